"""Provenance of a run: package versions, git commit and the machine it ran on."""

from __future__ import annotations

import os
import platform
import socket
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGES = (
    "es-bench",
    "numpy",
    "torch",
    "gymnasium",
    "stable-baselines3",
    "sb3-contrib",
    "pydantic",
    "ale-py",
    "mujoco",
    "scipy",
)


def package_versions() -> dict[str, str | None]:
    """Installed versions of the packages results depend on (None: not installed)."""
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


SOURCE_PATHS = ("es_bench", "pyproject.toml")  # what a run's results depend on


def git_info(path: Path | None = None) -> dict[str, Any]:
    """Commit of the es_bench source tree and whether its code had uncommitted changes.

    Only :data:`SOURCE_PATHS` count: a run directory, docs or leaderboards inside the checkout
    (``es-bench run ... --out leaderboards/stores/...`` writes to tracked files) do not make the
    code that produced the results dirty.
    """
    root = path or Path(__file__).resolve().parents[2]

    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(
                ["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=False
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return res.stdout.strip() if res.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = (git("status", "--porcelain", "--untracked-files=no", "--", *SOURCE_PATHS)
              if commit else None)
    return {"commit": commit, "dirty": bool(status) if status is not None else None}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _memory_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return None


def machine_info() -> dict[str, Any]:
    """Hostname, OS, CPU model, logical and usable cores, memory."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {
        "hostname": socket.gethostname(),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "usable_cores": usable,
        "memory_gib": _memory_gib(),
    }


def collect(threads_per_run: int | None = None, jobs: int | None = None) -> dict[str, Any]:
    """Everything recorded with a session: versions, git, machine, python, parallelism."""
    import es_bench

    return {
        "es_bench": es_bench.__version__,
        "python": sys.version.split()[0],
        "packages": package_versions(),
        "git": git_info(),
        "machine": machine_info(),
        "jobs": jobs,
        "threads_per_run": threads_per_run,
    }
