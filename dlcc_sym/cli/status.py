"""The progress line while anything compiles: on a terminal, the last line of stderr says what is compiling, how
many, and for how long, redrawn twice a second; other output is written above it. None with --quiet, off a
terminal, or with DLCC_PROGRESS=0. A command that ends while libraries still compile in the background says so
once (they go on: the next runs find them).
"""

from __future__ import annotations

import os
import shutil
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

from ..compiled import activity, background

REDRAW_S = 0.5


def describe(now: float | None = None) -> str | None:
    """The line's text (None: nothing compiles): the compiles this process waits for, then the background's."""
    now = time.monotonic() if now is None else now
    parts = [f"compiling {label} ({now - start:.0f} s)" for label, start in activity.foreground()]
    pending, done = background.status()
    if pending:
        running = [p for p in pending if p.started is not None]
        queued = len(pending) - len(running)
        now_on = ", ".join(f"{p.label} ({now - p.started:.0f} s)" for p in running)
        parts.append("compiling in the background: " + (now_on or min(pending, key=lambda p: p.submitted).label)
                     + (f", {queued} more queued" if running and queued else f" and {queued - 1} more queued"
                        if not running and queued > 1 else "") + (f", {len(done)} done" if done else ""))
    return "; ".join(parts) or None


class _Line:
    """The status line at the bottom of a terminal stream, and the lock every writer to that terminal takes."""

    def __init__(self, stream: TextIO):
        self.stream, self.lock, self.shown, self.pid = stream, threading.RLock(), "", os.getpid()

    def clear(self) -> None:
        if self.shown and os.getpid() == self.pid:  # not in a forked worker, which has no line of its own
            self.stream.write("\r\x1b[K")
            self.shown = ""

    def draw(self, text: str | None) -> None:
        with self.lock:
            width = max(20, shutil.get_terminal_size((100, 20)).columns - 1)
            text = "" if text is None else (text if len(text) <= width else text[:width - 1] + "…")
            if text == self.shown:
                return
            self.clear()
            if text:
                self.stream.write(text)
                self.shown = text
            self.stream.flush()


class _Above:
    """A text stream whose writes go above the status line: the line is cleared first and redrawn by the next
    tick."""

    def __init__(self, stream: TextIO, line: _Line):
        self._stream, self._line = stream, line

    def write(self, text: str) -> int:
        if os.getpid() != self._line.pid:  # a forked worker: the lock may have been held by a thread it lacks
            return self._stream.write(text)
        with self._line.lock:
            self._line.clear()
            return self._stream.write(text)

    def __getattr__(self, name: str) -> object:
        return getattr(self._stream, name)


def enabled(quiet: bool, stream: TextIO | None = None) -> bool:
    stream = stream or sys.stderr
    return not quiet and os.environ.get("DLCC_PROGRESS", "1") != "0" and hasattr(stream, "isatty") and \
        stream.isatty()


@contextmanager
def compile_status(on: bool) -> Iterator[None]:
    """While the block runs, keep the progress line on stderr (if `on`); afterwards say once how many libraries
    still compile in the background."""
    if not on:
        yield
        return
    err, out = sys.stderr, sys.stdout
    line = _Line(err)
    stop = threading.Event()

    def tick() -> None:
        while not stop.wait(REDRAW_S):
            try:
                line.draw(describe())
            except Exception:  # noqa: BLE001  (the line is decoration: never let it end the command)
                return

    sys.stderr = _Above(err, line)  # type: ignore[assignment]
    same = _same_terminal(out, err)
    if same:
        sys.stdout = _Above(out, line)  # type: ignore[assignment]
    thread = threading.Thread(target=tick, name="dlcc-status", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(2 * REDRAW_S)
        line.draw(None)
        sys.stderr = err
        if same:
            sys.stdout = out
        pending, _ = background.status()
        if pending:
            print(f"note: {len(pending)} librar{'y' if len(pending) == 1 else 'ies'} still compiling in the "
                  "background (later runs use them)", file=err)


def _same_terminal(a: TextIO, b: TextIO) -> bool:
    try:
        return a.isatty() and os.path.samestat(os.fstat(a.fileno()), os.fstat(b.fileno()))
    except (AttributeError, OSError, ValueError):
        return False
