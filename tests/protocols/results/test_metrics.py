"""Time-to-threshold on synthetic curves: censoring, multi-threshold jumps, AUC."""

from __future__ import annotations

import math

import pytest

from es_bench.protocols.results.metrics import (
    normalized_auc,
    thresholds_from_curve,
    time_to_threshold,
)
from es_bench.protocols.store import CurvePoint


def curve(returns, run_id="r", dt=10.0, dsteps=1000):
    return [
        CurvePoint(run_id, i, "train", i * dsteps, i * dt, 2 * i * dt, 3 * i * dt, r, 0.0, 5, 9.0)
        for i, r in enumerate(returns)
    ]


def test_first_crossing_is_reported():
    rec = time_to_threshold("r", curve([0, 1, 5, 3, 6]), 0.25, 5.0)
    assert rec.reached and not rec.censored
    assert (rec.seconds, rec.steps, rec.cpu_seconds, rec.eval_index) == (20.0, 2000, 40.0, 2)


def test_equal_to_threshold_counts():
    assert time_to_threshold("r", curve([0, 5.0]), 0.25, 5.0).eval_index == 1


def test_never_reached_is_censored_at_the_total():
    rec = time_to_threshold("r", curve([0, 1, 2, 3]), 0.25, 5.0)
    assert rec.censored and not rec.reached
    assert (rec.seconds, rec.steps, rec.eval_index) == (30.0, 3000, None)


def test_jump_past_several_thresholds_marks_all_at_that_point():
    # The paper's if/elif chain would only mark the lowest threshold at eval 2.
    recs = thresholds_from_curve("r", curve([0, 1, 50, 60]), [(0.1, 5.0), (0.25, 20.0), (0.5, 40.0)])
    assert [r.eval_index for r in recs] == [2, 2, 2]
    assert all(r.reached for r in recs)


def test_thresholds_are_independent():
    recs = thresholds_from_curve("r", curve([0, 6, 2, 30, 4]), [(0.1, 5.0), (0.25, 20.0), (0.9, 99.0)])
    assert [r.eval_index for r in recs] == [1, 3, None]
    assert [r.reached for r in recs] == [True, True, False]


def test_starting_above_threshold_is_time_zero():
    rec = time_to_threshold("r", curve([10, 0]), 0.25, 5.0)
    assert (rec.seconds, rec.steps) == (0.0, 0)


def test_empty_curve_raises():
    with pytest.raises(ValueError, match="empty curve"):
        time_to_threshold("r", [], 0.25, 1.0)


def test_normalized_auc():
    assert normalized_auc([0, 10], [0, 10]) == pytest.approx(5.0)
    assert normalized_auc([0, 1, 3], [2, 2, 2]) == pytest.approx(2.0)
    assert normalized_auc([0, 1, 3], [0, 2, 2]) == pytest.approx((1 + 4) / 3)
    assert normalized_auc([5], [7]) == 7.0
    assert math.isnan(normalized_auc([], []))
