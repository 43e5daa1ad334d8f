"""The one summary every table uses: censored medians per configuration, grid robustness."""

from __future__ import annotations

import dataclasses
import math

import pytest

from es_bench.protocols.results import stats
from es_bench.protocols.results.loading import Group, RunData
from es_bench.protocols.results.summary import (
    HORIZON_NOTE,
    IQM_NOTE,
    PROBABILITY_NOTE,
    STATISTICS_NOTE,
    compare_pretrained,
    headline_cells,
    headline_columns,
    robustness,
    summarize,
)
from es_bench.protocols.store import FinalMetrics, RunRecord, ThresholdRecord

FRACTION = 0.25


def _run(entry: str, grid_index: int, seed: int, reached: bool, seconds: float, final: float) -> RunData:
    run_id = f"{entry}-{grid_index}-{seed}"
    record = RunRecord(run_id, run_id, entry, "PPO", seed, grid_index, {"lr": grid_index}, None, {})
    metrics = FinalMetrics(
        run_id, final, 0.0, 1000, 100.0, 100.0, 100.0, 0, 0.0, final, final, 3, "timesteps"
    )
    steps = int(seconds * 10)
    threshold = ThresholdRecord(
        run_id, FRACTION, 1.0, reached, seconds, steps, seconds, 0 if reached else None
    )
    return RunData(record, (), metrics, {FRACTION: threshold})


def _group(entry: str, grid_index: int, runs: list[tuple[bool, float]], final: float = 1.0) -> Group:
    data = [_run(entry, grid_index, seed, ok, t, final + seed) for seed, (ok, t) in enumerate(runs)]
    return Group(f"{entry}[lr={grid_index}]", entry, "PPO", grid_index, {"lr": grid_index}, None, data)


def test_censored_runs_count_as_never_in_the_median() -> None:
    s = summarize(_group("a", 0, [(True, 10), (True, 30), (False, 99)]), [FRACTION])
    t = s.thresholds[FRACTION]
    assert t.seconds.median == 30  # not 20: the censored run counts as slower than all
    assert t.steps.median == 300
    assert (t.seconds.n_success, t.seconds.n_total) == (2, 3)
    half = summarize(_group("a", 0, [(True, 10), (True, 20), (False, 50), (False, 60)]), [FRACTION])
    assert math.isinf(half.thresholds[FRACTION].seconds.median)


def test_grid_robustness_from_the_same_censored_medians() -> None:
    summaries = [
        summarize(_group("a", 0, [(True, 10), (True, 20), (True, 30)]), [FRACTION]),  # median 20
        summarize(_group("a", 1, [(True, 40), (True, 80), (False, 99)]), [FRACTION]),  # median 80
        summarize(_group("a", 2, [(False, 99), (False, 99), (True, 5)]), [FRACTION]),  # not reached
        summarize(_group("b", 0, [(True, 1)]), [FRACTION]),  # no grid: skipped
    ]
    (row,) = robustness(summaries, FRACTION)
    assert row.entry == "a"
    assert (row.n_configs, row.n_reached) == (3, 2)
    assert (row.n_runs_reached, row.n_runs) == (6, 9)
    assert (row.min_median, row.max_median) == (20, 80)
    assert row.spread == pytest.approx(4.0)


def test_grid_robustness_when_no_configuration_reaches() -> None:
    summaries = [summarize(_group("a", i, [(False, 9)]), [FRACTION]) for i in range(2)]
    (row,) = robustness(summaries, FRACTION)
    assert row.n_reached == 0 and math.isnan(row.spread) and math.isinf(row.min_median)


def test_headline_cells_match_their_columns() -> None:
    s = summarize(_group("a", 0, [(True, 10), (True, 30), (False, 99)]), [FRACTION])
    assert headline_columns(FRACTION) == [
        "final return IQM [95% CI]",
        "time to 25% [s] median [n/N]",
        "time to 25% [env steps] median [n/N]",
    ]
    cells = headline_cells(s, FRACTION)
    assert cells[1:] == ["30 [2/3]", "300 [2/3]"]
    assert cells[0] == s.final_return.format()
    assert headline_cells(s, 0.5)[1:] == ["not measured", "not measured"]


def test_final_return_interval_is_the_order_statistic_one_with_its_coverage() -> None:
    # finals 1, 2, 3 (final + seed): 3 seeds -> IQM = mean = 2; interval = range [1, 3]; at 3
    # seeds the measured coverage is far below 93% (the range of 3 covers the median 75% of
    # the time), so the cell says how much it is
    s = summarize(_group("a", 0, [(True, 10), (True, 30), (False, 99)]), [FRACTION])
    est = s.final_return
    assert (est.value, est.low, est.high) == (2.0, 1.0, 3.0)
    coverage = stats.measured_coverage("iqm", "order_statistic", 3)
    assert coverage is not None and coverage < stats.ACCEPTED_COVERAGE
    assert est.coverage == coverage
    assert headline_cells(s, FRACTION)[0] == f"2 [1, 3] ({math.floor(100 * coverage)}% CI)"
    assert summarize(_group("a", 0, [(True, 10), (True, 30), (False, 99)]), [FRACTION]) == s


def test_median_at_the_common_horizon() -> None:
    # reached at 10, 30, 60; two runs stopped unreached at 40 and 100. Horizon 40: the run that
    # reached at 60 had not reached by then -> 10, 30, inf, inf, inf -> median inf, 2/5.
    # (Counting the censored runs as slower than everything would give 10 30 [60] inf inf = 60.)
    runs = [(True, 10), (True, 30), (True, 60), (False, 40), (False, 100)]
    t = summarize(_group("a", 0, runs), [FRACTION]).thresholds[FRACTION]
    assert t.seconds.median == math.inf and (t.seconds.n_success, t.seconds.n_total) == (2, 5)
    assert t.seconds.format() == "not reached [2/5]"
    assert t.success.value == pytest.approx(0.4)
    assert t.horizons == {"seconds": 40.0, "steps": 400.0, "cpu_seconds": 40.0}
    # the same runs with the early one censored at 70 instead: horizon 70, 60 counts
    runs[3] = (False, 70)
    t = summarize(_group("a", 0, runs), [FRACTION]).thresholds[FRACTION]
    assert (t.seconds.median, t.steps.median) == (60.0, 600.0)
    assert t.horizons["seconds"] == 70.0


def test_a_run_without_a_record_is_censored_at_its_total() -> None:
    group = _group("a", 0, [(True, 10), (True, 150), (True, 20)])
    bare = dataclasses.replace(group.runs[0], thresholds={})  # final total: 100 s, 1000 steps
    group = dataclasses.replace(group, runs=(bare, *group.runs[1:]))
    t = summarize(group, [FRACTION]).thresholds[FRACTION]
    # horizon 100 s: 150 counts as not reached -> 20, inf, inf -> not reached
    assert t.horizons["seconds"] == 100.0 and t.horizons["steps"] == 1000.0
    assert t.seconds.format() == "not reached [1/3]"


def test_compare_pretrained_at_the_common_horizon() -> None:
    # pretrained reached at 10, 30, 50; from scratch reached at 20 and 35, one stopped at 40.
    # At the horizon 40: 10 beats all (3), 30 beats inf and 35 (2), inf ties inf (0.5): 5.5/9.
    pre = _group("es_ppo", 0, [(True, 10), (True, 30), (True, 50)], final=10.0)
    scratch = _group("ppo", 0, [(True, 20), (False, 40), (True, 35)], final=0.0)
    pair = compare_pretrained(pre, scratch, [FRACTION])
    assert pair.faster[FRACTION].value == pytest.approx(5.5 / 9)
    assert pair.faster_steps[FRACTION].value == pytest.approx(5.5 / 9)
    assert (pair.horizon_seconds[FRACTION], pair.horizon_steps[FRACTION]) == (40.0, 400.0)
    # finals 10, 11, 12 vs 0, 1, 2: every pair won -> 1, Newcombe's 3 x 3 lower bound
    low, _ = stats.newcombe_interval(1.0, 3, 3)
    assert (pair.final_return.value, pair.final_return.low) == (1.0, float(low))
    coverage = stats.measured_coverage("probability_of_improvement", "newcombe", 3, 3)
    assert pair.final_return.coverage == coverage
    assert compare_pretrained(pre, scratch, [FRACTION]) == pair


def test_the_footer_defines_every_interval() -> None:
    for note in (IQM_NOTE, HORIZON_NOTE):
        assert note in STATISTICS_NOTE
    assert "order-statistic" in IQM_NOTE and "up to 8 seeds" in IQM_NOTE
    assert "'(NN% CI)'" in IQM_NOTE and "below 93%" in IQM_NOTE and "(coverage not measured)" in IQM_NOTE
    assert "fewer than 4 seeds it is the plain mean" in IQM_NOTE
    assert "Wilson 95% interval" in STATISTICS_NOTE
    assert "Newcombe score interval" in PROBABILITY_NOTE and "common horizon" in PROBABILITY_NOTE
    assert "bootstrap" not in STATISTICS_NOTE + PROBABILITY_NOTE
