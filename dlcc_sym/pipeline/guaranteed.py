"""The guaranteed load: the largest load every robot within the tolerances (`model.uncertainty`) carries along
the motion, for the motor limits (the arm joints' and the wheels'), exactly.

The motion is kinematic: q, q̇, q̈ do not depend on a mass, a mass centre or an inertia (checked per structure), so
the nominal evaluation's motion is every robot's. At one point, a body of mass m, mass centre c and inertia I about
c adds m·g(c) + ⟨D, I⟩ to each torque, g quadratic in c (the torques are linear in m, m·c and the inertia about the
joint I + m(|c|²E − ccᵀ)), with g(c0) = ∂τ/∂m, ∇g = ∂²τ/∂m∂c, ∇²g = ∂³τ/∂m∂c² and D = ∂τ/∂I: CasADi's derivatives of
the model's own torque expressions (`Model.state_expr`), one Function per structure with every number an input.
The end effector, the base's mass and inertia enter linearly. The bodies' parameters are independent, so a torque's
largest value over the box is the nominal plus, per body, max over m and c of m·g(c) less its nominal, plus
Σ|D|·r_I and |∂τ/∂m_ee|·r_ee...: m ≥ 0 at an end of its interval (the sign of max g), c where g is largest over its
box (a box-constrained quadratic, solved exactly by enumerating which coordinates sit on a bound: 3 candidates for
the planar link's one coordinate, 27 for a URDF body's three). The smallest value likewise.

The motor lines T+ = T_s(1 − v/w_nl), T− = −T_s(1 + v/w_nl) are worst at the smallest stall torque and, for T+, the
smallest no-load speed where v ≥ 0 (the largest where v < 0); for T−, the smallest where v ≤ 0 (the largest where
v > 0); the no-load speed gate at the smallest no-load speed. The load C then has to satisfy τ_max + C·τ_l <= T+_min
and τ_min + C·τ_l >= T−_max (τ_l, the load's torque, is kinematic too): an interval per point and motor as in the
nominal evaluation, reduced the same way (`capacity.capacity`), at both sides of an acceleration jump and at the
rests before the start and after the end. Every bound is attained by one robot of the box (the *vertex*: the
binding torque's extreme parameters, the binding motor's worst constants, everything else nominal), whose ordinary
evaluation gives the guaranteed load (to rounding).
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..chain.model import Model, Structure
from ..errors import ParameterError
from ..limits.limits import (
    AFTER,
    AT_END,
    AT_START,
    BEFORE,
    LOAD_TORQUE_EPS,
    NO_FIT,
    OK,
    ON_JUMP,
    OVERSPEED,
    REST_AFTER,
    REST_BEFORE,
    intersect_function,
    joint_names,
    motor_lines,
)
from ..model.joint_trajectory import JointTrajectory
from ..model.kinematics import BASE_FIELDS
from ..model.robot import Link, Motor, Robot
from ..model.uncertainty import Uncertainty
from ..spatial.kind import BASE_PARAMS
from ..spatial.urdf import ArmInertia
from .capacity import Capacity, Limiting, capacity
from .evaluate import Options, Result, counted_parts, get_model, path_end, structure_of, trajectory_inputs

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


@dataclass(frozen=True)
class Functions:
    """A structure's Functions for the guaranteed load, built once (`functions`)."""

    sensitivity: ca.Function
    """(q, qd, qdd, p, trial_load) -> tau_nl, tau_l, speeds and the torques' derivatives: d_mass (nj x bodies),
    d_com (∂²τ/∂m∂c, nj x bodies·dc), d2_com (∂³τ/∂m∂c², nj x bodies·dc²), d_inertia (nj x bodies·di), d_other
    (nj x 3: the end-effector mass, the base's mass and inertia)."""
    rates_before: ca.Function
    """(q, t, p, task...) -> qdot, qddot from the left (an acceleration jump's side before)."""
    sides: ca.Function
    """(t, durations) -> the point's second side (`limits.NO_SIDE`...) and (T, 1 where t lies before T)."""


@lru_cache(maxsize=16)
def functions(structure: Structure) -> Functions:
    """The guaranteed load's Functions of one structure; a `ParameterError` if its motion reads an inertial
    parameter (a custom constraint may read any parameter: then the motion is not kinematic)."""
    model = get_model(structure)
    lay = layout(structure)
    p = model.params.p
    moved = [i for i, name in enumerate(lay.names) if name]
    motion = ca.vertcat(model.h, ca.vec(model.ja))
    reads = np.asarray(ca.DM(ca.jacobian(motion, p).sparsity(), 1)).any(axis=0)
    if reads[moved].any():
        which = ", ".join(lay.names[i] for i in moved if reads[i])
        raise ParameterError(f"uncertainty: the motion reads {which} (a redundancy constraint does): the "
                             "guaranteed load needs a motion that does not depend on the inertial parameters")
    return Functions(_sensitivity(model, lay), _rates_before(model), _sides(model))


def _sensitivity(model: Model, lay: Layout) -> ca.Function:
    trial = ca.SX.sym("trial_load")
    state = model.state_expr(model.qd, model.qdd, trial)
    p = model.params.p
    tau = state.tau_nl
    jac = ca.jacobian(tau, p)
    d_com, d2_com = [], []
    for i, com in enumerate(lay.com):
        c = ca.vertcat(*[p[k] for k in com])
        first = ca.jacobian(jac[:, lay.mass[i]], c)
        d_com.append(first)
        d2_com += [ca.jacobian(first[:, a], c) for a in range(len(com))]
    outs = dict(tau_nl=tau, tau_l=state.tau_l, speeds=state.speeds, d_mass=jac[:, list(lay.mass)],
                d_com=ca.horzcat(*d_com), d2_com=ca.horzcat(*d2_com),
                d_inertia=ca.horzcat(*[jac[:, list(ix)] for ix in lay.inertia]),
                d_other=jac[:, [EE, BASE_MASS, BASE_INERTIA]])
    return ca.Function("sensitivity", [model.q, model.qd, model.qdd, p, trial], list(outs.values()),
                       ["q", "qd", "qdd", "p", "trial_load"], list(outs))


def _rates_before(model: Model) -> ca.Function:
    t = ca.SX.sym("t")
    task, names = model.task_symbols()
    _, xd, xdd = model.reference_expr(t, *task, side="before")
    qdot, qddot = model.rates_expr(xd, xdd)
    return ca.Function("rates_before", [model.q, t, model.params.p, *task], [qdot, qddot],
                       ["q", "t", "p", *names], ["qdot", "qddot"])


def _sides(model: Model) -> ca.Function:
    t = ca.SX.sym("t")
    d = model.task_symbols()[0][1]
    total, tail = model.tail_expr(t, d)
    return ca.Function("sides", [t, d], [model.sides_expr(t, d), total, tail], ["t", "durations"],
                       ["flag", "total", "tail"])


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


def quadratic_extremes(g0: np.ndarray, g1: np.ndarray, g2: np.ndarray, r: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """max and min of g(δ) = g0 + g1·δ + ½ δᵀ g2 δ over the box |δ_k| <= r_k, and where: g0 (...), g1 (..., d),
    g2 (..., d, d) symmetric, r (..., d) broadcastable. Exact: every extreme of a quadratic over a box is a point
    where each coordinate sits on a bound or is stationary given the others, so the 3^d patterns (free, lower,
    upper) are enumerated, the free coordinates solved for (singular patterns skipped: their extremes lie on a
    smaller face too) and clipped into the box (a clipped point is feasible, so it never exceeds the maximum)."""
    d = g1.shape[-1]
    r = np.broadcast_to(r, g1.shape)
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


@dataclass(frozen=True)
class States:
    """The motion states the motor limits are checked in: each grid point (side after), then each point's second
    side (the side before a jump, the rest at t = 0 or T), then the rest in q(T) where the grid stops short of T.
    Columns of q, qd, qdd; `other[k]` the column of point k's second side (−1: none), `tail` q(T)'s (−1: none)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    flag: np.ndarray
    other: np.ndarray
    tail: int


def states(model: Model, fns: Functions, result: Result) -> States:
    """The states of a nominal result's motion (`States`)."""
    robot, task, motion = result.robot, result.task, result.motion
    m, nq = motion.q.shape
    ins = trajectory_inputs(robot, task, result.options, motion.q[0])
    ref = [ins[k] for k in model.task_symbols()[1]]
    p = ins["p"]
    flag, total, tail = (np.asarray(v, dtype=float).ravel() for v in
                         fns.sides.map(m)(motion.t[None, :], ins["durations"]))
    q, qd, qdd = [motion.q.T], [motion.qdot.T], [motion.qddot.T]
    other = np.full(m, -1)
    at = m
    for k in np.flatnonzero(flag != 0):
        q.append(motion.q[k][:, None])
        if flag[k] == ON_JUMP:
            f, g = fns.rates_before(motion.q[k], motion.t[k], p, *ref)
            qd.append(np.asarray(f, dtype=float))
            qdd.append(np.asarray(g, dtype=float))
        else:
            qd.append(np.zeros((nq, 1)))
            qdd.append(np.zeros((nq, 1)))
        other[k] = at
        at += 1
    end = -1
    if tail[-1]:  # the end pose q(T): the evaluator's integration again, one more interval (`Model.trajectory`)
        steps = model.advance(model.substeps(m))
        zero = np.zeros(nq)
        carry = [motion.q[0], zero, zero, 0.0, 0.0]
        if m > 1:
            dt0 = (motion.t[1] - motion.t[0]) / model.substeps(m)
            acc = steps.mapaccum("integrate", m - 1, 5)(motion.q[0], zero, zero, dt0, 0, motion.t[None, :-1],
                                                        motion.t[None, 1:], p, *ref)
            carry = [np.asarray(a, dtype=float)[:, -1] for a in acc]
        q_end = np.asarray(steps(*carry, motion.t[-1], total[-1], p, *ref)[0], dtype=float)
        q.append(q_end)
        qd.append(np.zeros((nq, 1)))
        qdd.append(np.zeros((nq, 1)))
        end = at
    return States(np.hstack(q), np.hstack(qd), np.hstack(qdd), flag, other, end)


@dataclass(frozen=True)
class Bands:
    """Per state (rows) and motor (columns): the torque's largest and smallest value over the box, the load's
    torque per trial load, the motor lines at their worst, and the speed gate."""

    tau_max: np.ndarray
    tau_min: np.ndarray
    tau_l: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    overspeed: np.ndarray
    scale: np.ndarray
    raw: dict[str, np.ndarray]
    extremes: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    """quadratic_extremes' (g_max, δ_max, g_min, δ_min) per state, motor and body."""


def bands(fns: Functions, st: States, bx: Box, lay: Layout, trial_load: float, box_model: bool) -> Bands:
    """The torques' and motor lines' extremes over the box in every state."""
    count = st.q.shape[1]
    outs = fns.sensitivity.map(count)(st.q, st.qd, st.qdd, bx.p, trial_load)
    raw = {}
    for name, v in zip(fns.sensitivity.name_out(), outs, strict=True):
        a = np.asarray(v, dtype=float)
        raw[name] = a.reshape(a.shape[0], count, a.shape[1] // count).transpose(1, 0, 2)  # (state, motor, k)
    tau, tau_l, v = raw["tau_nl"][..., 0], raw["tau_l"][..., 0], raw["speeds"][..., 0]
    nb, dc = len(lay.mass), lay.dc
    g0 = raw["d_mass"]
    g1 = raw["d_com"].reshape(*g0.shape, dc)
    g2 = raw["d2_com"].reshape(*g0.shape, dc, dc)
    g2 = 0.5 * (g2 + np.swapaxes(g2, -1, -2))
    rc = np.array([[bx.radius[k] for k in com] for com in lay.com]).reshape(nb, dc)
    extremes = quadratic_extremes(g0, g1, g2, rc)
    g_max, _, g_min, _ = extremes
    m0 = bx.p[list(lay.mass)]
    m_lo, m_hi = m0 - bx.radius[list(lay.mass)], m0 + bx.radius[list(lay.mass)]
    nominal = m0 * g0
    up = np.maximum(m_hi * g_max, m_lo * g_max) - nominal
    down = nominal - np.minimum(m_hi * g_min, m_lo * g_min)
    r_lin = np.concatenate([bx.radius[list(ix)] for ix in lay.inertia] + [bx.radius[[EE, BASE_MASS, BASE_INERTIA]]])
    lin = np.abs(np.concatenate([raw["d_inertia"], raw["d_other"]], axis=-1)) @ r_lin
    tau_max, tau_min = tau + up.sum(axis=-1) + lin, tau - down.sum(axis=-1) - lin
    ts, w_lo, w_hi = bx.stall[1], bx.no_load[1], bx.no_load[2]
    upper = motor_lines(ts, np.where(v >= 0, w_lo, w_hi), v)[1]
    lower = motor_lines(ts, np.where(v <= 0, w_lo, w_hi), v)[0]
    if box_model:
        n = ts.size - 2
        lower[:, :n], upper[:, :n] = -ts[:n], ts[:n] + 0 * v[:, :n]
    return Bands(tau_max, tau_min, tau_l, upper, lower, np.abs(v) > w_lo, np.broadcast_to(ts, v.shape), raw,
                 extremes)


def intervals(b: Bands) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per state and motor the loads C >= 0 (in trial loads) every robot of the box admits, [c_lo, c_hi], and the
    reason code: τ_max + C·τ_l <= T+ and τ_min + C·τ_l >= T− (`limits._band_interval`'s cases)."""
    loaded = np.abs(b.tau_l) > LOAD_TORQUE_EPS * b.scale
    with np.errstate(divide="ignore", invalid="ignore"):
        x_up, x_low = (b.upper - b.tau_max) / b.tau_l, (b.lower - b.tau_min) / b.tau_l
    inside = (b.tau_max <= b.upper) & (b.tau_min >= b.lower)
    hi = np.where(loaded, np.where(b.tau_l > 0, x_up, x_low), np.where(inside, np.inf, -np.inf))
    lo = np.where(loaded, np.maximum(np.where(b.tau_l > 0, x_low, x_up), 0), 0.0)
    empty = ~(lo <= hi)
    code = np.where(b.overspeed, OVERSPEED, np.where(empty, NO_FIT, OK))
    bad = code != OK
    return np.where(bad, np.inf, lo), np.where(bad, 0.0, hi), code


def _point_intervals(st: States, lo: np.ndarray, hi: np.ndarray, code: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each grid point's intervals intersected with its second side's and, at the last point, the rest in q(T)
    (`limits.intersect_function`, as the evaluator does), with the side that decided."""
    m, nj = st.flag.size, lo.shape[1]
    c_lo, c_hi, c_code = lo[:m].copy(), hi[:m].copy(), code[:m].copy()
    side = np.where(st.flag[:, None] == ON_JUMP, AFTER, 0) * np.ones((1, nj))
    inter = intersect_function(nj)
    for k, o in enumerate(st.other):
        for s, which in ((o, {ON_JUMP: BEFORE, AT_START: REST_BEFORE, AT_END: REST_AFTER}.get(int(st.flag[k]))),
                         (st.tail if k == m - 1 else -1, REST_AFTER)):
            if s < 0:
                continue
            out = inter(c_lo[k], c_hi[k], c_code[k], side[k], lo[s], hi[s], code[s], np.full(nj, which))
            c_lo[k], c_hi[k], c_code[k], side[k] = (np.asarray(v, dtype=float).ravel() for v in out)
    return c_lo, c_hi, c_code.astype(int), side


@dataclass(frozen=True)
class Vertex:
    """The robot of the box that binds: the limiting torque at its extreme (`sense` +1: its largest value against
    the motor's upper line T+; −1: its smallest against T−), the limiting motor's constants at their worst, every
    other parameter nominal. Its ordinary evaluation gives the guaranteed load.

    moved : (parameter, nominal, vertex value) for every parameter away from its nominal value: "link2.mass" (kg),
        "link2.com" (m), "link2.inertia" (kg·m²), a URDF arm's "body3.com_x", "body3.ixy"..., "ee_mass",
        "base.mass", "base.inertia", "joint1.stall_torque" (N·m), "joint1.no_load_speed" (rad/s).
    """

    robot: Robot
    sense: int
    moved: tuple[tuple[str, float, float], ...]


@dataclass(frozen=True)
class Guaranteed:
    """The guaranteed load of a result over its tolerances (`guaranteed`).

    Attributes
    ----------
    m_load : float
        kg, the largest load every robot of the box carries (0 if some robot of the box cannot follow the path or
        no single load suits them all; inf if nothing counted feels the load).
    nominal : float
        kg, the nominal robot's m_load.
    capacity : Capacity
        The guaranteed capacity: per point and motor column the load every robot of the box admits, the limiting
        column, point and side.
    vertex : Vertex or None
        The binding robot (None where m_load is 0 or inf).
    uncertainty : Uncertainty
        The tolerances.
    """

    m_load: float
    nominal: float
    capacity: Capacity
    vertex: Vertex | None
    uncertainty: Uncertainty

    @property
    def limiting(self) -> Limiting | None:
        return self.capacity.limiting


def check(robot: Robot, task: object, options: Options, uncertainty: Uncertainty) -> None:
    """What `guaranteed` refuses before any evaluation (a config checks it when read): a joint trajectory, a counted
    limit it does not cover, a box outside the physical range."""
    if isinstance(task, JointTrajectory):
        raise ParameterError("uncertainty: the guaranteed load along a joint trajectory is not covered yet; give the "
                             "path as a task")
    other = [p for p in counted_parts(options.resolved(robot).counted) if p not in ("arm", "wheels")]
    if other:
        raise ParameterError("uncertainty: the guaranteed load covers the motor limits only, not yet "
                             f"{' and '.join(other)}; count only the motors (counted = 'arm' or 'arm+wheels')")
    box(robot, uncertainty, arm_layout(robot.n, robot.urdf is None))


def guaranteed(result: Result, uncertainty: Uncertainty) -> Guaranteed:
    """The guaranteed load of `result`'s robot and motion over `uncertainty`: the motor limits (the counted arm
    joints and wheels) for every robot in the box, exactly (the module docstring).

    Raises
    ------
    ParameterError
        A box outside the physical range, a counted limit the guaranteed load does not cover yet (tip-over,
        traction), a joint trajectory, or a motion that reads an inertial parameter.
    """
    options, robot = result.options, result.robot
    check(robot, result.task, options, uncertainty)
    structure = structure_of(robot, result.task, result.redundancy)
    model, fns, lay = get_model(structure), functions(structure), layout(structure)
    bx = box(robot, uncertainty, lay)
    st = states(model, fns, result)
    b = bands(fns, st, bx, lay, options.trial_load, robot.motor_model == "box")
    c_lo, c_hi, code, side = _point_intervals(st, *intervals(b))
    cap = capacity(c_lo, c_hi, code, result.motion.code, options.counted_mask(robot.n), options.trial_load,
                   result.motion.t, result.motion.tip, list(joint_names(robot.n)), jump=st.flag, side=side,
                   end=path_end(result.task))
    vertex = None
    lim = cap.limiting
    if lim is not None and 0 < cap.m_load < np.inf and cap.code[lim.row, lim.column] == OK:
        vertex = _vertex(robot, st, b, bx, lay, lim)
    return Guaranteed(cap.m_load, result.m_load, cap, vertex, uncertainty)


def _state_of(st: States, lim: Limiting) -> int:
    """The state (`States` column) where the limiting column was decided."""
    k = lim.row
    if lim.side in (None, "after"):
        return k
    if lim.side == "rest_after" and st.flag[k] != AT_END:
        return st.tail
    return int(st.other[k])


def _vertex(robot: Robot, st: States, b: Bands, bx: Box, lay: Layout, lim: Limiting) -> Vertex:
    """The binding robot: at the limiting state and motor j, sense = the sign of τ_l (the upper line binds a load
    that pushes the torque up), each body's mass and mass centre where m·g(c) is extreme, the linear entries at
    nominal ± radius by their derivative's sign, motor j's constants at its worst line."""
    s, j = _state_of(st, lim), lim.column
    sense = 1 if b.tau_l[s, j] > 0 else -1
    g_max, d_max, g_min, d_min = (e[s, j] for e in b.extremes)
    p = bx.p.copy()
    for i, mi in enumerate(lay.mass):
        m0, rm = bx.p[mi], bx.radius[mi]
        g, delta = (g_max[i], d_max[i]) if sense > 0 else (g_min[i], d_min[i])
        p[mi] = m0 if g == 0 else m0 + rm if (g > 0) == (sense > 0) else m0 - rm
        for k, dk in zip(lay.com[i], delta, strict=True):
            p[k] = bx.p[k] + dk
    linear = [k for ix in lay.inertia for k in ix] + [EE, BASE_MASS, BASE_INERTIA]
    slopes = np.concatenate([b.raw["d_inertia"][s, j], b.raw["d_other"][s, j]])
    p[linear] = bx.p[linear] + sense * np.sign(slopes) * bx.radius[linear]
    stall, no_load = bx.stall[0].copy(), bx.no_load[0].copy()
    v = b.raw["speeds"][s, j, 0]
    stall[j] = bx.stall[1][j]
    if not (robot.motor_model == "box" and j < robot.n):
        no_load[j] = bx.no_load[1][j] if (v >= 0 if sense > 0 else v <= 0) else bx.no_load[2][j]
    names = joint_names(robot.n)
    moved = [(lay.names[k], float(bx.p[k]), float(p[k])) for k in np.flatnonzero(p != bx.p)]
    for key, nominal, value in (("stall_torque", bx.stall[0][j], stall[j]), ("no_load_speed", bx.no_load[0][j],
                                                                                no_load[j])):
        if value != nominal:
            moved.append((f"{names[j]}.{key}", float(nominal), float(value)))
    return Vertex(robot_at(robot, p, stall, no_load), sense, tuple(moved))


def robot_at(robot: Robot, p: np.ndarray, stall: np.ndarray, no_load: np.ndarray) -> Robot:
    """`robot` with the inertial entries of p (`Robot.parameter_vector`'s order; its geometry entries unchanged)
    and the motor constants given."""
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
    return dataclasses.replace(robot, **changes)
