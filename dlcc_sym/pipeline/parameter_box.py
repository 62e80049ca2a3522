"""The box of robots a guaranteed load holds over (`pipeline.guaranteed`): where the uncertain parameters sit in
p, their radii, the extremes over the box of a quantity that is linear in each body's mass, first moment and
inertia, and the robot at a point of the box."""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..chain.model import Structure
from ..errors import ParameterError
from ..limits.motors import joint_names
from ..model.kinematics import BASE_FIELDS
from ..model.robot import Link, Motor, Robot
from ..model.uncertainty import Uncertainty
from ..spatial.kind import BASE_PARAMS
from ..spatial.urdf import ArmInertia

EE, BASE_MASS, BASE_INERTIA = 5, 1, 2
"""p's entries of the end-effector mass and the base's mass and inertia (every arm kind's first six)."""
INERTIA_NAMES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass(frozen=True)
class Layout:
    """Where each body's inertial parameters sit in p: per body its mass, mass-centre coordinates and inertia
    entries (the planar link: one each; a URDF body: 1, 3, 6)."""

    mass: tuple[int, ...]
    com: tuple[tuple[int, ...], ...]
    inertia: tuple[tuple[int, ...], ...]
    names: tuple[str, ...]
    """Per p entry that a tolerance moves, its name for users ("link2.mass", "body3.com_y", "base.mass"...)."""

    @property
    def dc(self) -> int:
        return len(self.com[0]) if self.com else 0


def layout(structure: Structure) -> Layout:
    """The uncertain entries of p for a structure's arm kind (`Robot.parameter_vector`'s order)."""
    return arm_layout(structure.n, structure.kind.kind == "planar")


@lru_cache(maxsize=64)
def arm_layout(n: int, planar: bool) -> Layout:
    """`layout` of an arm of n bodies, planar or a URDF chain."""
    names = {EE: "ee_mass", BASE_MASS: "base.mass", BASE_INERTIA: "base.inertia"}
    if planar:
        at = [BASE_FIELDS + 4 * i for i in range(n)]
        for i, a in enumerate(at):
            names.update({a + 1: f"link{i + 1}.mass", a + 2: f"link{i + 1}.com", a + 3: f"link{i + 1}.inertia"})
        mass, com, inertia = tuple(a + 1 for a in at), tuple((a + 2,) for a in at), tuple((a + 3,) for a in at)
    else:
        at = [BASE_PARAMS + 10 + 10 * i for i in range(n)]
        for i, a in enumerate(at):
            names[a] = f"body{i + 1}.mass"
            names.update({a + 1 + k: f"body{i + 1}.com_{'xyz'[k]}" for k in range(3)})
            names.update({a + 4 + k: f"body{i + 1}.{INERTIA_NAMES[k]}" for k in range(6)})
        mass = tuple(at)
        com = tuple(tuple(a + 1 + k for k in range(3)) for a in at)
        inertia = tuple(tuple(a + 4 + k for k in range(6)) for a in at)
    size = max(names) + 1
    return Layout(mass, com, inertia, tuple(names.get(i, "") for i in range(size)))


def linear_entries(lay: Layout) -> list[int]:
    """The entries of p that every row is affine in: each body's inertia entries, then the end-effector mass, the
    base's mass and inertia."""
    return [k for ix in lay.inertia for k in ix] + [EE, BASE_MASS, BASE_INERTIA]


@dataclass(frozen=True)
class Box:
    """The numeric box around a robot: p's nominal values and radii, the motors' intervals."""

    p: np.ndarray
    radius: np.ndarray
    stall: tuple[np.ndarray, np.ndarray, np.ndarray]
    """(nominal, lowest, highest) per motor, N·m."""
    no_load: tuple[np.ndarray, np.ndarray, np.ndarray]


def box(robot: Robot, uncertainty: Uncertainty, lay: Layout) -> Box:
    """The tolerances as p's radii and the motors' intervals; a `ParameterError` naming the key where a box leaves
    the physical range (a negative mass or inertia, a planar mass centre off its link, a motor constant <= 0)."""
    uncertainty.check(robot.n)
    p = robot.parameter_vector()
    r = np.zeros(p.size)
    planar = robot.urdf is None
    for i in range(robot.n):
        tol = uncertainty.link(i + 1)
        r[lay.mass[i]] = tol.mass.radius(p[lay.mass[i]])
        for k in lay.com[i]:
            r[k] = tol.com.radius(p[k])
        for k in lay.inertia[i]:
            r[k] = tol.inertia.radius(p[k])
        if planar:
            length, c, rc = p[lay.mass[i] - 1], p[lay.com[i][0]], r[lay.com[i][0]]
            if c - rc < 0 or c + rc > length:
                raise ParameterError(f"uncertainty.com: link {i + 1}'s mass centre {c:g} ± {rc:g} m leaves the link "
                                     f"[0, {length:g}] m; give a smaller tolerance")
    for k, tol in ((EE, uncertainty.ee_mass), (BASE_MASS, uncertainty.base_mass),
                   (BASE_INERTIA, uncertainty.base_inertia)):
        r[k] = tol.radius(p[k])
    lows = [k for k in (*lay.mass, EE, BASE_MASS, BASE_INERTIA, *(lay.inertia if planar else ())) for k in
            ([k] if isinstance(k, int) else k)]
    for k in lows:
        if p[k] - r[k] < 0:
            raise ParameterError(f"uncertainty: {lay.names[k]}'s interval {p[k]:g} ± {r[k]:g} reaches below 0; give "
                                 "a smaller tolerance")
    ts, wnl = robot.motor_vectors()
    rs, rw = uncertainty.stall_torque.radius(ts), uncertainty.no_load_speed.radius(wnl)
    names = joint_names(robot.n)
    for key, v, rv in (("stall_torque", ts, rs), ("no_load_speed", wnl, rw)):
        bad = np.flatnonzero(v - rv <= 0)
        if bad.size:
            raise ParameterError(f"uncertainty.{key}: {names[bad[0]]}'s interval {v[bad[0]]:g} ± {rv[bad[0]]:g} "
                                 "reaches 0; give a smaller tolerance")
    return Box(p, r, (ts, ts - rs, ts + rs), (wnl, wnl - rw, wnl + rw))


SUPPORT_AT = {"h_base": 1, "h_arm": 2, "margin": 3}
"""Where h_base, h_arm and the margin sit in the model input `support` (`Support.vector`)."""


def support_corners(robot: Robot, uncertainty: Uncertainty) -> list[tuple[np.ndarray, dict[str, float]]]:
    """The model input `support` at every corner of the box of the support's numbers (h_base, h_arm, margin; one
    corner, the nominal, without tolerances on them), each with the numbers it moves; a `ParameterError` naming the
    key where the box leaves the support's range or the robot has no support.

    Every support band is affine in these three for a fixed robot (the d'Alembert moments about G are the heights
    times forces, the margin multiplies the weight), so its extreme over the whole box is at one of these corners
    (a maximum over the other parameters of affine functions of them is convex in them)."""
    moved = {k: getattr(uncertainty, k) for k in SUPPORT_AT if not getattr(uncertainty, k).zero}
    if robot.support is None:
        if moved:
            raise ParameterError(f"uncertainty.{next(iter(moved))}: this robot has no support polygon (base.support);"
                                 " remove the tolerance")
        return [(np.zeros(0), {})]
    nominal = robot.support.vector(robot.base.half_track)
    ends = {}
    for key, tol in moved.items():
        v = float(nominal[SUPPORT_AT[key]])
        r = float(tol.radius(v))
        if v - r < 0:
            raise ParameterError(f"uncertainty.{key}: the support's {key} {v:g} ± {r:g} m reaches below 0; give a "
                                 "smaller tolerance")
        ends[key] = (v - r, v + r)
    corners = []
    for values in itertools.product(*ends.values()):
        vec = nominal.copy()
        at = dict(zip(ends, values, strict=True))
        for key, value in at.items():
            vec[SUPPORT_AT[key]] = value
        corners.append((vec, at))
    return corners


def quadratic_extremes(g0: np.ndarray, g1: np.ndarray, g2: np.ndarray, r: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """max and min of g(δ) = g0 + g1·δ + ½ δᵀ g2 δ over the box |δ_k| <= r_k, and where: g0 (...), g1 (..., d),
    g2 (..., d, d) symmetric, r (..., d) broadcastable. Exact: every extreme of a quadratic over a box is a point
    where each coordinate sits on a bound or is stationary given the others, so the 3^d patterns (free, lower,
    upper) are enumerated, the free coordinates solved for (singular patterns skipped: their extremes lie on a
    smaller face too) and clipped into the box (a clipped point is feasible, so it never exceeds the maximum)."""
    d = g1.shape[-1]
    r = np.broadcast_to(r, g1.shape)
    if not r.any():  # no mass-centre tolerance: g(0) is all there is
        return g0, np.zeros(g1.shape), g0, np.zeros(g1.shape)
    best_hi, best_lo = np.full(g0.shape, -np.inf), np.full(g0.shape, np.inf)
    arg_hi, arg_lo = np.zeros(g1.shape), np.zeros(g1.shape)
    for pattern in itertools.product((0, -1, 1), repeat=d):  # free first: ties keep the nominal
        delta = np.array(pattern, dtype=float) * r
        free = [k for k in range(d) if pattern[k] == 0]
        if free:
            fixed = [k for k in range(d) if pattern[k] != 0]
            h_ff = g2[..., free, :][..., :, free]
            rhs = -g1[..., free]
            if fixed:
                rhs = rhs - np.einsum("...ij,...j->...i", g2[..., free, :][..., :, fixed], delta[..., fixed])
            det_ok = np.abs(np.linalg.det(h_ff)) > 1e-300
            safe = np.where(det_ok[..., None, None], h_ff, np.eye(len(free)))
            sol = np.linalg.solve(safe, rhs[..., None])[..., 0]
            sol = np.clip(sol, -r[..., free], r[..., free])
            delta = delta.copy()
            delta[..., free] = np.where(det_ok[..., None], sol, 0.0)  # δ = 0 is feasible: harmless
        value = g0 + np.einsum("...i,...i->...", g1, delta) + 0.5 * np.einsum("...i,...ij,...j->...", delta, g2,
                                                                                delta)
        hi, lo = value > best_hi, value < best_lo
        best_hi, best_lo = np.where(hi, value, best_hi), np.where(lo, value, best_lo)
        arg_hi, arg_lo = np.where(hi[..., None], delta, arg_hi), np.where(lo[..., None], delta, arg_lo)
    return best_hi, arg_hi, best_lo, arg_lo


def robot_at(robot: Robot, p: np.ndarray, stall: np.ndarray, no_load: np.ndarray,
             support: dict[str, float] | None = None) -> Robot:
    """`robot` with the inertial entries of p (`Robot.parameter_vector`'s order; its geometry entries unchanged),
    the motor constants given and the support's numbers `support` moves (h_base, h_arm, margin)."""
    base = dataclasses.replace(robot.base, mass=float(p[BASE_MASS]), inertia=float(p[BASE_INERTIA]))
    motors = tuple(Motor(float(a), float(w)) for a, w in zip(stall, no_load, strict=True))
    n = robot.n
    changes: dict[str, object] = dict(base=base, ee_mass=float(p[EE]), arm_motors=motors[:n],
                                      wheel_motors=motors[n:])
    if robot.urdf is None:
        at = [BASE_FIELDS + 4 * i for i in range(n)]
        changes["links"] = tuple(Link(link.length, float(p[a + 1]), float(p[a + 2]), float(p[a + 3]))
                                 for link, a in zip(robot.links, at, strict=True))
    else:
        changes["urdf"] = dataclasses.replace(robot.urdf, inertia=ArmInertia.from_vector(p[BASE_PARAMS + 10:]))
    if support:
        changes["support"] = dataclasses.replace(robot.support, **support)
    return dataclasses.replace(robot, **changes)
