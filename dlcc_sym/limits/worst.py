"""A limit's worst case over a box of robots (`Limit.worst`): what the box tells a limit (`WorstBox`, made by the
guaranteed load, `pipeline.worst_case`) and the reduction of every limit's worst bands per column
(`worst_intervals`, as `LimitSet.intervals` reduces the nominal ones)."""

from __future__ import annotations

import dataclasses
from typing import Protocol

import casadi as ca

from .limits import LimitSet, PointState


class WorstBox(Protocol):
    """A box of robots, symbolically: what a limit's worst case over it reads (`Limit.worst`; the guaranteed
    load's, `pipeline.worst_case`, makes one)."""

    def extremes(self, expr: ca.SX) -> tuple[ca.SX, ca.SX]:
        """The smallest and the largest value of `expr` (a quantity at the point, linear in each body's mass,
        first moment and inertia) over the box's inertial parameters."""
        ...

    def low(self, name: str) -> ca.SX:
        """The lowest value over the box of each entry of the limit input `name` (its nominal without a
        tolerance)."""
        ...

    def high(self, name: str) -> ca.SX:
        """The highest value over the box of each entry of the limit input `name`."""
        ...

    def corners(self, name: str) -> list[ca.SX]:
        """The limit input `name` at every corner of the box of its entries that a tolerance moves (one: the
        nominal, where none does)."""
        ...


def worst_intervals(limits: LimitSet, s: PointState, box: WorstBox) -> tuple[ca.SX, ca.SX, ca.SX, tuple[str, ...]]:
    """`LimitSet.intervals` with every limit's bands at their worst over `box` (`Limit.worst`): per column the
    loads every robot of the box admits; and the names of the limits without a worst-case bound, whose columns
    then admit every load (to be refused where counted)."""
    bands, uncovered = [], []
    for lim, at in zip(limits.limits, limits.offsets, strict=True):
        worst = lim.worst(s, box)
        if worst is None:
            uncovered.append(lim.name)
            continue
        bands += [(lim, dataclasses.replace(b, column=at + b.column)) for b in worst]
    return (*limits.reduce_bands([], bands), tuple(uncovered))
