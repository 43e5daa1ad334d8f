"""The ``es-bench`` command line: argument parsing and exit codes; the work is in es_bench.protocols.

Never a traceback: a user's mistake or the machine's state (full disk, read-only or foreign
files, a damaged store) prints one line on stderr and exits with code 2; an unexpected
exception is an internal error, one line and code 3 (``ES_BENCH_DEBUG=1`` shows its traceback).

Exit codes: 0 ok, 1 some runs failed (rerun to retry them), 2 bad input or machine state,
3 internal error (please report), 130 interrupted (rerun to resume).
"""

from __future__ import annotations

import argparse
import errno
import os
import signal
import sqlite3
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import es_bench
from es_bench.errors import EsBenchError

EXIT_OK = 0
EXIT_RUNS_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 128 + signal.SIGTERM


class Terminated(BaseException):
    """Raised in the main thread when the process gets SIGTERM (``kill PID``, ``timeout``)."""


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated


@contextmanager
def _sigterm_stops_cleanly() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` while the command runs, then restore the handler.

    Unwinding like a Ctrl-C lets a run stop its worker processes (their runs stay 'running' and
    resume from their checkpoints) and say so, instead of dying with no word in the log.
    """
    try:
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread (e.g. main() called from a thread): leave it be
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


DEBUG_VARIABLE = "ES_BENCH_DEBUG"
_MESSAGE_LIMIT = 400
#: OSErrors that come from the machine's state, not from es_bench: errno -> what to do.
_MACHINE_ERRNOS = {
    errno.ENOSPC: "free some space, then rerun the same command (finished runs are kept)",
    errno.EDQUOT: "free some space (disk quota), then rerun the same command (finished runs are kept)",
    errno.EACCES: "check the permissions, or pick another path",
    errno.EPERM: "check the permissions, or pick another path",
    errno.EROFS: "the file system is read-only; pick another path",
    errno.ENAMETOOLONG: "use a shorter path",
    errno.ENOTDIR: "a part of the path is a file, not a directory; check the path",
    errno.EISDIR: "it is a directory; give a file",
    errno.EEXIST: "it already exists; remove it or give another path",
    errno.EIO: "check the disk (removed or failing), then rerun the same command",
    errno.EMFILE: "too many open files; raise the limit (ulimit -n) and rerun",
    errno.ENFILE: "too many open files; raise the limit (ulimit -n) and rerun",
}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="es-bench",
        description="Evolution Strategies vs DQN/PPO: run protocols, validate them, report.",
    )
    parser.add_argument("--version", action="version", version=f"es-bench {es_bench.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run (or resume) a protocol and print the summary")
    run.add_argument("protocol", metavar="PROTOCOL", help="protocol YAML file")
    run.add_argument("--out", metavar="DIR", help="run directory (default: runs/<protocol name>)")
    run.add_argument("--jobs", type=int, metavar="N", help="runs in parallel (default: executor.jobs)")
    run.add_argument("--fresh", action="store_true", help="discard earlier results in the run directory")
    run.add_argument("--quiet", action="store_true", help="no progress output")
    run.add_argument("--no-report", action="store_true", help="skip the plots and markdown report")
    run.add_argument("--executor", choices=["local", "ray"], help="where runs run (default: executor.kind)")
    run.add_argument("--address", metavar="ADDR", help="Ray cluster (HOST:PORT); implies --executor ray")
    run.add_argument(
        "--only",
        metavar="ENTRY[,ENTRY]",
        help="run only these algorithm entries (the others stay pending in the store; fill it in stages)",
    )
    run.add_argument(
        "--rerun",
        choices=["contended", "other-cpu"],
        help="contended: run again the finished runs that got less than 90%% of a core "
        "(their earlier results are replaced; steps come out the same, seconds do not); "
        "other-cpu: run again the finished runs that ran on a machine with another CPU, so "
        "that seconds (and what a seconds budget buys) come from this machine",
    )

    validate = sub.add_parser("validate", help="check a protocol file and show its runs")
    validate.add_argument("protocol", metavar="PROTOCOL", help="protocol YAML file")

    sub.add_parser("envs", help="list es_bench envs with their reference scores")

    report = sub.add_parser("report", help="summary, plots and markdown report of a run directory")
    report.add_argument("run_dir", metavar="RUN_DIR", help="an `es-bench run` output directory")
    report.add_argument("--json", action="store_true",
                        help="print the summary numbers as JSON (no plots, no markdown report)")

    export = sub.add_parser("export", help="a run directory's results as CSV or JSON (read-only)")
    export.add_argument("run_dir", metavar="RUN_DIR", help="an `es-bench run` output directory")
    export_format = export.add_mutually_exclusive_group(required=True)
    export_format.add_argument("--csv", dest="format", action="store_const", const="csv", help="write CSV")
    export_format.add_argument("--json", dest="format", action="store_const", const="json",
                               help="write JSON (a list of records)")
    export.add_argument("--out", metavar="FILE", help="the file to write (default: stdout)")
    export.add_argument("--runs", action="store_true",
                        help="one row per run (final metrics, threshold crossings), not per evaluation")

    claims = sub.add_parser("claims", help="grade a claims file against run directories (findings page)")
    claims.add_argument("claims_file", metavar="CLAIMS", help="claims YAML (see docs/reports.md)")
    claims.add_argument("--out", metavar="FILE", help="write the findings page here (default: stdout)")
    claims.add_argument("--base", metavar="DIR", default=".",
                        help="the directory run_dir paths are relative to (default: the current one)")

    board = sub.add_parser("leaderboard", help="per-env leaderboard tables and plots from run directories")
    board.add_argument("run_dirs", metavar="RUN_DIR", nargs="+", help="`es-bench run` output directories")
    board.add_argument("--out", metavar="DIR", default="leaderboards",
                       help="output folder (default: leaderboards)")

    video = sub.add_parser("video", help="record a saved model (or a run's model) playing its env")
    video.add_argument("source", metavar="SOURCE", help="a model zip, or a run directory with --run")
    video.add_argument("out", metavar="OUT", help="the video file to write (.mp4 or .gif)")
    video.add_argument("--env", metavar="ID", help="the env id (required for a model zip)")
    video.add_argument("--run", metavar="RUN_ID", help="SOURCE is a run directory: record this run's model")
    video.add_argument("--algo", metavar="NAME", help="the model's algorithm (default: read from the zip)")
    video.add_argument("--episodes", type=int, default=1, metavar="N", help="episodes to record (default 1)")
    video.add_argument("--seed", type=int, default=0, metavar="S", help="first episode seed (default 0)")
    video.add_argument("--max-steps", type=int, metavar="N", help="stop after this many agent steps")
    video.add_argument("--fps", type=float, metavar="F", help="frames per second (default: the env's)")
    video.add_argument("--stochastic", action="store_true", help="sample actions instead of the greedy ones")
    backup = sub.add_parser("backup", help="consistent copy of a run directory's store (SQLite backup API)")
    backup.add_argument("run_dir", metavar="RUN_DIR", help="an `es-bench run` output directory")
    backup.add_argument("file", metavar="FILE", help="the copy to write (a new file, e.g. backup.sqlite)")

    imp = sub.add_parser("importance", help="rank each entry's grid or search keys by fANOVA importance")
    imp.add_argument("run_dir", metavar="RUN_DIR", help="an `es-bench run` output directory")
    imp.add_argument("--entry", metavar="NAME", help="only this entry (default: each with a grid or search)")
    imp.add_argument("--objective", choices=["steps_to_threshold", "final_return"],
                     default="steps_to_threshold", help="what to rank against (default: steps_to_threshold)")
    imp.add_argument("--fraction", type=float, default=0.25, metavar="F",
                     help="the threshold of steps_to_threshold (default 0.25)")
    return parser


def _one_line(text: str) -> str:
    """``text`` on one line, cut at a few hundred characters."""
    flat = " ".join(text.split())
    return flat if len(flat) <= _MESSAGE_LIMIT else flat[: _MESSAGE_LIMIT - 3] + "..."


def machine_error(exc: BaseException) -> str | None:
    """The one-line message for an error caused by the machine's state, or None for a bug.

    Args:
        exc: An OSError (full disk, permissions, ...) or an sqlite3 error that escaped.

    Returns:
        ``"PATH: reason; what to do"``, or None when ``exc`` is not the machine's doing.
    """
    if isinstance(exc, sqlite3.Error):
        from es_bench.protocols.store import describe_sqlite_error

        return describe_sqlite_error(exc, "the results store")
    if isinstance(exc, OSError) and exc.errno in _MACHINE_ERRNOS:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror or type(exc).__name__}; {_MACHINE_ERRNOS[exc.errno]}"
    return None


def close_progress() -> None:
    """Close any progress display still open, so that a last message starts on a clean line.

    ``es-bench run`` closes its display as the error or Ctrl-C unwinds; this makes sure of it
    (bars cleared, the cursor below the protocol bar) without importing the run machinery
    where no display was ever made.
    """
    progress = sys.modules.get("es_bench.protocols.execution.progress")
    if progress is not None:
        progress.close_open_displays()


def _dispatch(args: argparse.Namespace) -> int:
    """Run the subcommand ``args`` names and return its exit code."""
    from es_bench.cli import commands

    if args.command == "run":
        if args.jobs is not None and args.jobs < 1:
            raise EsBenchError(f"--jobs: got {args.jobs}; use an integer >= 1")
        if args.address is not None and args.executor == "local":
            raise EsBenchError("--address: a Ray cluster address needs --executor ray")
        executor = "ray" if args.address is not None and args.executor is None else args.executor
        only = None if args.only is None else [n.strip() for n in args.only.split(",") if n.strip()]
        return commands.cmd_run(
            args.protocol, args.out, args.jobs, args.fresh, args.quiet, not args.no_report,
            executor=executor, address=args.address, only=only, rerun=args.rerun,
        )
    if args.command == "validate":
        return commands.cmd_validate(args.protocol)
    if args.command == "envs":
        return commands.cmd_envs()
    if args.command == "leaderboard":
        return commands.cmd_leaderboard(args.run_dirs, args.out)
    if args.command == "claims":
        return commands.cmd_claims(args.claims_file, args.out, args.base)
    if args.command == "video":
        return commands.cmd_video(args)
    if args.command == "backup":
        return commands.cmd_backup(args.run_dir, args.file)
    if args.command == "importance":
        return commands.cmd_importance(args.run_dir, args.entry, args.objective, args.fraction)
    if args.command == "export":
        return commands.cmd_export(args.run_dir, args.format, args.out, per="run" if args.runs else "eval")
    return commands.cmd_report(args.run_dir, as_json=args.json)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``es-bench`` console script.

    Args:
        argv: Arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit code: 0 ok, 1 some runs failed, 2 bad input or machine state (one line on
        stderr), 3 internal error, 130 interrupted (Ctrl-C), 143 stopped by SIGTERM.
    """
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error (argparse printed it)
        return int(exc.code or 0)
    try:
        with _sigterm_stops_cleanly():
            return _dispatch(args)
    except EsBenchError as exc:
        close_progress()
        print(f"es-bench: error: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # `es-bench ... | head`: the reader left; stay quiet
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:
        close_progress()  # the bars first: the message goes below them, not over one
        print("es-bench: interrupted; rerun the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        close_progress()
        print("es-bench: stopped by SIGTERM; rerun the same command to resume", file=sys.stderr)
        return EXIT_TERMINATED
    except Exception as exc:  # never a traceback: the machine's state, or a bug to report
        if os.environ.get(DEBUG_VARIABLE, "") not in ("", "0"):
            raise
        close_progress()
        message = machine_error(exc)
        if message is not None:
            print(f"es-bench: error: {_one_line(message)}", file=sys.stderr)
            return EXIT_USAGE
        detail = _one_line(f"{type(exc).__name__}: {exc}")
        print(
            f"es-bench: internal error: {detail} (please report; traceback with {DEBUG_VARIABLE}=1)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
