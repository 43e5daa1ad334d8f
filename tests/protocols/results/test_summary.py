"""The one summary every table uses: censored medians per configuration, grid robustness."""

from __future__ import annotations

import math

import pytest

from es_bench.protocols.results.loading import Group, RunData
from es_bench.protocols.results.summary import (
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
