"""Progress display of ``es-bench run``: a bar for the protocol and one per run in progress.

On a terminal these are tqdm bars on stderr: the protocol's bar on the first line and, below
it, one line per run in progress (``--jobs N``: up to N lines). A run's bar takes the lowest
free line and gives it back when the run ends, so two runs never share a line; each finished
run's line is printed above the bars. Every write goes through one lock. Elsewhere (a log
file, CI, tests) it prints one plain line per finished run.

:meth:`ProgressDisplay.close` (also on leaving the ``with`` block, Ctrl-C included) clears the
run bars and leaves the protocol bar with the cursor on the line below it, so what is printed
next (``es-bench: interrupted; ...``) starts on a clean line; :func:`close_open_displays`
closes any display still open.
"""

from __future__ import annotations

import itertools
import sys
import threading
import weakref
from typing import Any, TextIO

from es_bench.protocols.execution.single_run import RunOutcome

#: Displays entered and not yet closed (:func:`close_open_displays`).
_OPEN: weakref.WeakSet[ProgressDisplay] = weakref.WeakSet()


def close_open_displays() -> None:
    """Close every :class:`ProgressDisplay` still open (before a last message, e.g. on Ctrl-C)."""
    for display in list(_OPEN):
        display.close()


class ProgressDisplay:
    """Show protocol and run progress.

    Args:
        total: Runs in the protocol.
        done: Runs already finished before this invocation.
        enabled: Show anything at all.
        stream: Where to write (stderr by default).
    """

    def __init__(
        self, total: int, done: int = 0, *, enabled: bool = True, stream: TextIO | None = None
    ) -> None:
        self.total = total
        self.done = done
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.bars_on = enabled and self.stream.isatty()
        self._lock = threading.RLock()
        self._bars: dict[str, Any] = {}
        self._positions: dict[str, int] = {}  # run id -> its bar's line below the protocol bar (1, 2, ...)
        self._main: Any = None
        self._closed = False

    def __enter__(self) -> ProgressDisplay:
        if self.bars_on:
            from tqdm import tqdm

            with self._lock:
                self._main = tqdm(
                    total=self.total,
                    initial=self.done,
                    desc="protocol",
                    unit="run",
                    file=self.stream,
                    position=0,
                    leave=True,
                    dynamic_ncols=True,
                )
                self._home()
                _OPEN.add(self)
        elif self.enabled and self.done:
            more = ", resuming" if self.done < self.total else ""
            self._line(f"{self.done}/{self.total} runs already finished{more}")
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Clear the run bars and leave the protocol bar, the cursor below it (idempotent).

        Later events draw no bar; later lines are plain lines.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            _OPEN.discard(self)
            for run_id in list(self._bars):
                self._drop_bar(run_id)
            if self._main is not None:
                main, self._main = self._main, None
                main.close()  # leave=True: the bar stays, then a newline

    @property
    def positions(self) -> dict[str, int]:
        """Each run in progress and the line of its bar (1 is just below the protocol bar)."""
        with self._lock:
            return dict(self._positions)

    def _line(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def _home(self) -> None:
        """Put the cursor back at the start of the protocol bar's line; call with the lock held.

        tqdm leaves it after the text of the bar it drew last, up to the last column, where the
        ``^C`` a terminal echoes would wrap onto the next line and shift every later cursor move
        by one line (the bars would not be cleared, the protocol bar would be drawn twice).
        """
        self.stream.write("\r")
        self.stream.flush()

    def _free_position(self) -> int:
        """The lowest line below the protocol bar that no run's bar holds."""
        taken = set(self._positions.values())
        return next(p for p in itertools.count(1) if p not in taken)

    def _drop_bar(self, run_id: str) -> None:
        """Close a run's bar (its line is cleared and becomes free); call with the lock held."""
        bar = self._bars.pop(run_id, None)
        self._positions.pop(run_id, None)
        if bar is not None:
            bar.close()

    def on_event(self, event: dict[str, Any]) -> None:
        """Handle an event from a run: ``start``, ``progress``, ``retry`` (heartbeats are ignored)."""
        kind = event.get("event")
        if kind == "retry":
            self._retry(event)
            return
        if kind == "start" and event.get("resumed_from") is not None:
            steps = event["resumed_from"]
            self._say(f"{event['label']}: resuming from its checkpoint at {steps:,} env steps")
        if not self.bars_on or kind not in ("start", "progress"):
            return
        from tqdm import tqdm

        with self._lock:
            if self._closed:
                return
            run_id = event["run_id"]
            bar = self._bars.get(run_id)
            by_steps = event.get("budget_steps") is not None
            if bar is None:
                total = event.get("budget_steps") or event.get("budget_seconds")
                position = self._free_position()
                bar = tqdm(
                    total=total,
                    desc=event["label"],
                    unit="step" if by_steps else "s",
                    file=self.stream,
                    position=position,
                    leave=False,
                    dynamic_ncols=True,
                    unit_scale=by_steps,
                )
                self._bars[run_id] = bar
                self._positions[run_id] = position
            if kind == "progress":
                value = event["steps"] if by_steps else event["seconds"]
                bar.n = min(value, bar.total or value)
                ret = event.get("last_return")
                bar.set_postfix_str(
                    f"{event['phase']} return={ret:.2f}" if ret is not None else event["phase"],
                    refresh=False,
                )
                bar.refresh()
            self._home()

    def _say(self, text: str) -> None:
        """Print one line (above the bars, when there are bars)."""
        if not self.enabled:
            return
        with self._lock:
            self._write(text)

    def _write(self, text: str) -> None:
        """Print a line above the bars (``tqdm.write``), or plainly; call with the lock held."""
        if self._main is not None:
            self._main.write(text, file=self.stream)
            self._home()
        else:
            self._line(text)

    def _retry(self, event: dict[str, Any]) -> None:
        """Say that a failed run is tried again, and drop its bar (the new try makes one)."""
        with self._lock:
            self._drop_bar(event["run_id"])
        self._say(
            f"{event['label']}: try {event['try']} of {event['max_attempts']} failed: {event['error']}; "
            "trying again"
        )

    def finished(self, outcome: RunOutcome) -> None:
        """Handle a run's outcome: its bar goes, its line is printed above the bars."""
        if not self.enabled:
            return
        with self._lock:
            self._drop_bar(outcome.run_id)
            if outcome.status == "finished":
                self.done += 1
            if self._main is not None:
                self._main.update(1 if outcome.status == "finished" else 0)
            self._write(_describe(outcome, self.done, self.total))


def _describe(outcome: RunOutcome, done: int, total: int) -> str:
    resumed = "" if outcome.resumed_from is None else f" (resumed at {outcome.resumed_from:,} steps)"
    if outcome.status == "finished":
        return (
            f"[{done}/{total}] {outcome.label}: final return {outcome.final_return:.2f} after "
            f"{outcome.timesteps:,} steps, {outcome.seconds:.1f} s{resumed}"
        )
    if outcome.status == "failed":
        return f"[{done}/{total}] {outcome.label}: FAILED: {outcome.error}"
    return f"[{done}/{total}] {outcome.label}: {outcome.status}"
