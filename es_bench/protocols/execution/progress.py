"""Progress display of ``es-bench run``: a bar for the protocol and one per run in progress.

On a terminal these are tqdm bars on stderr; elsewhere (a log file, CI, tests) one plain line
per finished run.
"""

from __future__ import annotations

import sys
import threading
from typing import Any, TextIO

from es_bench.protocols.execution.single_run import RunOutcome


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
        self._lock = threading.Lock()
        self._bars: dict[str, Any] = {}
        self._main: Any = None

    def __enter__(self) -> ProgressDisplay:
        if self.bars_on:
            from tqdm import tqdm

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
        elif self.enabled and self.done:
            more = ", resuming" if self.done < self.total else ""
            self._line(f"{self.done}/{self.total} runs already finished{more}")
        return self

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            for bar in self._bars.values():
                bar.close()
            self._bars.clear()
            if self._main is not None:
                self._main.close()

    def _line(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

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
            run_id = event["run_id"]
            bar = self._bars.get(run_id)
            by_steps = event.get("budget_steps") is not None
            if bar is None:
                total = event.get("budget_steps") or event.get("budget_seconds")
                bar = tqdm(
                    total=total,
                    desc=event["label"],
                    unit="step" if by_steps else "s",
                    file=self.stream,
                    position=len(self._bars) + 1,
                    leave=False,
                    dynamic_ncols=True,
                    unit_scale=by_steps,
                )
                self._bars[run_id] = bar
            if event["event"] == "progress":
                value = event["steps"] if by_steps else event["seconds"]
                bar.n = min(value, bar.total or value)
                ret = event.get("last_return")
                bar.set_postfix_str(
                    f"{event['phase']} return={ret:.2f}" if ret is not None else event["phase"],
                    refresh=False,
                )
                bar.refresh()

    def _say(self, text: str) -> None:
        """Print one line (above the bars, when there are bars)."""
        if not self.enabled:
            return
        with self._lock:
            if self._main is not None:
                self._main.write(text, file=self.stream)
            else:
                self._line(text)

    def _retry(self, event: dict[str, Any]) -> None:
        """Say that a failed run is tried again, and drop its bar (the new try makes one)."""
        with self._lock:
            bar = self._bars.pop(event["run_id"], None)
            if bar is not None:
                bar.close()
        self._say(
            f"{event['label']}: try {event['try']} of {event['max_attempts']} failed: {event['error']}; "
            "trying again"
        )

    def finished(self, outcome: RunOutcome) -> None:
        """Handle a run's outcome."""
        if not self.enabled:
            return
        with self._lock:
            bar = self._bars.pop(outcome.run_id, None)
            if bar is not None:
                bar.close()
            if outcome.status == "finished":
                self.done += 1
            text = _describe(outcome, self.done, self.total)
            if self._main is not None:
                self._main.update(1 if outcome.status == "finished" else 0)
                self._main.write(text, file=self.stream)
            else:
                self._line(text)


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
