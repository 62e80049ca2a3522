"""Does the grid see the worst point? The same case on ten times as fine a grid, and what that costs the load.

The limits are checked at the grid points alone (eqs 17–22). Where the load falls between them — towards the end of
a path on the paper's grid t_k = (k−1)·T/m, which stops at T − T/m while a cubic law decelerates hardest at T, or
near a singular end pose — the grid's m_load is above what the robot can carry. `dlcc run` and `dlcc paper` evaluate
every task-path case again on the 10x grid (`finer`) and, where that load is lower by more than `DROP_TOL`, say so
with the lower load beside the quoted one (results.json's `grid_check`). The quoted m_load stays the configured
grid's: the grid is part of the question (the paper's A-7 grid), and the check says how far to trust it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..model.joint_trajectory import JointTrajectory
from ..model.task import Task
from .evaluate import Result, evaluate

FINE_FACTOR = 10
"""The finer grid has this many times as many intervals."""

MAX_FINE_POINTS = 200_000
"""A finer grid above this many points is not evaluated (the check then says so)."""

DROP_TOL = 1e-3
"""A finer grid's load this fraction below the quoted one is reported as the grid missing the worst point."""


def finer(task: Task, factor: int = FINE_FACTOR) -> Task:
    """`task` on `factor` times as many intervals, with the same time span and end convention: every point of the
    grid is a point of the finer one. Without t = T (t_k = (k−1)·T/m) that is factor·m points; with t = T
    included ((m − 1) intervals) it is factor·(m − 1) + 1."""
    if task.include_end:
        return dataclasses.replace(task, grid=(task.grid - 1) * factor + 1)
    return dataclasses.replace(task, grid=task.grid * factor)


@dataclass(frozen=True)
class GridCheck:
    """The case again on the finer grid.

    points : the finer grid's points (0 where not evaluated). m_load : kg, on it (nan where not evaluated).
    quoted : kg, the configured grid's m_load. limiting : what decides on the finer grid ("-" if nothing). k, t :
    its 1-based point and time, s (None where no point decides). skipped : why it was not evaluated, else "".
    """

    points: int
    m_load: float
    quoted: float
    limiting: str = "-"
    k: int | None = None
    t: float | None = None
    skipped: str = ""

    @property
    def drop(self) -> float:
        """The finer grid's shortfall as a fraction of the quoted load (0 where the quoted load is 0 or infinite,
        or the check was skipped)."""
        if self.skipped or not math.isfinite(self.quoted) or self.quoted <= 0:
            return 0.0
        if math.isinf(self.m_load):
            return 0.0
        return (self.quoted - self.m_load) / self.quoted

    @property
    def misses(self) -> bool:
        """The finer grid finds a load more than `DROP_TOL` below the quoted one."""
        return self.drop > DROP_TOL

    def line(self) -> str:
        """One line for the table, where the check has something to say (else "")."""
        if self.skipped:
            return f"grid check: not done ({self.skipped})"
        if not self.misses:
            return ""
        where = "" if self.k is None else f", {self.limiting} at k = {self.k}, t = {self.t:.3f} s"
        return (f"grid check: on {FINE_FACTOR}x the grid ({self.points} points) m_load is {self.m_load:.3f} kg, "
                f"{100 * self.drop:.1f} % below{where}: the grid misses the worst point; quote the lower load or "
                "give a finer grid (docs/method.md)")

    def as_dict(self) -> dict[str, Any]:
        """results.json's `grid_check` entry (docs/results.md)."""
        return {"factor": FINE_FACTOR, "points": self.points, "m_load_kg": self.m_load, "drop": self.drop,
                "misses": self.misses, "limiting": self.limiting, "k": self.k, "t_s": self.t,
                "skipped": self.skipped or None}


def grid_check(result: Result) -> GridCheck | None:
    """`result`'s case evaluated again on the 10x grid (`finer`); None for a joint trajectory (its samples are
    its grid: there is nothing between them to evaluate)."""
    task = result.task
    if isinstance(task, JointTrajectory) or result.redundancy is None:
        return None
    fine = finer(task)
    if fine.grid > MAX_FINE_POINTS:
        return GridCheck(0, math.nan, result.m_load,
                         skipped=f"the 10x grid would have {fine.grid} points, above {MAX_FINE_POINTS}")
    again = evaluate(result.robot, fine, result.redundancy, result.options, name=result.name)
    lim = again.capacity.limiting
    return GridCheck(fine.grid, again.m_load, result.m_load, again.capacity.limiting_name,
                     None if lim is None else lim.k, None if lim is None else lim.t)
