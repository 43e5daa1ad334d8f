"""Results do not depend on the machine's load: the same protocol, run on a quiet machine and
under a CPU hog, stores the same curves, crossings and final returns for ES, DQN, PPO and
ES-pretrained DQN (only seconds and the contention fields may differ).

Evaluations are due on env steps (a geometric schedule), never on seconds, so nothing in the
stored steps or returns can move with the load; this test is the proof, not the assumption.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from es_bench.protocols.execution.runner import run_protocol
from es_bench.protocols.results.conditions import CONTENDED_RATIO
from es_bench.protocols.store import Store
from tests.support.protocol_helpers import write

PROTOCOL = """\
name: load-invariance
env: {id: FlappyBird-v0}
seeds: [3, 4]
budget: {timesteps: 3000}
eval: {first_steps: 250, ratio: 1.5, max_gap_steps: 1000, episodes: 2, deterministic: true}
threshold: {definition: paper, fractions: [0.002, 0.25]}
executor: {jobs: 1}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}
    policy_kwargs: {net_arch: [16]}
  dqn:
    algo: DQN
    n_envs: 4
    hyperparams: {learning_starts: 200, buffer_size: 2000, train_freq: 1, gradient_steps: 1,
                  target_update_interval: 200, exploration_fraction: 0.5}
    policy_kwargs: {net_arch: [16]}
  ppo:
    algo: PPO
    n_envs: 4
    hyperparams: {n_steps: 128, batch_size: 128, n_epochs: 2}
    policy_kwargs: {net_arch: [16]}
  es_dqn:
    algo: DQN
    n_envs: 4
    pretrain: {from: es, timesteps: 1500}
    hyperparams: {learning_starts: 200, buffer_size: 2000, train_freq: 1, gradient_steps: 1,
                  target_update_interval: 200, exploration_fraction: 0.5}
    policy_kwargs: {net_arch: [16]}
"""

HOG = "import time\nend = time.time() + 600\nwhile time.time() < end:\n    pass\n"


def _results(run_dir: Path) -> dict[str, tuple]:
    """Everything a run stores that must not depend on the load, by run id."""
    with Store(run_dir / "store.sqlite", readonly=True) as store:
        curves = store.curves()
        finals = store.final_metrics()
        thresholds = store.thresholds()
        out = {}
        for run in store.runs():
            assert run.status == "finished", (run.run_id, run.status)
            points = tuple(
                (p.eval_index, p.phase, p.timesteps, p.return_mean, p.return_std, p.length_mean, *p.returns)
                for p in curves[run.run_id]
            )
            final = finals[run.run_id]
            crossings = tuple(
                (t.fraction, t.threshold, t.reached, t.steps, t.eval_index, t.prev_steps)
                for t in thresholds.get(run.run_id, [])
            )
            out[run.run_id] = (
                points, final.final_return_mean, final.timesteps, final.pretrain_timesteps, crossings
            )
        return out


def _ratios(run_dir: Path) -> list[float]:
    with Store(run_dir / "store.sqlite", readonly=True) as store:
        return [m.cpu_wall_ratio for m in store.final_metrics().values()]


@pytest.mark.slow
def test_a_cpu_hog_changes_no_stored_step_or_return(tmp_path: Path) -> None:
    protocol = write(tmp_path, PROTOCOL)
    quiet = run_protocol(protocol, out=tmp_path / "quiet", progress=False)
    assert not quiet.failed
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(2 * cores)]
    try:
        time.sleep(0.5)
        loaded = run_protocol(protocol, out=tmp_path / "loaded", progress=False)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert not loaded.failed
    a, b = _results(tmp_path / "quiet"), _results(tmp_path / "loaded")
    assert set(a) == set(b) and len(a) == 8
    assert a == b
    # the load was real: runs under it got less than a core (the leaderboards flag them contended)
    assert min(_ratios(tmp_path / "loaded")) < CONTENDED_RATIO
    # the runs did learn something measurable: not a comparison of empty curves
    assert all(len(points) >= 4 for points, *_ in a.values())
