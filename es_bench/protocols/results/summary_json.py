"""``es-bench report --json``: the summary numbers of every configuration, as JSON data.

The numbers are those the terminal table and the markdown report show (computed by
:func:`~es_bench.protocols.results.summary.summarize`, the same code), unrounded: per
configuration (an algorithm entry at one grid point) the final-return IQM and the IQM of the
mean return over training time with their 95% intervals, the median totals, and per threshold
fraction the success count with its Wilson interval and the censored median time to it in
training seconds, env steps and CPU seconds at the configuration's common horizon. A median
that is not reached (at most half of the seeds reached the threshold) is ``null`` with
``"reached": false``; NaN and infinities are ``null`` too. Nothing is written to disk.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from es_bench.protocols.results import stats
from es_bench.protocols.results.export import json_safe
from es_bench.protocols.results.loading import Group, load_results
from es_bench.protocols.results.summary import CLOCKS, GroupSummary, ThresholdSummary, summarize

__all__ = ["summary_data", "summary_json"]


def _estimate(estimate: stats.Estimate, name: str) -> dict[str, Any]:
    return {
        name: estimate.value,
        "low": estimate.low,
        "high": estimate.high,
        "confidence_level": estimate.confidence_level,
        "coverage": estimate.coverage,
    }


def _median(median: stats.CensoredMedian, horizon: float | None) -> dict[str, Any]:
    return {
        "median": median.median if median.reached else None,
        "reached": median.reached,
        "n_success": median.n_success,
        "n_total": median.n_total,
        "horizon": horizon,
    }


def _threshold(t: ThresholdSummary) -> dict[str, Any]:
    return {
        "fraction": t.fraction,
        "threshold": t.threshold,
        "success": {
            "n_success": t.seconds.n_success,
            "n_total": t.seconds.n_total,
            **_estimate(t.success, "rate"),
        },
        **{clock: _median(getattr(t, clock), t.horizons.get(clock)) for clock in CLOCKS},
    }


def _configuration(group: Group, summary: GroupSummary | None) -> dict[str, Any]:
    data: dict[str, Any] = {
        "label": group.label,
        "entry": group.entry,
        "algo": group.algo,
        "grid_index": group.grid_index,
        "grid_point": dict(group.grid_point),
        "pretrain_from": group.pretrain_from,
        "seeds_finished": len(group.runs),
        "seeds_total": len(group.runs) + len(group.unfinished),
        "seeds": group.seeds,
    }
    if summary is None:
        return {**data, "final_return": None, "auc_seconds": None, "thresholds": []}
    return {
        **data,
        "final_return": _estimate(summary.final_return, "iqm"),
        "auc_seconds": _estimate(summary.auc_seconds, "iqm"),
        "median_total_seconds": summary.total_seconds,
        "median_total_steps": summary.total_steps,
        "median_pretrain_seconds": summary.pretrain_seconds,
        "median_pretrain_steps": summary.pretrain_steps,
        "thresholds": [_threshold(t) for t in summary.thresholds.values()],
    }


def summary_data(run_dir: str | Path) -> dict[str, Any]:
    """The summary of a run directory as plain JSON data (``null`` for NaN and infinities).

    Args:
        run_dir: The run directory (``es-bench run --out``), read through a read-only store.

    Returns:
        ``protocol``, ``env_id``, ``thresholds`` (fraction and return), ``configurations`` (in
        protocol order, those without a finished run with ``null`` statistics) and
        ``failed_runs``.

    Raises:
        StoreError: If the directory holds no store, or it is foreign or damaged.
    """
    results = load_results(Path(run_dir))
    fractions = list(results.fractions)
    configurations = [_configuration(g, summarize(g, fractions) if g.runs else None) for g in results.groups]
    failed = [
        {"run_id": r.run_id, "label": r.label, "error": (r.error or "").splitlines()[0] if r.error else None}
        for g in results.groups
        for r in g.unfinished
        if r.status == "failed"
    ]
    return json_safe(
        {
            "protocol": results.protocol_name,
            "env_id": results.env_id,
            "thresholds": [{"fraction": f, "threshold": v} for f, v in results.threshold_values.items()],
            "configurations": configurations,
            "failed_runs": failed,
        }
    )


def summary_json(run_dir: str | Path) -> str:
    """:func:`summary_data` as indented JSON text."""
    return json.dumps(summary_data(run_dir), indent=2, allow_nan=False)
