"""The capacity along a given joint trajectory: Motion (given) -> Torques -> Limits -> Capacity, as for a task path.

A task path's kernels resolve q̇, q̈ from the task (eqs 8–9) and integrate q; here the motion is given, so only the
per-point stage remains: at every point the state (`Model.state_expr`: both Newton–Euler passes, the speeds, the
balance), the limits' load intervals (`LimitSet.intervals`) and the balance outputs, the very expressions the
compiled `point`/`post` kernels are made of (no second dynamics), as one CasADi Function mapped over every point of
every design in one call. The reduction is the task path's (`capacity.capacity`). Nothing is inverted, so no point
is singular; det J_a is reported as 1 and results.json writes it as null. Before its first sample and after its last
the robot stands still in those poses: the two rest states (zero rates) are evaluated in the same call and
intersected into the first and last point's limits, as a task path's (`limits.intersect_function`).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from ..chain.model import Model
from ..chain.structure import get_model, motion_structure
from ..compiled.vectorized import evaluate_columns
from ..errors import ParameterError
from ..limits.limits import AT_END, AT_START, REST_AFTER, REST_BEFORE, intersect_function
from ..model.joint_trajectory import JointTrajectory
from ..model.robot import Robot
from .capacity import capacity, point_flags
from .evaluate import Motion, Options, Result, Torques, _balance, column_details
from .path_limits import path_capacity

VECTORIZE_FROM = 512
"""Points (of every design together) from which the state Function is evaluated by numpy over all of them at once
(`compiled.vectorized`, ~1 µs of Python per instruction, then the arithmetic) instead of CasADi's VM per point."""


def state_function(model: Model) -> ca.Function:
    """(q, qdot, qddot, p, trial_load, stall, no_load[, support]) -> the point outputs of `Model.point` that do not
    come from the task (torques, speeds, tip, c_lo, c_hi, code, the balance) and `slip`, G's sideways velocity."""
    if "motion_point" in model._cache:
        return model._cache["motion_point"]
    qd, qdd = ca.SX.sym("qdot", model.nq), ca.SX.sym("qddot", model.nq)
    trial = ca.SX.sym("trial_load")
    state = model.state_expr(qd, qdd, trial)
    c_lo, c_hi, code = model.limits.intervals(state)
    outs = dict(tau_nl=state.tau_nl, tau_l=state.tau_l, lateral_nl=state.lateral_nl, lateral_l=state.lateral_l,
                speeds=state.speeds, tip=model.geo.tip, c_lo=c_lo, c_hi=c_hi, code=code,
                **model.balance_outputs(state), slip=ca.mtimes(model.jc, qd))
    fn = ca.Function("motion_point", [model.q, qd, qdd, model.params.p, trial, *model.limit_symbols()],
                     list(outs.values()), ["q", "qdot", "qddot", "p", "trial_load", *model.limit_names],
                     list(outs.keys()))
    model._cache["motion_point"] = fn  # one per model, as the model's own Functions
    return fn


def motion_model(robot: Robot) -> Model:
    """The model a joint trajectory of `robot` is evaluated with (`evaluate.motion_structure`)."""
    return get_model(motion_structure(robot))


def _inputs(robot: Robot, options: Options, model: Model) -> list[np.ndarray]:
    return [robot.parameter_vector(), np.array([options.trial_load]), *model.limits.values(robot).values()]


def _check(robot: Robot, motion: JointTrajectory, model: Model, where: str = "") -> None:
    if not isinstance(motion, JointTrajectory):
        raise ParameterError(f"{where}give a JointTrajectory (model.joint_trajectory.from_arrays or "
                             f"io.trajectory.read), got {type(motion).__name__}")
    if motion.q.shape[1] != model.nq:
        raise ParameterError(f"{where}the joint trajectory has {motion.q.shape[1]} columns, the robot {model.nq} "
                             "(x_f, y_f, theta0 and its arm joints)")


def evaluate_motions(robots: Robot | Sequence[Robot], motions: JointTrajectory | Sequence[JointTrajectory],
                     options: Options | Sequence[Options] | None = None, *,
                     names: Sequence[str] | None = None) -> list[Result]:
    """The capacity along each design's joint trajectory (one robot, motion and options each, or one per design;
    the robots of one structure), every point of every design in one call of the state Function
    (`evaluate_many` returns them as a `Batch`)."""
    robot_list = [robots] if isinstance(robots, Robot) else list(robots)
    motion_list = [motions] if isinstance(motions, JointTrajectory) else list(motions)
    option_list = [options or Options()] if options is None or isinstance(options, Options) else list(options)
    designs = max(len(robot_list), len(motion_list), len(option_list))
    for what, items in (("robots", robot_list), ("motions", motion_list), ("options", option_list)):
        if len(items) not in (1, designs) or not items:
            raise ParameterError(f"evaluate_many: {what} gives {len(items)} values for {designs} designs (give one, "
                                 "or one per design)")
    label = list(names) if names is not None else [f"design{i + 1}" for i in range(designs)]

    def pick(items: list, i: int):  # noqa: ANN202
        return items[i if len(items) > 1 else 0]

    structure = motion_structure(robot_list[0])
    model = get_model(structure)
    for i in range(designs):
        r = pick(robot_list, i)
        if motion_structure(r) != structure:
            raise ParameterError(f"evaluate_many: design {i + 1}'s robot has another model structure than design 1's "
                                 "(joints, support layout, arm, motor model); evaluate it in a separate call")
        _check(r, pick(motion_list, i), model, f"design {i + 1}: ")
    resolved = [pick(option_list, i).resolved(pick(robot_list, i)) for i in range(designs)]
    sizes = [pick(motion_list, i).grid for i in range(designs)]
    cols: list[list[np.ndarray]] = []
    for i in range(designs):  # every input as columns, one per point of every design, then its two rests
        mot, m = pick(motion_list, i), sizes[i]
        rest = np.zeros((model.nq, 2))
        per = [np.hstack([mot.q.T, mot.q[[0, -1]].T]), np.hstack([mot.qdot.T, rest]),
               np.hstack([mot.qddot.T, rest])] + [np.repeat(np.atleast_1d(v)[:, None], m + 2, axis=1)
                                                  for v in _inputs(pick(robot_list, i), resolved[i], model)]
        cols.append(per)
    total = sum(sizes) + 2 * designs
    f = state_function(model)
    stacked = [np.hstack([c[k] for c in cols]) for k in range(len(cols[0]))]
    if total >= VECTORIZE_FROM:  # many points: numpy over every point at once, else CasADi's VM per point
        raw = {k: v[:, 0, :].T for k, v in zip(f.name_out(), evaluate_columns(f, stacked, total, model._cache),
                                                strict=True)}
    else:
        raw = {k: np.asarray(v, dtype=float).T for k, v in zip(f.name_out(), f.map(total)(*stacked), strict=True)}
    results, at = [], 0
    for i in range(designs):
        m = sizes[i]
        a = {k: v[at:at + m] for k, v in raw.items()}
        rests = {k: v[at + m:at + m + 2] for k, v in raw.items()}
        at += m + 2
        results.append(_result(label[i], pick(robot_list, i), pick(motion_list, i), resolved[i], model, a, rests))
    return results


def evaluate_motion(robot: Robot, motion: JointTrajectory, options: Options | None = None, *,
                    name: str = "case") -> Result:
    """The maximum allowable load of `robot` along the joint trajectory `motion`, every limit counted as for a task
    path (`Options.counted`)."""
    return evaluate_motions(robot, motion, options, names=[name])[0]


def _with_rests(model: Model, a: dict[str, np.ndarray], rests: dict[str, np.ndarray]
                ) -> tuple[np.ndarray, ...]:
    """c_lo, c_hi, code, jump, side of the motion's points with the rest before the first sample intersected into
    the first point's limits and the rest after the last into the last point's (`limits.intersect_function`)."""
    lims = [a["c_lo"].copy(), a["c_hi"].copy(), a["code"].copy()]
    m, nc = lims[0].shape
    side = np.zeros((m, nc))
    jump = np.zeros(m)
    inter = intersect_function(nc, model.limits.empty_codes)
    for r, (row, flag, code) in enumerate(((0, AT_START, REST_BEFORE), (m - 1, AT_END, REST_AFTER))):
        mine = [v[row] for v in lims] + [side[row]]
        other = [rests[k][r] for k in ("c_lo", "c_hi", "code")] + [np.full(nc, float(code))]
        for v, new in zip([*lims, side], inter(*mine, *other), strict=True):
            v[row] = np.asarray(new, dtype=float).ravel()
        jump[row] = flag
    return (*lims, jump, side)


def _result(name: str, robot: Robot, motion: JointTrajectory, options: Options, model: Model,
            a: dict[str, np.ndarray], rests: dict[str, np.ndarray]) -> Result:
    m = motion.grid
    m_l = options.trial_load
    ones, zeros = np.ones(m), np.zeros(m)
    finite = np.all(np.isfinite(np.hstack([motion.q, motion.qdot, motion.qddot, a["tau_nl"], a["tau_l"]])), axis=1)
    code = point_flags(ones, zeros, finite, singular_tol=options.singular_tol, residual_tol=options.residual_tol)
    mot = Motion(motion.t, motion.q, motion.qdot, motion.qddot, ones, ones, zeros, a["tip"], code)
    ts, wnl = robot.motor_vectors()
    limits = model.limits
    tor = Torques(a["tau_nl"], a["tau_l"] / m_l, a["lateral_nl"].ravel(), a["lateral_l"].ravel() / m_l, a["speeds"],
                  *limits.motor_bounds(ts, wnl, a["speeds"], robot.friction()))
    c_lo, c_hi, c_code, jump, side = _with_rests(model, a, rests)
    cap = capacity(c_lo, c_hi, c_code.astype(int), code, options.counted_mask(limits), m_l, motion.t,
                   a["tip"], list(limits.columns), limits.kinds, column_details(robot, limits.kinds), jump=jump,
                   side=side, reason=limits.describer(robot, motion.q))
    cap = path_capacity(cap, model, robot, motion, motion.t, motion.q, tor.tau_nl, tor.tau_l)
    return Result(name, robot, motion, None, options, mot, tor, cap, _balance(robot, a, m_l))  # type: ignore[arg-type]
