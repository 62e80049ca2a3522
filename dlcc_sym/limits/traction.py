"""The traction limit: each drive wheel's ground force within friction, on the normal loads of a rigid base on
compliant supports with lift-off (`grip`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca

from .grip import Grip
from .limits import LOAD_TORQUE_EPS, Band, PointState, Reason, SupportLimit

if TYPE_CHECKING:
    from ..model.robot import Robot


ROW_CAP = 1e6
"""The traction row with the load, C − c_hi (units of the trial load), is clipped to [−1, ROW_CAP]: finite where
c_hi is infinite (nothing binds)."""


@dataclass(frozen=True)
class Traction(SupportLimit):
    """Each drive wheel's ground force within friction, by the inner pyramid of the cone (|F_x|, |F_y| <=
    mu·N/√2, inscribed in |F| <= mu·N): |F_R| <= k·N_R and |F_L| <= k·N_L for the longitudinal forces, and
    |F_lat| <= k·min(N_R, N_L) for the no-slip force (k = mu/√2), which either wheel may carry alone (the split
    between the wheels, both on the axle through G, is statically indeterminate: the worse one is taken). The normal
    loads are those of a rigid base on compliant vertical supports with lift-off (`grip`): piecewise affine in the
    load, so a column's admissible loads are a union of intervals, of which the limit reports the first run
    (`Grip.intervals`), certain to hold throughout."""

    name = "traction"
    all_parts = ("traction",)
    needs = "the drive wheels' friction coefficient (Support.mu; base.support.mu in a config)"
    reasons = (Reason("TRACTION", "no load C >= 0 keeps both drive wheels on the ground with their ground forces "
                                  "within friction (a wheel slips or lifts)"),)
    empty_code = "TRACTION"

    @classmethod
    def for_robot(cls, robot: Robot) -> Traction | None:
        """A robot with a support whose friction coefficient is given (`Support.mu`)."""
        return None if robot.support is None or robot.support.mu is None else cls(robot.support.layout())

    def columns(self, n: int) -> tuple[str, ...]:
        return ("traction_right", "traction_left", "traction_lateral")

    def bands(self, s: PointState) -> list[Band]:
        return []

    def grip(self, s: PointState) -> Grip:
        sup, bal = self.support(s), s.balance
        assert bal is not None
        forces = ((s.wheel_force_nl[0], s.wheel_force_l[0]), (s.wheel_force_nl[1], s.wheel_force_l[1]),
                  (s.lateral_nl, s.lateral_l))
        return Grip(sup.rows, sup.contacts, sup.mu, bal.w0, bal.q0, bal.w1, bal.q1, s.trial_load, forces,
                    LOAD_TORQUE_EPS)

    def intervals(self, s: PointState) -> list[tuple[ca.SX, ca.SX]]:
        return self.grip(s).intervals()

    def rows(self, s: PointState, load: ca.SX) -> list[tuple[int, ca.SX, ca.SX]]:
        """Per column: with the load, C − c_hi clipped to [−1, ROW_CAP] (c_hi the end of the run that starts at 0;
        C itself where no load is admissible); without it, minus the smallest friction slack at no load (units of
        W, 1 where no contact set holds)."""
        grip = self.grip(s)
        slack, _ = grip.at_rest_of_load()
        out = []
        for col, (lo, hi) in enumerate(grip.intervals()):
            # where no load is admissible the row without it says so (with its gradient); this one is then C <= 0
            reach = ca.if_else(lo <= 0, hi, 0)
            out.append((col, ca.fmin(ca.fmax(load - reach, -1.0), ROW_CAP), -slack[col]))
        return out

    def normal_loads(self, s: PointState) -> ca.SX:
        """The normal loads without load (N, per contact: right wheel, left wheel, then the casters in the order of
        the support's points, `Support.contact_order`; 0 where no contact set holds)."""
        return self.grip(s).at_rest_of_load()[1]
