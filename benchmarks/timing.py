"""Timing on a shared, noisy machine: two callables against each other, and compiled code only."""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any


def alternated_runs(a: Callable[[], Any], b: Callable[[], Any], repeat: int) -> tuple[list[float], list[float]]:
    """Wall times of a and b run alternately `repeat` times each (a, b, a, b, ...): the i-th runs of both meet the
    same state of the machine, so their difference or ratio is not biased by its drifts between two separate
    timings."""
    ta: list[float] = []
    tb: list[float] = []
    for _ in range(repeat):
        for fn, runs in ((a, ta), (b, tb)):
            t0 = time.perf_counter()
            fn()
            runs.append(time.perf_counter() - t0)
    return ta, tb


def alternated(a: Callable[[], Any], b: Callable[[], Any], repeat: int) -> tuple[float, float]:
    """Median wall times of a and b run alternately `repeat` times each (`alternated_runs`)."""
    ta, tb = alternated_runs(a, b, repeat)
    return statistics.median(ta), statistics.median(tb)


@contextmanager
def compiled_only() -> Iterator[None]:
    """Within the block a library missing from the cache is compiled before the call that needs it returns
    (DLCC_COMPILE=wait), so what a benchmark times is the compiled path: by default a cold cache runs the call on
    CasADi's virtual machine while the library compiles in the background, and a timing taken then measures the
    virtual machine (reports/bench.md once gave `evaluate()` at m = 40 7.12 ms against its kernel's 136 µs)."""
    old = os.environ.get("DLCC_COMPILE")
    os.environ["DLCC_COMPILE"] = "wait"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("DLCC_COMPILE", None)
        else:
            os.environ["DLCC_COMPILE"] = old
