"""The plain-text summary printed at the end of ``es-bench run``: time-to-threshold per entry.

One row per algorithm entry (grid points and seeds pooled): runs finished, median training
seconds and env steps to the threshold (censored runs counted as not reached; ``>T`` when at
least half never reached it), success n/N, final return mean ± std over runs. Entries with a
grid get a robustness line (how many configurations reach the threshold and how spread their
median times are).
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from es_bench.protocols import metrics
from es_bench.protocols.store import Store

PREFERRED_FRACTION = 0.25


def _fmt_time(value: float, censored_at: float | None, unit: str) -> str:
    if math.isnan(value):
        return "-"
    if math.isinf(value):
        if censored_at is None:
            return "never"
        return f">{censored_at:,.1f}{unit}" if unit == "s" else f">{censored_at:,.0f}"
    return f"{value:,.1f}{unit}" if unit == "s" else f"{value:,.0f}"


def _table(rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for k, row in enumerate(rows):
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def summary_table(store: Store, fraction: float | None = None) -> str:
    """Summary of a run directory's results for one threshold fraction.

    Args:
        store: The run directory's store.
        fraction: The threshold fraction to tabulate (default: 0.25 if the protocol has it,
            else its first).
    """
    config = store.protocol_config()
    fractions = config.get("threshold", {}).get("fractions", [PREFERRED_FRACTION])
    if fraction is None:
        fraction = PREFERRED_FRACTION if PREFERRED_FRACTION in fractions else fractions[0]
    runs = store.runs()
    finals = store.final_metrics()
    thresholds = store.thresholds()
    pct = f"{fraction * 100:g}%"
    header = [
        "entry",
        "algo",
        "finished",
        f"t{pct} median",
        f"t{pct} steps",
        "reached",
        "final return",
    ]
    rows = [header]
    threshold_value = None
    robustness_lines = []
    entries: dict[str, list] = defaultdict(list)
    for r in runs:
        entries[r.entry].append(r)
    for entry, entry_runs in entries.items():
        records = []
        by_point: dict[int, list] = defaultdict(list)
        for r in entry_runs:
            for t in thresholds.get(r.run_id, []):
                if math.isclose(t.fraction, fraction):
                    records.append(t)
                    by_point[r.grid_index].append(t)
                    threshold_value = t.threshold
        finished = [r for r in entry_runs if r.run_id in finals]
        if records:
            s = metrics.summarize_times(records)
            t_sec = _fmt_time(s.median_seconds, s.censored_at_seconds, "s")
            t_steps = _fmt_time(s.median_steps, s.censored_at_steps, "")
            reached = f"{s.n_reached}/{s.n}"
        else:
            t_sec = t_steps = reached = "-"
        returns = [finals[r.run_id].final_return_mean for r in finished]
        final = f"{np.mean(returns):.2f} ± {np.std(returns):.2f}" if returns else "-"
        algo = entry_runs[0].algo
        if entry_runs[0].pretrain_from:
            algo = f"{entry_runs[0].pretrain_from}->{algo}"
        rows.append([entry, algo, f"{len(finished)}/{len(entry_runs)}", t_sec, t_steps, reached, final])
        if len(by_point) > 1:
            g = metrics.grid_robustness(by_point)
            spread = "" if math.isnan(g.spread_seconds) else f", median times spread {g.spread_seconds:.1f}x"
            robustness_lines.append(
                f"  {entry}: {g.n_reaching}/{g.n_configs} grid configurations reach {pct} "
                f"(runs: {g.success_rate:.0%}){spread}"
            )
    failed = [r for r in runs if r.status == "failed"]
    title = f"{store.protocol_name()}: {config.get('env', {}).get('id', '?')}"
    if threshold_value is not None:
        title += f", threshold {pct} = return {threshold_value:.2f}"
    parts = [title, _table(rows)]
    if robustness_lines:
        parts.append("grid robustness:\n" + "\n".join(robustness_lines))
    if failed:
        parts.append(
            "failed runs (rerun the same command to retry):\n"
            + "\n".join(f"  {r.label}: {(r.error or '').splitlines()[0]}" for r in failed)
        )
    parts.append(
        "times are training wall-clock seconds (evaluation excluded, ES pretraining charged); "
        "'>T': at least half the runs never reached it within T."
    )
    return "\n".join(parts)
