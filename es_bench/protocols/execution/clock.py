"""The training clock: wall-clock and CPU seconds of training, with evaluation paused out.

CPU seconds count every thread of this process (``time.process_time``) plus its worker
processes: live children (read from ``/proc`` on Linux) and children already waited for
(``resource.getrusage(RUSAGE_CHILDREN)``).

A run resumed from a checkpoint starts its clock from the checkpoint's :class:`ClockReading`,
so its clocks go on from where the interrupted attempt saved them.
"""

from __future__ import annotations

import os
import resource
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path


def _live_children_cpu() -> float:
    """CPU seconds of this process's live descendants (0.0 where /proc is unavailable)."""
    proc = Path("/proc")
    if not proc.is_dir():
        return 0.0
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    pending = [os.getpid()]
    seen: set[int] = set()
    while pending:
        pid = pending.pop()
        try:
            tasks = list((proc / str(pid) / "task").iterdir())
        except OSError:
            continue
        for task in tasks:
            try:
                children = (task / "children").read_text().split()
            except OSError:
                continue
            for child in map(int, children):
                if child in seen:
                    continue
                seen.add(child)
                pending.append(child)
                try:
                    fields = (proc / str(child) / "stat").read_text().rsplit(")", 1)[1].split()
                except (OSError, IndexError):
                    continue
                # fields[11], [12] = utime, stime (ticks), after the ")" of the comm field
                total += (int(fields[11]) + int(fields[12])) / tick
    return total


def cpu_seconds() -> float:
    """CPU seconds used so far by this process and its child processes."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime + _live_children_cpu()


@dataclass(frozen=True)
class ClockReading:
    """The three clocks of a run at one moment (what a checkpoint keeps of them).

    Attributes:
        seconds: Training wall-clock seconds (pauses excluded).
        cpu_seconds: Training CPU seconds (pauses excluded).
        wall_seconds: Elapsed seconds (pauses included).
    """

    seconds: float = 0.0
    cpu_seconds: float = 0.0
    wall_seconds: float = 0.0


class TrainingClock:
    """Wall-clock and CPU seconds since the clock was made, minus the time spent :meth:`paused`.

    Args:
        start: The reading to go on from (a resumed run's checkpoint); zero by default.
    """

    def __init__(self, start: ClockReading | None = None) -> None:
        self._start = start or ClockReading()
        self._wall0 = time.perf_counter()
        self._cpu0 = cpu_seconds()
        self._paused_wall = 0.0
        self._paused_cpu = 0.0

    def seconds(self) -> float:
        """Training wall-clock seconds (pauses excluded)."""
        return self._start.seconds + time.perf_counter() - self._wall0 - self._paused_wall

    def wall_seconds(self) -> float:
        """Elapsed seconds of the run (pauses included)."""
        return self._start.wall_seconds + time.perf_counter() - self._wall0

    def cpu_seconds(self) -> float:
        """Training CPU seconds (pauses excluded)."""
        return self._start.cpu_seconds + cpu_seconds() - self._cpu0 - self._paused_cpu

    def reading(self) -> ClockReading:
        """The three clocks now."""
        return ClockReading(self.seconds(), self.cpu_seconds(), self.wall_seconds())

    @contextmanager
    def paused(self) -> Iterator[None]:
        """Exclude the enclosed block (an evaluation) from the training clocks."""
        wall, cpu = time.perf_counter(), cpu_seconds()
        try:
            yield
        finally:
            self._paused_wall += time.perf_counter() - wall
            self._paused_cpu += cpu_seconds() - cpu
