"""The progress display on a terminal: one line per run in progress, and a clean exit on Ctrl-C.

The display writes to a fake terminal (a ``StringIO`` whose ``isatty()`` is True); what it
wrote is replayed on :class:`Screen`, a minimal terminal (``\\r``, ``\\n`` as a terminal's
CR LF, cursor up ``ESC [ A``, wrapping at its width) that is enough for tqdm's output, so the
tests assert what a user sees line by line. tqdm is told the screen's size (it cannot ask a
``StringIO``) and, as on a real terminal, draws its bars one column short of the width.
"""

from __future__ import annotations

import io
import re

import pytest

from es_bench.cli import main
from es_bench.cli.main import EXIT_INTERRUPTED
from es_bench.protocols.execution.progress import ProgressDisplay
from es_bench.protocols.execution.single_run import RunOutcome

INTERRUPTED = "es-bench: interrupted; rerun the same command to resume"
WIDTH = 100


@pytest.fixture(autouse=True)
def _terminal_size(monkeypatch):
    # tqdm's own probe (os.get_terminal_size of the stream's fd) returns (cols - 1, lines - 1)
    monkeypatch.setattr("tqdm.std._screen_shape_wrapper", lambda: lambda fp: (WIDTH - 1, 29))


class FakeTTY(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


class Screen:
    """Replay terminal output: printable text, ``\\r``, ``\\n`` (to column 0) and ``ESC [ n A``.

    A character written past the last column goes to the start of the next line (as xterm's
    pending wrap does).
    """

    def __init__(self, text: str, width: int = WIDTH) -> None:
        self.rows: list[list[str]] = [[]]
        self.row = self.col = 0
        for token in re.findall(r"\x1b\[(\d*)A|(\r)|(\n)|(.)", text, flags=re.S):
            up, cr, lf, char = token
            if cr:
                self.col = 0
            elif lf:
                self._next_line()
            elif char:
                if self.col >= width:
                    self._next_line()
                line = self.rows[self.row]
                line.extend(" " * (self.col + 1 - len(line)))
                line[self.col] = char
                self.col += 1
            else:  # cursor up
                self.row = max(0, self.row - int(up or 1))

    def _next_line(self) -> None:
        self.row, self.col = self.row + 1, 0
        while len(self.rows) <= self.row:
            self.rows.append([])

    def lines(self) -> list[str]:
        """The screen's lines, trailing blanks dropped (blank lines kept as '')."""
        out = ["".join(r).rstrip() for r in self.rows]
        while out and not out[-1]:
            out.pop()
        return out


def _start(run_id: str) -> dict:
    return {"event": "start", "run_id": run_id, "label": f"run {run_id}", "budget_steps": 1000,
            "budget_seconds": None, "resumed_from": None}


def _progress(run_id: str, steps: int) -> dict:
    return {"event": "progress", "run_id": run_id, "label": f"run {run_id}", "budget_steps": 1000,
            "budget_seconds": None, "steps": steps, "seconds": 1.0, "phase": "train",
            "last_return": 1.5}


def _finished(run_id: str) -> RunOutcome:
    return RunOutcome(run_id, f"run {run_id}", "finished", final_return=2.0, seconds=1.0, timesteps=1000)


def _bar_rows(lines: list[str]) -> dict[str, int]:
    """Each run's bar -> its screen row."""
    return {m.group(1): i for i, line in enumerate(lines) if (m := re.match(r"run (\w+):\s+\d+%", line))}


def test_each_run_in_progress_has_its_own_line_and_a_finished_runs_line_is_reused():
    tty = FakeTTY()
    with ProgressDisplay(3, stream=tty) as display:
        display.on_event(_start("a"))
        display.on_event(_start("b"))
        display.on_event(_progress("a", 100))
        display.on_event(_progress("b", 200))
        assert display.positions == {"a": 1, "b": 2}
        lines = Screen(tty.getvalue()).lines()
        assert lines[0].startswith("protocol:")
        assert _bar_rows(lines) == {"a": 1, "b": 2}

        display.finished(_finished("a"))  # frees line 1 while b goes on at line 2
        display.on_event(_start("c"))
        display.on_event(_progress("c", 300))
        display.on_event(_progress("b", 400))
        assert display.positions == {"b": 2, "c": 1}  # c takes a's line, not b's
        screen = Screen(tty.getvalue())
        lines = screen.lines()
        # the finished run's line above the bars, then the protocol bar and a line per run
        assert lines[0] == "[1/3] run a: final return 2.00 after 1,000 steps, 1.0 s"
        assert lines[1].startswith("protocol:") and "1/3" in lines[1]
        assert _bar_rows(lines) == {"c": 2, "b": 3}
        assert "300/1" in lines[2] and "400/1" in lines[3]
        assert (screen.row, screen.col) == (1, 0)  # back at the protocol bar's start after each write
    lines = Screen(tty.getvalue()).lines()
    assert lines[0].startswith("[1/3] run a") and lines[1].startswith("protocol:")
    assert _bar_rows(lines) == {}  # the run bars are cleared when the display closes


def test_a_retried_run_gives_back_its_line():
    tty = FakeTTY()
    with ProgressDisplay(2, stream=tty) as display:
        display.on_event(_start("a"))
        display.on_event(_start("b"))
        display.on_event({"event": "retry", "run_id": "a", "label": "run a", "try": 1, "max_attempts": 2,
                          "error": "boom"})
        assert display.positions == {"b": 2}
        display.on_event(_start("a"))
        assert display.positions == {"a": 1, "b": 2}
        assert "run a: try 1 of 2 failed: boom; trying again" in Screen(tty.getvalue()).lines()


def test_close_is_idempotent_and_later_events_draw_no_bar():
    tty = FakeTTY()
    display = ProgressDisplay(2, stream=tty)
    with display:
        display.on_event(_start("a"))
    display.close()
    written = tty.getvalue()
    display.on_event(_start("b"))
    display.on_event(_progress("b", 10))
    assert display.positions == {} and tty.getvalue() == written
    display.finished(_finished("a"))  # a plain line now, below the closed bars
    assert Screen(tty.getvalue()).lines()[-1].startswith("[1/2] run a: final return")


def test_not_a_terminal_one_plain_line_per_finished_run():
    stream = io.StringIO()
    with ProgressDisplay(2, 1, stream=stream) as display:
        display.on_event(_start("a"))
        display.on_event(_progress("a", 10))
        display.finished(_finished("a"))
    assert stream.getvalue().splitlines() == [
        "1/2 runs already finished, resuming",
        "[2/2] run a: final return 2.00 after 1,000 steps, 1.0 s",
    ]


def _interrupt_mid_run(close_on_the_way: bool):
    def cmd_run(*args, **kwargs):
        display = ProgressDisplay(4)
        display.__enter__()
        display.on_event(_start("a"))
        display.on_event(_start("b"))
        display.on_event(_progress("a", 500))
        display.on_event(_progress("b", 600))
        if close_on_the_way:  # as `with display:` in run_protocol does
            display.__exit__(KeyboardInterrupt, KeyboardInterrupt(), None)
        raise KeyboardInterrupt

    return cmd_run


@pytest.mark.parametrize("closed_by_runner", [True, False])
def test_ctrl_c_message_lands_on_a_clean_line_below_the_closed_bars(monkeypatch, closed_by_runner):
    tty = FakeTTY()
    monkeypatch.setattr("sys.stderr", tty)
    monkeypatch.setattr("es_bench.cli.commands.cmd_run", _interrupt_mid_run(closed_by_runner))
    assert main(["run", "p.yaml"]) == EXIT_INTERRUPTED
    text = tty.getvalue()
    assert text.endswith(INTERRUPTED + "\n")
    before = text[: -len(INTERRUPTED) - 1]
    assert before.endswith("\n")  # the message starts a line of its own
    lines = Screen(text).lines()
    assert lines[0].startswith("protocol:")  # left, as the bars are closed
    assert lines[1] == INTERRUPTED  # just below it, where a run's bar was (cleared)
    assert len(lines) == 2 and _bar_rows(lines) == {}


@pytest.mark.parametrize("runs_started", [0, 1])
def test_ctrl_c_echoed_at_the_end_of_a_line_does_not_shift_the_bars(runs_started):
    """A terminal echoes ``^C`` at the cursor: tqdm leaves it at the end of a bar, the display at column 0."""
    tty = FakeTTY()
    with ProgressDisplay(2, stream=tty) as display:
        if runs_started:
            display.on_event(_start("a"))
            display.on_event(_progress("a", 10))
        tty.write("^C")  # the terminal's echo, at the cursor
    tty.write(INTERRUPTED + "\n")
    lines = Screen(tty.getvalue()).lines()
    assert lines[0].startswith("protocol:") and lines[1] == INTERRUPTED and len(lines) == 2
