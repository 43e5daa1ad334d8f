"""Metrics of one learning curve: time-to-threshold and area under the curve.

Time-to-threshold is survival data: a run that reaches a threshold has an event time (the
training seconds, env steps and CPU seconds of the first evaluation whose mean return is at or
above it); a run that never does is *censored* at its total training, and is kept, not dropped.
Each threshold is checked on its own, so an evaluation that jumps past several thresholds at
once marks all of them there (the paper's code used an if/elif chain that marked only one).

These are computed while a run trains (:mod:`es_bench.protocols.execution.single_run`) and
stored with it. Aggregates over seeds (censored medians, IQM, bootstrap intervals) live in
:mod:`es_bench.protocols.results.stats` and are applied in one place,
:mod:`es_bench.protocols.results.summary`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from es_bench.protocols.store import CurvePoint, FinalMetrics, ThresholdRecord


def time_to_threshold(
    run_id: str, curve: Sequence[CurvePoint], fraction: float, threshold: float
) -> ThresholdRecord:
    """First evaluation of ``curve`` whose mean return is >= ``threshold`` (or censored).

    Args:
        run_id: The run the curve belongs to.
        curve: Evaluations in training order (must not be empty).
        fraction: The threshold's fraction (recorded, not used).
        threshold: The threshold return.

    Returns:
        A ThresholdRecord: reached with the time of that evaluation, or censored at the last
        evaluation's time (the run's total training).
    """
    if not curve:
        raise ValueError(f"run {run_id}: empty curve")
    for p in curve:
        if p.return_mean >= threshold:
            return ThresholdRecord(
                run_id,
                fraction,
                threshold,
                True,
                p.seconds,
                p.timesteps,
                p.cpu_seconds,
                p.eval_index,
            )
    last = curve[-1]
    return ThresholdRecord(
        run_id, fraction, threshold, False, last.seconds, last.timesteps, last.cpu_seconds, None
    )


def thresholds_from_curve(
    run_id: str, curve: Sequence[CurvePoint], thresholds: Sequence[tuple[float, float]]
) -> list[ThresholdRecord]:
    """:func:`time_to_threshold` for each ``(fraction, threshold)``, each checked independently."""
    return [time_to_threshold(run_id, curve, f, t) for f, t in thresholds]


def normalized_auc(x: Sequence[float], y: Sequence[float]) -> float:
    """Trapezoidal area under ``y(x)`` divided by the x range: the curve's mean height.

    With a single point (or a zero range) this is that point's value.
    """
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    if xs.size == 0:
        return math.nan
    span = float(xs[-1] - xs[0])
    if xs.size == 1 or span <= 0:
        return float(ys[-1])
    area = float(np.sum((xs[1:] - xs[:-1]) * (ys[1:] + ys[:-1]) / 2.0))
    return area / span


CENSORED_PENALTY = 1.0
"""Default ``censored_penalty`` of the ``steps_to_threshold`` objective: a run that never reaches
the threshold counts as ``(1 + penalty) x`` the env steps it trained (twice its budget), so it
ranks behind every run that reaches it within the same budget."""


def run_objective(
    objective: str,
    final: FinalMetrics,
    thresholds: Sequence[ThresholdRecord],
    fraction: float | None = None,
    censored_penalty: float = CENSORED_PENALTY,
) -> float:
    """One run's value of a search objective (what ``search:`` optimises, ``es-bench importance`` ranks).

    Args:
        objective: ``"steps_to_threshold"`` (minimised) or ``"final_return"`` (maximised).
        final: The run's final metrics.
        thresholds: The run's time-to-threshold records.
        fraction: The threshold fraction (``steps_to_threshold``).
        censored_penalty: A censored run counts as ``(1 + censored_penalty) x`` its steps trained.

    Returns:
        The env steps of the first evaluation at or above the threshold (censored: the steps it
        trained times ``1 + censored_penalty``), or the final mean return; NaN when the run
        holds no record of ``fraction``.
    """
    if objective == "final_return":
        return float(final.final_return_mean)
    if objective != "steps_to_threshold":
        raise ValueError(f"unknown objective {objective!r}; use steps_to_threshold or final_return")
    for t in thresholds:
        if fraction is not None and math.isclose(t.fraction, fraction):
            return float(t.steps) if t.reached else float(t.steps) * (1.0 + censored_penalty)
    return math.nan
