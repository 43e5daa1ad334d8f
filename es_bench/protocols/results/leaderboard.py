"""Per-env leaderboards from one or more run directories.

:func:`write_leaderboards` reads each run directory's store and writes, for every env, a
markdown table ``OUT/<env>.md`` (one row per algorithm configuration and run directory, ranked
by median env steps to 25% of optimal, then median training seconds, censored runs counted;
where 25% is at or below the trivial return, as on Hopper, by the lowest measured threshold above
it: :func:`page_fraction`) with the
training and CPU seconds at the crossing beside the steps, the threshold (its value, its
definition, ``⚠ ≤ trivial`` where a trivial policy reaches it), the crossings' resolution (when
the store recorded it), the conditions (``⚠ dirty tree``, ``⚠ contended``; see
:mod:`.conditions`), the provenance of each row and the command that reproduces it, plus the
learning-curve PNGs under ``OUT/<env>/``. It also writes
``OUT/sources.txt``, the run directories it was made from, so a test can regenerate the shipped
leaderboards and compare them byte for byte.

Everything is a function of the stored results: no "now" timestamps, no absolute paths, rows
and files in a fixed order, seeded bootstraps, byte-stable PNGs.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from pathlib import Path

from es_bench.errors import ConfigError
from es_bench.protocols.results import conditions
from es_bench.protocols.results.formatting import format_fraction, format_number, markdown_table
from es_bench.protocols.results.loading import (
    Results,
    budget_text,
    distinct_provenance,
    load_results,
)
from es_bench.protocols.results.report import write_learning_curve_plots, writing_to
from es_bench.protocols.results.sessions import SESSION_TABLE_HEADER, session_summaries, session_table_rows
from es_bench.protocols.results.summary import (
    HORIZON_NOTE,
    IQM_NOTE,
    GroupSummary,
    summarize,
)
from es_bench.protocols.store import write_atomic

__all__ = ["LEADERBOARD_FRACTION", "SOURCES_FILENAME", "env_slug", "page_fraction", "write_leaderboards"]

LEADERBOARD_FRACTION = 0.25
"""The threshold the leaderboards rank by: 25% of optimal (by each protocol's definition), unless
a trivial policy already reaches it (:func:`page_fraction`)."""

SOURCES_FILENAME = "sources.txt"
"""File in the output folder listing the run directories the leaderboards were made from."""


def env_slug(env_id: str) -> str:
    """A file-name-safe form of an env id (``es_bench/Breakout-v0 -> es_bench-Breakout-v0``).

    Args:
        env_id: The Gymnasium env id.

    Returns:
        The id with every run of characters other than letters, digits, ``.``, ``_`` and ``-``
        replaced by ``-``.
    """
    return re.sub(r"[^A-Za-z0-9._-]+", "-", env_id).strip("-") or "env"


def _trivially_reached(result: Results, fraction: float) -> bool:
    """Whether the store's threshold ``fraction`` is at or below its trivial-policy return."""
    return conditions.trivial_crossing((run for g in result.groups for run in g.runs), fraction) is not None


def page_fraction(results: Sequence[Results]) -> float:
    """The threshold an env's page ranks by.

    :data:`LEADERBOARD_FRACTION` (25% of optimal), unless a trivial policy reaches it in some
    store (Hopper: standing still earns more than 25%): then the lowest fraction above it that
    every store measured and no trivial policy reaches (Hopper's protocols: 50%). When there is
    none, 25% again, and the threshold cell says ``⚠ ≤ trivial``.

    Args:
        results: The stores of one env's page.

    Returns:
        The fraction of optimal the page ranks by and reports times to.
    """
    if not any(_trivially_reached(r, LEADERBOARD_FRACTION) for r in results):
        return LEADERBOARD_FRACTION
    common = set.intersection(*(set(r.threshold_values) for r in results))
    for fraction in sorted(f for f in common if f > LEADERBOARD_FRACTION):
        if not any(_trivially_reached(r, fraction) for r in results):
            return fraction
    return LEADERBOARD_FRACTION


def _rank_key(result: Results, s: GroupSummary, fraction: float) -> tuple[float, float, float, str, str, str]:
    """Fewest median env steps to ``fraction`` first (not reached last), then seconds, final IQM, names."""
    t = s.thresholds.get(fraction)
    steps = t.steps.median if t is not None and t.steps.n_total else math.inf
    seconds = t.seconds.median if t is not None and t.seconds.n_total else math.inf
    final = s.final_return.value
    return (
        steps,
        seconds,
        -final if math.isfinite(final) else math.inf,
        s.group.label,
        result.protocol_name,
        result.name,
    )


def _time_cells(s: GroupSummary, fraction: float) -> list[str]:
    """Median env steps, training seconds and CPU seconds to the page's threshold."""
    t = s.thresholds.get(fraction)
    if t is None:
        return ["not measured"] * 3
    return [t.steps.format(), t.seconds.format(), t.cpu_seconds.format()]


def _threshold_cell(result: Results, s: GroupSummary, fraction: float) -> str:
    """The threshold return, its definition, and ``⚠ ≤ trivial X`` where a trivial policy reaches it."""
    value = result.threshold_values.get(fraction)
    if value is None:
        return "not measured"
    definition = conditions.threshold_definition(result.protocol).replace("_", "-")
    mark = conditions.trivial_text(value, conditions.trivial_return(s.group.runs, fraction))
    return " ".join(part for part in (f"≥ {format_number(value)} ({definition})", mark) if part)


def _conditions_cell(result: Results, s: GroupSummary) -> str:
    """The row's warnings, ``; ``-joined, or ``ok``.

    ``⚠ incomplete [n/N runs finished]``, ``⚠ dirty tree``, ``⚠ contended [n/N runs]``,
    ``⚠ mixed machines [CPU; CPU]``.

    Only the sessions that ran this configuration's finished runs count for the dirty tree.
    """
    marks = []
    n_runs = len(s.group.runs) + len(s.group.unfinished)
    if s.group.unfinished:
        marks.append(f"⚠ incomplete [{len(s.group.runs)}/{n_runs} runs finished]")
    if conditions.dirty_sessions(result, result.group_sessions(s.group)):
        marks.append("⚠ dirty tree")
    contended = conditions.contended_runs([s.group])
    if contended:
        marks.append(f"⚠ contended [{len(contended)}/{len(s.group.runs)} runs]")
    mixed = conditions.mixed_machines_text(conditions.machines([(result, [s.group])]))
    if mixed:
        marks.append(mixed)
    return "; ".join(marks) or "ok"


def _reproduce_cell(result: Results, s: GroupSummary, run_dir: str) -> str:
    """The distinct commands of the sessions that ran the row's runs, in the order they ran."""
    return "; then ".join(f"`{c}`" for c in result.reproduce_commands([s.group], run_dir))


def _rows(
    results: Sequence[Results],
    run_dirs: Sequence[str],
    with_resolution: bool,
    fraction: float,
    *,
    complete: bool = True,
) -> list[list[str]]:
    """The ranked table rows of one env, ranked by env steps to ``fraction`` of optimal.

    ``run_dirs`` names each result's run directory as ``sources.txt`` does. ``complete``: the
    configurations whose every run finished (ranked), else those with runs still to run (in
    the same order, ``–`` for the rank).
    """
    ranked = []
    source = {id(r): d for r, d in zip(results, run_dirs, strict=True)}
    for result in results:
        fractions = sorted({*result.fractions, fraction})
        fractions = [f for f in fractions if f in result.threshold_values]
        for g in result.groups:
            if g.runs and (not g.unfinished) == complete:
                ranked.append((result, summarize(g, fractions)))
    ranked.sort(key=lambda item: _rank_key(*item, fraction))
    rows = []
    for rank, (result, s) in enumerate(ranked, start=1):
        provs = distinct_provenance(result.group_sessions(s.group)) or [
            {"es_bench": "?", "commit": "?", "hardware": "?"}
        ]
        resolution = []
        if with_resolution:
            resolution = [conditions.resolution_text(s.group.runs, fraction)]
        rows.append(
            [
                str(rank) if complete else "–",
                s.group.label,
                f"`{result.protocol_name}`",
                budget_text(result.protocol, s.group.entry, s.group.grid_point),
                str(len(s.group.runs)),
                s.final_return.format(),
                *_time_cells(s, fraction),
                _threshold_cell(result, s, fraction),
                *resolution,
                _conditions_cell(result, s),
                "; ".join(sorted({p["hardware"] for p in provs})),
                "; ".join(sorted({p["es_bench"] for p in provs})),
                "; ".join(sorted({f"`{p['commit']}`" for p in provs})),
                _reproduce_cell(result, s, source[id(result)]),
            ]
        )
    return rows


def _unique_stems(results: Sequence[Results]) -> list[str]:
    """A distinct plot file stem per run directory (protocol name, ``-2``... on clashes)."""
    stems, used = [], set()
    for r in results:
        base = env_slug(r.protocol_name)
        stem, k = base, 1
        while stem in used:
            k += 1
            stem = f"{base}-{k}"
        used.add(stem)
        stems.append(stem)
    return stems


def _env_page(env_id: str, results: Sequence[Results], run_dirs: Sequence[str], out_dir: Path) -> list[Path]:
    """Write one env's markdown table and plots; return the paths written.

    ``run_dirs`` names each result's run directory as ``sources.txt`` does.
    """
    slug = env_slug(env_id)
    plot_dir = out_dir / slug
    fraction = page_fraction(results)
    pct = format_fraction(fraction)
    with_resolution = conditions.has_resolution(results, fraction)
    header = [
        "rank",
        "algorithm",
        "protocol",
        "budget",
        "seeds",
        "final return IQM [95% CI]",
        f"time to {pct} [env steps] median [n/N]",
        f"time to {pct} [s] median [n/N]",
        f"time to {pct} [CPU s] median [n/N]",
        f"{pct} threshold (definition)",
        *([f"{pct} crossing resolution (largest gap)"] if with_resolution else []),
        "conditions",
        "hardware",
        "es_bench",
        "commit",
        "reproduce",
    ]
    definitions = sorted({conditions.threshold_definition(r.protocol) for r in results})
    formulas = "; ".join(
        f"`{d.replace('_', '-')}`: {conditions.definition_formula(d, fraction)}"
        + (", the paper's definition" if d == "paper" else "")
        for d in definitions
    )
    then = "; the threshold column"
    if fraction != LEADERBOARD_FRACTION:
        then = (
            f". {format_fraction(LEADERBOARD_FRACTION)} of optimal is at or below what a trivial policy "
            f"earns here, so the page ranks by the lowest measured threshold above it. The threshold column"
        )
    notes = [
        f"Ranked by median env steps to {pct} of optimal (then by median training seconds){then} "
        f"gives the return each row had to reach and its definition ({formulas}), "
        "marked `⚠ ≤ trivial X` where a trivial policy (never flap, stand still, zero action) "
        "already earns X. Runs that never reached it count as never, so a median is finite only "
        "when more than half of the seeds reached it (`n/N` = seeds that did). Beside the steps: "
        "median training wall-clock seconds and CPU seconds to the crossing, pretraining charged; "
        "times are from the hardware named in each row, compare them only across rows on the "
        "same hardware. " + HORIZON_NOTE + " Final return: " + IQM_NOTE,
    ]
    if with_resolution:
        notes.append(
            "Crossing resolution: the largest (steps − steps of the evaluation before) / steps over "
            "the row's crossings: each crossing happened within that share of its step count "
            "(`n/a`: not recorded, or every crossing at the first evaluation)."
        )
    notes.append(
        "Conditions: `⚠ dirty tree`: a session ran from a git working tree with uncommitted "
        "changes, so the commit does not pin the code (only the sessions that ran the row's runs "
        "count); `⚠ contended [n/N runs]`: n runs got less "
        f"than {conditions.CONTENDED_RATIO:.0%} of a core (training CPU seconds / training seconds "
        f"< {conditions.CONTENDED_RATIO:g}), so their seconds overstate what the algorithm needs; "
        "`⚠ incomplete [n/N runs finished]`: the configuration still has runs to run, so the row "
        "shows n seeds; `⚠ mixed machines [CPU; CPU]`: the row's runs ran on machines with "
        "different CPUs, so its seconds mix machines (and, where a seconds budget stopped runs, "
        "so do its env steps); `ok`: none of these. Hardware, commit and reproduce name the sessions "
        "that ran the row's runs (`; then`: the commands in the order they ran)."
    )
    lines = [
        f"# Leaderboard: `{env_id}`",
        "",
        "Generated by `es-bench leaderboard` from the stored results of the run directories "
        "below; do not edit by hand, regenerate.",
        "",
    ]
    for note in notes:
        lines += [note, ""]
    lines += [markdown_table(header, _rows(results, run_dirs, with_resolution, fraction))]
    in_progress = _rows(results, run_dirs, with_resolution, fraction, complete=False)
    if in_progress:
        lines += [
            "## Configurations with runs still to run (not ranked)",
            "",
            "Their rows show the seeds finished so far (`⚠ incomplete [n/N runs finished]`); they "
            "join the ranking when the store's last run of the configuration finishes.",
            "",
            markdown_table(header, in_progress),
        ]
    lines += [
        "## Stores: how long each took and on what",
        "",
        "Each `es-bench run` session that ran some of the rows' runs: when it started, its wall "
        "time, the runs it finished and their training CPU hours, its commit and machine. "
        "`(unclosed)`: the session recorded no end (it was stopped, killed, or is still running), "
        "so its wall time runs to its last finished run.",
        "",
        markdown_table(
            SESSION_TABLE_HEADER,
            [
                row
                for result, run_dir in zip(results, run_dirs, strict=True)
                for row in session_table_rows(session_summaries(result, run_dir), result.name)
            ],
        ),
        "## Learning curves",
        "",
    ]
    written = []
    for result, stem in zip(results, _unique_stems(results), strict=True):
        if not any(g.runs for g in result.groups):
            continue
        paths = write_learning_curve_plots(result, plot_dir, stem=stem)
        written += [paths["seconds"], paths["steps"]]
        lines += [
            f"### `{result.protocol_name}` (run directory `{result.name}`)",
            "",
            f"![{result.protocol_name} vs training time]({slug}/{paths['seconds'].name})",
            "",
            f"![{result.protocol_name} vs env steps]({slug}/{paths['steps'].name})",
            "",
        ]
    page = write_atomic(out_dir / f"{slug}.md", "\n".join(lines).rstrip("\n") + "\n")
    return [page, *written]


def _source_line(run_dir: Path, out_dir: Path) -> str:
    """A run directory as a POSIX path relative to the output folder's parent, if possible."""
    try:
        rel = os.path.relpath(run_dir.resolve(), out_dir.resolve().parent)
    except ValueError:  # another drive on Windows
        return run_dir.resolve().as_posix()
    return Path(rel).as_posix()


def _page_name(run_dir: Path, out_dir: Path) -> str:
    """How the pages name a run directory in its sessions' commands.

    As given when relative (to where ``es-bench leaderboard`` runs, where one would type the
    command), else as ``sources.txt`` does.
    """
    return run_dir.as_posix() if not run_dir.is_absolute() else _source_line(run_dir, out_dir)


def _output_folder(out_dir: Path) -> None:
    """Create the leaderboards' folder.

    Raises:
        ConfigError: If ``out_dir`` exists as something other than a folder, or cannot be created.
    """
    if (out_dir.exists() or out_dir.is_symlink()) and not out_dir.is_dir():
        raise ConfigError(f"--out {out_dir}: exists and is not a folder; give a folder for the leaderboards")
    with writing_to(out_dir, "leaderboards", "pick a writable folder for --out"):
        out_dir.mkdir(parents=True, exist_ok=True)


def write_leaderboards(run_dirs: list[Path], out_dir: Path) -> list[Path]:
    """Write a leaderboard page per env, its plots and ``sources.txt`` from run directories.

    The stores are opened read-only; every file is written atomically (:func:`write_atomic`).

    Args:
        run_dirs: ``--out`` directories of ``es-bench run`` (each holds a ``store.sqlite``).
        out_dir: The output folder (e.g. ``leaderboards/``); created if missing. Files of envs
            not in ``run_dirs`` are left as they are.

    Returns:
        Every file written, env pages first (sorted by env id), then ``sources.txt``.

    Raises:
        ConfigError: If a directory holds no results store, or ``out_dir`` cannot be written.
    """
    loaded = [load_results(Path(d)) for d in run_dirs]
    out_dir = Path(out_dir)
    _output_folder(out_dir)
    by_env: dict[str, list[tuple[Results, str]]] = {}
    for r, d in zip(loaded, run_dirs, strict=True):
        by_env.setdefault(r.env_id, []).append((r, _page_name(Path(d), out_dir)))
    written: list[Path] = []
    with writing_to(out_dir, "leaderboards", "pick a writable folder for --out"):
        for env_id in sorted(by_env):
            pairs = sorted(by_env[env_id], key=lambda p: (p[0].protocol_name, p[0].name, p[0].command, p[1]))
            written += _env_page(env_id, [p[0] for p in pairs], [p[1] for p in pairs], out_dir)
        lines = sorted({_source_line(Path(d), out_dir) for d in run_dirs})
        written.append(write_atomic(out_dir / SOURCES_FILENAME, "".join(f"{line}\n" for line in lines)))
    return written
