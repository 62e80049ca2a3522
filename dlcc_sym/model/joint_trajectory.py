"""A joint trajectory of the whole robot: the motion given instead of resolved from a task.

Planners (MoveIt, OCS2, toppra, one's own) give joint trajectories: times, the base's pose and the arm joints by
name, with or without velocities and accelerations. `Samples` holds such columns as read (`io.trajectory` reads CSV,
JSON and ROS YAML); `from_samples` maps them onto the robot's joint vector q = (x_f, y_f, theta0, q_1..q_n), fills
what is missing by the not-a-knot cubic spline through the positions (`spline`), and checks the base's no-slip
constraint, giving a `JointTrajectory`: the motion on its grid, the one thing the capacity needs
(`pipeline.joint_motion`).

The base. Its columns are one of: F (x_f, y_f), the axle centre G (x_g, y_g), or a planar joint's ``J/x``, ``J/y``
(MoveIt's names; a floating joint's ``J/trans_x``, ``J/trans_y``), which give the pose of the arm's base link (a URDF
arm: its `mount` in the base frame; the planar arm: G itself); with the heading (theta0, ``J/theta``, or a floating
joint's ``J/rot_z``, ``J/rot_w``: the yaw of a rotation about the vertical). No base column: the base stands still at
G = (0, 0), heading 0.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from .robot import Robot
from .spline import NotAKnotSpline

SLIP_TOL = 1e-3
"""m/s: the largest sideways velocity of the axle centre G a joint trajectory may have (the no-slip constraint,
eq A-4); a planner's samples interpolated by a spline meet it only approximately. Above it the motion is refused
(or, on request, the base motion is projected onto the constraint: `project_base`)."""
INTERPOLATION = "not-a-knot cubic spline through the positions (scipy's CubicSpline(bc_type='not-a-knot'))"
BASE_NAMES = ("x_f", "y_f", "x_g", "y_g", "theta0")
PLANAR_SUFFIXES = ("x", "y", "theta", "trans_x", "trans_y", "trans_z", "rot_x", "rot_y", "rot_z", "rot_w")
LOCKED_TOL = 1e-9
"""rad or m: how far a locked joint's column may stray from its locked value."""


@dataclass(frozen=True)
class Samples:
    """Columns as a file gives them: times (s) and, per name, positions with optional velocities and accelerations
    (one value per time; rad, m, their rates). `source` names the file (for messages)."""

    t: np.ndarray
    positions: Mapping[str, np.ndarray]
    velocities: Mapping[str, np.ndarray] = field(default_factory=dict)
    accelerations: Mapping[str, np.ndarray] = field(default_factory=dict)
    source: str = "arrays"


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """The robot's motion on a grid, given: q, qdot, qddot (m, 3+n) in (x_f, y_f, theta0, q_1..q_n), t (m,) s.

    names : the columns that gave it. interpolation : how qdot and qddot were obtained ("given", or the spline).
    slip : m/s, the largest sideways velocity of G along it (after a projection: of the motion as given), and
    slip_t its time. moved : m, how far the projection onto the no-slip constraint moved F at most (None: not
    projected). source : the file (or "arrays"). Equality is identity (it holds arrays)."""

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray
    names: tuple[str, ...] = ()
    interpolation: str = "given"
    slip: float = 0.0
    slip_t: float = 0.0
    moved: float | None = None
    source: str = "arrays"

    def __post_init__(self) -> None:
        arrays = {}
        t = np.array(self.t, dtype=float).ravel()
        for key in ("q", "qdot", "qddot"):
            a = np.array(getattr(self, key), dtype=float)
            if a.ndim != 2 or a.shape[0] != t.size:
                raise ParameterError(f"joint trajectory: {key} needs one row per time ({t.size}), got shape {a.shape}")
            if not np.all(np.isfinite(a)):
                row = int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0])
                raise ParameterError(f"joint trajectory: {key} is not finite at t = {t[row]:g} s (point {row + 1})")
            a.setflags(write=False)
            arrays[key] = a
        if t.size < 1 or not np.all(np.isfinite(t)):
            raise ParameterError("joint trajectory: give at least one finite time")
        if np.any(np.diff(t) <= 0):
            k = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise ParameterError(f"joint trajectory: the times must increase; t = {t[k + 1]:g} s (point {k + 2}) "
                                 f"follows t = {t[k]:g} s")
        if len({a.shape[1] for a in arrays.values()}) != 1:
            raise ParameterError("joint trajectory: q, qdot and qddot need the same number of columns")
        t.setflags(write=False)
        object.__setattr__(self, "t", t)
        for key, a in arrays.items():
            object.__setattr__(self, key, a)

    # what the figures and reports read of a task
    @property
    def grid(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """s, from the first time to the last."""
        return float(self.t[-1] - self.t[0])

    include_end = True
    time_law = "joint trajectory"
    law = None

    def times(self) -> np.ndarray:
        return self.t


def no_slip_velocity(q: np.ndarray, qdot: np.ndarray, l0: float) -> np.ndarray:
    """(m,) m/s, G's sideways velocity −sin θ0·ẋ_f + cos θ0·ẏ_f − l0·θ̇0 (eq A-4's row times q̇; 0 without slip)."""
    s, c = np.sin(q[:, 2]), np.cos(q[:, 2])
    return -s * qdot[:, 0] + c * qdot[:, 1] - l0 * qdot[:, 2]


def project_base(t: np.ndarray, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray, l0: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The base motion projected onto the no-slip constraint: the heading and G's forward speed v = e·Ġ kept, G's
    sideways velocity removed (the smallest change of Ġ that meets eq A-4 at each instant), G's path integrated from
    its start by the two-point Hermite rule (fourth order, from Ġ and G̈ at the samples). Returns q, qdot, qddot and
    how far F moved at most (m)."""
    q, qdot, qddot = q.copy(), qdot.copy(), qddot.copy()
    th, w, wd = q[:, 2], qdot[:, 2], qddot[:, 2]
    e = np.stack([np.cos(th), np.sin(th)], axis=1)
    nrm = np.stack([-np.sin(th), np.cos(th)], axis=1)
    f, fd, fdd = q[:, :2].copy(), qdot[:, :2].copy(), qddot[:, :2].copy()
    gd = fd - l0 * w[:, None] * nrm
    gdd = fdd - l0 * (wd[:, None] * nrm - (w * w)[:, None] * e)
    v = np.sum(e * gd, axis=1)
    vd = np.sum(e * gdd, axis=1) + w * np.sum(nrm * gd, axis=1)
    gd_new = v[:, None] * e
    gdd_new = vd[:, None] * e + (v * w)[:, None] * nrm
    g = f[0] - l0 * e[0]
    path = [g]
    for k in range(1, t.size):
        h = t[k] - t[k - 1]
        g = g + h / 2 * (gd_new[k - 1] + gd_new[k]) + h * h / 12 * (gdd_new[k - 1] - gdd_new[k])
        path.append(g)
    g_new = np.array(path)
    q[:, :2] = g_new + l0 * e
    qdot[:, :2] = gd_new + l0 * w[:, None] * nrm
    qddot[:, :2] = gdd_new + l0 * (wd[:, None] * nrm - (w * w)[:, None] * e)
    moved = float(np.max(np.linalg.norm(q[:, :2] - f, axis=1))) if t.size else 0.0
    return q, qdot, qddot, moved


def arm_names(robot: Robot) -> tuple[str, ...]:
    """The arm joints' names in a trajectory: a URDF arm's joint names on its chain; the planar arm's theta1..thetan
    (the relative joint angles, as `trajectory.q0` names them)."""
    if robot.urdf is not None:
        return robot.urdf.chain.names
    return tuple(f"theta{i + 1}" for i in range(robot.n))


def _suggest(name: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else f"the robot's joints: {', '.join(known)}"


def _urdf_joints(robot: Robot) -> tuple[str, ...]:
    """Every joint name in the robot's URDF file (for 'did you mean' and to tell an off-chain joint from a typo)."""
    if robot.urdf is None or not robot.urdf.path:
        return ()
    from xml.etree import ElementTree

    try:
        root = ElementTree.parse(robot.urdf.path).getroot()
    except (OSError, ElementTree.ParseError):
        return ()
    return tuple(j.get("name", "") for j in root.iter("joint"))


@dataclass
class _Channel:
    """One column's position, velocity and acceleration on the evaluation times."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


def _channels(s: Samples, names: Sequence[str], grid: int | None) -> tuple[np.ndarray, dict[str, _Channel], bool]:
    """Each named column on the evaluation times (the samples', or `grid` uniform times from the first to the last),
    its missing rates from the not-a-knot spline; and whether any rate came from the spline."""
    t = s.t
    given_v = [n for n in names if n in s.velocities]
    given_a = [n for n in names if n in s.accelerations]
    for n in given_a:
        if n not in s.velocities:
            raise ParameterError(f"{s.source}: '{n}' has accelerations but no velocities; give both or neither")
    if grid is not None and (given_v or given_a):
        raise ParameterError(f"{s.source}: grid resamples the spline through the positions, but the file gives "
                             f"velocities ('{(given_v or given_a)[0]}'); drop grid to evaluate on the samples")
    if t.size < 2 and len(given_a) < len(names):
        raise ParameterError(f"{s.source}: one sample: give every joint's velocities and accelerations (a spline "
                             "needs at least two samples)")
    times = t if grid is None else np.linspace(t[0], t[-1], grid)
    out: dict[str, _Channel] = {}
    splined = False
    need = [n for n in names if n not in s.accelerations]
    if need:
        splined = True
        if grid is None:
            pos = np.stack([s.positions[n] for n in need], axis=1)
            spl = NotAKnotSpline(t, pos).at_knots()
        else:
            spl = NotAKnotSpline(t, np.stack([s.positions[n] for n in need], axis=1))(times)
        for i, n in enumerate(need):
            if n in s.velocities:  # velocities given, accelerations not: the spline through the velocities
                rate = NotAKnotSpline(t, s.velocities[n]).at_knots()[1][:, 0]
                out[n] = _Channel(s.positions[n], s.velocities[n], rate)
            else:
                out[n] = _Channel(spl[0][:, i], spl[1][:, i], spl[2][:, i])
    for n in names:
        if n not in out:
            out[n] = _Channel(s.positions[n], s.velocities[n], s.accelerations[n])
    return times, out, splined


def _base_columns(s: Samples, robot: Robot) -> tuple[str | None, list[str]]:
    """Which base columns the samples hold: 'F', 'G', a planar or floating joint's prefix, or None; and them."""
    have = set(s.positions)
    if {"x_f", "y_f"} & have:
        return "F", ["x_f", "y_f", "theta0"]
    if {"x_g", "y_g"} & have:
        return "G", ["x_g", "y_g", "theta0"]
    prefixes = {n.rsplit("/", 1)[0] for n in have if "/" in n and n.rsplit("/", 1)[1] in PLANAR_SUFFIXES}
    if len(prefixes) > 1:
        raise ParameterError(f"{s.source}: columns of several planar or floating joints ({', '.join(sorted(prefixes))})"
                             "; give the base's one")
    if prefixes:
        j = prefixes.pop()
        if f"{j}/x" in have or f"{j}/theta" in have:
            return j, [f"{j}/x", f"{j}/y", f"{j}/theta"]
        return j, [f"{j}/trans_x", f"{j}/trans_y", f"{j}/rot_z", f"{j}/rot_w"]
    if "theta0" in have:
        raise ParameterError(f"{s.source}: theta0 is given without the base's position; give x_f, y_f (F) or x_g, "
                             "y_g (G) with it")
    return None, []


def _floating_yaw(s: Samples, j: str) -> Samples:
    """A floating joint's columns as a planar joint's: x, y and the yaw of its quaternion, which must turn about the
    vertical alone (z, roll and pitch constant)."""
    pos = dict(s.positions)
    qx, qy = (pos.get(f"{j}/rot_{a}", np.zeros(s.t.size)) for a in "xy")
    qz, qw = pos[f"{j}/rot_z"], pos[f"{j}/rot_w"]
    tilt = np.max(np.abs(np.stack([qx, qy]))) if s.t.size else 0.0
    if tilt > 1e-9:
        raise ParameterError(f"{s.source}: the floating joint '{j}' tilts (rot_x or rot_y up to {tilt:.3g}); the base "
                             "turns about the vertical only")
    z = pos.get(f"{j}/trans_z")
    if z is not None and np.ptp(z) > 1e-9:
        raise ParameterError(f"{s.source}: the floating joint '{j}' moves vertically ({np.ptp(z):.3g} m); the base "
                             "stays on the ground")
    if any(f"{j}/{k}" in s.velocities for k in PLANAR_SUFFIXES[3:]):
        raise ParameterError(f"{s.source}: a floating joint's velocities cannot be read; give its positions alone")
    for k in PLANAR_SUFFIXES[3:]:
        pos.pop(f"{j}/{k}", None)
    pos[f"{j}/x"], pos[f"{j}/y"] = s.positions[f"{j}/trans_x"], s.positions[f"{j}/trans_y"]
    pos[f"{j}/theta"] = np.unwrap(2 * np.arctan2(qz, qw))
    return Samples(s.t, pos, s.velocities, s.accelerations, s.source)


def _base_offset(robot: Robot, kind: str | None) -> tuple[np.ndarray, float]:
    """The point the base columns give, in the base frame (origin G, x forward), and its heading offset (rad)."""
    if kind == "F":
        return np.array([robot.base.l0, 0.0]), 0.0
    if kind in (None, "G") or robot.urdf is None:
        return np.zeros(2), 0.0
    mount = np.asarray(robot.mount, dtype=float)
    return mount[:2, 3].copy(), math.atan2(mount[1, 0], mount[0, 0])


def check_names(s: Samples, robot: Robot, ignore: Sequence[str] = ()) -> tuple[str | None, list[str], list[str]]:
    """The base's kind and columns and the arm's columns, every other name refused with a 'did you mean' (or, for a
    locked joint, checked against its locked value; names in `ignore` are dropped)."""
    kind, base = _base_columns(s, robot)
    arm = list(arm_names(robot))
    locked = dict(robot.urdf.locked) if robot.urdf is not None else {}
    in_file = _urdf_joints(robot)
    known = [*arm, *base, *(BASE_NAMES if kind is None else ())]
    for name in ignore:
        if name not in s.positions:
            raise ParameterError(f"{s.source}: ignore: '{name}' is not a column of the file")
    for name in s.positions:
        if name in arm or name in base or name in ignore:
            continue
        if kind is not None and "/" in name and name.rsplit("/", 1)[0] == kind:
            continue  # a floating joint's other variables, checked by _floating_yaw
        if name in locked:
            off = float(np.max(np.abs(s.positions[name] - locked[name])))
            if off > LOCKED_TOL:
                raise ParameterError(f"{s.source}: '{name}' is locked at {locked[name]:g} in the robot, but the "
                                     f"trajectory moves it by up to {off:.3g}; unlock it (arm.locked) or drop the "
                                     "column")
            continue
        if name in in_file:
            raise ParameterError(f"{s.source}: joint '{name}' is in the URDF but not on the arm's chain (base_link "
                                 "to tool_link) and not locked: its motion is not modelled; drop the column or list "
                                 "it in trajectory.ignore")
        raise ParameterError(f"{s.source}: unknown joint '{name}'; {_suggest(name, known + list(locked))}")
    missing = [n for n in arm if n not in s.positions]
    if missing:
        raise ParameterError(f"{s.source}: no column for the arm joint{'s' if len(missing) > 1 else ''} "
                             f"{', '.join(missing)}; every moving joint of the arm needs one")
    if kind is not None:
        absent = [n for n in base if n not in s.positions]
        if absent:
            raise ParameterError(f"{s.source}: the base needs {', '.join(base)}; missing {', '.join(absent)}")
    return kind, base, arm


def from_samples(s: Samples, robot: Robot, *, grid: int | None = None, slip_tol: float = SLIP_TOL,
                 project: bool = False, ignore: Sequence[str] = ()) -> JointTrajectory:
    """The robot's `JointTrajectory` from columns: names checked against the robot, missing rates from the
    not-a-knot spline, the base converted to F and the heading, the no-slip constraint checked (refused above
    `slip_tol` m/s in one line naming the time and the value; with `project`, the base motion projected onto it)."""
    t = np.asarray(s.t, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ParameterError(f"{s.source}: no samples")
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ParameterError(f"{s.source}: the times must increase; sample {k + 2} (t = {t[k + 1]:g} s) does not come "
                             f"after sample {k + 1} (t = {t[k]:g} s)")
    if grid is not None and (isinstance(grid, bool) or not isinstance(grid, int) or grid < 2):
        raise ParameterError(f"{s.source}: grid must be a whole number of points >= 2, got {grid!r}")
    if not (math.isfinite(slip_tol) and slip_tol > 0):
        raise ParameterError(f"slip_tol must be a positive speed in m/s, got {slip_tol!r}")
    for what, cols in (("positions", s.positions), ("velocities", s.velocities), ("accelerations", s.accelerations)):
        for n, v in cols.items():
            if np.shape(v) != t.shape or not np.all(np.isfinite(v)):
                raise ParameterError(f"{s.source}: '{n}' {what}: give one finite value per time ({t.size})")
    kind, base, arm = check_names(s, robot, ignore)
    if kind is not None and kind not in ("F", "G") and base[-1].endswith("rot_w"):
        s = _floating_yaw(s, kind)
        base = [f"{kind}/x", f"{kind}/y", f"{kind}/theta"]
    if base:  # the heading without jumps of 2π (ROS wraps it)
        s = Samples(s.t, {**s.positions, base[2]: np.unwrap(s.positions[base[2]])}, s.velocities, s.accelerations,
                    s.source)
    times, ch, splined = _channels(s, base + arm, grid)
    m = times.size
    nq = robot.n + 3
    q, qd, qdd = np.zeros((m, nq)), np.zeros((m, nq)), np.zeros((m, nq))
    for i, n in enumerate(arm):
        q[:, 3 + i], qd[:, 3 + i], qdd[:, 3 + i] = ch[n].q, ch[n].qd, ch[n].qdd
    if base:
        offset, yaw = _base_offset(robot, kind)
        px, py, th = (ch[n] for n in base)
        heading = th.q - yaw
        e = np.array([robot.base.l0, 0.0]) - offset  # from the given point to F, base frame
        c, sn = np.cos(heading), np.sin(heading)
        rx, ry = c * e[0] - sn * e[1], sn * e[0] + c * e[1]  # R(θ)·e
        q[:, 0], q[:, 1], q[:, 2] = px.q + rx, py.q + ry, heading
        qd[:, 0], qd[:, 1], qd[:, 2] = px.qd - th.qd * ry, py.qd + th.qd * rx, th.qd
        qdd[:, 0] = px.qdd - th.qdd * ry - th.qd ** 2 * rx
        qdd[:, 1] = py.qdd + th.qdd * rx - th.qd ** 2 * ry
        qdd[:, 2] = th.qdd
    else:
        q[:, 0] = robot.base.l0
    slip = no_slip_velocity(q, qd, robot.base.l0)
    k = int(np.argmax(np.abs(slip)))
    worst, at = float(abs(slip[k])), float(times[k])
    moved = None
    if worst > slip_tol:
        if not project:
            raise ParameterError(f"{s.source}: the base slips sideways: G's lateral velocity reaches {worst:.4g} m/s "
                                 f"at t = {at:g} s (point {k + 1}), above slip_tol = {slip_tol:g} m/s; a "
                                 "differential base cannot follow it (set trajectory.project_base = true, or "
                                 "--project-base, to project the base motion onto the no-slip constraint)")
        q, qd, qdd, moved = project_base(times, q, qd, qdd, robot.base.l0)
    return JointTrajectory(times, q, qd, qdd, tuple(base + arm), INTERPOLATION if splined else "given", worst, at,
                           moved, s.source)


def from_arrays(robot: Robot, t: Sequence[float], q: np.ndarray, qdot: np.ndarray | None = None,
                qddot: np.ndarray | None = None, **kwargs: object) -> JointTrajectory:
    """A `JointTrajectory` from arrays in the robot's joint order (x_f, y_f, theta0, q_1..q_n), one row per time;
    qdot and qddot optional (the spline gives them); keyword arguments as `from_samples`."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    names = ["x_f", "y_f", "theta0", *arm_names(robot)]
    if q.shape[1] != len(names):
        raise ParameterError(f"joint trajectory: q needs {len(names)} columns ({', '.join(names)}), got {q.shape[1]}")

    def cols(a: np.ndarray | None) -> dict[str, np.ndarray]:
        if a is None:
            return {}
        a = np.atleast_2d(np.asarray(a, dtype=float))
        if a.shape != q.shape:
            raise ParameterError(f"joint trajectory: qdot and qddot need q's shape {q.shape}, got {a.shape}")
        return {n: a[:, i] for i, n in enumerate(names)}

    return from_samples(Samples(np.asarray(t, dtype=float), cols(q), cols(qdot), cols(qddot)), robot,
                        **kwargs)  # type: ignore[arg-type]
