"""Per-env leaderboards from one or more run directories.

:func:`write_leaderboards` reads each run directory's store and writes, for every env, a
markdown table ``OUT/<env>.md`` (one row per algorithm configuration and run directory, ranked
by median time-to-25%, censored runs counted) with the provenance of each row and the command
that reproduces it, plus the learning-curve PNGs under ``OUT/<env>/``. It also writes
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

from es_bench.protocols.report import markdown_table, plot_learning_curves
from es_bench.protocols.stats import format_number
from es_bench.protocols.summary import (
    N_RESAMPLES,
    GroupSummary,
    Results,
    budget_text,
    format_fraction,
    load_results,
    summarize,
)

__all__ = ["LEADERBOARD_FRACTION", "SOURCES_FILENAME", "env_slug", "write_leaderboards"]

LEADERBOARD_FRACTION = 0.25
"""The threshold the leaderboards rank by: 25% of the way from random to optimal."""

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


def _rank_key(result: Results, s: GroupSummary) -> tuple[float, float, str, str, str]:
    """Fastest median time-to-25% first (not reached last), then higher final IQM, then names."""
    t = s.thresholds.get(LEADERBOARD_FRACTION)
    seconds = t.seconds.median if t is not None and t.seconds.n_total else math.inf
    final = s.final_return.value
    return (
        seconds,
        -final if math.isfinite(final) else math.inf,
        s.group.label,
        result.protocol_name,
        result.name,
    )


def _time_cell(s: GroupSummary, attr: str) -> str:
    """``median [n/N]`` for the leaderboard fraction, or ``not measured``."""
    t = s.thresholds.get(LEADERBOARD_FRACTION)
    if t is None:
        return "not measured"
    return getattr(t, attr).format()


def _rows(results: Sequence[Results]) -> list[list[str]]:
    """The ranked table rows of one env."""
    ranked = []
    for result in results:
        fractions = sorted({*result.fractions, LEADERBOARD_FRACTION})
        fractions = [f for f in fractions if f in result.threshold_values]
        for g in result.groups:
            if g.runs:
                ranked.append((result, summarize(g, fractions)))
    ranked.sort(key=lambda item: _rank_key(*item))
    rows = []
    for rank, (result, s) in enumerate(ranked, start=1):
        provs = result.provenance or [{"es_bench": "?", "commit": "?", "hardware": "?"}]
        rows.append(
            [
                str(rank),
                s.group.label,
                f"`{result.protocol_name}`",
                budget_text(result.protocol, s.group.entry),
                str(len(s.group.runs)),
                s.final_return.format(),
                _time_cell(s, "seconds"),
                _time_cell(s, "steps"),
                "; ".join(sorted({p["hardware"] for p in provs})),
                "; ".join(sorted({p["es_bench"] for p in provs})),
                "; ".join(sorted({f"`{p['commit']}`" for p in provs})),
                f"`{result.command}`",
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


def _env_page(env_id: str, results: Sequence[Results], out_dir: Path) -> list[Path]:
    """Write one env's markdown table and plots; return the paths written."""
    slug = env_slug(env_id)
    plot_dir = out_dir / slug
    pct = format_fraction(LEADERBOARD_FRACTION)
    header = [
        "rank",
        "algorithm",
        "protocol",
        "budget",
        "seeds",
        "final return IQM [95% CI]",
        f"time to {pct} [s] median [n/N]",
        f"time to {pct} [env steps] median [n/N]",
        "hardware",
        "es_bench",
        "commit",
        "reproduce",
    ]
    thresholds = sorted(
        {
            format_number(r.threshold_values[LEADERBOARD_FRACTION])
            for r in results
            if LEADERBOARD_FRACTION in r.threshold_values
        }
    )
    lines = [
        f"# Leaderboard: `{env_id}`",
        "",
        "Generated by `es_bench.protocols.leaderboard.write_leaderboards` from the stored results "
        "of the run directories below; do not edit by hand, regenerate.",
        "",
        f"Ranked by median time to {pct} of optimal (return ≥ "
        f"{', '.join(thresholds) or 'n/a'}) in training wall-clock seconds, pretraining "
        "charged; runs that never reached it count as never, so a median is finite only when "
        "more than half of the seeds reached it (`n/N` = seeds that did). Final return: IQM "
        f"over seeds with a 95% stratified bootstrap CI ({N_RESAMPLES} resamples, seeded). "
        "Times are from the hardware named in each row; compare seconds only across rows on "
        "the same hardware.",
        "",
        markdown_table(header, _rows(results)),
        "## Learning curves",
        "",
    ]
    written = []
    for result, stem in zip(results, _unique_stems(results), strict=True):
        if not any(g.runs for g in result.groups):
            continue
        paths = plot_learning_curves(result, plot_dir, stem=stem)
        written += [paths["seconds"], paths["steps"]]
        lines += [
            f"### `{result.protocol_name}` (run directory `{result.name}`)",
            "",
            f"![{result.protocol_name} vs training time]({slug}/{paths['seconds'].name})",
            "",
            f"![{result.protocol_name} vs env steps]({slug}/{paths['steps'].name})",
            "",
        ]
    page = out_dir / f"{slug}.md"
    page.write_text("\n".join(lines).rstrip("\n") + "\n", encoding="utf-8")
    return [page, *written]


def _source_line(run_dir: Path, out_dir: Path) -> str:
    """A run directory as a POSIX path relative to the output folder's parent, if possible."""
    try:
        rel = os.path.relpath(run_dir.resolve(), out_dir.resolve().parent)
    except ValueError:  # another drive on Windows
        return run_dir.resolve().as_posix()
    return Path(rel).as_posix()


def write_leaderboards(run_dirs: list[Path], out_dir: Path) -> list[Path]:
    """Write a leaderboard page per env, its plots and ``sources.txt`` from run directories.

    Args:
        run_dirs: ``--out`` directories of ``es-bench run`` (each holds a ``store.sqlite``).
        out_dir: The output folder (e.g. ``leaderboards/``); created if missing. Files of envs
            not in ``run_dirs`` are left as they are.

    Returns:
        Every file written, env pages first (sorted by env id), then ``sources.txt``.

    Raises:
        ConfigError: If a directory holds no results store.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    loaded = [load_results(Path(d)) for d in run_dirs]
    by_env: dict[str, list[Results]] = {}
    for r in loaded:
        by_env.setdefault(r.env_id, []).append(r)
    written: list[Path] = []
    for env_id in sorted(by_env):
        results = sorted(by_env[env_id], key=lambda r: (r.protocol_name, r.name, r.command))
        written += _env_page(env_id, results, out_dir)
    sources = out_dir / SOURCES_FILENAME
    lines = sorted({_source_line(Path(d), out_dir) for d in run_dirs})
    sources.write_text("".join(f"{line}\n" for line in lines), encoding="utf-8")
    written.append(sources)
    return written
