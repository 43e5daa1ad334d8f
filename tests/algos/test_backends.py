import numpy as np
import pytest

from es_bench.algos import ESAlgo
from es_bench.algos.backends import SerialBackend, backend_names, register_backend
from es_bench.errors import ConfigError, NonFiniteReturnError


def train(env_id: str, backend: str, generations_per_call: int = 3, calls: int = 2, **kw) -> ESAlgo:
    model = ESAlgo("MlpPolicy", env_id, population_size=8, sigma=0.1, learning_rate=0.05, seed=5,
                   backend=backend, n_workers=2, episodes_per_candidate=2, **kw)
    for _ in range(calls):
        stop = model._n_updates + generations_per_call
        model.learn(10**9, callback=lambda _l, _g, stop=stop: model._n_updates < stop,
                    reset_num_timesteps=False)
    return model


def snapshot(model: ESAlgo) -> tuple:
    return (model.get_flat_params(), model.num_timesteps, model.obs_rms.mean.copy(),
            model.obs_rms.var.copy(), model.es.fingerprint())


def assert_same(a: tuple, b: tuple) -> None:
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]
    np.testing.assert_array_equal(a[2], b[2])
    np.testing.assert_array_equal(a[3], b[3])
    assert a[4] == b[4]


@pytest.mark.parametrize("env_id", ["CartPole-v1", "FlappyBird-v0", "Pendulum-v1"])
def test_serial_and_processes_agree_bit_for_bit(env_id):
    serial = train(env_id, "serial")
    procs = train(env_id, "processes")
    try:
        assert procs._backend.n_workers == 2
        assert_same(snapshot(serial), snapshot(procs))
    finally:
        procs.close()


@pytest.mark.parametrize("shared", [True, False], ids=["shared-noise", "rebuilt-noise"])
@pytest.mark.parametrize(("population", "workers", "antithetic"),
                         [(10, 3, True), (5, 2, False)], ids=["pair-across-workers", "plain"])
def test_processes_noise_sharing_keeps_results_bit_for_bit(monkeypatch, population, workers,
                                                          antithetic, shared):
    # 10 on 3 workers: slices 0-3, 4-6, 7-9, so the antithetic pair (6, 7) spans two workers.
    from es_bench.algos import backends

    if not shared:  # as on a machine without /dev/shm (or with too little of it)
        monkeypatch.setattr(backends.SharedNoise, "create", classmethod(lambda *a: None))
    kw = dict(population_size=population, sigma=0.1, learning_rate=0.05, seed=3,
              antithetic=antithetic)
    serial = ESAlgo("MlpPolicy", "CartPole-v1", backend="serial", **kw)
    procs = ESAlgo("MlpPolicy", "CartPole-v1", backend="processes", n_workers=workers, **kw)
    asks, ask = [], procs.es.ask
    procs.es.ask = lambda: asks.append(ask()) or asks[-1]
    try:
        for m in (serial, procs):
            m.learn(10**9, callback=lambda _l, _g, m=m: m._n_updates < 4)
        backend = procs._backend
        assert (backend._shared is not None) == shared
        if shared:  # the workers' rows make up the whole noise matrix of the last generation
            np.testing.assert_array_equal(backend.shared_noise(asks[-1]), procs.es.noise(asks[-1]))
        else:
            assert backend.shared_noise(asks[-1]) is None
        assert_same(snapshot(serial), snapshot(procs))
    finally:
        procs.close()


def test_shared_noise_file_is_removed():
    import glob

    before = set(glob.glob("/dev/shm/es_bench_noise_*"))
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=4, seed=0, backend="processes",
                   n_workers=2)
    model.learn(1)
    model.close()
    assert set(glob.glob("/dev/shm/es_bench_noise_*")) <= before


def test_replicas_resync_after_parameters_change_outside_learn():
    models = [train("CartPole-v1", b, calls=1) for b in ("serial", "processes")]
    for m in models:
        m.set_flat_params(m.get_flat_params() * 0.5)
        stop = m._n_updates + 2
        m.learn(10**9, callback=lambda _l, _g, m=m, stop=stop: m._n_updates < stop,
                reset_num_timesteps=False)
    try:
        assert_same(snapshot(models[0]), snapshot(models[1]))
    finally:
        models[1].close()


def test_worker_errors_reach_the_caller_with_their_type():
    model = ESAlgo("MlpPolicy", "es_bench_test/NaNReward-v0", population_size=4, sigma=5.0,
                   seed=0, backend="processes", n_workers=2)
    try:
        with pytest.raises(NonFiniteReturnError, match="returned nan"):
            model.learn(10_000)
    finally:
        model.close()


def test_processes_backend_needs_a_rebuildable_env():
    from stable_baselines3.common.env_util import make_vec_env

    model = ESAlgo("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2), backend="processes")
    with pytest.raises(ConfigError, match="can only be evaluated in-process"):
        model.learn(1000)


def test_auto_backend_choice():
    assert ESAlgo("MlpPolicy", "FlappyBird-v0").resolved_backend() == "serial"
    assert ESAlgo("MlpPolicy", "CartPole-v1", n_workers=2).resolved_backend() == "processes"
    assert ESAlgo("MlpPolicy", "CartPole-v1", n_workers=1).resolved_backend() == "serial"


def test_backends_are_pluggable():
    class CountingSerial(SerialBackend):
        name = "counting"
        calls = 0

        def evaluate(self, ask, task):
            CountingSerial.calls += 1
            return super().evaluate(ask, task)

    register_backend("counting", CountingSerial)
    assert "counting" in backend_names()
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=4, seed=1, backend="counting")
    model.learn(500)
    assert isinstance(model._backend, CountingSerial)
    assert CountingSerial.calls == model._n_updates >= 1
    reference = ESAlgo("MlpPolicy", "CartPole-v1", population_size=4, seed=1, backend="serial")
    reference.learn(500)
    np.testing.assert_array_equal(model.get_flat_params(), reference.get_flat_params())


def test_backend_kwargs_reach_the_backend_and_bad_keys_name_the_valid_ones():
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=4, seed=0, backend="processes",
                   n_workers=2, backend_kwargs={"start_method": "spawn"})
    try:
        model.learn(1)
        assert model._backend._procs[0]._start_method == "spawn"
    finally:
        model.close()
    with pytest.raises(ConfigError, match=r"invalid backend_kwargs: got 'num_cpu'; backend 'ray' "
                                          r"takes address, num_cpus_per_worker, max_restarts") as info:
        ESAlgo("MlpPolicy", "CartPole-v1", backend="ray", backend_kwargs={"num_cpu": 1})
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="backend 'serial' takes no options"):
        ESAlgo("MlpPolicy", "CartPole-v1", backend="serial", backend_kwargs={"start_method": "fork"})
    with pytest.raises(ConfigError, match="backend 'auto' takes start_method"):
        ESAlgo("MlpPolicy", "CartPole-v1", backend_kwargs={"address": "auto"})
    with pytest.raises(ConfigError, match="invalid start_method: got 'thread'"):
        ESAlgo("MlpPolicy", "CartPole-v1", backend="processes", backend_kwargs={"start_method": "thread"})
    with pytest.raises(ConfigError, match="invalid num_cpus_per_worker: got 0"):
        ESAlgo("MlpPolicy", "CartPole-v1", backend="ray", backend_kwargs={"num_cpus_per_worker": 0})
    with pytest.raises(ConfigError, match="invalid backend_kwargs: got"):
        ESAlgo("MlpPolicy", "CartPole-v1", backend_kwargs=["start_method"])
    # "auto" passes each backend only its own options: serial here (a native vector env)
    auto = ESAlgo("MlpPolicy", "FlappyBird-v0", population_size=4, seed=0,
                  backend_kwargs={"start_method": "spawn"})
    auto.learn(1)
    assert auto.resolved_backend() == "serial" and isinstance(auto._backend, SerialBackend)


def test_backend_kwargs_are_saved_and_can_be_replaced_at_load(tmp_path):
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=4, seed=0, backend="processes",
                   n_workers=2, backend_kwargs={"start_method": "forkserver"})
    model.save(tmp_path / "m.zip")
    assert ESAlgo.load(tmp_path / "m.zip").backend_kwargs == {"start_method": "forkserver"}
    loaded = ESAlgo.load(tmp_path / "m.zip", env="CartPole-v1", backend_kwargs={"start_method": "fork"})
    assert loaded.backend_kwargs == {"start_method": "fork"}
    with pytest.raises(ConfigError, match="backend 'processes' takes start_method"):
        ESAlgo.load(tmp_path / "m.zip", backend_kwargs={"address": "auto"})


@pytest.mark.parametrize(
    ("env_id", "population", "workers", "episodes", "shaping"),
    [("es_bench_test/TinyImage-v0", 4, 2, 2, "centered_rank"),
     ("es_bench_test/TinyImageBox-v0", 4, 2, 2, "none"),
     ("es_bench_test/TinyImageBox-v0", 4, 4, 1, "none")],
    ids=["discrete", "continuous", "continuous-one-candidate-per-worker"],
)
def test_cnn_policy_serial_and_processes_agree_bit_for_bit(env_id, population, workers, episodes,
                                                           shaping):
    # The continuous cases feed every output's last bit into the update (raw-return weights);
    # the last one gives each worker a single candidate, where PyTorch's batch-of-one matmul
    # used to round differently from the serial batch (see batched.torch_forward._one_thread).
    kw = dict(population_size=population, seed=0, episodes_per_candidate=episodes,
              fitness_shaping=shaping,
              policy_kwargs={"features_extractor_kwargs": {"features_dim": 16}})
    serial = ESAlgo("CnnPolicy", env_id, backend="serial", **kw)
    procs = ESAlgo("CnnPolicy", env_id, backend="processes", n_workers=workers, **kw)
    try:
        for m in (serial, procs):
            m.learn(10**9, callback=lambda _l, _g, m=m: m._n_updates < 3)
        np.testing.assert_array_equal(serial.get_flat_params(), procs.get_flat_params())
        assert serial.num_timesteps == procs.num_timesteps
    finally:
        procs.close()


def test_the_processes_master_drains_every_workers_progress_while_it_waits():
    """Worker 1's pulses are read while worker 0 has not answered (sequential reads would block)."""
    import multiprocessing as mp
    import threading

    from es_bench.algos.process_backend import _gather
    from es_bench.algos.rollouts import Pulse

    (m0, w0), (m1, w1) = mp.Pipe(), mp.Pipe()
    seen: list[int] = []
    saw_worker_1 = threading.Event()

    def report(total: int) -> None:
        seen.append(total)
        if total >= 30:
            saw_worker_1.set()

    in_time: list[bool] = []

    def worker_0() -> None:  # answers only once worker 1's progress has been read (or after 10 s)
        in_time.append(saw_worker_1.wait(10))
        w0.send(("pulse", 5))
        w0.send(("ok", "slice 0"))

    for steps in (10, 20, 30):
        w1.send(("pulse", steps))
    w1.send(("ok", "slice 1"))
    thread = threading.Thread(target=worker_0)
    thread.start()
    answers = _gather([m0, m1], Pulse(report))
    thread.join()
    assert in_time == [True]  # worker 1 was heard before worker 0 answered
    assert answers == [("ok", "slice 0"), ("ok", "slice 1")]
    assert seen == [10, 20, 30, 35]  # the sum of each worker's latest count
