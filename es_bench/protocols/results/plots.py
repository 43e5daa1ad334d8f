"""Learning-curve and hyperparameter-robustness figures from plain arrays.

This module knows nothing of the store: it takes per-seed curves (``x``, ``y`` arrays) and
per-configuration results and draws them. The conventions:

* **Aggregation on a common grid.** Each seed's curve is a step function: its value at ``x`` is
  the last evaluation at or before ``x`` (last observation carried forward). It is undefined
  before its first evaluation and after its last one (never extrapolated). The IQM line and its
  95% bootstrap band are drawn only where *every* seed is defined (the common support), so the
  aggregate never silently turns into an average of the surviving runs; each seed's own curve
  is drawn faintly over its full extent, so nothing is hidden.
* **Charged pretraining.** For a pretrained entry the caller passes each seed's charged
  pretraining cost on the x axis (seconds or steps). The run's clocks start with the ES phase
  and the fine-tuning continues them, so the curve is drawn from 0; the span ``[0, cost]``
  (median over seeds) is shaded and hatched in the entry's colour and the hand-over to the
  fine-tuned algorithm is marked with a dot, so the reader sees what the pretraining cost.
* **Byte-stable files.** Figures are built with :class:`matplotlib.figure.Figure` on the Agg
  canvas (pyplot and the global backend are never touched), PNG metadata is dropped
  (``Software: None``) and SVG ids use a fixed ``svg.hashsalt`` with no date, so the same data
  give the same bytes with the same matplotlib.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.typing import ColorType
from numpy.typing import ArrayLike, NDArray

from es_bench.protocols.results import stats

__all__ = [
    "AggregateCurve",
    "Curve",
    "CurveGroup",
    "GridPoint",
    "aggregate_curves",
    "palette",
    "plot_grid_robustness",
    "plot_learning_curves",
    "save_figure",
    "step_interpolate",
]

MAX_GRID_POINTS = 600
"""Most x positions at which an aggregate curve is evaluated."""

_RC = {
    "svg.hashsalt": "es_bench",
    "svg.fonttype": "path",
    "path.simplify": False,
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "figure.dpi": 100.0,
}


@dataclass(frozen=True)
class Curve:
    """One run's learning curve: evaluation returns ``y`` at positions ``x``.

    Attributes:
        x: Ascending positions (cumulative training seconds, or env steps).
        y: The evaluation return at each position.
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]

    @classmethod
    def of(cls, x: ArrayLike, y: ArrayLike) -> Curve:
        """Build a curve from array-likes, sorting by ``x`` and validating shapes.

        Args:
            x: Positions.
            y: Values, same length as ``x``.

        Returns:
            The curve, sorted by ``x`` (stable, so equal positions keep their order).

        Raises:
            ValueError: If the lengths differ or a value is not finite.
        """
        xa = np.asarray(x, dtype=np.float64).reshape(-1)
        ya = np.asarray(y, dtype=np.float64).reshape(-1)
        if xa.shape != ya.shape:
            raise ValueError(f"x and y differ in length: {xa.size} vs {ya.size}")
        if not (np.isfinite(xa).all() and np.isfinite(ya).all()):
            raise ValueError("curve values must be finite")
        order = np.argsort(xa, kind="stable")
        return cls(xa[order], ya[order])


@dataclass(frozen=True)
class CurveGroup:
    """The seeds of one algorithm entry (one line on a learning-curve plot).

    Attributes:
        label: Legend label (e.g. ``"es_dqn"`` or ``"es sigma=0.05"``).
        curves: One curve per seed.
        pretrain_cost: Per seed, the charged pretraining cost on the plot's x axis (empty when
            the entry is not pretrained).
        color: Line colour; default: the group's position in :func:`palette`.
    """

    label: str
    curves: Sequence[Curve]
    pretrain_cost: Sequence[float] = field(default_factory=tuple)
    color: ColorType | None = None


@dataclass(frozen=True)
class AggregateCurve:
    """IQM across seeds on a common grid, with a bootstrap band.

    Attributes:
        x: Grid positions (empty when the seeds share no common support).
        iqm: IQM across seeds at each position.
        low: Lower band.
        high: Upper band.
    """

    x: NDArray[np.float64]
    iqm: NDArray[np.float64]
    low: NDArray[np.float64]
    high: NDArray[np.float64]


@dataclass(frozen=True)
class GridPoint:
    """One hyperparameter configuration's per-seed outcome for the robustness plot.

    Attributes:
        entry: Algorithm entry name (configurations are grouped and coloured by entry).
        config: Short label of the configuration (e.g. ``"sigma=0.05"``).
        values: Per seed, the plotted value (time-to-threshold, or final return).
        censored: Per seed, whether the value is censored (threshold never reached).
        color: Marker colour; default: the point's position in :func:`palette`.
    """

    entry: str
    config: str
    values: Sequence[float]
    censored: Sequence[bool]
    color: ColorType | None = None


def step_interpolate(curve: Curve, grid: ArrayLike) -> NDArray[np.float64]:
    """Evaluate a curve as a step function (last observation carried forward) on ``grid``.

    Args:
        curve: The run's curve.
        grid: Positions at which to evaluate.

    Returns:
        The last observed value at or before each position; NaN before the first observation
        and after the last one (no extrapolation).
    """
    g = np.asarray(grid, dtype=np.float64)
    out = np.full(g.shape, np.nan)
    if curve.x.size == 0:
        return out
    pos = np.searchsorted(curve.x, g, side="right") - 1
    inside = (pos >= 0) & (g <= curve.x[-1])
    out[inside] = curve.y[pos[inside]]
    return out


def _common_grid(curves: Sequence[Curve], max_points: int) -> NDArray[np.float64]:
    """Union of the seeds' x positions inside their common support (thinned to max_points)."""
    nonempty = [c for c in curves if c.x.size]
    if len(nonempty) != len(curves) or not curves:
        return np.empty(0)
    lo = max(float(c.x[0]) for c in curves)
    hi = min(float(c.x[-1]) for c in curves)
    if hi < lo:
        return np.empty(0)
    xs = np.unique(np.concatenate([c.x for c in curves]))
    xs = xs[(xs >= lo) & (xs <= hi)]
    if xs.size > max_points:
        xs = np.unique(np.concatenate([np.linspace(lo, hi, max_points), [lo, hi]]))
    return xs


def aggregate_curves(
    curves: Sequence[Curve],
    *,
    n_resamples: int = 1000,
    confidence_level: float = 0.95,
    rng: stats.RngLike = 0,
    max_points: int = MAX_GRID_POINTS,
) -> AggregateCurve:
    """IQM across seeds with a bootstrap band, on the seeds' common support.

    Args:
        curves: One curve per seed.
        n_resamples: Bootstrap resamples for the band.
        confidence_level: Coverage of the band.
        rng: A seed or a Generator (seeded: the band is reproducible).
        max_points: Most grid positions.

    Returns:
        The aggregate; empty arrays if the seeds have no common support.
    """
    grid = _common_grid(curves, max_points)
    if grid.size == 0:
        empty = np.empty(0)
        return AggregateCurve(empty, empty, empty, empty)
    mat = np.stack([step_interpolate(c, grid) for c in curves])
    mid, low, high = stats.iqm_ci_per_column(
        mat, n_resamples=n_resamples, confidence_level=confidence_level, rng=rng
    )
    return AggregateCurve(grid, mid, low, high)


def palette(n: int) -> list[tuple[float, float, float, float]]:
    """A fixed qualitative palette of ``n`` colours (tab10, or tab20 for more than 10).

    Args:
        n: Number of colours.

    Returns:
        RGBA tuples; pass the same list to both plots so a configuration keeps its colour.
    """
    cmap = mpl.colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(n)]


def _new_figure(width: float, height: float) -> Figure:
    """A Figure attached to an Agg canvas (no pyplot, no global backend change)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    """Save a figure so that the same figure always gives the same bytes.

    Args:
        fig: The figure.
        path: Destination; ``.png`` (default when no suffix) or ``.svg``.

    Returns:
        The path written.
    """
    path = Path(path)
    if not path.suffix:
        path = path.with_suffix(".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix.lstrip(".").lower()
    metadata: dict[str, None] = {"Software": None} if fmt == "png" else {"Date": None}
    if fmt == "svg":
        metadata["Creator"] = None
    with mpl.rc_context(_RC):
        fig.savefig(path, format=fmt, metadata=metadata)
    return path


def plot_learning_curves(
    groups: Sequence[CurveGroup],
    path: Path,
    *,
    xlabel: str,
    ylabel: str = "evaluation return",
    title: str = "",
    thresholds: Mapping[str, float] | None = None,
    n_resamples: int = 1000,
    seed: int = 0,
    xscale: str = "linear",
) -> Path:
    """Plot one IQM line with a 95% band per group, seeds faintly, thresholds dashed.

    Args:
        groups: One group per algorithm entry (or entry x configuration).
        path: Output file (``.png`` or ``.svg``).
        xlabel: X-axis label (e.g. "training wall-clock time [s]").
        ylabel: Y-axis label.
        title: Figure title.
        thresholds: Label -> return value of each threshold line (e.g. ``{"25%": 12.3}``).
        n_resamples: Bootstrap resamples for the bands.
        seed: Bootstrap seed (each group uses ``seed`` + its index, so results are stable).
        xscale: Matplotlib x scale (``"linear"`` or ``"log"``).

    Returns:
        The path written.
    """
    with mpl.rc_context(_RC):
        fig = _new_figure(7.5, 4.5)
        ax = fig.add_subplot()
        colors = palette(len(groups))
        for i, (group, fallback) in enumerate(zip(groups, colors, strict=True)):
            color = fallback if group.color is None else group.color
            _draw_group(ax, group, color, n_resamples=n_resamples, seed=seed + i)
        for j, (name, value) in enumerate(sorted((thresholds or {}).items())):
            ax.axhline(
                value,
                color="0.25",
                linestyle=(0, (5, 3 + 2 * j)),
                linewidth=1.0,
                label=f"threshold {name} ({value:.4g})",
            )
        ax.set_xscale(xscale)
        if xscale == "linear":
            ax.set_xlim(left=0.0)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title)
        if groups or thresholds:
            ax.legend(loc="best", fontsize=8, framealpha=0.85)
        return save_figure(fig, path)


def _draw_group(ax: Axes, group: CurveGroup, color: ColorType, *, n_resamples: int, seed: int) -> None:
    """Draw one group's seeds, IQM line, band and charged pretraining span."""
    for curve in group.curves:
        ax.plot(curve.x, curve.y, drawstyle="steps-post", color=color, alpha=0.25, linewidth=0.7)
    agg = aggregate_curves(group.curves, n_resamples=n_resamples, rng=seed)
    n = len(group.curves)
    label = f"{group.label} (IQM, n={n})"
    if agg.x.size:
        ax.fill_between(agg.x, agg.low, agg.high, step="post", color=color, alpha=0.2, linewidth=0)
        ax.plot(agg.x, agg.iqm, drawstyle="steps-post", color=color, linewidth=1.8, label=label)
    elif group.curves:
        ax.plot([], [], color=color, label=f"{group.label} (no common support, n={n})")
    costs = [float(c) for c in group.pretrain_cost if c and math.isfinite(c)]
    if costs:
        cost = float(np.median(costs))
        ax.axvspan(0.0, cost, color=color, alpha=0.08, hatch="//", linewidth=0)
        ax.axvline(cost, color=color, linestyle=":", linewidth=1.0)
        if agg.x.size:  # mark where the charged ES phase hands over to the fine-tuning
            start = min(max(cost, float(agg.x[0])), float(agg.x[-1]))
            level = step_interpolate(Curve(agg.x, agg.iqm), [start])[0]
            ax.plot([start], [level], marker="o", color=color, markersize=5, linestyle="none")
        ax.annotate(
            f"{group.label}: ES pretraining charged ({cost:.4g})",
            xy=(cost, 0.02),
            xycoords=("data", "axes fraction"),
            rotation=90,
            ha="right",
            va="bottom",
            fontsize=7,
            color=color,
        )


def plot_grid_robustness(
    points: Sequence[GridPoint],
    path: Path,
    *,
    ylabel: str,
    title: str = "",
    censor_level: float | None = None,
    reference: float | None = None,
    reference_label: str = "",
    show_counts: bool = True,
) -> Path:
    """Per configuration, each seed's value, the median, and censored seeds marked.

    Finite values are filled circles; censored seeds (threshold never reached) are hollow
    triangles on a dotted "not reached" line drawn above every finite value and above
    ``censor_level`` (e.g. the budget). Each configuration is labelled with its success count
    ``n/N`` and, where it is finite, its censored median (a short bar); with
    ``show_counts=False`` (uncensored values such as final returns) the bar is the IQM.

    Args:
        points: One entry per (algorithm entry, configuration), in plotting order.
        path: Output file.
        ylabel: Y-axis label (e.g. "time to 25% [s]").
        title: Figure title (keep it short; the figure is narrow for few points).
        censor_level: The censoring time (e.g. the budget); censored seeds are drawn 8% above
            the larger of it and the largest finite value.
        reference: Optional horizontal reference line (e.g. a threshold or the budget).
        reference_label: Legend label of the reference line.
        show_counts: Whether to write each configuration's ``n/N`` success count (turn off
            for uncensored values such as final return).

    Returns:
        The path written.
    """
    with mpl.rc_context(_RC):
        width = max(5.5, min(16.0, 1.5 + 0.9 * len(points)))
        fig = _new_figure(width, 4.5)
        ax = fig.add_subplot()
        finite = [
            float(v)
            for p in points
            for v, c in zip(p.values, p.censored, strict=True)
            if not c and math.isfinite(v)
        ]
        highest = max([*finite, censor_level or 0.0, 0.0])
        top = 1.08 * highest if highest > 0 else 1.0
        fallback = palette(len(points))
        for i, p in enumerate(points):
            color = fallback[i] if p.color is None else p.color
            _draw_grid_point(ax, i, p, color, top, show_counts)
        if any(c for p in points for c in p.censored):
            ax.axhline(top, color="0.5", linewidth=0.8, linestyle=":")
            ax.plot(
                [],
                [],
                marker="^",
                markerfacecolor="none",
                color="0.3",
                linestyle="none",
                label="not reached (censored)",
            )
        ax.plot([], [], marker="o", color="0.3", linestyle="none", label="one seed")
        center = "median (censored counted)" if show_counts else "IQM over seeds"
        ax.plot([], [], color="0.3", linewidth=2.0, label=center)
        if reference is not None:
            ax.axhline(
                reference,
                color="0.25",
                linestyle="--",
                linewidth=1.0,
                label=reference_label or None,
            )
        ax.set_xticks(
            range(len(points)),
            [f"{p.entry}\n{p.config}" for p in points],
            rotation=30 if len(points) > 6 else 0,
            fontsize=7,
        )
        ax.set_xlim(-0.6, len(points) - 0.4)
        ax.set_ylabel(ylabel)
        if finite and min(finite) >= 0:
            ax.set_ylim(0.0, top * 1.1)
        if title:
            ax.set_title(title, fontsize=9)
        ax.legend(loc="lower right", fontsize=7, framealpha=0.85)
        return save_figure(fig, path)


def _draw_grid_point(ax: Axes, i: int, p: GridPoint, color: ColorType, top: float, counts: bool) -> None:
    """Draw one configuration's seeds (deterministic jitter), centre bar and n/N label."""
    values = np.asarray(p.values, dtype=np.float64)
    cens = np.asarray(p.censored, dtype=bool) | ~np.isfinite(values)
    n = values.size
    jitter = np.linspace(-0.18, 0.18, n) if n > 1 else np.zeros(n)
    ax.plot(i + jitter[~cens], values[~cens], "o", color=color, markersize=4)
    ax.plot(
        i + jitter[cens],
        np.full(int(cens.sum()), top),
        "^",
        color=color,
        markerfacecolor="none",
        markersize=5,
    )
    # censored values (times): the censored median; uncensored ones (returns, maybe < 0): the IQM
    med = stats.median_time_to_threshold(np.where(cens, math.inf, values)) if counts else None
    level = med.median if med is not None else stats.iqm(values)
    if math.isfinite(level):
        ax.plot([i - 0.28, i + 0.28], [level, level], color=color, linewidth=2.0)
    if med is not None:
        ax.annotate(
            f"{med.n_success}/{med.n_total}",
            xy=(i, top),
            xytext=(0, 6),
            textcoords="offset points",
            ha="center",
            fontsize=7,
        )
