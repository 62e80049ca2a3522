"""The designs of a sweep: a grid (``KEY=START:STOP:N``), a list (``KEY=a,b,c``), their product, or a Latin
hypercube sample over ``KEY=START:STOP`` ranges (``--samples N``, seeded)."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import StudyError
from . import keys

MAX_DESIGNS = 10_000_000
"""More designs are refused (the CSV of a larger study would be a poor format anyway)."""


@dataclass(frozen=True)
class Vary:
    """One varied key: a list of values, or (for a Latin hypercube) a range lo..hi."""

    key: str
    values: tuple[float, ...] = ()
    lo: float = math.nan
    hi: float = math.nan

    @property
    def spec(self) -> str:
        """The normalised --vary text (part of the sweep definition that resume compares)."""
        if self.values:
            return f"{self.key}=" + ",".join(repr(v) for v in self.values)
        return f"{self.key}={self.lo!r}:{self.hi!r}"


@dataclass(frozen=True)
class Design:
    """One design: its 1-based number in the study and the value of every varied key."""

    number: int
    values: tuple[float, ...]


def _number(text: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise StudyError(f"--vary {spec}: '{text}' is not a number") from None
    if not math.isfinite(value):
        raise StudyError(f"--vary {spec}: '{text}' is not finite")
    return value


def parse_vary(spec: str, data: dict[str, Any], *, sample: bool = False) -> Vary:
    """``KEY=START:STOP:N`` (N values, ends included), ``KEY=a,b,c``, or with `sample` ``KEY=START:STOP``.

    The key must hold a number in `data` (keys.get); an integer key takes integral values only."""
    key, sep, rest = spec.partition("=")
    key = key.strip()
    if not sep or not key or not rest.strip():
        form = "KEY=START:STOP" if sample else "KEY=START:STOP:N or KEY=a,b,c"
        raise StudyError(f"--vary {spec}: write {form}, e.g. trajectory.duration=1.5:3:7")
    key = keys.text(keys.parse(key))
    keys.get(data, key)  # exists and is numeric
    integer = keys.is_integer(data, key)
    if ":" in rest:
        parts = rest.split(":")
        if sample:
            if len(parts) != 2:
                raise StudyError(f"--vary {spec}: with --samples give a range KEY=START:STOP (no N: --samples "
                                 "sets the number of designs)")
            lo, hi = (_number(p, spec) for p in parts)
            if not lo < hi:
                raise StudyError(f"--vary {spec}: START must be below STOP")
            if integer:
                raise StudyError(f"--vary {spec}: {key} is an integer; a Latin hypercube samples real values, "
                                 "use a grid or a list")
            return Vary(key, lo=lo, hi=hi)
        if len(parts) != 3:
            raise StudyError(f"--vary {spec}: a grid is KEY=START:STOP:N")
        lo, hi = (_number(p, spec) for p in parts[:2])
        try:
            n = int(parts[2])
        except ValueError:
            raise StudyError(f"--vary {spec}: N = '{parts[2]}' must be a whole number of values") from None
        if n < 1 or (n == 1 and lo != hi):
            raise StudyError(f"--vary {spec}: N must be at least 2 (or 1 with START = STOP), got {n}")
        values = tuple(float(v) for v in np.linspace(lo, hi, n))
    else:
        if sample:
            raise StudyError(f"--vary {spec}: with --samples give a range KEY=START:STOP")
        values = tuple(_number(p.strip(), spec) for p in rest.split(","))
    if len(set(values)) != len(values):
        raise StudyError(f"--vary {spec}: the values repeat; give each value once")
    if integer:
        bad = [v for v in values if not v.is_integer()]
        if bad:
            raise StudyError(f"--vary {spec}: {key} is an integer in the config; {bad[0]!r} is not")
    return Vary(key, values)


def grid(varies: list[Vary]) -> list[Design]:
    """The product of the lists, the first key varying slowest."""
    _check_unique(varies)
    size = math.prod(len(v.values) for v in varies)
    if size > MAX_DESIGNS:
        raise StudyError(f"--vary: the grid has {size:,} designs, more than {MAX_DESIGNS:,}")
    combos = itertools.product(*(v.values for v in varies))
    return [Design(i + 1, c) for i, c in enumerate(combos)]


def latin_hypercube(varies: list[Vary], samples: int, seed: int) -> list[Design]:
    """`samples` designs, each key's range cut into `samples` equal strata with one design in each (uniform within
    its stratum), the strata paired at random; reproducible for a given seed."""
    _check_unique(varies)
    if not 1 <= samples <= MAX_DESIGNS:
        raise StudyError(f"--samples: must be between 1 and {MAX_DESIGNS:,}, got {samples}")
    rng = np.random.default_rng(seed)
    columns = []
    for v in varies:
        u = (rng.permutation(samples) + rng.uniform(size=samples)) / samples
        columns.append(v.lo + (v.hi - v.lo) * u)
    return [Design(i + 1, tuple(float(c[i]) for c in columns)) for i in range(samples)]


def _check_unique(varies: list[Vary]) -> None:
    if not varies:
        raise StudyError("--vary: give at least one KEY=START:STOP:N, KEY=a,b,c (or KEY=START:STOP with --samples)")
    seen = set()
    for v in varies:
        if v.key in seen:
            raise StudyError(f"--vary {v.key}: given twice; give each key once")
        seen.add(v.key)
