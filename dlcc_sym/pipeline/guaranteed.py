"""The guaranteed load: the largest load every robot within the tolerances (`model.uncertainty`) carries along
the motion, for the counted motors (arm joints and wheels) and tip-over edges, exactly (the traction limit is
refused: the compliant support's normal loads are not affine in the masses).

The motion is kinematic: q, q̇, q̈ do not depend on a mass, a mass centre or an inertia (checked per structure), so
the nominal evaluation's motion is every robot's, and so are the load's own torques and forces (checked in numbers).
Each *row* (a joint torque, a support band's value `limits.TipOver`, `limits.Traction`) is linear in each body's
mass m, first moment m·c and inertia about the joint I + m(|c|²E − ccᵀ) (the regressor form of Newton–Euler; W, Q
about G, the normal loads and wheel forces are sums of the bodies' weights and d'Alembert forces), so a body adds
m·g(c) + ⟨D, I⟩ to a row, g quadratic in c, with g(c0) = ∂row/∂m, ∇g = ∂²row/∂m∂c, ∇²g = ∂³row/∂m∂c² and D =
∂row/∂I: CasADi's derivatives of the model's own expressions (`Model.state_expr`, `LimitSet.bands`), one Function
per structure with every number an input. The end effector, the base's mass and inertia enter linearly (the base's
d'Alembert moment m_base·h_base·a at its exact height). The bodies' parameters are independent, so a row's largest
value over the box is the nominal plus, per body, max over m and c of m·g(c) less its nominal, plus Σ|D|·r_I and
the linear entries' |∂row/∂π|·r: m at an end of its interval (the sign of max g), c where g is largest over its box
(a box-constrained quadratic, solved exactly by enumerating which coordinates sit on a bound: 3 candidates for the
planar link's one coordinate, 27 for a URDF body's three). The smallest value likewise.

The motor lines T+ = T_s(1 − v/w_nl), T− = −T_s(1 + v/w_nl) are worst at the smallest stall torque and no-load
speed where the speed pushes that way (the largest otherwise); joint friction (no tolerance) shifts them exactly,
as the evaluator's (`limits.friction_shift`). The load C then has to satisfy τ_max + C·τ_l <= T+_min and τ_min +
C·τ_l >= T−_max per motor, and a support band's smallest value + C·per_load >= 0: an interval per point and column,
reduced as the nominal's, at both sides of a jump and at the rests. Every bound is attained by one robot of the box
(the *vertex*: the binding row's extreme parameters, the binding motor's worst constants, everything else nominal),
whose ordinary evaluation gives the guaranteed load (to rounding).

How it is computed: each limit's own worst-case bands (`Limit.worst`) in one compiled Function per structure
(`worst_case`); the numpy reduction below (`bands`, `intervals`) is the second implementation, finds the vertex
and serves a URDF arm whose mass centres move (docs/design.md, "The guaranteed load over parameter tolerances").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..chain.model import Model, Structure
from ..chain.structure import get_model, structure_of
from ..compiled import runtime
from ..errors import ParameterError
from ..limits.limits import (
    AFTER,
    AT_END,
    AT_START,
    BEFORE,
    LOAD_TORQUE_EPS,
    OK,
    ON_JUMP,
    REST_AFTER,
    REST_BEFORE,
    LimitSet,
    friction_shift,
    intersect_function,
    motor_lines,
)
from ..limits.motors import joint_names
from ..limits.registry import OVERSPEED
from ..model.joint_trajectory import JointTrajectory
from ..model.robot import Robot
from ..model.uncertainty import Uncertainty
from . import guaranteed_library
from .capacity import Capacity, Limiting, Reason, capacity, reduced_in_c
from .evaluate import Options, Result, column_details, counted_parts, path_end, task_inputs
from .lazy import Lazy, build
from .parameter_box import (
    BASE_INERTIA,
    BASE_MASS,
    EE,
    Box,
    Layout,
    arm_layout,
    box,
    layout,
    linear_entries,
    quadratic_extremes,
    robot_at,
    support_corners,
)
from .worst_case import worst_intervals


@dataclass(frozen=True)
class Functions:
    """A structure's Functions for the guaranteed load, built once (`functions`)."""

    sensitivity: ca.Function
    """(q, qd, qdd, p, trial_load[, support]) -> tau_nl, tau_l, speeds (nj each), the support limits' bands
    (band_value, band_per_load, band_scale: value + C·per_load >= 0 per band, `limits.TipOver`, `limits.Traction`)
    and the derivatives of the rows (the torques, then the bands' values): d_mass (rows x bodies), d_com (∂²/∂m∂c,
    rows x bodies·dc), d2_com (∂³/∂m∂c², rows x bodies·dc²), d_linear (rows x the inertia entries, then the
    end-effector mass, the base's mass and inertia)."""
    band_columns: tuple[int, ...]
    """Per support band its capacity column (`LimitSet.columns`)."""
    moved: tuple[int, ...]
    """The entries of p a tolerance moves (`d_per_load`'s columns)."""
    rates_before: ca.Function
    """(q, t, p, task...) -> qdot, qddot from the left (an acceleration jump's side before)."""
    sides: ca.Function
    """(t, durations) -> the point's second side (`limits.NO_SIDE`...) and (T, 1 where t lies before T)."""
    substep: ca.Function
    """One step of the evaluator's integrator (`guaranteed_library.substep_function`), for the end pose."""
    intersect: ca.Function
    """A point's intervals and another side's intersected (`limits.intersect_function`)."""
    blocks: dict[str, dict[int, ca.Function] | None] = dataclasses.field(default_factory=dict)
    """The compiled block twins by name and size (`guaranteed_library.blocks_of`)."""

    def by_name(self) -> dict[str, ca.Function]:
        return {k: getattr(self, k) for k in guaranteed_library.NAMES}


@lru_cache(maxsize=16)
def functions(structure: Structure) -> Functions:
    """The guaranteed load's Functions of one structure; a `ParameterError` if its motion or a load's own torque or
    force reads an inertial parameter (a custom constraint may read any parameter: then the motion is not
    kinematic)."""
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
    sensitivity, columns = _sensitivity(model, lay, moved)
    return Functions(sensitivity, columns, tuple(moved), _rates_before(model), _sides(model),
                     guaranteed_library.substep_function(model),
                     intersect_function(len(model.limits.columns), model.limits.empty_codes))


def runnable(structure: Structure) -> Functions:
    """`functions(structure)` with its Functions compiled where the library is in the cache (else the virtual
    machine's, the library compiling meanwhile: `guaranteed_library.compiled`)."""
    fns = functions(structure)
    ext = guaranteed_library.compiled(structure, get_model(structure), fns.by_name())
    return fns if ext is None else dataclasses.replace(fns, **{k: ext[k] for k in guaranteed_library.NAMES}, blocks={
        k: guaranteed_library.blocks_of(ext, k) for k in guaranteed_library.NAMES})


def compile_job(structure: Structure) -> None:
    """A background job (`compiled.background`): the compiled library of `structure`'s Functions."""
    guaranteed_library.compile_now(structure, get_model(structure), functions(structure).by_name())


def _sensitivity(model: Model, lay: Layout, moved: list[int]) -> tuple[ca.Function, tuple[int, ...]]:
    trial = ca.SX.sym("trial_load")
    state = model.state_expr(model.qd, model.qdd, trial)
    p = model.params.p
    # the load bands of the limits besides the motors' (a gate, such as a joint's range, reads the motion alone)
    support = [b for lim, b in model.limits.bands(state)
               if lim.name not in ("motor", "speed") and b.per_load is not None]
    for b in support:
        assert b.upper is None and b.lower.is_zero(), "a support band is value + C·per_load >= 0"
    # the load's own torques and forces are kinematic (the load at the tool; tau_l = tau(m_ee + m_l) − tau(m_ee)
    # reads the masses only in terms that cancel): checked in numbers at every state (`bands`)
    per_load = ca.vertcat(state.tau_l, *[b.per_load for b in support])
    rows = ca.vertcat(state.tau_nl, *[b.value for b in support])
    jac = ca.jacobian(rows, p)
    d_com, d2_com = [], []
    for i, com in enumerate(lay.com):
        c = ca.vertcat(*[p[k] for k in com])
        first = ca.jacobian(jac[:, lay.mass[i]], c)
        d_com.append(first)
        d2_com += [ca.jacobian(first[:, a], c) for a in range(len(com))]
    linear = [k for ix in lay.inertia for k in ix] + [EE, BASE_MASS, BASE_INERTIA]
    outs = dict(tau_nl=state.tau_nl, tau_l=state.tau_l, speeds=state.speeds,
                band_value=ca.vertcat(*[b.value for b in support]),
                band_per_load=ca.vertcat(*[b.per_load for b in support]),
                band_scale=ca.vertcat(*[b.scale for b in support]),
                d_mass=jac[:, list(lay.mass)], d_com=ca.horzcat(*d_com), d2_com=ca.horzcat(*d2_com),
                d_linear=jac[:, linear], d_per_load=ca.jacobian(per_load, ca.vertcat(*[p[i] for i in moved])))
    # the inputs of the limits besides the motors' (theirs are the box's own), as the limit set declares them
    extra = list(dict.fromkeys(name for lim in model.limits.limits if lim.name not in ("motor", "speed")
                               for name in lim.inputs(model.n)))
    ins = [model.q, model.qd, model.qdd, p, trial, *(model.limit_inputs[k] for k in extra)]
    names = ["q", "qd", "qdd", "p", "trial_load", *extra]
    return (ca.Function("sensitivity", ins, [ca.densify(v) for v in outs.values()], names, list(outs)),
            tuple(b.column for b in support))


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
class States:
    """The motion states the limits are checked in: each grid point (side after), then each point's second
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
    ins = task_inputs(task)
    ref = [ins[k] for k in fns.rates_before.name_in()[3:]]  # the task's inputs (q, t, p first)
    p = robot.parameter_vector()
    flag, total, tail = (v.ravel() for v in guaranteed_library.call(fns.sides, m, [motion.t], [ins["durations"]],
                                                                     fns.blocks.get("sides")))
    flagged = np.flatnonzero(flag != 0)
    jump = flag[flagged] == ON_JUMP
    # the second sides: the rates before a jump (one mapped call), the robot at rest at t = 0 and T
    qd2, qdd2 = np.zeros((nq, flagged.size)), np.zeros((nq, flagged.size))
    if jump.any():
        ks = flagged[jump]
        qd2[:, jump], qdd2[:, jump] = guaranteed_library.call(fns.rates_before, ks.size, [motion.q[ks].T, motion.t[ks]],
                                                              [p, *ref])
    q, qd, qdd = [motion.q.T, motion.q[flagged].T], [motion.qdot.T, qd2], [motion.qddot.T, qdd2]
    other = np.full(m, -1)
    other[flagged] = m + np.arange(flagged.size)
    at = m + flagged.size
    end = -1
    if tail[-1]:  # the end pose q(T): the evaluator's integration again, one more interval (`Model.trajectory`)
        last = None if m < 2 else (motion.q[m - 1], motion.qdot[m - 2], motion.qddot[m - 2])
        q.append(guaranteed_library.end_pose(fns.substep, model.substeps(m), motion.q[0], motion.t, total[-1], p,
                                             ref, fns.blocks.get("substep"), last))
        qd.append(np.zeros((nq, 1)))
        qdd.append(np.zeros((nq, 1)))
        end = at
    return States(np.hstack(q), np.hstack(qd), np.hstack(qdd), flag, other, end)


@dataclass(frozen=True)
class Bands:
    """Per state (rows of every array): each row's (the torques, then the support bands' values) largest and
    smallest value over the box, the motors' lines at their worst and the speed gate, the Function's raw outputs,
    and per row and body `quadratic_extremes`' (g_max, δ_max, g_min, δ_min)."""

    row_max: np.ndarray
    row_min: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    overspeed: np.ndarray
    raw: dict[str, np.ndarray]
    extremes: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def bands(fns: Functions, st: States, bx: Box, lay: Layout, trial_load: float, box_model: bool,
          extra: list[np.ndarray], friction: tuple[np.ndarray, np.ndarray] | None = None) -> Bands:
    """The torques', the support bands' and the motor lines' extremes over the box in every state; `extra` the
    numbers of the sensitivity's inputs after the trial load (the other limits' inputs); `friction` the arm
    joints' (damping, Coulomb friction), `Robot.friction`: their lines less the friction torque at each state's
    joint rate, as the evaluator's (`limits.friction_shift`, the worse sign at rest)."""
    count = st.q.shape[1]
    same = [bx.p, trial_load, *extra]
    raw = {}
    for name, a in zip(fns.sensitivity.name_out(),
                       guaranteed_library.call(fns.sensitivity, count, [st.q, st.qd, st.qdd], same), strict=True):
        raw[name] = a.reshape(a.shape[0], count, a.shape[1] // count).transpose(1, 0, 2)  # (state, row, k)
    rows = np.concatenate([raw["tau_nl"][..., 0], raw["band_value"][..., 0]], axis=1)
    per_load = np.concatenate([raw["tau_l"][..., 0], raw["band_per_load"][..., 0]], axis=1)
    drift = np.abs(raw["d_per_load"]) @ bx.radius[list(fns.moved)]
    if not np.all(drift <= 1e-9 * (np.abs(per_load) + np.abs(rows)).max(axis=0, initial=1e-300)):  # rounding
        raise ParameterError("uncertainty: a load's torque or force moves with an inertial parameter here: the "
                             "guaranteed load needs it kinematic")
    v = raw["speeds"][..., 0]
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
    lin = np.abs(raw["d_linear"]) @ bx.radius[linear_entries(lay)]
    ts, w_lo, w_hi = bx.stall[1], bx.no_load[1], bx.no_load[2]
    upper = motor_lines(ts, np.where(v >= 0, w_lo, w_hi), v)[1]
    lower = motor_lines(ts, np.where(v <= 0, w_lo, w_hi), v)[0]
    if box_model:
        n = ts.size - 2
        lower[:, :n], upper[:, :n] = -ts[:n], ts[:n] + 0 * v[:, :n]
    if friction is not None:  # kinematic: d, f have no tolerance and q̇ is every robot's, so the shift is exact
        n = ts.size - 2
        f_lo, f_up = friction_shift(friction[0], friction[1], v[:, :n])
        lower[:, :n] -= f_lo
        upper[:, :n] -= f_up
    return Bands(rows + up.sum(axis=-1) + lin, rows - down.sum(axis=-1) - lin, upper, lower, np.abs(v) > w_lo,
                 raw, extremes)


def _one_sided(value: np.ndarray, per_load: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[lo, hi] of C >= 0 with value + C·per_load >= 0 (`limits._band_interval`'s cases; lo > hi: empty)."""
    loaded = np.abs(per_load) > LOAD_TORQUE_EPS * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        end = -value / per_load
    hi = np.where(loaded, np.where(per_load < 0, end, np.inf), np.where(value >= 0, np.inf, -np.inf))
    lo = np.where(loaded, np.where(per_load > 0, np.maximum(end, 0), 0.0), 0.0)
    return lo, hi


def intervals(b: Bands, fns: Functions, bx: Box, empty_codes: tuple[int, ...]
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per state and column the loads C >= 0 (in trial loads) every robot of the box admits, [c_lo, c_hi], and the
    reason code: for a motor τ_max + C·τ_l <= T+ and τ_min + C·τ_l >= T−, for a support band its smallest value
    + C·per_load >= 0, a column the intersection of its bands."""
    nj = b.upper.shape[1]
    tau_l = b.raw["tau_l"][..., 0]
    lo_a, hi_a = _one_sided(b.upper - b.row_max[:, :nj], -tau_l, bx.stall[1])
    lo_b, hi_b = _one_sided(b.row_min[:, :nj] - b.lower, tau_l, bx.stall[1])
    lo, hi = np.maximum(lo_a, lo_b), np.minimum(hi_a, hi_b)
    count, ncol = lo.shape[0], len(empty_codes)
    c_lo, c_hi = np.zeros((count, ncol)), np.full((count, ncol), np.inf)
    c_lo[:, :nj], c_hi[:, :nj] = lo, hi
    band_lo, band_hi = _one_sided(b.row_min[:, nj:], b.raw["band_per_load"][..., 0], b.raw["band_scale"][..., 0])
    for k, j in enumerate(fns.band_columns):
        c_lo[:, j], c_hi[:, j] = np.maximum(c_lo[:, j], band_lo[:, k]), np.minimum(c_hi[:, j], band_hi[:, k])
    empty = ~(c_lo <= c_hi)
    code = np.where(empty, np.array(empty_codes), OK)
    code[:, :nj] = np.where(b.overspeed, OVERSPEED, code[:, :nj])
    bad = code != OK
    return np.where(bad, np.inf, c_lo), np.where(bad, 0.0, c_hi), code


def _point_intervals(fns: Functions, st: States, lo: np.ndarray, hi: np.ndarray, code: np.ndarray,
                     empty_codes: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each grid point's intervals intersected with its second side's and, at the last point, the rest in q(T)
    (`limits.intersect_function`, as the evaluator does), with the side that decided."""
    m, nj = st.flag.size, lo.shape[1]
    c_lo, c_hi, c_code = lo[:m].copy(), hi[:m].copy(), code[:m].copy()
    side = np.where(st.flag[:, None] == ON_JUMP, AFTER, 0) * np.ones((1, nj))
    which = {ON_JUMP: BEFORE, AT_START: REST_BEFORE, AT_END: REST_AFTER}
    ks = np.flatnonzero(st.other >= 0)
    passes = [(ks, st.other[ks], [which.get(int(st.flag[k])) for k in ks])]
    if st.tail >= 0:
        passes.append((np.array([m - 1]), np.array([st.tail]), [REST_AFTER]))
    for rows, others, codes in passes:  # a point's second side first, then the last point's rest in q(T)
        if rows.size == 0:
            continue
        out = guaranteed_library.call(fns.intersect, rows.size, [
            c_lo[rows].T, c_hi[rows].T, c_code[rows].T, side[rows].T, lo[others].T, hi[others].T, code[others].T,
            np.repeat(np.array(codes, dtype=float)[None, :], nj, axis=0)], [], fns.blocks.get("intersect"))
        c_lo[rows], c_hi[rows], c_code[rows], side[rows] = (v.T for v in out)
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
class Guaranteed(Lazy):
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
        The binding robot (None where m_load is 0 or inf), found when first read (`lazy`).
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
    """What `guaranteed` refuses before any evaluation (a config checks it when read): a joint trajectory, the
    traction limit, a box outside the physical range."""
    _checked_box(robot, task, options, uncertainty, arm_layout(robot.n, robot.urdf is None))


_boxes: dict[tuple[int, ...], tuple] = {}


def _checked_box(robot: Robot, task: object, options: Options, uncertainty: Uncertainty, lay: Layout
                 ) -> tuple[Box, list[tuple[np.ndarray, dict[str, float]]]]:
    """`check`, then the box and the support's corners; kept for the last few argument objects (frozen: the same
    objects give the same answer, the objects kept alive so that their ids stay theirs)."""
    key = (id(robot), id(task), id(options), id(uncertainty), id(lay))
    hit = _boxes.get(key)
    if hit is None:
        if isinstance(task, JointTrajectory):
            raise ParameterError("uncertainty: the guaranteed load along a joint trajectory is not covered yet; give "
                                 "the path as a task")
        if "traction" in counted_parts(options.resolved(robot).counted):
            raise ParameterError("uncertainty: the guaranteed load does not cover the traction limit yet (its normal "
                                 "loads come from the compliant support's contact sets, not affine in the masses); "
                                 "count the motors and tipover only (e.g. counted = 'arm+wheels+tipover')")
        hit = ((robot, task, options, uncertainty, lay), (box(robot, uncertainty, lay), support_corners(robot,
                                                                                                  uncertainty)))
        if len(_boxes) >= 16:
            _boxes.pop(next(iter(_boxes)))
        _boxes[key] = hit
    return hit[1]


def guaranteed(result: Result, uncertainty: Uncertainty) -> Guaranteed:
    """The guaranteed load of `result`'s robot and motion over `uncertainty`: every counted limit (the motors, the
    tip-over edges) for every robot in the box, exactly (the module docstring).

    Raises
    ------
    ParameterError
        A box outside the physical range, a joint trajectory, or a motion that reads an inertial parameter.
    """
    options, robot = result.options, result.robot
    structure = structure_of(robot, result.task, result.redundancy)
    model, fns, lay = get_model(structure), runnable(structure), layout(structure)
    bx, corners = _checked_box(robot, result.task, options, uncertainty, lay)
    limits = model.limits
    counted = options.counted_mask(limits)
    nj = robot.n + 2
    # the joints' ranges read the motion alone, the same for every robot of the box (the masses do not move it):
    # their columns are the nominal result's
    kinematic = limits.always
    if any(p.counted.any() for p in result.capacity.paths):
        raise ParameterError("uncertainty: the guaranteed load does not cover the continuous torque (a whole-path "
                             "limit) yet; remove motors.*.continuous_torque or the [uncertainty] table")
    st = states(model, fns, result)
    values = limits.values(robot)
    com = bool(bx.radius[[k for c in lay.com for k in c]].any())
    if com and lay.dc != 1:  # a URDF body's moving mass centre: the 27 patterns' solves in numpy, every state
        uncovered = [limits.columns[j] for j in np.flatnonzero(counted)
                     if j >= nj and j not in fns.band_columns and not kinematic[j]]
        if uncovered:  # a limit without affine bands (never ignored: its columns would admit every load)
            raise ParameterError(f"uncertainty: the guaranteed load does not cover {', '.join(uncovered)} yet; "
                                 "leave its limit out of counted")
        per = _per_corner(fns, st, bx, lay, result, corners, values, limits)
        lo, hi, codes = _across(per, limits.empty_codes)
    else:  # every limit's worst case in one Function (`worst_case`)
        lo, hi, codes = worst_intervals(structure, model, (st.q, st.qd, st.qdd), bx, values, options.trial_load,
                                        uncertainty, com, counted)
    c_lo, c_hi, code, side = _point_intervals(fns, st, lo, hi, codes, limits.empty_codes)
    own = result.capacity.code[:, kinematic]
    code[:, kinematic] = own
    if result.capacity.sides is not None:  # and where they were decided (a joint out of its range at rest after T)
        side[:, kinematic] = result.capacity.sides[:, kinematic]
    c_lo[:, kinematic], c_hi[:, kinematic] = np.where(own == OK, 0.0, np.inf), np.where(own == OK, np.inf, 0.0)
    cap = _capacity(structure, result, c_lo, c_hi, code, side, st.flag, counted, limits,
                    _reasons(limits, robot, result, st))

    def vertex() -> Vertex | None:
        lim = cap.limiting
        if lim is None or not (0 < cap.m_load < np.inf) or cap.code[lim.row, lim.column] != OK:
            return None
        s = _state_of(st, lim)  # the binding state's bands per corner (numpy, one state): which corner, which robot
        one = dataclasses.replace(st, q=st.q[:, [s]], qd=st.qd[:, [s]], qdd=st.qdd[:, [s]])
        per = _per_corner(fns, one, bx, lay, result, corners, values, limits)
        at = min(range(len(per)), key=lambda i: per[i][2][0, lim.column] if per[i][3][0, lim.column] == OK else np.inf)
        return _vertex(robot, 0, per[at][0], fns, bx, lay, lim, corners[at][1])

    return build(Guaranteed, dict(m_load=cap.m_load, nominal=result.m_load, capacity=cap, uncertainty=uncertainty),
                 dict(vertex=vertex))


def _capacity(structure: Structure, result: Result, c_lo: np.ndarray, c_hi: np.ndarray, code: np.ndarray,
              side: np.ndarray, flag: np.ndarray, counted: np.ndarray, limits: LimitSet, reason: Reason) -> Capacity:
    """The capacity of the per-point intervals: by the evaluator's C reduction where its library is loaded."""
    motion, opts, fn, details = result.motion, result.options, runtime.loaded(structure), column_details(
        result.robot, limits.kinds)
    if fn is None:
        return capacity(c_lo, c_hi, code, motion.code, counted, opts.trial_load, motion.t, motion.tip,
                        list(limits.columns), limits.kinds, details, jump=flag, side=side, end=path_end(result.task),
                        reason=reason)
    return reduced_in_c(fn, motion, result.torques, c_lo, c_hi, code, side, flag, counted, opts, limits.columns,
                        limits.kinds, details, path_end(result.task), reason)


def _per_corner(fns: Functions, st: States, bx: Box, lay: Layout, result: Result,
                corners: list[tuple[np.ndarray, dict[str, float]]], values: dict[str, np.ndarray], limits: LimitSet
                ) -> list[tuple[Bands, np.ndarray, np.ndarray, np.ndarray]]:
    """Per corner of the support's numbers, the states' bands and intervals by the sensitivities in numpy."""
    per = []
    for vec, _ in corners:  # the sensitivity's inputs after the trial load: the other limits', the corner's support
        extra = [vec if name == "support" else values[name] for name in fns.sensitivity.name_in()[5:]]
        b = bands(fns, st, bx, lay, result.options.trial_load, limits.box, extra, result.robot.friction())
        per.append((b, *intervals(b, fns, bx, limits.empty_codes)))
    return per


def _reasons(limits: LimitSet, robot: Robot, result: Result, st: States) -> Reason:
    """The reasons' texts as the nominal's (`LimitSet.describer`), q(T) the states' own past the grid."""
    rests = None if st.tail < 0 else (lambda: st.q[:, st.tail][None, :])
    return limits.describer(robot, result.motion.q, rests)


def _across(per: list[tuple[Bands, np.ndarray, np.ndarray, np.ndarray]], empty_codes: tuple[int, ...]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The loads every corner of the support's numbers admits: the intersection of their intervals (each corner's
    first bad code where one is bad, the column's empty code where they do not overlap)."""
    lo = np.max([p[1] for p in per], axis=0)
    hi = np.min([p[2] for p in per], axis=0)
    code = np.full(lo.shape, OK)
    for p in reversed(per):  # the first corner's bad code last: it wins
        code = np.where(p[3] != OK, p[3], code)
    code = np.where((code == OK) & ~(lo <= hi), np.array(empty_codes), code)
    bad = code != OK
    return np.where(bad, np.inf, lo), np.where(bad, 0.0, hi), code


def _state_of(st: States, lim: Limiting) -> int:
    """The state (`States` column) where the limiting column was decided."""
    k = lim.row
    if lim.side in (None, "after"):
        return k
    if lim.side == "rest_after" and st.flag[k] != AT_END:
        return st.tail
    return int(st.other[k])


def _vertex(robot: Robot, s: int, b: Bands, fns: Functions, bx: Box, lay: Layout, lim: Limiting,
            support: dict[str, float]) -> Vertex:
    """The binding robot. At the limiting state and column: a motor's torque (row j) at its largest against T+
    where τ_l > 0 (sense +1), else at its smallest against T−, the motor's constants on that worst line; a support
    column's binding band (the one of the smallest hi) at its smallest value (sense −1). Each body's mass and mass
    centre where m·g(c) is extreme, the linear entries at nominal ± radius by their derivative's sign; `s` the
    limiting state's index in `b`."""
    j = lim.column
    nj = robot.n + 2
    if j < nj:
        row, sense = j, 1 if b.raw["tau_l"][s, j, 0] > 0 else -1
    else:
        ks = [k for k, col in enumerate(fns.band_columns) if col == j]
        his = _one_sided(b.row_min[s, nj:], b.raw["band_per_load"][s, :, 0], b.raw["band_scale"][s, :, 0])[1]
        row, sense = nj + min(ks, key=lambda k: his[k]), -1
    g_max, d_max, g_min, d_min = (e[s, row] for e in b.extremes)
    p = bx.p.copy()
    for i, mi in enumerate(lay.mass):
        m0, rm = bx.p[mi], bx.radius[mi]
        g, delta = (g_max[i], d_max[i]) if sense > 0 else (g_min[i], d_min[i])
        p[mi] = m0 if g == 0 else m0 + rm if (g > 0) == (sense > 0) else m0 - rm
        for k, dk in zip(lay.com[i], delta, strict=True):
            p[k] = bx.p[k] + dk
    linear = linear_entries(lay)
    p[linear] = bx.p[linear] + sense * np.sign(b.raw["d_linear"][s, row]) * bx.radius[linear]
    stall, no_load = bx.stall[0].copy(), bx.no_load[0].copy()
    if j < nj:
        v = b.raw["speeds"][s, j, 0]
        stall[j] = bx.stall[1][j]
        if not (robot.motor_model == "box" and j < robot.n):
            no_load[j] = bx.no_load[1][j] if (v >= 0 if sense > 0 else v <= 0) else bx.no_load[2][j]
    names = joint_names(robot.n)
    moved = [(lay.names[k], float(bx.p[k]), float(p[k])) for k in np.flatnonzero(p != bx.p)]
    for jj in np.flatnonzero((stall != bx.stall[0]) | (no_load != bx.no_load[0])):
        for key, nominal, value in (("stall_torque", bx.stall[0][jj], stall[jj]),
                                    ("no_load_speed", bx.no_load[0][jj], no_load[jj])):
            if value != nominal:
                moved.append((f"{names[jj]}.{key}", float(nominal), float(value)))
    for key, value in support.items():  # the corner of the support's numbers that binds
        moved.append((f"support.{key}", float(getattr(robot.support, key)), float(value)))
    return Vertex(robot_at(robot, p, stall, no_load, support), sense, tuple(moved))
