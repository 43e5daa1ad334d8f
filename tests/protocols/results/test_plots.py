"""Learning-curve aggregation and the figures (valid, byte-stable files)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib import image as mpimg

from es_bench.protocols.results import plots

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _groups():
    x = np.arange(0.0, 101.0, 10.0)
    es = [plots.Curve.of(x, k * x / 100) for k in (10, 20, 30, 40)]
    dqn = [plots.Curve.of(x, k * x / 100) for k in (5, 6, 7, 8)]
    pre = [plots.Curve.of(x, k * x / 100) for k in (9, 10, 11, 12)]
    return [
        plots.CurveGroup("es", es),
        plots.CurveGroup("dqn", dqn),
        plots.CurveGroup("es_dqn", pre, pretrain_cost=[20.0] * 4),
    ]


def test_curve_of_sorts_and_validates():
    c = plots.Curve.of([2, 0, 1], [20, 0, 10])
    np.testing.assert_array_equal(c.x, [0, 1, 2])
    np.testing.assert_array_equal(c.y, [0, 10, 20])
    with pytest.raises(ValueError, match="length"):
        plots.Curve.of([0, 1], [0])
    with pytest.raises(ValueError, match="finite"):
        plots.Curve.of([0, 1], [0, math.nan])


def test_step_interpolate_locf_without_extrapolation():
    c = plots.Curve.of([0, 10, 20], [1, 2, 3])
    # before the first eval: undefined; between evals: the last one; after the last: undefined
    out = plots.step_interpolate(c, [-1, 0, 5, 10, 19.9, 20, 25])
    np.testing.assert_array_equal(out, [np.nan, 1, 1, 2, 2, 3, np.nan])


def test_aggregate_on_common_support():
    a = plots.Curve.of([0, 10], [0, 4])
    b = plots.Curve.of([0, 5, 20], [2, 6, 8])
    agg = plots.aggregate_curves([a, b], n_resamples=200)
    # support is [0, 10] (a ends at 10); grid = union of x inside it = 0, 5, 10
    np.testing.assert_array_equal(agg.x, [0, 5, 10])
    # n=2 -> IQM is the mean: (0+2)/2, (0+6)/2, (4+6)/2
    np.testing.assert_allclose(agg.iqm, [1, 3, 5])
    assert (agg.low <= agg.iqm).all() and (agg.iqm <= agg.high).all()


def test_aggregate_identical_seeds_has_zero_width_band():
    c = plots.Curve.of([0, 1, 2], [1, 3, 2])
    agg = plots.aggregate_curves([c, c, c])
    np.testing.assert_array_equal(agg.low, agg.iqm)
    np.testing.assert_array_equal(agg.high, agg.iqm)


def test_aggregate_without_common_support_is_empty():
    agg = plots.aggregate_curves([plots.Curve.of([0, 1], [0, 1]), plots.Curve.of([2, 3], [0, 1])])
    assert agg.x.size == 0


def test_learning_curves_png_valid_and_byte_stable(tmp_path):
    kwargs = {"xlabel": "training time [s]", "thresholds": {"25%": 5.0}, "title": "t"}
    p1 = plots.plot_learning_curves(_groups(), tmp_path / "a.png", **kwargs)
    p2 = plots.plot_learning_curves(_groups(), tmp_path / "b.png", **kwargs)
    data = p1.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    assert data == p2.read_bytes()
    img = mpimg.imread(p1)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300
    assert b"Software" not in data  # no matplotlib version stamp


def test_svg_is_byte_stable(tmp_path):
    p1 = plots.plot_learning_curves(_groups(), tmp_path / "a.svg", xlabel="x")
    p2 = plots.plot_learning_curves(_groups(), tmp_path / "b.svg", xlabel="x")
    assert p1.read_bytes() == p2.read_bytes()
    assert b"<dc:date>" not in p1.read_bytes()


def test_grid_robustness_with_censored_config(tmp_path):
    points = [
        plots.GridPoint("es", "sigma=0.01", [10, 20, math.inf], [False, False, True]),
        plots.GridPoint("es", "sigma=0.1", [math.inf] * 3, [True] * 3),
        plots.GridPoint("dqn", "default", [50, 60, 70], [False] * 3),
    ]
    p = plots.plot_grid_robustness(points, tmp_path / "g.png", ylabel="s", censor_level=100)
    again = plots.plot_grid_robustness(points, tmp_path / "h.png", ylabel="s", censor_level=100)
    assert p.read_bytes().startswith(PNG_SIGNATURE)
    assert p.read_bytes() == again.read_bytes()


def test_grid_robustness_of_negative_final_returns(tmp_path):
    """Final returns can be negative (Flappy's trivial return is -0.2): drawn, not refused."""
    points = [
        plots.GridPoint("es", "sigma=0.01", [-0.2, -0.2, 19.8], [False] * 3),
        plots.GridPoint("es", "sigma=0.05", [37.5, 56.4, 80.0], [False] * 3),
    ]
    p = plots.plot_grid_robustness(points, tmp_path / "r.png", ylabel="return", show_counts=False)
    assert p.read_bytes().startswith(PNG_SIGNATURE)


def test_empty_plot_still_writes(tmp_path):
    p = plots.plot_learning_curves([], tmp_path / "empty", xlabel="x")
    assert p.suffix == ".png" and p.read_bytes().startswith(PNG_SIGNATURE)
