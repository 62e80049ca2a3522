"""The tip-over limit: the zero-moment point inside the support polygon, one column per edge."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca

from .limits import Band, PointState, Reason, SupportLimit

if TYPE_CHECKING:
    from ..model.robot import Robot
    from .worst import WorstBox


@dataclass(frozen=True)
class TipOver(SupportLimit):
    """The ZMP stays at least `margin` inside every edge of the support polygon: S_e = W·(c_e − margin) − n_e·Q_b
    >= 0 per edge (support.py), affine in the load through W and Q_b."""

    name = "tipover"
    all_parts = ("tipover",)
    needs = "the base's support polygon (Robot.support; [base.support] in a config)"
    reasons = (Reason("TIPOVER", "no load C >= 0 keeps the zero-moment point inside the support polygon (the robot "
                                 "tips over)"),)
    empty_code = "TIPOVER"

    @classmethod
    def for_robot(cls, robot: Robot) -> TipOver | None:
        """A robot with a support polygon (`Robot.support`)."""
        return None if robot.support is None else cls(robot.support.layout())

    def columns(self, n: int) -> tuple[str, ...]:
        return tuple(f"tipover_e{i + 1}" for i in range(self.layout.edges))

    def bands(self, s: PointState) -> list[Band]:
        sup, bal = self.support(s), s.balance
        assert bal is not None
        w0, q0, w1, q1 = bal.w0, bal.q0, bal.w1, bal.q1
        out = []
        for i, (n_e, c_e) in enumerate(zip(sup.normals, sup.offsets, strict=True)):
            inner = c_e - sup.margin
            value = w0 * inner - ca.dot(n_e, q0)
            per_load = s.trial_load * (w1 * inner - ca.dot(n_e, q1))
            scale = s.trial_load * (w1 * ca.fabs(inner) + ca.fabs(n_e[0] * q1[0]) + ca.fabs(n_e[1] * q1[1]))
            out.append(Band(i, value, per_load, ca.SX(0), None, scale, w0, "TIPOVER"))
        return out

    def worst(self, s: PointState, box: WorstBox) -> list[Band]:
        """Per edge and corner of the support's numbers' box (`WorstBox.corners`: h_base, h_arm, margin) its band
        with the value at its smallest over the inertial box. A band is affine in those numbers for a fixed robot,
        so its worst over the whole box is at a corner; the intersection of the corners' intervals is exact."""
        sym = s.inputs["support"]
        out = []
        for corner in box.corners("support"):
            for b in self.bands(s):
                value, per_load, scale, norm = (ca.substitute(x, sym, corner) for x in (b.value, b.per_load, b.scale,
                                                                                      b.norm))
                out.append(Band(b.column, box.extremes(value)[0], per_load, b.lower, None, scale, norm, b.code))
        return out
