"""Numbers for results.json and the other JSON files: JSON has no inf or NaN, so they are written as the strings
"inf", "-inf" and "nan" (docs/results.md), read back by `float`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def number(x: float) -> float | str:
    """A JSON number, or "inf"/"-inf"/"nan"."""
    x = float(x)
    if math.isfinite(x):
        return x
    return "inf" if x > 0 else ("-inf" if x < 0 else "nan")


def array(a: np.ndarray) -> Any:
    """A JSON array (nested for a matrix), non-finite entries as `number` writes them."""
    a = np.asarray(a, dtype=float)
    if np.all(np.isfinite(a)):
        return a.tolist()
    return [array(r) for r in a] if a.ndim > 1 else [number(v) for v in a]
