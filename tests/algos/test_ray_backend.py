"""ESAlgo(backend="ray"): bit-for-bit agreement with the local backends, and surviving killed actors.

All tests share one local Ray instance with 2 CPUs (module-scoped), so the file runs in about a
minute on a 2-core machine.
"""

from __future__ import annotations

import os
import signal
import sys
import time

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from es_bench import ESAlgo  # noqa: E402
from es_bench.errors import MissingDependencyError  # noqa: E402

ENV = "FlappyBird-v0"
POP = 16
STEPS = 3_000  # ~12 generations of 16 candidates


@pytest.fixture(scope="module")
def ray_cluster():
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="warning")
    yield
    ray.shutdown()


def _model(backend: str, n_workers: int | None = 2, seed: int = 0, **backend_kwargs) -> ESAlgo:
    return ESAlgo("MlpPolicy", ENV, population_size=POP, seed=seed, backend=backend,
                  n_workers=n_workers, backend_kwargs=backend_kwargs or None)


def _snapshot(model: ESAlgo) -> dict:
    state = model.es.state_dict()
    return {
        "theta": state["theta"],
        "m": state["m"],
        "v": state["v"],
        "generation": state["generation"],
        "obs_mean": model.obs_rms.mean.copy(),
        "obs_var": model.obs_rms.var.copy(),
        "obs_count": model.obs_rms.count,
        "num_timesteps": model.num_timesteps,
        "returns": [ep["r"] for ep in model.ep_info_buffer],
        "lengths": [ep["l"] for ep in model.ep_info_buffer],
    }


def _assert_identical(a: dict, b: dict) -> None:
    for key in a:
        if isinstance(a[key], np.ndarray):
            assert a[key].dtype == b[key].dtype, key
            assert np.array_equal(a[key], b[key]), key
        else:
            assert a[key] == b[key], key


@pytest.fixture(scope="module")
def reference() -> dict:
    """The processes backend's run (2 workers) that every Ray run must reproduce exactly."""
    model = _model("processes", 2)
    try:
        model.learn(STEPS)
        return _snapshot(model)
    finally:
        model.close()


def _learn_ray(n_workers: int | None = 2, on_submitted=None) -> tuple[dict, object]:
    model = _model("ray", n_workers)
    try:
        backend = model._get_backend()
        backend.on_submitted = on_submitted
        model.learn(STEPS)
        return _snapshot(model), backend.comm
    finally:
        model.close()


def _at_generation(gen: int, action):
    """An ``on_submitted`` hook that runs ``action(backend)`` once, in generation ``gen``."""
    calls = {"n": 0}

    def hook(backend) -> None:
        if calls["n"] == gen:
            action(backend)
        calls["n"] += 1

    return hook


@pytest.mark.parametrize("n_workers", [2, 1])
def test_bit_for_bit_with_processes_backend(ray_cluster, reference, n_workers):
    snap, comm = _learn_ray(n_workers)
    _assert_identical(reference, snap)
    assert comm.reruns == 0 and comm.generations == reference["generation"]
    assert comm.syncs == n_workers  # the replicas never needed the full state again


def test_rollout_progress_comes_as_each_slice_returns_and_changes_nothing(ray_cluster, reference):
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.reports: list[tuple[int, int]] = []  # (num_timesteps at the report, reported)

        def _on_step(self) -> bool:
            return True

        def es_bench_on_rollout_progress(self, num_timesteps: int) -> None:
            self.reports.append((self.model.num_timesteps, num_timesteps))

    model, progress = _model("ray", 2), Progress()
    try:
        model.learn(STEPS, callback=progress)
        _assert_identical(reference, _snapshot(model))
    finally:
        model.close()
    # two slices: one report per generation, when the first slice is back, within its generation
    assert len(progress.reports) == reference["generation"]
    starts = [before for before, _ in progress.reports] + [reference["num_timesteps"]]
    for (before, reported), end in zip(progress.reports, starts[1:], strict=True):
        assert before < reported < end


def test_serial_backend_gives_the_same_run(reference):
    model = _model("serial", None)
    try:
        model.learn(STEPS)
        _assert_identical(reference, _snapshot(model))
    finally:
        model.close()


def _wait_until_alive(actor, old_pid: int | None = None, timeout: float = 60.0) -> int:
    """Wait until ``actor`` answers from a process other than ``old_pid``; return its pid."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            pid = ray.get(actor.pid.remote(), timeout=5)
            if pid != old_pid:
                return pid
        except (ray.exceptions.RayActorError, ray.exceptions.GetTimeoutError):
            pass
        if time.monotonic() > deadline:
            raise TimeoutError("the actor did not come back")
        time.sleep(0.2)


def test_sigkilled_actor_mid_generation_loses_nothing(ray_cluster, reference):
    killed = []

    def kill(backend) -> None:
        pid = backend.actor_pids()[0]
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    model = _model("ray", 2)
    try:
        backend = model._get_backend()
        backend.on_submitted = _at_generation(2, kill)
        model.learn(STEPS)
        comm = backend.comm
        assert killed
        _assert_identical(reference, _snapshot(model))
        assert comm.reruns >= 1
        assert comm.generations == reference["generation"]  # no generation lost or repeated
        # Once Ray has restarted it, the actor gets the optimiser state again and its slice back.
        _wait_until_alive(backend.actors[0], killed[0])
        time.sleep(1.5)  # past the backend's probe patience
        reruns = comm.reruns
        model.learn(POP * 100, reset_num_timesteps=False)
        assert comm.syncs == 3 and comm.reruns == reruns  # 2 initial + 1 for the restarted actor
        assert all(slot.healthy for slot in backend.pool.slots)
    finally:
        model.close()


def test_ray_kill_with_restart_mid_generation(ray_cluster, reference):
    snap, comm = _learn_ray(2, _at_generation(1, lambda b: ray.kill(b.actors[1], no_restart=False)))
    _assert_identical(reference, snap)
    assert comm.reruns >= 1 and comm.dropped_workers == 0


def test_permanently_killed_actor_is_dropped(ray_cluster, reference):
    snap, comm = _learn_ray(2, _at_generation(1, lambda b: ray.kill(b.actors[0], no_restart=True)))
    _assert_identical(reference, snap)
    assert comm.reruns >= 1 and comm.dropped_workers == 1


def test_out_of_step_replica_is_resynced(ray_cluster, reference):
    model = _model("ray", 2)
    try:
        backend = model._get_backend()
        model.learn(POP * 100)
        # Give actor 1 other parameters behind the driver's back: its next slice must be refused
        # (fingerprint mismatch), the actor re-synced and the slice re-run; results unchanged.
        es = backend.strategy
        state = es.state_dict()
        wrong = (type(es), {**state, "theta": state["theta"] + np.float32(0.5)})
        ray.get(backend.actors[1].sync.remote(wrong))
        syncs = backend.comm.syncs
        model.learn(STEPS - model.num_timesteps, reset_num_timesteps=False)
        assert backend.comm.reruns == 1 and backend.comm.syncs == syncs + 1
        _assert_identical(reference, _snapshot(model))
    finally:
        model.close()


def test_restarted_actor_without_replica_is_resynced(ray_cluster, reference):
    model = _model("ray", 2)
    try:
        backend = model._get_backend()
        model.learn(POP * 100)
        old = backend.actor_pids()[1]
        ray.kill(backend.actors[1], no_restart=False)  # between generations
        _wait_until_alive(backend.actors[1], old)
        syncs = backend.comm.syncs
        model.learn(STEPS - model.num_timesteps, reset_num_timesteps=False)
        assert backend.comm.reruns == 1 and backend.comm.syncs == syncs + 1
        _assert_identical(reference, _snapshot(model))
    finally:
        model.close()


def test_large_population_matches_serial_backend(ray_cluster):
    # 512 candidates: the driver (multi-threaded BLAS) and the 1-thread actors must apply the
    # same update bit for bit (the noise is summed in a fixed order), and each replica reuses
    # its own slice's noise rows in the update; the results are the serial backend's.
    snaps = []
    for backend in ("serial", "ray"):
        model = ESAlgo("MlpPolicy", ENV, population_size=512, seed=3, backend=backend, n_workers=2)
        try:
            model.learn(512 * 16 * 3)
            snaps.append(_snapshot(model))
            if backend == "ray":
                assert model._backend.comm.syncs == 2  # no replica ever fell out of step
        finally:
            model.close()
    _assert_identical(*snaps)


def test_bytes_per_generation(ray_cluster):
    model = _model("ray", 2)
    try:
        model.learn(POP * 200)
        comm = model._backend.comm
        per_gen = comm.per_generation()
        num_params = model.es.num_params
        obs_dim = int(np.prod(model.observation_space.shape))
        # Returns + lengths + per-candidate observation sums (float64), plus pickling framing.
        assert comm.last_from_workers < POP * (16 + 16 * obs_dim) + 2 * 1500
        # To each actor: noise + episode seeds, obs mean/var, slice bounds and fingerprint, then
        # the fitness vector; never the parameters after the first full state.
        assert per_gen["to_workers"] < 2 * 2000 < num_params * 4
        assert comm.syncs == 2 and comm.sync_bytes >= 2 * 3 * num_params * 4
    finally:
        model.close()


def test_without_ray_installed_the_error_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    model = ESAlgo("MlpPolicy", ENV, population_size=4, seed=0, backend="ray", n_workers=1)
    with pytest.raises(MissingDependencyError, match=r"pip install 'es-bench\[ray\]'"):
        model.learn(100)
    model.close()


@pytest.mark.parametrize("option", ["num_cpu", "param_sync", "obs_stats"])
def test_bad_options_are_one_line_errors(option):
    from es_bench.errors import ConfigError

    with pytest.raises(ConfigError, match=f"invalid backend_kwargs: got '{option}'; backend 'ray' "
                                          "takes address, num_cpus_per_worker") as info:
        _model("ray", 2, **{option: 1})
    assert "\n" not in str(info.value)


def test_workers_the_cluster_cannot_place_do_not_block_training(ray_cluster, reference):
    # 2 CPUs, 1.5 per worker: only one of the two actors can start; it evaluates both slices.
    model = _model("ray", 2, num_cpus_per_worker=1.5, startup_timeout_s=20)  # slack for a loaded machine
    try:
        with pytest.warns(RuntimeWarning, match="1 of 2 Ray ES workers did not start"):
            model._get_backend()
        model.learn(STEPS)
        _assert_identical(reference, _snapshot(model))
    finally:
        model.close()


def test_no_placeable_worker_is_a_one_line_error(ray_cluster):
    from es_bench.errors import EsBenchError

    model = _model("ray", 1, num_cpus_per_worker=3, startup_timeout_s=1)
    with pytest.raises(EsBenchError, match="none of the 1 Ray ES workers started within 1 s"):
        model.learn(100)
    model.close()
