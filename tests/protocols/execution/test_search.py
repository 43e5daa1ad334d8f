"""Optuna searches run into the store: trials are runs, a killed search resumes on the same sequence."""

from __future__ import annotations

import statistics
import sys

import pytest
from support.protocol_helpers import write

from es_bench.errors import ConfigError
from es_bench.protocols.execution import executors
from es_bench.protocols.execution.runner import run_protocol
from es_bench.protocols.execution.search import SearchPlan, trial_seed
from es_bench.protocols.results.metrics import run_objective
from es_bench.protocols.store import Store
from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.plan import resolve_thresholds, trial_runs

PROTOCOL = """\
name: search
env: {{id: FlappyBird-v0}}
seeds: [0]
budget: {{timesteps: 300}}
eval: {{every_steps: 150, episodes: 1}}
threshold: {{fractions: [0.01]}}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {{population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}}
    policy_kwargs: {{net_arch: [4]}}
    search:
      trials: {trials}
      sampler: tpe
      startup_trials: 1
      seed: {seed}
      params:
        sigma: {{low: 0.01, high: 0.5, log: true}}
        learning_rate: {{low: 0.001, high: 0.1}}
        population_size: {{choices: [4, 6]}}
"""


def _run(tmp_path, out, trials: int, seed: int = 3):
    path = write(tmp_path, PROTOCOL.format(trials=trials, seed=seed), f"p{trials}-{seed}.yaml")
    return run_protocol(path, out=out, progress=False)


def _trials(out) -> list[tuple[int, dict, str]]:
    """(trial number, values, run id) of each stored run, by trial number."""
    with Store(out, readonly=True) as store:
        runs = store.runs()
    assert all(r.status == "finished" for r in runs)
    return sorted((r.grid_index, r.grid_point, r.run_id) for r in runs)


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """An uninterrupted 3-trial search."""
    tmp = tmp_path_factory.mktemp("straight")
    result = _run(tmp, tmp / "out", 3)
    return tmp, result


def test_trials_are_runs_in_the_store(straight):
    tmp, result = straight
    assert (result.total, result.skipped, len(result.outcomes)) == (3, 0, 3)
    trials = _trials(tmp / "out")
    assert [n for n, _, _ in trials] == [0, 1, 2]
    assert len({repr(sorted(p.items())) for _, p, _ in trials}) == 3  # three different suggestions
    p = load_protocol(tmp / "p3-3.yaml", build=False).protocol
    thresholds = resolve_thresholds(p)
    with Store(tmp / "out", readonly=True) as store:
        for number, point, run_id in trials:
            (spec,) = trial_runs(p, "es", number, point, thresholds)
            record = store.run(run_id)
            assert spec.run_id == run_id and record.config == spec.config()
            assert record.config["trial"]["number"] == number
            assert record.config["hyperparams"]["sigma"] == point["sigma"]
            assert record.label.startswith(f"es[trial={number},sigma=")
            assert 0.01 <= point["sigma"] <= 0.5 and 0.001 <= point["learning_rate"] <= 0.1
            assert point["population_size"] in (4, 6)
        # the objective told to Optuna: steps to the 1% threshold, the median over the seeds
        plan = SearchPlan(p, thresholds, store)
        (spec,) = trial_runs(p, "es", 0, trials[0][1], thresholds)
        expected = run_objective(
            "steps_to_threshold",
            store.final_metrics(spec.run_id)[spec.run_id],
            store.thresholds(spec.run_id)[spec.run_id],
            0.01,
        )
        assert plan.trial_value(p.algorithms["es"].search, [spec]) == statistics.median([expected])
        assert plan.stored_ids == {run_id for _, _, run_id in trials}
        assert (plan.total, plan.done) == (3, 3)


def test_a_search_stopped_after_2_trials_asks_the_same_third_trial(straight, tmp_path):
    tmp, _ = straight
    first = _run(tmp_path, tmp_path / "out", 2)
    assert (first.total, len(first.outcomes)) == (2, 2)
    second = _run(tmp_path, tmp_path / "out", 3)  # the study grows by a trial
    assert (second.total, second.skipped, len(second.outcomes)) == (3, 2, 1)
    assert _trials(tmp_path / "out") == _trials(tmp / "out")


def test_a_search_killed_during_a_trial_resumes_it(straight, tmp_path, monkeypatch):
    tmp, _ = straight
    run = executors.LocalExecutor.run

    def killed_in_trial_2(self, specs, *args, **kwargs):
        if any(s.trial is not None and s.trial["number"] == 2 for s in specs):
            raise KeyboardInterrupt
        yield from run(self, specs, *args, **kwargs)

    monkeypatch.setattr(executors.LocalExecutor, "run", killed_in_trial_2)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path, tmp_path / "out", 3)
    with Store(tmp_path / "out", readonly=True) as store:
        assert sorted((r.grid_index, r.status) for r in store.runs()) == [
            (0, "finished"),
            (1, "finished"),
            (2, "pending"),
        ]
    monkeypatch.setattr(executors.LocalExecutor, "run", run)
    resumed = _run(tmp_path, tmp_path / "out", 3)
    assert (resumed.skipped, len(resumed.outcomes)) == (2, 1)
    assert _trials(tmp_path / "out") == _trials(tmp / "out")


def test_a_rerun_of_a_finished_search_runs_nothing(straight):
    tmp, _ = straight
    again = _run(tmp, tmp / "out", 3)
    assert (again.total, again.skipped, again.outcomes) == (3, 3, [])


def test_another_search_seed_is_another_study(straight):
    tmp, _ = straight
    changed = r"holds results of a different protocol \(algorithms\.es\.search\.seed: 3 -> 4"
    with pytest.raises(ConfigError, match=changed):
        _run(tmp, tmp / "out", 3, seed=4)


def test_each_trial_has_its_own_sampler_seed():
    assert trial_seed(3, 0) == trial_seed(3, 0)
    assert len({trial_seed(3, n) for n in range(100)} | {trial_seed(4, 0)}) == 101


def test_a_search_without_optuna_fails_before_any_run(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna -> ImportError
    missing = r'a search: needs Optuna, which is not installed; pip install "es-bench\[optuna\]"'
    with pytest.raises(ConfigError, match=missing):
        _run(tmp_path, tmp_path / "out", 3)
    with Store(tmp_path / "out", readonly=True) as store:
        assert store.runs() == []
