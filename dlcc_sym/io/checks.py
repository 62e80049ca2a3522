"""The checks of a config's Case that need the model (`validate`): every waypoint is reachable, the start
configuration exists (or the given one meets the task) and is not singular; each problem a `ConfigError` naming the
waypoint or key at fault. `start_in_ranges` is `dlcc check`'s check that the start is inside the joints' ranges
(`dlcc run` evaluates such a start and reports its points unrealizable). `describe` is `dlcc check`'s summary of a
checked case."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..chain.model import Model
from ..chain.structure import get_model, motion_structure, range_bounds, structure_of
from ..errors import ConfigError, DlccError
from ..model.joint_trajectory import JointTrajectory, arm_names
from ..model.redundancy import BasePosition, Custom
from ..model.support import Support
from ..pipeline.evaluate import Case, singular_start
from ..pipeline.start_pose import gauss_newton, kinematics_at, seed_configuration, start_pose
from .constraints import ParsedExpression
from .tables import errors_at


@dataclass(frozen=True)
class Checked:
    """What `validate` found: the model, the start configuration and its singularity measure."""

    model: Model
    q0: np.ndarray
    det_ratio: float


def _unit(angular: bool, value: float) -> str:
    return f"{value:.4g} rad ({math.degrees(value):.4g} deg)" if angular else f"{value:.4g} m"


def _base_position_reach(case: Case, i: int, x: np.ndarray) -> None:
    """Geometric check when F is prescribed: the tip must lie in the annulus the arm sweeps about F."""
    labels = ("x_e", "y_e") + case.redundancy.labels(case.robot.n)
    d = math.hypot(x[0] - x[labels.index("x_f")], x[1] - x[labels.index("y_f")])
    lengths = [link.length for link in case.robot.links]
    reach = sum(lengths)
    inner = max(0.0, 2 * max(lengths) - reach)
    tol = 1e-9 * max(reach, 1.0)
    where = f"trajectory.waypoints[{i}]: unreachable: the end effector is {d:.4g} m from F"
    if d > reach + tol:
        raise ConfigError(f"{where} but the arm reaches {reach:.4g} m ({d - reach:.4g} m too far)")
    if d < inner - tol:
        raise ConfigError(f"{where} but the arm cannot fold closer than {inner:.4g} m ({inner - d:.4g} m too close)")


def closest_miss(model: Model, p: np.ndarray, x: np.ndarray, *, tol: float = 1e-10) -> np.ndarray | None:
    """h(q) − x for the closest configuration found to task vector x over all joints (theta0 free), or None if x
    is reached (within tol).

    Damped Gauss–Newton with minimum-norm steps from several headings and elbow spreads, for the waypoints after the
    start, where the heading is not known before the path is integrated.
    """
    best: np.ndarray | None = None
    for heading in np.arange(8) * (math.pi / 4):
        for spread in (1.0, -1.0, 2.0, -2.0):
            q = seed_configuration(model, p, x, heading, spread)
            for res, jac in gauss_newton(model, p, x, q, range(model.nq), iterations=60):
                if not (np.all(np.isfinite(res)) and np.all(np.isfinite(jac))):
                    break
                if np.max(np.abs(res)) < tol:
                    return None
                if best is None or np.linalg.norm(res) < np.linalg.norm(best):
                    best = res
    return best if best is not None else np.full(model.nx, np.inf)


def _constraint_key(case: Case, row: int) -> str:
    """The config key of the constraint that gives task row `row` (the first rows are the tool point's)."""
    n = case.robot.n
    constraints = case.redundancy.constraints
    first = case.robot.tool_coordinates
    for i, c in enumerate(constraints):
        if row < first + c.size(n):
            key = f"redundancy[{i}]" if len(constraints) > 1 else "redundancy"
            return f"{key}.expression" if isinstance(c, Custom) else key
        first += c.size(n)
    return "redundancy"


def _not_finite(case: Case, model: Model, p: np.ndarray, x: np.ndarray, i: int) -> None:
    """Raise the ConfigError for a task function that is not finite (it overflows, or is undefined) at waypoint
    i's first trial configuration, naming the constraint's key: an overflow is not a distance."""
    out = kinematics_at(model, seed_configuration(model, p, x, 0.0, 1.0), p)
    values, jac = out["task"].ravel(), out["ja"][: model.nx]
    bad = [j for j in range(model.nx) if not (np.isfinite(values[j]) and np.all(np.isfinite(jac[j])))] or [2]
    j = bad[0]
    label = model.task_labels[j]
    parsed = next((c.function.parsed for c in case.redundancy.constraints if isinstance(c, Custom)
                   and isinstance(c.function, ParsedExpression) and label in c.names), None)
    shown = f" '{parsed.text}'" if parsed is not None else ""
    raise ConfigError(f"{_constraint_key(case, j)}:{shown} is not finite near trajectory.waypoints[{i}] ({label} = "
                      f"{values[j]:.4g}, its derivative {', '.join(f'{d:.4g}' for d in jac[j] if not np.isfinite(d))}"
                      "): it overflows or is undefined there; rewrite it")


def validate(case: Case) -> Checked:
    """Check what needs the model: every waypoint is reachable, the start configuration exists (or the given q0
    meets the task) and J_a is not singular there. Raises ConfigError at the waypoint or key at fault."""
    if isinstance(case.task, JointTrajectory):  # checked when read: names, samples, the no-slip constraint
        return Checked(get_model(motion_structure(case.robot)), case.task.q[0].copy(), 1.0)
    with errors_at("redundancy"):
        model = get_model(structure_of(case.robot, case.task, case.redundancy))
    p = case.robot.parameter_vector()
    prescribed_f = any(isinstance(c, BasePosition) for c in case.redundancy.constraints)
    only_f = all(isinstance(c, BasePosition) for c in case.redundancy.constraints)
    for i, w in enumerate(case.task.waypoints):  # the start too: the first unreachable waypoint is named
        x = np.asarray(w, dtype=float)
        if prescribed_f and case.robot.urdf is None:
            _base_position_reach(case, i, x)
        if only_f:
            continue
        miss = closest_miss(model, p, x)
        if miss is not None and not np.all(np.isfinite(miss)):
            _not_finite(case, model, p, x, i)
        if miss is not None:
            largest = np.max(np.abs(miss))
            # the main misses only (least squares spreads a small share of the error onto the other variables),
            # in the order of the task vector
            parts = [f"{model.task_labels[j]} by {_unit(model.task_angular[j], abs(miss[j]))}"
                     for j in range(model.nx) if not abs(miss[j]) < 0.01 * largest]
            raise ConfigError(f"trajectory.waypoints[{i}]: unreachable: the closest configuration found misses "
                              + ", ".join(parts))
    where = "trajectory.q0" if case.task.q0 is not None else "trajectory.waypoints[0]"
    try:
        start = start_pose(model, p, case.task, ranges=range_bounds(model, case.robot))
    except DlccError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except np.linalg.LinAlgError as exc:
        raise ConfigError(f"{where}: the start configuration solve failed ({exc}); an expression may be undefined "
                          "there") from None
    ratio = start.det_ratio
    if not ratio >= case.options.singular_tol:
        raise ConfigError(f"{where}: {singular_start(ratio, case.options.singular_tol, 'options.singular_tol')}")
    return Checked(model, start.q0, ratio)


def start_in_ranges(case: Case, checked: Checked) -> None:
    """Raise ConfigError, one line, at the first arm joint whose start position (`checked.q0`) is outside its range
    (`Robot.ranges`), naming the joint, its range and the keys to change (the range, or the start)."""
    robot = case.robot
    ranges = robot.ranges()
    names = arm_names(robot)
    for k in range(1, robot.n + 1):  # q = (x_f, y_f, theta0, q_1..q_n): joint k is q[2 + k]
        lo, hi = ranges[k - 1]
        value = float(checked.q0[2 + k])
        if lo <= value <= hi:
            continue
        if isinstance(case.task, JointTrajectory):
            where, start = f"trajectory.file ({case.task.source})", "the motion's first sample"
        else:
            where = "trajectory.q0" if case.task.q0 is not None else "trajectory.waypoints[0]"
            start = "trajectory.q0" if robot.urdf is not None else "trajectory.q0 or trajectory.elbow"
        if robot.urdf is None:
            at, span = f"{math.degrees(value):.4g} deg", f"[{math.degrees(lo):.4g}, {math.degrees(hi):.4g}] deg"
            key = f"arm.links[{k - 1}].range_deg (or range, rad)"
        else:
            unit = "m" if robot.urdf.chain.joints[k - 1].prismatic else "rad"
            at, span = f"{value:.4g} {unit}", f"[{lo:.4g}, {hi:.4g}] {unit}"
            key = f"arm.ranges.{names[k - 1]} (or the URDF's <limit>)"
        raise ConfigError(f"{where}: the start configuration has joint {k} ({names[k - 1]}) at {at}, outside its "
                          f"range {span}: widen {key}, or change the start ({start})")


NOISE = 1e-12
"""Relative size below which a solved start coordinate is rounding noise and shown as 0 (the Gauss–Newton solve
stops at ~1e-16 of the arm's reach)."""


def _denoise(value: float, scale: float) -> float:
    """0.0 for a value that is rounding noise at `scale` (m or rad), else the value."""
    return 0.0 if abs(value) < NOISE * scale else float(value)


def describe_motion(case: Case) -> str:
    """`describe` for a joint trajectory: where it comes from, its grid, how its rates were found, the slip."""
    task, robot = case.task, case.robot
    assert isinstance(task, JointTrajectory)
    arm = f"{robot.n}-link arm" if robot.urdf is None else \
        f"{robot.n}-joint URDF arm {Path(robot.urdf.path).name} ({robot.urdf.base_link} to {robot.urdf.tool_link})"
    moved = "" if task.moved is None else f"; projected onto the no-slip constraint: F moved by {task.moved:.3g} m"
    return (f"{case.name}: {case.title}\n  {arm}, joint trajectory {task.source}\n"
            f"  {task.grid} points from t = {task.t[0]:g} to {task.t[-1]:g} s; rates: {task.interpolation}\n"
            f"  largest sideways velocity of G: {task.slip:.3g} m/s at t = {task.slip_t:g} s{moved}")


def describe(case: Case, checked: Checked) -> str:
    """A few lines on what a config describes and where it starts, for `dlcc check`."""
    task, robot, model = case.task, case.robot, checked.model
    if isinstance(task, JointTrajectory):
        return describe_motion(case)
    segs = task.segments
    arm = f"{robot.n}-link arm" if robot.urdf is None else \
        f"{robot.n}-joint URDF arm {Path(robot.urdf.path).name} ({robot.urdf.base_link} to {robot.urdf.tool_link})"
    head = (f"{case.name}: {case.title}\n"
            f"  {arm} (reach {robot.reach:.4g} m), redundancy {case.redundancy.name}, "
            f"task ({', '.join(model.task_labels)})\n"
            f"  {len(task.waypoints)} waypoints, {segs} segment{'s' if segs > 1 else ''}, {task.duration:g} s, "
            f"time law {task.time_law}, {task.grid} grid points")
    names = ["x_f", "y_f", *(f"theta{i}" for i in range(robot.n + 1))]
    q0 = [_denoise(v, robot.reach if i < 2 else 1.0) for i, v in enumerate(checked.q0)]
    start = ", ".join(f"{k} = {v:.4g} m" if i < 2 else f"{k} = {math.degrees(v):.4g} deg"
                      for i, (k, v) in enumerate(zip(names, q0, strict=True)))
    lines = [head, f"  start configuration: {start}", f"  |det J_a| / row norms at the start: {checked.det_ratio:.3g}"]
    if robot.support is not None:
        lines.append(_describe_support(robot.support))
    return "\n".join(lines)


def _describe_support(support: Support) -> str:
    """The support polygon in one line, and what a contact point that is not one of its corners does."""
    text = (f"  support: {len(support.points)} contact points, a polygon of {len(support.edges)} edges, margin "
            f"{support.margin:g} m" + ("" if support.mu is None else f", mu {support.mu:g}"))
    inner = support.interior
    if inner:
        which = ", ".join(f"base.support.points[{i}]" for i in inner)
        text += (f"; {which} {'is' if len(inner) == 1 else 'are'} not a corner of the polygon: no effect on "
                 "tip-over" + ("" if support.mu is None else ", a caster of the traction model (a contact on "
                               "its own spring)"))
    return text
