"""The value of one key at which the robot carries a given load: `dlcc fastest` (the duration) and `dlcc solve`.

m_load(x) is evaluated as `dlcc run` would with the key set to x (`run.evaluate_design`; a design that fails its
checks carries nothing). The search brackets the answer by halving or doubling the key from its config value (or
takes the user's range), samples m_load on the bracket to check that it is monotone there — and, if it is not,
keeps the first crossing among the samples and says so — then bisects to the tolerance. The value returned always
carries the load (it is the bracket's passing end).

For the duration the direction is known (a slower path needs smaller torques: m_load grows with the duration) and
checked on the bracket; for any other key it is detected from m_load at x/2, x and 2x. A very short duration
makes the path unrealizable (m_load 0): that is the expected failing end of the bracket.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ..errors import StudyError
from ..io.tables import MAX_MAGNITUDE
from ..model.task import MAX_DURATION, MIN_DURATION
from . import keys
from .designs import Design
from .run import Row, evaluate_design

SAMPLES = 9
"""m_load samples on the bracket for the monotonicity check (ends included)."""
MAX_STEPS = 40
"""Halvings or doublings while bracketing."""
DURATION_TOL = 1e-3
"""s, the tolerance of `fastest` (1 ms)."""
RELATIVE_TOL = 1e-6
"""The default tolerance of `solve`, relative to the key's config value (to the range's larger end where it is 0)."""
RANGE_HINT = "bracket=(LO, HI) in Python, --range LO:HI on the command line"
"""How the messages name the range to search, for both callers of `solve`."""


@dataclass
class Search:
    """The answer and how it was found.

    value : the key's value found (it carries `load`); row : its evaluation (m_load, limit, k, t).
    direction : +1 if m_load grows with the key, −1 if it falls. monotone : whether the bracket samples were.
    monotone_overall : whether every value evaluated was (the probes and the expansion too); if not, `value` is
        a crossing that carries the load, not a threshold beyond which every value does (the notes say which
        values contradict it).
    bracket : the final (failing, passing) ends. curve : every (x, m_load) evaluated, sorted by x.
    """

    key: str
    load: float
    start: float
    value: float
    row: Row
    direction: int
    monotone: bool
    bracket: tuple[float, float]
    tol: float
    notes: list[str] = field(default_factory=list)
    curve: list[tuple[float, float]] = field(default_factory=list)
    evaluations: int = 0
    monotone_overall: bool = True

    def as_dict(self) -> dict[str, Any]:
        return {"key": self.key, "load_kg": self.load, "config_value": self.start, "value": self.value,
                "m_load_kg": self.row.m_load, "limit": self.row.limit, "k": self.row.k, "t_s": self.row.t,
                "status": self.row.status, "direction": "increasing" if self.direction > 0 else "decreasing",
                "monotone_on_bracket": self.monotone, "monotone": self.monotone_overall,
                "bracket": list(self.bracket), "tol": self.tol,
                "evaluations": self.evaluations, "notes": self.notes,
                "curve": [{"value": x, "m_load_kg": m} for x, m in self.curve]}


class _Objective:
    """m_load(x), memoised; a failing design counts as carrying nothing (0 kg) and is remembered as a note."""

    def __init__(self, data: dict[str, Any], key: str) -> None:
        self.data, self.key = data, key
        self.rows: dict[float, Row] = {}
        self.failures: list[str] = []

    def row(self, x: float) -> Row:
        if x not in self.rows:
            r = evaluate_design(self.data, (self.key,), Design(len(self.rows) + 1, (x,)))
            if r.status == "failed":
                self.failures.append(f"{self.key} = {x:.6g}: {r.detail}")
            self.rows[x] = r
        return self.rows[x]

    def m(self, x: float) -> float:
        r = self.row(x)
        return 0.0 if r.status == "failed" or math.isnan(r.m_load) else r.m_load


def limits(data: dict[str, Any], key: str) -> tuple[float, float]:
    """The range the search may explore: for the duration, what keeps every segment within the trajectory's
    MIN_DURATION..MAX_DURATION; otherwise positive values up to the config's MAX_MAGNITUDE."""
    if key == keys.DURATION:
        segs = keys.segment_durations(data)
        total = sum(segs)
        return total * max(MIN_DURATION / d for d in segs), total * min(MAX_DURATION / d for d in segs)
    return 0.0, MAX_MAGNITUDE


def solve(data: dict[str, Any], key: str, load: float, *, tol: float | None = None,
          bracket: tuple[float, float] | None = None, samples: int = SAMPLES) -> Search:
    """The value of `key` at which m_load reaches `load` kg: the smallest such value if m_load grows with the key,
    the largest if it falls (so `fastest` is the shortest duration). See the module docstring."""
    key = keys.text(keys.parse(key))
    start = keys.get(data, key)
    if not (math.isfinite(load) and load > 0):
        raise StudyError(f"load = {load:g}: must be a positive mass in kg")
    lo_lim, hi_lim = limits(data, key)
    if tol is not None and not tol > 0:
        raise StudyError(f"tol = {tol:g}: must be positive (in the key's unit)")
    f = _Objective(data, key)
    notes: list[str] = []
    if bracket is not None:
        a, b = bracket
        if not a < b:
            raise StudyError(f"bracket = ({a:g}, {b:g}): its low end must be below its high end")
        direction = 1 if key == keys.DURATION else _direction(f, a, b, key)
        fail = ok = a
        span = (a, b)  # sampled whole: both ends may carry with a dip between them, or neither with a hump
    else:
        if not start > 0:
            raise StudyError(f"{key}: the search halves and doubles the config value, and {key} = {start:g} is "
                             f"not positive; give the range to search ({RANGE_HINT})")
        direction = 1 if key == keys.DURATION else _direction(f, start / 2, start * 2, key)
        fail, ok = _expand(f, start, direction, load, key, lo_lim, hi_lim, notes)
        span = (min(fail, ok), max(fail, ok))
    if tol is None:  # relative to the config value, or to the range's ends where that value is 0
        tol = DURATION_TOL if key == keys.DURATION else RELATIVE_TOL * (abs(start) or max(map(abs, span)))
    monotone = True
    if span[0] != span[1]:
        fail, ok, monotone = _check_monotone(f, span, direction, load, key, samples, notes)
    if fail == ok and bracket is not None and monotone:
        notes.append(f"every sampled value of the range {bracket[0]:g}:{bracket[1]:g} carries {load:g} kg; the answer "
                     "is its end")
    while abs(ok - fail) > tol:
        mid = 0.5 * (ok + fail)
        if mid in (ok, fail):
            break
        if f.m(mid) >= load:
            ok = mid
        else:
            fail = mid
    overall = _assess(f, ok, direction, load, key, notes)
    notes += f.failures[:3]
    curve = sorted((x, f.m(x)) for x in f.rows)
    return Search(key, load, start, ok, f.row(ok), direction, monotone, (fail, ok), tol, notes, curve, len(f.rows),
                  overall)


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b), 1e-300)


def _direction(f: _Objective, a: float, b: float, key: str) -> int:
    mid = 0.5 * (a + b)
    ma, mm, mb = f.m(a), f.m(mid), f.m(b)
    if _close(ma, mb) and _close(ma, mm):
        raise StudyError(f"{key}: m_load does not change between {key} = {a:.6g} and {b:.6g} "
                         f"({ma:.6g} kg): {key} cannot decide the load here")
    if _close(ma, mb):
        return 1 if mm > ma else -1
    return 1 if mb > ma else -1


def _expand(f: _Objective, start: float, direction: int, load: float, key: str, lo: float, hi: float,
            notes: list[str]) -> tuple[float, float]:
    """Halve or double from `start` until the load is carried at one end and not at the other."""
    carries = f.m(start) >= load
    # to find a failing end when the start carries, move against the direction; else with it
    step = 2.0 if (direction > 0) != carries else 0.5
    x = start
    for _ in range(MAX_STEPS):
        nxt = min(max(x * step, lo), hi)
        if nxt == x:
            break
        if (f.m(nxt) >= load) != carries:
            return (nxt, x) if carries else (x, nxt)
        x = nxt
    if carries:
        notes.append(f"{key} = {x:.6g} is the end of the allowed range and still carries {load:g} kg")
        return x, x
    best = max(f.rows, key=f.m)
    raise StudyError(f"load {load:g} kg: no {key} between {min(f.rows):.6g} and {max(f.rows):.6g} carries it; the "
                     f"most found is {f.m(best):.6g} kg at {key} = {best:.6g}")


def _check_monotone(f: _Objective, span: tuple[float, float], direction: int, load: float, key: str, samples: int,
                    notes: list[str]) -> tuple[float, float, bool]:
    """Sample m_load on the span; if it is not monotone, say so. Returns the bracket of the first crossing among
    the samples (the smallest passing value if m_load grows, the largest if it falls) and whether they were
    monotone; (end, end) when every sample carries the load."""
    a, b = span
    xs = [a] + [a + (b - a) * i / (samples - 1) for i in range(1, samples - 1)] + [b]  # the ends exactly
    ms = [f.m(x) for x in xs]
    drops = _drops(ms, direction)
    if drops:
        i = drops[0]
        notes.append(f"m_load is not monotone in {key} on [{a:.6g}, {b:.6g}]: it goes from {ms[i]:.6g} kg at "
                     f"{xs[i]:.6g} to {ms[i + 1]:.6g} kg at {xs[i + 1]:.6g}; the answer is the "
                     f"{'smallest' if direction > 0 else 'largest'} sampled crossing, there may be others")
    passing = [j for j in range(samples) if ms[j] >= load]
    if not passing:  # a user's range (an expanded bracket has a passing end)
        best = max(range(samples), key=lambda j: ms[j])
        raise StudyError(f"range {a:g}:{b:g}: no sampled {key} carries {load:g} kg; the most is {ms[best]:.6g} kg "
                         f"at {key} = {xs[best]:.6g}: widen the range")
    if direction > 0:
        j = passing[0]
        return (xs[j - 1], xs[j], not drops) if j > 0 else (xs[0], xs[0], not drops)
    j = passing[-1]
    return (xs[j + 1], xs[j], not drops) if j < samples - 1 else (xs[-1], xs[-1], not drops)


def _drops(ms: list[float], direction: int) -> list[int]:
    """Indices i where m_load goes against `direction` from sample i to i + 1 (beyond rounding)."""
    scale = max(max(ms), 1e-300)
    return [i for i in range(len(ms) - 1) if direction * (ms[i + 1] - ms[i]) < -1e-9 * scale]


def _assess(f: _Objective, answer: float, direction: int, load: float, key: str, notes: list[str]) -> bool:
    """Whether m_load is monotone over every value evaluated (the direction probes, the expansion, the samples,
    the bisection); if not, what the answer then means: it carries the load, but values beyond it on its carrying
    side that were found not to, and values on the other side found to carry it, are named."""
    xs = sorted(f.rows)
    ms = [f.m(x) for x in xs]
    if not _drops(ms, direction):
        return True
    side = "larger" if direction > 0 else "smaller"
    beyond = [(x, m) for x, m in zip(xs, ms, strict=True) if direction * (x - answer) > 0 and m < load]
    before = [(x, m) for x, m in zip(xs, ms, strict=True) if direction * (x - answer) < 0 and m >= load]
    text = (f"m_load is not monotone in {key} over the values evaluated ({xs[0]:.6g} to {xs[-1]:.6g}): the answer "
            f"{answer:.6g} carries {load:g} kg, but it is a crossing, not a threshold")
    if beyond:
        x, m = beyond[0]
        text += f"; not every {side} value carries it ({key} = {x:.6g}: {m:.6g} kg)"
    if before:
        x, m = before[-1] if direction > 0 else before[0]
        other = "smaller" if direction > 0 else "larger"
        text += f"; a {other} value carries it too ({key} = {x:.6g}: {m:.6g} kg)"
    notes.append(text + f"; a range ({RANGE_HINT}) searches one stretch of the curve")
    return False
