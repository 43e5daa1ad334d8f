"""``es-bench report RUN_DIR``: plots and a markdown report from a run directory's store.

:func:`write_report` reads the store (through :mod:`es_bench.protocols.results.summary`), draws the
learning curves against cumulative training wall-clock seconds and against env steps (IQM over
seeds, 95% bootstrap band, threshold lines, charged ES pretraining shaded), a grid-robustness
figure per threshold, and writes ``RUN_DIR/report/report.md`` embedding them with the tables:
time-to-threshold (censored runs counted, ``n/N`` success), final-return IQM with its CI,
probability of improvement of pretrained over from-scratch runs, robustness of each grid, the
conditions the runs had (dirty tree, contended runs; :mod:`.conditions`), and any run that did
not finish. Thresholds say their definition and are marked where a trivial policy reaches them;
the crossings' resolution is shown when the store recorded it.

The output depends only on the stored results: no "now" timestamps, seeded bootstraps, fixed
ordering (protocol order), byte-stable PNGs — rerunning gives identical files. The store is
opened read-only, and every file is written atomically (a temporary file in the same folder,
then ``os.replace``): a reader or a crash never sees half a report. A folder that cannot be
written (read-only, full disk) is one :class:`~es_bench.errors.ConfigError` line.
"""

from __future__ import annotations

import errno
import math
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from functools import partial
from pathlib import Path

import numpy as np
from matplotlib.typing import ColorType

from es_bench.errors import ConfigError
from es_bench.protocols.results import conditions, plots
from es_bench.protocols.results.formatting import format_fraction, format_number, markdown_table
from es_bench.protocols.results.loading import Group, Results, budget_text, load_results, status_text
from es_bench.protocols.results.sessions import SESSION_TABLE_HEADER, session_summaries, session_table_rows
from es_bench.protocols.results.summary import (
    PROBABILITY_NOTE,
    STATISTICS_NOTE,
    GroupSummary,
    compare_pretrained,
    pretrained_pairs,
    robustness,
    stable_seed,
    summarize,
)
from es_bench.protocols.store import write_atomic

__all__ = [
    "REPORT_DIRNAME",
    "atomic_figure",
    "curve_groups",
    "group_colors",
    "write_learning_curve_plots",
    "write_report",
    "writing_to",
]

REPORT_DIRNAME = "report"
"""Subdirectory of the run directory that receives ``report.md`` and its PNGs."""

AXES = {
    "seconds": "cumulative training wall-clock time [s] (evaluation excluded)",
    "steps": "env steps",
}
"""Learning-curve x axes: file suffix -> axis label."""


@contextmanager
def writing_to(folder: Path, what: str, fix: str) -> Iterator[None]:
    """Turn an OSError met while writing ``what`` into ``folder`` into one ConfigError line.

    Args:
        folder: The folder being written.
        what: What is written (``"report"``, ``"leaderboards"``).
        fix: What to do when the folder is not writable.

    Raises:
        ConfigError: Naming the folder, the reason and the fix (free space on a full disk).
    """
    try:
        yield
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            fix = "free some space and run the command again"
        raise ConfigError(f"{folder}: cannot write the {what} ({reason}); {fix}") from None


def atomic_figure(path: Path, draw: Callable[[Path], object]) -> Path:
    """Have ``draw`` save a figure to a temporary file beside ``path``, then rename it into place.

    Args:
        path: The figure's file (its suffix chooses the format).
        draw: Saves the figure to the path it is given.

    Returns:
        ``path``.
    """
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        draw(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def group_colors(results: Results) -> dict[str, ColorType]:
    """One fixed colour per configuration with finished runs (protocol order), for every plot.

    Args:
        results: The run directory's results.

    Returns:
        Group label -> colour.
    """
    labels = [g.label for g in results.groups if g.runs]
    return dict(zip(labels, plots.palette(len(labels)), strict=True))


def curve_groups(results: Results, axis: str) -> list[plots.CurveGroup]:
    """Each group's per-seed learning curves on one x axis, for :mod:`plots`.

    Args:
        results: The run directory's results.
        axis: ``"seconds"`` (training wall-clock) or ``"steps"`` (env steps).

    Returns:
        One curve group per configuration with finished runs, in protocol order; pretrained
        groups carry each seed's charged ES cost on that axis.
    """
    out = []
    colors = group_colors(results)
    for g in results.groups:
        if not g.runs:
            continue
        curves = [
            plots.Curve.of(
                [p.seconds if axis == "seconds" else p.timesteps for p in r.curve],
                [p.return_mean for p in r.curve],
            )
            for r in g.runs
        ]
        cost: tuple[float, ...] = ()
        if g.pretrain_from is not None:
            cost = tuple(
                r.final.pretrain_seconds if axis == "seconds" else float(r.final.pretrain_timesteps)
                for r in g.runs
            )
        out.append(plots.CurveGroup(g.label, curves, cost, colors[g.label]))
    return out


def write_learning_curve_plots(results: Results, out_dir: Path, stem: str = "curves") -> dict[str, Path]:
    """Draw the learning curves of a run directory vs training seconds and vs env steps.

    Args:
        results: The run directory's results.
        out_dir: Folder for the PNGs.
        stem: File name stem; files are ``{stem}_seconds.png`` and ``{stem}_steps.png``.

    Returns:
        Axis name -> PNG path.
    """
    thresholds = {
        f"{format_fraction(f)} of optimal": v for f, v in results.threshold_values.items() if math.isfinite(v)
    }
    paths = {}
    for axis, xlabel in AXES.items():
        draw = partial(
            plots.plot_learning_curves,
            curve_groups(results, axis),
            xlabel=xlabel,
            title=f"{results.env_id} — {results.protocol_name}",
            thresholds=thresholds,
            seed=stable_seed(results.protocol_name, axis) % 2**16,
        )
        paths[axis] = atomic_figure(out_dir / f"{stem}_{axis}.png", draw)
    return paths


def _grid_points(
    summaries: Sequence[GroupSummary], fraction: float, colors: dict[str, ColorType]
) -> list[plots.GridPoint]:
    """Per configuration, each seed's time (s) to ``fraction`` (censored marked)."""
    points = []
    for s in summaries:
        g = s.group
        values, censored = [], []
        for r in g.runs:
            t = r.thresholds.get(fraction)
            reached = t is not None and t.reached
            values.append(t.seconds if reached else math.inf)
            censored.append(not reached)
        points.append(plots.GridPoint(g.entry, g.config_label, values, censored, colors[g.label]))
    return points


def _final_points(summaries: Sequence[GroupSummary], colors: dict[str, ColorType]) -> list[plots.GridPoint]:
    """Per configuration, each seed's final return (never censored)."""
    return [
        plots.GridPoint(
            s.group.entry,
            s.group.config_label,
            [r.final.final_return_mean for r in s.group.runs],
            [False] * len(s.group.runs),
            colors[s.group.label],
        )
        for s in summaries
    ]


def _header(results: Results, groups: Sequence[Group]) -> list[str]:
    """Title and the provenance table."""
    n_done = sum(len(g.runs) for g in groups)
    n_all = n_done + sum(len(g.unfinished) for g in groups)
    seeds = sorted({r.run.seed for g in groups for r in g.runs})
    finished = [r for g in groups for r in g.runs]
    description = str(results.protocol.get("description", "") or "").strip()
    definition = conditions.threshold_definition(results.protocol)
    rows = [
        ["env", f"`{results.env_id}`"],
        ["protocol", f"`{results.protocol_name}`"],
        ["runs", f"{n_done} finished of {n_all}"],
        ["seeds", ", ".join(str(s) for s in seeds) or "none"],
        [
            "thresholds",
            "; ".join(
                " ".join(
                    x
                    for x in (
                        f"{format_fraction(f)} of optimal: return ≥ {format_number(v)}",
                        conditions.trivial_text(v, conditions.trivial_return(finished, f)),
                    )
                    if x
                )
                for f, v in results.threshold_values.items()
            )
            or "none recorded",
        ],
        [
            "threshold definition",
            f"`{definition.replace('_', '-')}`: {conditions.definition_formula(definition)}"
            + (" (the paper's)" if definition == "paper" else ""),
        ],
    ]
    for i, prov in enumerate(results.provenance):
        suffix = f" ({i + 1})" if len(results.provenance) > 1 else ""
        rows += [
            [f"es_bench{suffix}", prov["es_bench"]],
            [f"commit{suffix}", f"`{prov['commit']}`"],
            [f"hardware{suffix}", prov["hardware"]],
        ]
    commands = results.reproduce_commands(groups, results.source or results.name)
    rows.append(["reproduce", "; then ".join(f"`{c}`" for c in commands)])
    lines = [f"# {results.protocol_name} on `{results.env_id}`", ""]
    if description:
        lines += [description, ""]
    lines += [markdown_table(["", ""], rows)]
    lines += [STATISTICS_NOTE, ""]
    return lines


def _threshold_section(results: Results, summaries: Sequence[GroupSummary]) -> list[str]:
    """One time-to-threshold table per fraction."""
    lines = ["## Time to threshold", ""]
    if not results.fractions:
        return [*lines, "No threshold results recorded.", ""]
    definition = conditions.threshold_definition(results.protocol)
    finished = [r for s in summaries for r in s.group.runs]
    for f in results.fractions:
        value = results.threshold_values[f]
        lines += [
            f"### {format_fraction(f)} of optimal (return ≥ {format_number(value)})",
            "",
            f"Threshold: {conditions.definition_formula(definition, f)} "
            f"(`{definition.replace('_', '-')}`).",
            "",
        ]
        mark = conditions.trivial_text(value, conditions.trivial_return(finished, f))
        if mark:
            lines += [
                f"{mark}: a trivial policy (never flap, stand still, zero action) already earns "
                "this; reaching it says little about learning the task.",
                "",
            ]
        with_resolution = conditions.max_resolution(finished, f) is not None
        rows = []
        for s in summaries:
            t = s.thresholds[f]
            rows.append(
                [
                    s.group.label,
                    str(len(s.group.runs)),
                    f"{t.seconds.n_success}/{t.seconds.n_total} "
                    f"[{format_number(t.success.low, 2)}, {format_number(t.success.high, 2)}]",
                    t.seconds.format(),
                    t.steps.format(),
                    t.cpu_seconds.format(),
                    *([conditions.resolution_text(s.group.runs, f)] if with_resolution else []),
                ]
            )
        lines.append(
            markdown_table(
                [
                    "algorithm",
                    "seeds",
                    "success n/N [95% CI of rate]",
                    "median time [s] [n/N]",
                    "median env steps [n/N]",
                    "median CPU time [s] [n/N]",
                    *(["crossing resolution (largest gap)"] if with_resolution else []),
                ],
                rows,
            )
        )
    return lines


def _conditions_section(results: Results) -> list[str]:
    """The sessions, dirty trees, mixed machines and contended runs: what the numbers' conditions were."""
    lines = [
        "## Run conditions",
        "",
        "Sessions that ran the finished runs (`(unclosed)`: no end recorded, because it was "
        "stopped, killed or still runs; its wall time runs to its last finished run):",
        "",
        markdown_table(
            SESSION_TABLE_HEADER,
            session_table_rows(session_summaries(results, results.source or results.name), results.name),
        ),
    ]
    dirty = conditions.dirty_sessions(results)
    contended = conditions.contended_runs(results.groups)
    if dirty:
        lines += [
            "⚠ dirty tree: a session ran from a git working tree with uncommitted changes, so the "
            "commit above does not pin the code that ran.",
            "",
        ]
    cpus = conditions.machines([(results, results.groups)])
    if len(cpus) > 1:
        lines += [
            f"⚠ mixed machines: the finished runs ran on {len(cpus)} CPUs ({'; '.join(cpus)}): "
            "compare seconds only between runs of one machine (the sessions table names each "
            "session's), and env steps too where a seconds budget stopped runs.",
            "",
        ]
    if not contended:
        lines += [f"Every finished run got at least {conditions.CONTENDED_RATIO:.0%} of a core.", ""]
        return lines
    rows = [
        [
            c.label,
            format_number(c.cpu_wall_ratio or math.nan, 3),
            "n/a" if c.load_average is None else format_number(c.load_average, 3),
        ]
        for c in contended
    ]
    return [
        *lines,
        f"⚠ contended: these runs got less than {conditions.CONTENDED_RATIO:.0%} of a core "
        "(training CPU seconds / training seconds), so their seconds overstate what the "
        "algorithm needs; compare them by env steps.",
        "",
        markdown_table(["run", "training CPU / wall", "largest 1-min load average"], rows),
    ]


def _final_section(results: Results, summaries: Sequence[GroupSummary]) -> list[str]:
    """Final return and AUC table."""
    rows = [
        [
            s.group.label,
            budget_text(results.protocol, s.group.entry, s.group.grid_point),
            str(len(s.group.runs)),
            s.final_return.format(),
            s.auc_seconds.format(),
            format_number(s.total_seconds),
            format_number(s.total_steps),
        ]
        for s in summaries
    ]
    return [
        "## Final return",
        "",
        markdown_table(
            [
                "algorithm",
                "budget",
                "seeds",
                "final return IQM [95% CI]",
                "mean return over training time IQM [95% CI]",
                "median training [s]",
                "median env steps",
            ],
            rows,
        ),
    ]


def _pretrain_section(results: Results) -> list[str]:
    """Probability of improvement of each pretrained configuration over from-scratch."""
    pairs = pretrained_pairs(results.groups)
    if not pairs:
        return []
    fractions = results.fractions
    rows = []
    for pre, scratch in pairs:
        cmp = compare_pretrained(pre, scratch, fractions)
        charged_s = [r.final.pretrain_seconds for r in pre.runs]
        charged_n = [float(r.final.pretrain_timesteps) for r in pre.runs]
        row = [
            pre.label,
            scratch.label,
            f"{format_number(float(np.median(charged_s)))} s, "
            f"{format_number(float(np.median(charged_n)))} steps",
            cmp.final_return.format(3),
        ]
        for f in fractions:
            row += [cmp.faster[f].format(3), cmp.faster_steps[f].format(3)]
        rows.append(row)
    header = ["pretrained", "from scratch", "charged ES (median)", "P(higher final return)"]
    for f in fractions:
        header += [
            f"P(sooner to {format_fraction(f)}, time)",
            f"P(sooner to {format_fraction(f)}, steps)",
        ]
    return [
        "## Pretrained vs from scratch",
        "",
        PROBABILITY_NOTE,
        "",
        markdown_table(header, rows),
    ]


def _grid_section(
    results: Results, summaries: Sequence[GroupSummary], out_dir: Path
) -> tuple[list[str], list[Path]]:
    """Robustness figures and table (only when some entry has several grid points)."""
    with_runs = [s for s in summaries if s.group.runs]
    if len({s.group.entry for s in with_runs}) == len(with_runs):  # no entry has a grid
        return [], []
    lines = ["## Hyperparameter robustness", ""]
    colors = group_colors(results)
    written = []
    budget_top = max((r.final.seconds for s in with_runs for r in s.group.runs), default=None)
    for i, f in enumerate(results.fractions):
        draw = partial(
            plots.plot_grid_robustness,
            _grid_points(with_runs, f, colors),
            ylabel=f"time to {format_fraction(f)} of optimal [s]",
            title=f"{results.env_id}: time to {format_fraction(f)} of optimal",
            censor_level=budget_top,
        )
        path = atomic_figure(out_dir / f"grid_time_{i}.png", draw)
        written.append(path)
        lines += [f"![time to {format_fraction(f)} per configuration]({path.name})", ""]
    draw = partial(
        plots.plot_grid_robustness,
        _final_points(with_runs, colors),
        ylabel="final evaluation return",
        title=f"{results.env_id}: final return",
        show_counts=False,
    )
    path = atomic_figure(out_dir / "grid_final_return.png", draw)
    written.append(path)
    lines += [f"![final return per configuration]({path.name})", ""]
    for f in results.fractions:
        rows = [
            [
                r.entry,
                f"{r.n_reached}/{r.n_configs}",
                f"{r.n_runs_reached}/{r.n_runs}",
                "n/a"
                if not r.n_reached
                else f"{format_number(r.min_median)} – {format_number(r.max_median)} "
                f"(×{format_number(r.spread, 3)})",
                f"{format_number(r.final_return_spread[0])} – {format_number(r.final_return_spread[1])}",
            ]
            for r in robustness(with_runs, f)
        ]
        if rows:
            lines += [
                f"### {format_fraction(f)} of optimal",
                "",
                markdown_table(
                    [
                        "entry",
                        "configurations with finite median time",
                        "runs reaching it",
                        "fastest – slowest median [s] (ratio)",
                        "final return IQM, lowest – highest",
                    ],
                    rows,
                ),
            ]
    return lines, written


def _unfinished_section(results: Results) -> list[str]:
    """Runs that are not finished (they are left out of every statistic above)."""
    rows = [
        [
            r.label,
            status_text(r.status),
            str(r.attempts),
            (r.error or "").splitlines()[0][:120] if r.error else "",
        ]
        for g in results.groups
        for r in g.unfinished
    ]
    if not rows:
        return []
    return [
        "## Runs not finished",
        "",
        "These runs are left out of every statistic above; rerun the same `es-bench run` "
        "command to finish them (an interrupted run, whose `es-bench run` was stopped or killed, "
        "resumes from its last checkpoint).",
        "",
        markdown_table(["run", "status", "attempts", "error"], rows),
    ]


def write_report(run_dir: Path) -> Path:
    """Write ``RUN_DIR/report/report.md`` and its PNG figures from the run's store.

    Args:
        run_dir: The ``--out`` directory of an ``es-bench run`` (or its store file).

    Returns:
        The path of ``report.md``.

    Raises:
        ConfigError: If the directory holds no results store, or the report folder cannot be
            written (read-only directory, full disk).
    """
    run_dir = Path(run_dir)
    results = load_results(run_dir)
    out_dir = (run_dir.parent if run_dir.is_file() else run_dir) / REPORT_DIRNAME  # beside a store file
    fix = (
        "make the run directory writable, or copy it somewhere writable and run `es-bench report` "
        "there (the results are not touched)"
    )
    with writing_to(out_dir, "report", fix):
        out_dir.mkdir(parents=True, exist_ok=True)
        return write_atomic(out_dir / "report.md", _report_text(results, out_dir))


def _report_text(results: Results, out_dir: Path) -> str:
    """The markdown report, with its figures drawn into ``out_dir``."""
    summaries = [summarize(g, results.fractions) for g in results.groups if g.runs]
    lines = _header(results, results.groups)
    lines += ["## Learning curves", ""]
    if summaries:
        curve_paths = write_learning_curve_plots(results, out_dir)
        lines += [
            "IQM over seeds (thick line) with its 95% bootstrap band, each seed faintly; dashed: "
            "thresholds; hatched span: ES pretraining charged to a pretrained run (the dot marks "
            "the hand-over). The aggregate is drawn where every seed has data.",
            "",
            f"![learning curves vs training time]({curve_paths['seconds'].name})",
            "",
            f"![learning curves vs env steps]({curve_paths['steps'].name})",
            "",
        ]
        lines += _threshold_section(results, summaries)
        lines += _final_section(results, summaries)
        lines += _pretrain_section(results)
        grid_lines, _ = _grid_section(results, summaries, out_dir)
        lines += grid_lines
        lines += _conditions_section(results)
    else:
        lines += ["No finished runs yet.", ""]
    lines += _unfinished_section(results)
    return "\n".join(lines).rstrip("\n") + "\n"
