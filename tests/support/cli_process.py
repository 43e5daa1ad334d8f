"""``es-bench run`` as a subprocess the fault and checkpoint tests can watch and ``kill -9``."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parents[1]
RUNNER = TESTS / "support" / "run_faulty.py"


def start_run(
    protocol: Path, out: Path, *args: str, env: dict[str, str] | None = None, quiet: bool = True
) -> subprocess.Popen:
    """Start ``es-bench run PROTOCOL --out OUT --no-report [--quiet] ARGS`` (fault-test envs registered).

    Args:
        protocol: The protocol file.
        out: The run directory.
        args: More command-line arguments (``--jobs 2``).
        env: Environment variables to set (``ES_BENCH_*``).
        quiet: Pass ``--quiet`` (no progress lines on stderr).
    """
    environ = {**os.environ, "PYTHONPATH": str(TESTS), **(env or {})}
    cmd = [sys.executable, str(RUNNER), "run", str(protocol), "--out", str(out), "--no-report", *args]
    if quiet:
        cmd.append("--quiet")
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=environ, text=True)


def wait_until(proc: subprocess.Popen, ready: Callable[[], bool], timeout: float = 180.0) -> None:
    """Poll ``ready`` until it holds; fail if ``proc`` exits first or time runs out."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if ready():
            return
        if proc.poll() is not None:
            _, err = proc.communicate()
            code = proc.returncode
            pytest.fail(f"es-bench run exited ({code}) before the moment to kill it:\n{err[-3000:]}")
        time.sleep(0.02)
    proc.kill()
    pytest.fail("es-bench run never reached the moment to kill it")


def kill_9(proc: subprocess.Popen) -> None:
    """``kill -9`` the run and reap it."""
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)


def finish(proc: subprocess.Popen, timeout: float = 300.0) -> tuple[int, str, str]:
    """Wait for the run to end; return its exit code, stdout and stderr."""
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"es-bench run did not end within {timeout} s:\n{err[-3000:]}")
    return proc.returncode, out, err


def child_pids(pid: int) -> list[int]:
    """The direct child processes of ``pid``, from every thread's ``/proc/PID/task/*/children``."""
    tasks = Path(f"/proc/{pid}/task").iterdir()
    return [int(x) for task in tasks for x in (task / "children").read_text().split()]
