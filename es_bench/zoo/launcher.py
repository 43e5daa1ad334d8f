"""``python -m es_bench.zoo COMMAND [rl_zoo3 arguments]``: rl_zoo3's own scripts, with es_bench hooked in.

``COMMAND`` is ``train`` (``rl_zoo3.train.train``, also ``-optimize``), ``enjoy``
(``rl_zoo3.enjoy.enjoy``) or ``record_video`` (the ``rl_zoo3.record_video`` script). The
arguments are rl_zoo3's, unchanged; before the script parses them, :func:`~es_bench.zoo.register`
adds ``es`` and es_bench's envs, and ``train`` gets ``--conf-file`` pointing at es_bench's preset
(:func:`~es_bench.zoo.presets.conf_file_for`) unless one is given.
"""

from __future__ import annotations

import argparse
import runpy
import sys
from collections.abc import Sequence

from es_bench.errors import EsBenchError
from es_bench.zoo.presets import conf_file_for
from es_bench.zoo.registry import register

COMMANDS = ("train", "enjoy", "record_video")
PROG = "python -m es_bench.zoo"
USAGE = (
    f"usage: {PROG} {{{','.join(COMMANDS)}}} [rl_zoo3 arguments]\n"
    f"  e.g. {PROG} train --algo es --env FlappyBird-v0 -n 20000 -f logs/\n"
    f"  '{PROG} COMMAND -h' lists rl_zoo3's arguments of COMMAND; see docs/zoo.md"
)


def _zoo_defaults(args: Sequence[str]) -> argparse.Namespace:
    """``--algo``, ``--env`` and ``--conf-file`` as rl_zoo3's train parser reads them (same defaults)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-conf", "--conf-file", default=None)
    known, _ = parser.parse_known_args(list(args))
    return known


def train_arguments(args: Sequence[str]) -> list[str]:
    """The arguments given to rl_zoo3's train: ``args``, plus es_bench's ``--conf-file`` if it applies.

    Args:
        args: The arguments after ``train``.

    Returns:
        ``["--conf-file", PRESET, *args]`` when ``args`` name no conf file and es_bench ships a
        preset for the algorithm and env (:func:`~es_bench.zoo.presets.conf_file_for`); else
        ``args`` unchanged.
    """
    known = _zoo_defaults(args)
    if known.conf_file is not None:
        return list(args)
    path = conf_file_for(known.algo, known.env)
    return list(args) if path is None else ["--conf-file", str(path), *args]


def _run(command: str, args: list[str]) -> None:
    """Run rl_zoo3's script ``command`` with ``args`` as its command line."""
    if command == "train":
        from rl_zoo3.train import train

        sys.argv = [f"{PROG} train", *train_arguments(args)]
        train()
    elif command == "enjoy":
        from rl_zoo3.enjoy import enjoy

        sys.argv = [f"{PROG} enjoy", *args]
        enjoy()
    else:  # record_video: a script without a function, run as rl_zoo3 runs it
        sys.argv = [f"{PROG} record_video", *args]
        runpy.run_module("rl_zoo3.record_video", run_name="__main__")


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``python -m es_bench.zoo``.

    Args:
        argv: The arguments after the program name (``None``: ``sys.argv[1:]``).

    Returns:
        The exit status: 0 on success, 2 for a missing or unknown command, 1 for an es_bench
        error (printed on one line). rl_zoo3's own errors propagate as they do from its scripts.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE, file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    command, args = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"{PROG}: unknown command {command!r}; use one of {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    try:
        register()
    except EsBenchError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 1
    saved_argv = sys.argv
    try:
        _run(command, args)
    finally:
        sys.argv = saved_argv
    return 0
