"""Joint position ranges: every arm joint with a range stays within it, lo_k <= q_k <= hi_k (rad; m for a
prismatic joint), a gate per joint in a column of its own ("range_joint<k>"). A URDF arm's ranges are its
revolute and prismatic joints' <limit lower upper> (a continuous joint has none), a planar arm's the config's
per-link `range`; a config may tighten or widen them (`Robot.joint_ranges`).

The range does not depend on the load: a grid point where a joint is outside it is unrealizable (reason RANGE), for
every load, and its columns count whatever `Options.counted` says (`Limit.always`: like J_a's singularity, a
property of the motion). The optimisers keep every joint inside its range at every constraint point (the gate's
rows)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .limits import Band, Limit, PointState, Reason

if TYPE_CHECKING:
    from ..model.robot import Robot
    from .worst import WorstBox


@dataclass(frozen=True)
class JointRange(Limit):
    """lo_k <= q_k <= hi_k for the arm joints `joints` (1-based), each a gate in its own column; the input "range"
    holds (lo, hi) per such joint, in that order."""

    joints: tuple[int, ...] = ()
    name = "range"
    reasons = (Reason("RANGE", "a joint outside its range"),)
    empty_code = "RANGE"
    always = True  # a motion outside a joint's range cannot be run, whatever the load and what is counted

    @classmethod
    def for_robot(cls, robot: Robot) -> JointRange | None:
        """A robot with a range on at least one arm joint (`Robot.ranges`)."""
        ranges = robot.ranges()
        joints = tuple(int(k) + 1 for k in np.flatnonzero(np.isfinite(ranges).any(axis=1)))
        return cls(joints) if joints else None

    def inputs(self, n: int) -> dict[str, int]:
        return {"range": 2 * len(self.joints)}

    def columns(self, n: int) -> tuple[str, ...]:
        return tuple(f"range_joint{k}" for k in self.joints)

    def bands(self, s: PointState) -> list[Band]:
        bounds = s.inputs["range"]
        q = s.geo.q
        out = []
        for i, k in enumerate(self.joints):  # q = (x_f, y_f, theta0, q_1..q_n): joint k is q[2 + k]
            out.append(Band(i, q[2 + k], None, bounds[2 * i], bounds[2 * i + 1], 1.0, 1.0, "RANGE"))
        return out

    def worst(self, s: PointState, box: WorstBox) -> list[Band]:
        """Its own bands: q is every robot's (the motion is kinematic)."""
        return self.bands(s)

    @property
    def default_parts(self) -> tuple[str, ...]:
        return ()  # counted always (`always`), not a part of `Options.counted`

    def values(self, robot: Robot) -> dict[str, np.ndarray]:
        ranges = robot.ranges()
        return {"range": np.asarray([ranges[k - 1] for k in self.joints], dtype=float).ravel()}

    def describe(self, robot: Robot, q: np.ndarray, rests: Callable[[], np.ndarray] | None = None
                 ) -> Callable[[int], str]:
        """Per own column i, the reason of its unrealizable points: "joint k outside its range [lo, hi] by X rad"
        (X the largest excess over the grid, `q` (m, nq) the motion's joint positions, and over the rest poses off
        the grid, `rests()` (r, nq): the end pose where the grid stops short of T)."""
        ranges = robot.ranges()

        def text(i: int) -> str:
            k = self.joints[i]
            lo, hi = ranges[k - 1]
            poses = q if rests is None else np.vstack([q, rests()])
            qk = poses[:, 2 + k]
            excess = float(np.max(np.maximum(lo - qk, qk - hi), initial=0.0))
            unit = "m" if robot.urdf is not None and robot.urdf.chain.joints[k - 1].prismatic else "rad"
            return f"joint {k} outside its range [{lo:.6g}, {hi:.6g}] by {excess:.4g} {unit}"

        return text
