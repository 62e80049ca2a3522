"""The compiles this process waits for in the foreground now (what the progress line shows: `cli/status.py`)."""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

_active: dict[int, tuple[str, float]] = {}
_keys = itertools.count()
_lock = threading.Lock()


@contextmanager
def compiling(label: str) -> Iterator[None]:
    """Mark a compile of `label` while the block runs."""
    key = next(_keys)
    with _lock:
        _active[key] = (label, time.monotonic())
    try:
        yield
    finally:
        with _lock:
            _active.pop(key, None)


def foreground() -> list[tuple[str, float]]:
    """(label, start) of every compile this process waits for now."""
    with _lock:
        return list(_active.values())
