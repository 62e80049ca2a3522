"""The motors' limits: the torque–speed band (eq 16) and the no-load speed, in the columns of the motors (arm joints
1..n, then wheel_right, wheel_left).

Joint friction (`Robot.joint_friction`: a damping d and a Coulomb friction f per arm joint) takes its share of the
arm motor's torque: the motor supplies tau_motor = tau + d·qdot + f·sign(qdot), so the torque tau left for the motion
and the load lies within the motor's lines shifted by the friction torque (`limits.friction_shift`),

    T+_eff = T+ − d·qdot − f·s+,    T−_eff = T− − d·qdot − f·s−,

with s± = sign(qdot) where the joint moves. Where it stands still (|qdot| <= ZERO_SPEED, the robot at rest before
and after the path included) the sign is unknown, and each side of the band takes the worse one: s+ = +1, s− = −1
(static friction may act either way, so the band narrows by f on both sides). The wheels have no friction term.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .limits import Band, Limit, LimitSet, PointState, Reason, friction_shift, motor_lines

if TYPE_CHECKING:
    from ..model.robot import Robot
    from .worst import WorstBox


def joint_names(n: int) -> tuple[str, ...]:
    """The motors in joint order: arm joints 1..n, then wheel_right, wheel_left."""
    return tuple(f"joint{i + 1}" for i in range(n)) + ("wheel_right", "wheel_left")


@dataclass(frozen=True)
class MotorBand(Limit):
    """The motor's torque–speed band (eq 16) for every motor: T− <= tau_nl + C·tau_l <= T+; with `box`, the box
    model |tau_nl + C·tau_l| <= T_s (a URDF's effort limit) for the arm joints, the wheels keeping eq 16. With
    `friction`, the arm joints' lines less their friction torque (`friction_shift`; inputs "damping" and "coulomb",
    one per arm joint)."""

    box: bool = False
    friction: bool = False
    name = "motor"
    all_parts = ("arm", "wheels")
    reasons = (Reason("NO_FIT", "no load C >= 0 keeps the torque within the motor band (the robot alone cannot "
                                "follow the path)"),)
    empty_code = "NO_FIT"

    @classmethod
    def for_robot(cls, robot: Robot) -> MotorBand:
        """Every robot has motors; a robot's `motor_model` "box" gives the box model, its `joint_friction` the
        friction terms."""
        return cls(robot.motor_model == "box", robot.joint_friction is not None)

    def inputs(self, n: int) -> dict[str, int]:
        own = {"damping": n, "coulomb": n} if self.friction else {}
        return {"stall": n + 2, "no_load": n + 2, **own}

    def columns(self, n: int) -> tuple[str, ...]:
        return joint_names(n)

    def bands(self, s: PointState) -> list[Band]:
        out = []
        stall, no_load = s.inputs["stall"], s.inputs["no_load"]
        for j in range(s.tau_nl.numel()):
            ts = stall[j]
            arm = j < s.tau_nl.numel() - 2
            lower, upper = motor_lines(ts, no_load[j], s.speeds[j], self.box and arm)
            if self.friction and arm:
                down, up = friction_shift(s.inputs["damping"][j], s.inputs["coulomb"][j], s.speeds[j])
                lower, upper = lower - down, upper - up
            out.append(Band(j, s.tau_nl[j], s.tau_l[j], lower, upper, ts, ts, "NO_FIT"))
        return out

    def worst(self, s: PointState, box: WorstBox) -> list[Band]:
        """Per motor two one-sided bands: the torque's largest value over the box + C·tau_l <= the upper line at
        its lowest, its smallest + C·tau_l >= the lower line at its highest. Both lines are lowest in magnitude
        at the smallest stall torque; T+ = T_s(1 − v/w_nl) at the smallest no-load speed where v >= 0 (the
        largest where v < 0), T− at the smallest where v <= 0 (the largest where v > 0): exact, the torques not
        depending on the motor constants. Friction reads only the motion: shifted as in `bands`."""
        out = []
        stall, w_lo, w_hi = box.low("stall"), box.low("no_load"), box.high("no_load")
        for j in range(s.tau_nl.numel()):
            ts, v = stall[j], s.speeds[j]
            arm = j < s.tau_nl.numel() - 2
            if self.box and arm:
                lower, upper = motor_lines(ts, w_lo[j], v, True)
            else:
                upper = motor_lines(ts, ca.if_else(v >= 0, w_lo[j], w_hi[j]), v)[1]
                lower = motor_lines(ts, ca.if_else(v <= 0, w_lo[j], w_hi[j]), v)[0]
            if self.friction and arm:
                down, up = friction_shift(s.inputs["damping"][j], s.inputs["coulomb"][j], v)
                lower, upper = lower - down, upper - up
            smallest, largest = box.extremes(s.tau_nl[j])
            out += [Band(j, upper - largest, -s.tau_l[j], ca.SX(0), None, ts, ts, "NO_FIT"),
                    Band(j, smallest - lower, s.tau_l[j], ca.SX(0), None, ts, ts, "NO_FIT")]
        return out

    def values(self, robot: Robot) -> dict[str, np.ndarray]:
        out = dict(zip(("stall", "no_load"), robot.motor_vectors(), strict=True))
        friction = robot.friction() if self.friction else None
        return out if friction is None else {**out, **dict(zip(("damping", "coulomb"), friction, strict=True))}

    def parts(self, n: int) -> tuple[str, ...]:
        """The arm's motors count as "arm", the drive wheels' as "wheels"."""
        return ("arm",) * n + ("wheels",) * 2

    @property
    def default_parts(self) -> tuple[str, ...]:
        return ("arm",)  # the paper's: the wheels' motors only when asked for


@dataclass(frozen=True)
class NoLoadSpeed(Limit):
    """|speed| <= w_nl for every motor: beyond its no-load speed a motor gives no torque in the load's favour."""

    name = "speed"
    reasons = (Reason("OVERSPEED", "joint speed beyond the motor's no-load speed"),)
    nlp_margin = 1e-2
    shares = "motor"

    @classmethod
    def for_robot(cls, robot: Robot) -> NoLoadSpeed:
        return cls()

    def inputs(self, n: int) -> dict[str, int]:
        return {"no_load": n + 2}

    def columns(self, n: int) -> tuple[str, ...]:
        return joint_names(n)

    def bands(self, s: PointState) -> list[Band]:
        out = []
        no_load = s.inputs["no_load"]
        for j in range(s.speeds.numel()):
            wnl = no_load[j]
            out.append(Band(j, s.speeds[j], None, -wnl, wnl, wnl, wnl, "OVERSPEED"))
        return out

    def worst(self, s: PointState, box: WorstBox) -> list[Band]:
        """The gate at the smallest no-load speed (the speed is kinematic)."""
        w_lo = box.low("no_load")
        return [Band(j, s.speeds[j], None, -w_lo[j], w_lo[j], w_lo[j], w_lo[j], "OVERSPEED")
                for j in range(s.speeds.numel())]

    def values(self, robot: Robot) -> dict[str, np.ndarray]:
        return {"no_load": robot.motor_vectors()[1]}


def motor_intervals(nj: int, friction: bool = False) -> ca.Function:
    """(tau_nl, tau_l, speed, stall, no_load[, damping, coulomb]) -> c_lo, c_hi, code over nj motors: the motor
    band and the no-load speed alone, as `LimitSet.intervals` computes them in the model (for tests and direct use);
    with `friction`, the arm joints' (the first nj − 2) damping and Coulomb friction too."""
    names = ("tau_nl", "tau_l", "speed", "stall", "no_load")
    sym = {k: ca.SX.sym(k, nj) for k in names}
    if friction:
        sym.update({k: ca.SX.sym(k, max(nj - 2, 0)) for k in ("damping", "coulomb")})
    none = ca.SX(0)
    own = {k: v for k, v in sym.items() if k not in names[:3]}
    s = PointState(None, sym["tau_nl"], sym["tau_l"], sym["speed"], none, none, none, none,  # type: ignore[arg-type]
                   ca.SX(1), own)
    limits = LimitSet((MotorBand(friction=friction), NoLoadSpeed()), max(nj - 2, 0))  # columns of nj − 2 joints
    outs = [v[:nj] for v in limits.intervals(s)]
    return ca.Function("interval", list(sym.values()), outs, list(sym), ["c_lo", "c_hi", "code"])
