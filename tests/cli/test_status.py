"""The progress line while anything compiles (`cli/status.py`): what, how many, how long; above it the command's
own output, intact; nothing off a terminal or with --quiet."""

from __future__ import annotations

import io
import sys
import time
from pathlib import Path

import pytest

from dlcc_sym.cli import status
from dlcc_sym.compiled import activity, background


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def jobs(monkeypatch):
    """Two background compiles this process waits for (one running 3 s, one queued) and one done."""
    now = time.monotonic()
    state = background._State()
    state.pending[Path("/a")] = background.Pending(Path("/a"), "the evaluator (2 links, base_position)", Path("/j"),
                                                   now - 5, started=now - 3)
    state.pending[Path("/b")] = background.Pending(Path("/b"), "the NLP (2 links, base_position, K = 4, 79 points)",
                                                   Path("/k"), now - 4)
    state.done.append(("the NLP's blocks", 2.0))
    monkeypatch.setattr(background, "_state", state)
    monkeypatch.setattr(background, "poll", lambda force=False: [])
    return state


def test_the_line_names_what_compiles_how_many_and_how_long(jobs):
    text = status.describe(time.monotonic())
    assert text == ("compiling in the background: the evaluator (2 links, base_position) (3 s), 1 more queued, "
                    "1 done")
    with activity.compiling("the NLP's blocks (3 links, base_position, width 5)"):
        assert status.describe().startswith("compiling the NLP's blocks (3 links, base_position, width 5) (0 s); ")
    jobs.pending.clear()
    assert status.describe() is None


def test_the_output_goes_above_the_line_and_the_end_says_what_still_compiles(jobs, monkeypatch):
    """Lines the command prints while the status line shows come out whole, the line is erased at the end, and
    one note says how many libraries still compile in the background."""
    err = Tty()
    monkeypatch.setattr(sys, "stderr", err)
    monkeypatch.setattr(status, "REDRAW_S", 0.01)
    with status.compile_status(True):
        time.sleep(0.1)
        print("  case1: base_position, K = 4", file=sys.stderr)
        time.sleep(0.1)
    shown = err.getvalue()
    assert "compiling in the background: the evaluator" in shown
    lines = [part.split("\r\x1b[K")[-1] for part in shown.split("\n")]
    assert "  case1: base_position, K = 4" in lines
    assert lines[-2] == "note: 2 libraries still compiling in the background (later runs use them)"
    assert sys.stderr is err


def test_no_line_off_a_terminal_or_when_quiet(jobs, monkeypatch):
    assert not status.enabled(False, io.StringIO())
    assert not status.enabled(True, Tty())
    monkeypatch.setenv("DLCC_PROGRESS", "0")
    assert not status.enabled(False, Tty())
    monkeypatch.delenv("DLCC_PROGRESS")
    assert status.enabled(False, Tty())
