"""The plain-text summary printed by ``es-bench run`` and ``es-bench report``.

It shows the same statistics as the markdown report and the leaderboards, computed by the same
code (:func:`~es_bench.protocols.results.summary.summarize`): one row per configuration (an
algorithm entry at one grid point), the final-return IQM with its 95% bootstrap CI and the
censored median time to the threshold in training seconds and in env steps, with ``n/N``
seeds reaching it. The title says how the threshold is defined (and marks one a trivial policy
reaches); entries with a grid get a robustness line; the resolution of the crossings is given
when the store recorded it; each run that got less than 90% of a core gets a warning line;
interrupted runs (left running by an ``es-bench run`` that is gone) and failed runs are listed.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

from es_bench.protocols.results import conditions
from es_bench.protocols.results.formatting import format_fraction, format_number, text_table
from es_bench.protocols.results.loading import INTERRUPTED, Results, load_results, status_text
from es_bench.protocols.results.summary import (
    STATISTICS_NOTE,
    headline_cells,
    headline_columns,
    robustness,
    summarize,
)

__all__ = ["FOOTER_WIDTH", "PREFERRED_FRACTION", "summary_table"]

FOOTER_WIDTH = 100
"""The footer is wrapped at this many characters."""

PREFERRED_FRACTION = 0.25
"""The threshold the table shows when the protocol has it (the paper's 25% of optimal)."""


def _fraction(results: Results, fraction: float | None) -> float | None:
    if fraction is not None:
        return fraction
    configured = results.protocol.get("threshold", {}).get("fractions") or []
    known = list(results.fractions) or list(configured)
    if not known:
        return None
    return PREFERRED_FRACTION if PREFERRED_FRACTION in known else known[0]


def summary_table(run_dir: str | Path, fraction: float | None = None) -> str:
    """Summary of a run directory's results for one threshold fraction.

    Args:
        run_dir: The run directory (``es-bench run --out``).
        fraction: The threshold fraction to tabulate (default: 0.25 if the protocol has it,
            else its first).

    Returns:
        The text: a title, the table, grid robustness, failed runs and the footer that defines
        every statistic shown.
    """
    results = load_results(Path(run_dir))
    fraction = _fraction(results, fraction)
    fractions = [fraction] if fraction is not None else []
    title = f"{results.protocol_name}: {results.env_id}"
    finished = [r for g in results.groups for r in g.runs]
    if fraction is not None and fraction in results.threshold_values:
        value = results.threshold_values[fraction]
        definition = conditions.threshold_definition(results.protocol)
        title += (
            f", threshold {format_fraction(fraction)} of optimal = return {format_number(value)} "
            f"({definition.replace('_', '-')}: {conditions.definition_formula(definition, fraction)})"
        )
        mark = conditions.trivial_text(value, conditions.trivial_return(finished, fraction))
        if mark:
            title += f" {mark}: a trivial policy reaches it"
    headline = headline_columns(fraction if fraction is not None else PREFERRED_FRACTION)
    rows = []
    summaries = []
    for group in results.groups:
        algo = f"{group.pretrain_from}->{group.algo}" if group.pretrain_from else group.algo
        seeds = f"{len(group.runs)}/{len(group.runs) + len(group.unfinished)}"
        if group.runs:
            s = summarize(group, fractions)
            summaries.append(s)
            cells = headline_cells(s, fraction) if fraction is not None else ["-", "-", "-"]
        else:
            cells = ["-", "-", "-"]
        rows.append([group.label, algo, seeds, *cells])
    parts = [title, text_table(["configuration", "algo", "seeds finished", *headline], rows)]
    if fraction is not None:
        lines = []
        for r in robustness(summaries, fraction):
            spread = "" if math.isnan(r.spread) else f", median times spread {format_number(r.spread, 3)}x"
            lines.append(
                f"  {r.entry}: {r.n_reached}/{r.n_configs} grid configurations reach "
                f"{format_fraction(fraction)} (runs {r.n_runs_reached}/{r.n_runs}){spread}"
            )
        if lines:
            parts.append("grid robustness:\n" + "\n".join(lines))
    if fraction is not None and conditions.max_resolution(finished, fraction) is not None:
        parts.append(
            f"crossings of {format_fraction(fraction)} measured to "
            f"{conditions.resolution_text(finished, fraction)}: largest (steps - previous "
            "evaluation's steps) / steps"
        )
    for c in conditions.contended_runs(results.groups):
        parts.append(
            f"warning: {c.label} got {c.cpu_wall_ratio:.2f} of a core (training CPU/wall < "
            f"{conditions.CONTENDED_RATIO:g}"
            + (f", load average up to {c.load_average:.2f}" if c.load_average is not None else "")
            + "): its seconds are inflated; run fewer runs at once or on a quieter machine"
        )
    stopped = [r for g in results.groups for r in g.unfinished if r.status == INTERRUPTED]
    if stopped:
        parts.append(
            f"{status_text(INTERRUPTED)}, their es-bench run was stopped or killed:\n"
            + "\n".join(f"  {r.label}" for r in stopped)
        )
    failed = [r for g in results.groups for r in g.unfinished if r.status == "failed"]
    if failed:
        parts.append(
            "failed runs (rerun the same command to retry):\n"
            + "\n".join(f"  {r.label}: {(r.error or '').splitlines()[0] if r.error else ''}" for r in failed)
        )
    footer = (
        "Times are training wall-clock seconds (evaluation excluded) and env steps; "
        "'not reached [n/N]': at most half of the seeds reached the threshold. " + STATISTICS_NOTE
    )
    parts.append(textwrap.fill(footer, width=FOOTER_WIDTH))
    return "\n".join(parts)
