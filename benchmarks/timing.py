"""Timing two callables against each other on a shared, noisy machine."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def alternated(a: Callable[[], Any], b: Callable[[], Any], repeat: int) -> tuple[float, float]:
    """Median wall times of a and b run alternately `repeat` times each (a ratio that the machine's drifts between
    two separate timings do not bias)."""
    ta: list[float] = []
    tb: list[float] = []
    for _ in range(repeat):
        for fn, runs in ((a, ta), (b, tb)):
            t0 = time.perf_counter()
            fn()
            runs.append(time.perf_counter() - t0)
    return statistics.median(ta), statistics.median(tb)
