"""What each ``es-bench`` subcommand does (the CLI in :mod:`es_bench.cli` only parses arguments).

Each function prints its output and returns the process exit code: 0 success, 1 some runs
failed (their errors are in the summary; rerunning retries them); user errors are raised as
:class:`~es_bench.errors.EsBenchError` for the CLI to print as one line (exit code 2). Results are
read through read-only stores (``Store(..., readonly=True)``): a report changes nothing on disk
but its own files.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TextIO

from es_bench.envs.reference import all_reference_scores
from es_bench.errors import ConfigError, EsBenchError
from es_bench.protocols.execution.runner import plan_protocol, run_protocol
from es_bench.protocols.results.formatting import text_table
from es_bench.protocols.store import Store
from es_bench.protocols.study.defaults import entry_settings, wrap_settings
from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.plan import count_runs
from es_bench.protocols.study.search_space import describe_search

# The results modules (summary tables, report, leaderboard) import SciPy and matplotlib, about
# 2 s of start-up: they are imported by the subcommands that print results, so that
# `es-bench validate` and `es-bench envs` answer at once.


def _write_report(run_dir: Path, out: TextIO) -> bool:
    """Write the plots and the markdown report; False if that failed (the results are safe)."""
    from es_bench.protocols.results.report import write_report

    try:
        path = write_report(run_dir)
    except EsBenchError:
        raise
    except Exception as exc:  # a report bug must not hide that the results are safe
        message = " ".join(f"{type(exc).__name__}: {exc}".split())
        print(
            f"es-bench: report failed ({message}); the results are safe in {run_dir}; "
            f"retry with `es-bench report {run_dir}`",
            file=sys.stderr,
        )
        return False
    print(f"report: {path}", file=out)
    return True


def cmd_run(
    protocol: str,
    out_dir: str | None,
    jobs: int | None,
    fresh: bool,
    quiet: bool,
    report: bool = True,
    out: TextIO | None = None,
    executor: str | None = None,
    address: str | None = None,
    only: list[str] | None = None,
    rerun: str | None = None,
) -> int:
    """``es-bench run``: run or resume a protocol, print the summary, write the report."""
    from es_bench.protocols.results.terminal import summary_table

    out = out or sys.stdout
    result = run_protocol(
        protocol,
        out=out_dir,
        jobs=jobs,
        fresh=fresh,
        progress=not quiet,
        executor=executor,
        address=address,
        only=only,
        rerun=rerun,
    )
    print(summary_table(result.run_dir), file=out)
    with Store(result.run_dir, readonly=True) as store:
        unfinished = [r for r in store.runs() if r.status != "finished" and (only is None or r.entry in only)]
    print(f"results: {result.run_dir / 'store.sqlite'}", file=out)
    report_ok = _write_report(result.run_dir, out) if report else True
    return 1 if unfinished or not report_ok else 0


def cmd_validate(protocol: str, out: TextIO | None = None) -> int:
    """``es-bench validate``: check a protocol, show what it expands to and every learning setting.

    Each entry is followed by its settings (:mod:`es_bench.protocols.study.defaults`): the
    values the protocol gives as ``name=value``, the others marked with where they come from,
    e.g. ``gamma=0.99 (SB3 default)``.
    """
    out = out or sys.stdout
    loaded = load_protocol(protocol)
    specs, thresholds = plan_protocol(loaded)
    p = loaded.protocol
    trial_runs = sum(n for name, n in count_runs(p).items() if p.algorithms[name].search is not None)
    searched = f" and {trial_runs} search trial runs" if trial_runs else ""
    print(f"{protocol}: ok: {p.name}, env {p.env.id}, {len(specs)} runs{searched}", file=out)
    for name, entry in p.algorithms.items():
        n_points = len({s.grid_index for s in specs if s.entry == name})
        pre = f", pretrained from {entry.pretrain.source}" if entry.pretrain else ""
        settings = entry_settings(p, name)
        n_default = sum(s.is_default for s in settings)
        shape = f"{n_points} grid point(s) x {len(p.seeds)} seed(s)" if entry.search is None else "a search"
        print(
            f"  {name}: {entry.algo}{pre}, {shape}; "
            f"{n_default} of {len(settings)} settings are defaults (marked)",
            file=out,
        )
        if entry.search is not None:
            for line in describe_search(p, entry):
                print(f"    {line}", file=out)
        for line in wrap_settings(settings, width=100, indent="    "):
            print(line, file=out)
    thr = ", ".join(f"{f:g} -> {t:.2f}" for f, t in thresholds)
    print(f"  thresholds (fraction -> return): {thr}", file=out)
    return 0


def cmd_envs(out: TextIO | None = None) -> int:
    """``es-bench envs``: registered es_bench envs with their reference scores."""
    out = out or sys.stdout
    rows = [
        (
            r.env_id,
            f"{r.random:.2f}",
            f"{r.optimal:.2f}",
            f"{r.trivial:.2f}",
            f"{r.random_source}; {r.optimal_source}; {r.trivial_source}",
        )
        for r in all_reference_scores()
    ]
    header = ("env id", "random", "optimal", "trivial", "sources (random; optimal; trivial)")
    print(text_table(header, rows), file=out)
    return 0


def _given(what: str, value: str) -> str:
    """``value``, refused when it is an empty path (which would mean the current directory).

    Raises:
        ConfigError: If ``value`` is empty or blank.
    """
    if not value.strip():
        raise ConfigError(f"{what}: got {value!r}, an empty path; give a path")
    return value


def cmd_claims(claims_file: str, out_file: str | None, base: str, out: TextIO | None = None) -> int:
    """``es-bench claims``: grade a claims file and print (or write) the findings page."""
    from es_bench.protocols.results.claims import grade_claims, load_claims, render_findings, write_findings

    out = out or sys.stdout
    _given("CLAIMS", claims_file)
    if out_file is not None:
        path = write_findings(claims_file, _given("--out", out_file), base)
        print(f"wrote {path}", file=out)
        return 0
    spec = load_claims(claims_file)
    print(render_findings(spec, grade_claims(spec, base)), file=out, end="")
    return 0


def cmd_report(run_dir: str, out: TextIO | None = None, *, as_json: bool = False) -> int:
    """``es-bench report``: summary table and (if available) plots + markdown report.

    With ``as_json``, the summary numbers of every configuration as JSON on ``out`` instead
    (:mod:`es_bench.protocols.results.summary_json`), and nothing written to disk.
    """
    out = out or sys.stdout
    _given("RUN_DIR", run_dir)
    if as_json:
        from es_bench.protocols.results.summary_json import summary_json

        print(summary_json(run_dir), file=out)
        return 0
    from es_bench.protocols.results.terminal import summary_table

    print(summary_table(run_dir), file=out)
    return 0 if _write_report(Path(run_dir), out) else 1


def cmd_export(
    run_dir: str, fmt: str, dest: str | None, *, per: str = "eval", out: TextIO | None = None
) -> int:
    """``es-bench export``: the results table as CSV or JSON, on ``out`` or into the file ``dest``.

    The store is opened read-only, so a study still running can be exported; ``per`` is
    ``"eval"`` (one row per evaluation) or ``"run"`` (one row per run).
    """
    from es_bench.protocols.results.export import export_table, table_csv, table_json, write_export

    out = out or sys.stdout
    data = export_table(_given("RUN_DIR", run_dir), per)
    text = table_csv(data) if fmt == "csv" else table_json(data)
    if dest is None:
        out.write(text)
        return 0
    path = write_export(dest, text, run_dir)
    what = "run" if per == "run" else "evaluation"
    print(f"export: {path} ({len(data.rows)} rows, one per {what})", file=out)
    return 0


def cmd_leaderboard(run_dirs: list[str], out_dir: str, out: TextIO | None = None) -> int:
    """``es-bench leaderboard``: per-env markdown tables and plots from run directories."""
    from es_bench.protocols.results.leaderboard import write_leaderboards

    out = out or sys.stdout
    dirs = [Path(_given("RUN_DIR", d)) for d in run_dirs]
    for path in write_leaderboards(dirs, Path(_given("--out", out_dir))):
        print(f"wrote {path}", file=out)
    return 0


def cmd_video(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """``es-bench video``: record a saved model, or a run's final model, playing its env."""
    from es_bench.video import record_run_video, record_video

    out = out or sys.stdout
    options = {
        "episodes": args.episodes,
        "seed": args.seed,
        "max_steps": args.max_steps,
        "fps": args.fps,
        "deterministic": not args.stochastic,
    }
    if args.run is not None:
        recording = record_run_video(args.source, args.run, args.out, **options)
    else:
        if args.env is None:
            raise EsBenchError("--env: give the env id to play a model zip on, e.g. --env FlappyBird-v0")
        recording = record_video(args.source, args.env, args.out, algo=args.algo, **options)
    returns = ", ".join(f"{r:.4g}" for r in recording.episode_returns)
    print(
        f"wrote {recording.path}: {len(recording.episode_returns)} episodes at {recording.fps:g} fps, "
        f"returns {returns}",
        file=out,
    )
    return 0


def cmd_backup(run_dir: str, dest: str, out: TextIO | None = None) -> int:
    """``es-bench backup``: a consistent copy of a run directory's store in one new file.

    The store is opened read-only and copied with SQLite's backup API (a snapshot, even while
    an ``es-bench run`` is writing), into a file that holds everything on its own.
    """
    out = out or sys.stdout
    with Store(_given("RUN_DIR", run_dir), readonly=True) as store:
        path = store.backup(_given("FILE", dest))
        runs = store.runs()
    finished = sum(r.status == "finished" for r in runs)
    print(
        f"backup: {path} ({len(runs)} runs, {finished} finished); read it with `es-bench report {path}`",
        file=out,
    )
    return 0


def cmd_importance(
    run_dir: str, entry: str | None, objective: str, fraction: float, out: TextIO | None = None
) -> int:
    """``es-bench importance``: each entry's grid or search keys ranked by fANOVA, read-only."""
    from es_bench.protocols.results.importance import importance, importance_text

    out = out or sys.stdout
    report = importance(_given("RUN_DIR", run_dir), entry=entry, objective=objective, fraction=fraction)
    print(importance_text(report), file=out)
    return 0
