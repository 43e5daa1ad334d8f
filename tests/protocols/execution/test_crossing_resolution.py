"""A real ESAlgo run on the geometric schedule: every crossing measured to 20% plus one generation.

The run goes through ``es-bench run`` into a store; the ES training is then replayed with the
same seed and hyperparameters (evaluation does not touch the ES random streams) to find the end
of every generation, which is where the callback (and so an evaluation) can happen.
"""

from __future__ import annotations

from functools import cache

import pytest
from support.protocol_helpers import write

from es_bench.cli import main
from es_bench.protocols.execution.policy_evaluation import EvalTimer
from es_bench.protocols.execution.single_run import build_model
from es_bench.protocols.store import Store

FIRST, RATIO = 200, 1.25

PROTOCOL = f"""\
name: tiny-geometric
env: {{id: CartPole-v1}}
seeds: [0, 1]
budget: {{timesteps: 6000}}
eval: {{first_steps: {FIRST}, ratio: {RATIO}, episodes: 2}}
threshold: {{fractions: [0.05, 0.1, 0.2, 0.3], reference: {{random: 0, optimal: 500}}}}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {{population_size: 4, sigma: 0.1, learning_rate: 0.05, backend: serial}}
    policy_kwargs: {{net_arch: [8]}}
"""


@cache
def _generation_ends(seed: int, budget: int) -> tuple[int, ...]:
    """``num_timesteps`` at each callback of a replay of the run's ES training."""
    from stable_baselines3.common.callbacks import BaseCallback

    ends: list[int] = []

    class Ends(BaseCallback):
        es_bench_per_generation = True  # called where the protocol's callback is: generation ends

        def _on_step(self) -> bool:
            ends.append(int(self.model.num_timesteps))
            return self.model.num_timesteps < budget

    model = build_model(
        "ESAlgo",
        "MlpPolicy",
        "CartPole-v1",
        {},
        {"population_size": 4, "sigma": 0.1, "learning_rate": 0.05, "backend": "serial",
         "policy_kwargs": {"net_arch": [8]}},
        seed=seed,
    )
    model.learn(total_timesteps=budget, callback=Ends(), progress_bar=False)
    return tuple(ends)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("geo")
    out = tmp / "run"
    assert main(["run", str(write(tmp, PROTOCOL)), "--out", str(out), "--quiet", "--no-report"]) == 0
    with Store(out) as store:
        runs = store.runs()
        curves = {r.run_id: store.curve(r.run_id) for r in runs}
        return runs, curves, store.thresholds(), store.final_metrics()


def test_evaluations_happen_at_the_first_generation_end_after_each_due_point(run):
    runs, curves, _, _ = run
    timer = EvalTimer(first_steps=FIRST, ratio=RATIO)
    for r in runs:
        steps = [p.timesteps for p in curves[r.run_id]]
        ends = _generation_ends(r.seed, 6000)
        assert set(steps[1:]) <= set(ends), "the replay must see every evaluated step"
        assert steps[0] == 0  # at_start
        due = timer.geometric_after(0)
        for s in steps[1:-1]:  # the last one is the end-of-training evaluation
            assert s == min(e for e in ends if e >= due)  # the first generation end at/after it
            due = timer.geometric_after(s)


def test_every_crossing_within_20_percent_plus_one_generation(run):
    """(crossing - previous evaluation) <= 20% of the crossing's steps + the generation ending there.

    The previous evaluation q is followed by the due point d = the first schedule point after q
    (d - q <= 20% of d with ratio 1.25); the crossing's evaluation c is the first generation end
    at or after d, so c - q <= (d - q) + (c - the generation end before c).
    """
    runs, curves, thresholds, finals = run
    resolved = 0
    for r in runs:
        ends = _generation_ends(r.seed, 6000)
        curve = curves[r.run_id]
        for t in thresholds[r.run_id]:
            if not t.reached or t.eval_index == 0:
                assert t.prev_steps is None
                continue
            assert t.prev_steps == curve[t.eval_index - 1].timesteps
            generation = t.steps - max(e for e in [0, *ends] if e < t.steps)
            assert t.steps - t.prev_steps <= 0.2 * t.steps + generation, (t, ends)
            resolved += 1
        final = finals[r.run_id]
        assert final.cpu_wall_ratio == pytest.approx(final.cpu_seconds / final.seconds)
        assert final.load_average is not None and final.load_average >= 0
    assert resolved >= 2, "the thresholds are set so that some crossings come after the start"
