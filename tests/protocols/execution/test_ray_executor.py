"""``es-bench run --executor ray``: the same stored results as the local executor, one writer, resume.

One local Ray instance with 2 CPUs for the module; a 4-run protocol (ES + PPO on FlappyBird-v0,
2 seeds) takes a few seconds per executor.
"""

from __future__ import annotations

import os
import signal
import sys

import pytest

ray = pytest.importorskip("ray")

from es_bench.cli import main  # noqa: E402
from es_bench.protocols.execution import runner  # noqa: E402
from es_bench.protocols.execution.ray_executor import RayExecutor  # noqa: E402
from es_bench.protocols.store import Store  # noqa: E402

PROTOCOL = """\
name: tiny-ray
env: {id: FlappyBird-v0}
seeds: [0, 1]
budget: {timesteps: 3000}
eval: {every_steps: 1500, episodes: 2}
threshold: {fractions: [0.01, 0.25]}
save_models: true
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {population_size: 8, sigma: 0.05, learning_rate: 0.01, backend: serial}
    policy_kwargs: {net_arch: [16]}
  ppo:
    algo: PPO
    hyperparams: {n_steps: 256, batch_size: 64, n_epochs: 2}
    policy_kwargs: {net_arch: [16]}
"""


@pytest.fixture(scope="module")
def protocol(tmp_path_factory):
    path = tmp_path_factory.mktemp("proto") / "tiny.yaml"
    path.write_text(PROTOCOL, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def local_run(protocol, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "run"
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report"]) == 0
    return out


@pytest.fixture(scope="module")
def ray_cluster():
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="warning")
    yield
    ray.shutdown()


def _deterministic(out) -> dict:
    """Everything stored that does not depend on wall-clock time."""
    with Store(out) as store:
        runs = {r.run_id: r for r in store.runs()}
        curves = {
            run_id: [
                (p.eval_index, p.phase, p.timesteps, p.return_mean, p.return_std, p.n_episodes,
                 p.length_mean, tuple(p.returns))
                for p in points
            ]
            for run_id, points in store.curves().items()
        }
        finals = {
            run_id: (f.final_return_mean, f.final_return_std, f.timesteps, f.pretrain_timesteps,
                     f.n_evals, f.stop_reason, f.auc_steps)
            for run_id, f in store.final_metrics().items()
        }
        thresholds = {
            run_id: [(t.fraction, t.threshold, t.reached, t.steps, t.eval_index) for t in ts]
            for run_id, ts in store.thresholds().items()
        }
    return {
        "status": {k: r.status for k, r in runs.items()},
        "curves": curves,
        "finals": finals,
        "thresholds": thresholds,
    }


def test_ray_executor_stores_the_local_executor_results(ray_cluster, protocol, local_run, tmp_path):
    out = tmp_path / "ray"
    assert main(["run", str(protocol), "--out", str(out), "--executor", "ray", "--quiet", "--no-report"]) == 0
    local, remote = _deterministic(local_run), _deterministic(out)
    assert set(remote["status"].values()) == {"finished"} and len(remote["status"]) == 4
    assert remote == local
    for run_id in remote["status"]:  # the models came back to the driver's run directory
        assert (out / "models" / f"{run_id}.zip").stat().st_size > 0
    assert not list(out.rglob("*.part"))

    # Resume semantics unchanged: a rerun finds every run finished and redoes none.
    assert main(["run", str(protocol), "--out", str(out), "--executor", "ray", "--quiet", "--no-report"]) == 0
    with Store(out) as store:
        assert [r.attempts for r in store.runs()] == [1, 1, 1, 1]
        assert len(store.sessions()) == 1  # a rerun with nothing left records no session


def test_interrupted_ray_run_resumes_only_the_unfinished_runs(ray_cluster, protocol, local_run, tmp_path):
    out = tmp_path / "resume"
    # A first invocation that stops after two runs (as a killed driver would leave it).
    original = runner.make_executor

    class StopAfterTwo(RayExecutor):
        def run(self, specs, run_dir, session_id, on_event=None):
            for n, outcome in enumerate(super().run(specs, run_dir, session_id, on_event)):
                yield outcome
                if n == 1:
                    raise KeyboardInterrupt

    runner.make_executor = lambda *args, **kwargs: StopAfterTwo(1)
    try:
        code = main(["run", str(protocol), "--out", str(out), "--executor", "ray", "--quiet", "--no-report"])
    finally:
        runner.make_executor = original
    assert code == 130
    with Store(out) as store:
        statuses = sorted(r.status for r in store.runs())
    assert statuses.count("finished") == 2
    assert main(["run", str(protocol), "--out", str(out), "--executor", "ray", "--quiet", "--no-report"]) == 0
    assert _deterministic(out) == _deterministic(local_run)
    with Store(out) as store:
        assert [r.attempts for r in store.runs()] == [1, 1, 1, 1]  # nothing finished was redone


def test_a_killed_ray_worker_reruns_its_run(ray_cluster, protocol, local_run, tmp_path, monkeypatch):
    out = tmp_path / "killed"
    killed: dict[str, int] = {}

    class KillFirstPPO(RayExecutor):
        def _drain(self, queue, store, on_event):
            super()._drain(queue, store, on_event)
            for run_id, pid in list(self.worker_pids.items()):
                if not killed and "ppo" in self._labels.get(run_id, ""):
                    os.kill(pid, signal.SIGKILL)
                    killed[run_id] = pid

        def run(self, specs, run_dir, session_id, on_event=None):
            self._labels = {s.run_id: s.label for s in specs}
            yield from super().run(specs, run_dir, session_id, on_event)

    executor = KillFirstPPO(2)
    monkeypatch.setattr(runner, "make_executor", lambda *args, **kwargs: executor)
    assert main(["run", str(protocol), "--out", str(out), "--executor", "ray", "--quiet", "--no-report"]) == 0
    assert killed
    with Store(out) as store:
        attempts = {r.run_id: r.attempts for r in store.runs()}
    (run_id,) = killed
    assert attempts[run_id] == 2  # claimed again: the dead attempt's rows are gone
    assert _deterministic(out) == _deterministic(local_run)


def test_address_needs_the_ray_executor(protocol, capsys):
    assert main(["run", str(protocol), "--executor", "local", "--address", "x:1"]) == 2
    assert "needs --executor ray" in capsys.readouterr().err


def test_without_ray_the_error_says_how_to_install(protocol, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    code = main(["run", str(protocol), "--out", str(tmp_path / "x"), "--executor", "ray", "--quiet"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'es-bench[ray]'" in err[0]
