"""The ``es-bench`` command line: argument parsing only; the work is in es_bench.protocols.

User errors print one line on stderr and exit with code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys

from es_bench.errors import EsBenchError

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="es-bench",
        description="Evolution Strategies vs DQN/PPO: run protocols, validate them, report.",
    )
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

    validate = sub.add_parser("validate", help="check a protocol file and show its runs")
    validate.add_argument("protocol", metavar="PROTOCOL", help="protocol YAML file")

    sub.add_parser("envs", help="list es_bench envs with their reference scores")

    report = sub.add_parser("report", help="summary, plots and markdown report of a run directory")
    report.add_argument("run_dir", metavar="RUN_DIR", help="an `es-bench run` output directory")

    board = sub.add_parser("leaderboard", help="per-env leaderboard tables and plots from run directories")
    board.add_argument("run_dirs", metavar="RUN_DIR", nargs="+", help="`es-bench run` output directories")
    board.add_argument("--out", metavar="DIR", default="leaderboards",
                       help="output folder (default: leaderboards)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``es-bench`` console script.

    Args:
        argv: Arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit code: 0 ok, 1 some runs failed, 2 bad input, 130 interrupted.
    """
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error (argparse printed it)
        return int(exc.code or 0)
    from es_bench.cli import commands

    try:
        if args.command == "run":
            if args.jobs is not None and args.jobs < 1:
                raise EsBenchError(f"--jobs: got {args.jobs}; use an integer >= 1")
            if args.address is not None and args.executor == "local":
                raise EsBenchError("--address: a Ray cluster address needs --executor ray")
            executor = "ray" if args.address is not None and args.executor is None else args.executor
            only = None if args.only is None else [n.strip() for n in args.only.split(",") if n.strip()]
            return commands.cmd_run(
                args.protocol, args.out, args.jobs, args.fresh, args.quiet, not args.no_report,
                executor=executor, address=args.address, only=only,
            )
        if args.command == "validate":
            return commands.cmd_validate(args.protocol)
        if args.command == "envs":
            return commands.cmd_envs()
        if args.command == "leaderboard":
            return commands.cmd_leaderboard(args.run_dirs, args.out)
        return commands.cmd_report(args.run_dir)
    except EsBenchError as exc:
        print(f"es-bench: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # `es-bench ... | head`: the reader left; stay quiet
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("es-bench: interrupted; rerun the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED

