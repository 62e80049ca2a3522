"""`pipeline.lazy`: fields computed on first read, also when two threads read one at once."""

from __future__ import annotations

import threading
from dataclasses import dataclass

from dlcc_sym.pipeline.lazy import Lazy, build


@dataclass(frozen=True)
class _Pair(Lazy):
    ready: int
    slow: int


def test_a_field_read_by_two_threads_at_once_is_there_for_both():
    """Thread A is inside the field's computation when the main thread reads the same field: the main thread gets
    the value (computing it too), not an AttributeError (the field used to leave the pending set before it was
    set, and a figure's pickling thread once caught a Capacity that way)."""
    started, release = threading.Event(), threading.Event()
    calls = []

    def slow() -> int:
        calls.append(threading.current_thread().name)
        if len(calls) == 1:  # the first reader waits inside the computation until the second has read
            started.set()
            release.wait(5)
        return 42

    obj = build(_Pair, {"ready": 1}, {"slow": slow})
    got = {}
    reader = threading.Thread(target=lambda: got.update(a=obj.slow), name="reader")
    reader.start()
    assert started.wait(5)
    try:
        got["main"] = obj.slow
    finally:
        release.set()
        reader.join(5)
    assert got == {"a": 42, "main": 42} and obj.ready == 1
    assert obj.slow == 42 and len(calls) == 2  # stored: a third read computes nothing


def test_a_field_is_computed_once_and_kept():
    calls = []
    obj = build(_Pair, {"ready": 1}, {"slow": lambda: calls.append(1) or 7})
    assert (obj.slow, obj.slow, obj.ready) == (7, 7, 1) and calls == [1]
    assert obj == _Pair(1, 7)
