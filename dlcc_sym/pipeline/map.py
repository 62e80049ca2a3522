"""Payload maps: the capacity over a grid of tool positions, each cell at the best pose found over the arm's
redundancy, the robot held still (or starting to accelerate its tool), with the binding limit per cell.

The base stands still with G at the origin, heading 0 (the map's frame is the base frame: x forward, y left, z up).
A planar arm's cells lie in its plane; a URDF arm's on a horizontal plane at a height, or on the vertical plane
through the base along its heading (y = 0).

The search over the redundancy (docs/maps.md): `samples` arm configurations drawn uniformly within the joint
ranges (seeded), their tool points by forward kinematics; for each cell the `candidates` samples whose tool lies
nearest its centre, each moved onto the centre by damped Gauss–Newton on the tool point (minimum-norm steps in the
arm's joints, kept inside their ranges); the cell's value is the largest capacity among the poses that reach it
(1e-12 m). The value is a capacity the robot has at that pose, so a lower bound of the best over every pose; more
samples or candidates raise it towards the best. A cell no candidate reaches is unreachable. No collision check.

At each pose the state is the robot at rest (q̇ = 0), with q̈ = 0 (held still: the load meets gravity alone) or,
for a dynamic map, q̈ = J_a⁻¹ [a; 0; 0]: the tool accelerates at `accel` (m/s², base frame) from rest while the
config's redundancy variables keep still (the config's own resolution, eq 9 with q̇ = 0). The capacity of each
pose is the task path's per point (the state, the limits' intervals: `joint_motion.state_function`), reduced over
the counted columns as `capacity.capacity` reduces one point; `evaluate.hold` gives the same value (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..chain.model import Model
from ..chain.structure import get_model, motion_structure, structure_of
from ..compiled.vectorized import evaluate_columns
from ..errors import ParameterError
from ..limits.limits import OK, REASONS
from ..model.redundancy import Redundancy
from ..model.robot import Robot
from ..model.task import Task
from .evaluate import Options
from .joint_motion import state_function

PLANES = ("horizontal", "vertical")
REACH_TOL = 1e-12
"""m: a projected pose reaches its cell when its tool point is this close to the cell's centre (Gauss–Newton
converges quadratically: a few steps more than 1e-9 costs)."""


@dataclass(frozen=True)
class MapSpec:
    """What to map. plane : "horizontal" (z = height) or "vertical" (the x-z plane through the base, y = 0); a
    planar arm's plane is its own. height : m (horizontal plane; None: the height of the arm's first joint).
    cell : m, the cells' size. samples, candidates : the search's resolution (module docstring). accel : m/s², the
    tool's acceleration in the base frame (None: held still). seed : the samples' random seed. extent : ((u0, u1),
    (v0, v1)) m, the plane's range (None: the sampled tool points' range)."""

    plane: str = "horizontal"
    height: float | None = None
    cell: float = 0.05
    samples: int = 20000
    candidates: int = 6
    accel: tuple[float, ...] | None = None
    seed: int = 0
    extent: tuple[tuple[float, float], tuple[float, float]] | None = None

    def __post_init__(self) -> None:
        if self.plane not in PLANES:
            raise ParameterError(f"plane must be one of {', '.join(PLANES)}, got {self.plane!r}")
        if not (math.isfinite(self.cell) and self.cell > 0):
            raise ParameterError(f"cell must be a positive size in m, got {self.cell!r}")
        if self.samples < 1 or self.candidates < 1:
            raise ParameterError("samples and candidates must be at least 1")


@dataclass(frozen=True)
class PayloadMap:
    """The map. u, v : (nu,), (nv,) m, the cells' centres along the plane's two axes (x, then y or z). points : (nv,
    nu, 3) m, the cells' centres in the base frame. m_load : (nv, nu) kg, each cell's capacity at its best pose
    (inf: no counted limit feels the load; NaN: unreachable). binding : (nv, nu) the binding column's name ("" where
    none binds or unreachable). reason : (nv, nu) "ok", "unreachable", "unbounded" or an unrealizable reason.
    q : (nv, nu, 3 + n) the best pose (NaN where unreachable). axes : the names of u and v ("x", "y" or "z").
    counted : what limits the load (`Options.counted`, resolved)."""

    u: np.ndarray
    v: np.ndarray
    points: np.ndarray
    m_load: np.ndarray
    binding: np.ndarray
    reason: np.ndarray
    q: np.ndarray
    axes: tuple[str, str]
    spec: MapSpec
    counted: str
    robot: Robot
    name: str = "map"


def _fk(model: Model) -> ca.Function:
    """(q, p) -> the tool point (3: a planar arm's z is 0) and its Jacobian in the arm joints."""
    if "map_fk" not in model._cache:
        tip = model.geo.tip
        tip3 = ca.vertcat(tip, ca.SX.zeros(3 - tip.numel())) if tip.numel() < 3 else tip
        model._cache["map_fk"] = ca.Function("map_fk", [model.q, model.params.p],
                                             [tip3, ca.jacobian(tip3, model.q[3:])], ["q", "p"], ["tip", "jac"])
    return model._cache["map_fk"]


def _ranges(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """The arm joints' ranges the poses are sampled over and kept inside: `Robot.ranges` (the config's ranges, else
    a URDF's limits), ±π for a joint without one (a continuous joint, the planar arm's joints without a range)."""
    ranges = robot.ranges()
    return np.where(np.isfinite(ranges[:, 0]), ranges[:, 0], -math.pi), \
        np.where(np.isfinite(ranges[:, 1]), ranges[:, 1], math.pi)


def _tool(fk: ca.Function, q: np.ndarray, p: np.ndarray, cache: dict) -> tuple[np.ndarray, np.ndarray]:
    """The tool points (N, 3) and their Jacobians (N, 3, n) of the poses q (N, 3 + n)."""
    tip, jac = evaluate_columns(fk, [q.T, p], q.shape[0], cache)
    return tip[:, 0, :].T, jac.transpose(2, 0, 1)


def _project(fk: ca.Function, q: np.ndarray, p: np.ndarray, target: np.ndarray, lo: np.ndarray, hi: np.ndarray,
             axes: list[int], cache: dict, iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Each pose moved onto its target tool point (the coordinates `axes`) by damped Gauss–Newton in the arm's
    joints within their ranges (minimum-norm steps, no joint by more than 0.5 rad a step): the poses and whether
    they reach it (REACH_TOL). Only the poses still moving are evaluated again."""
    q = q.copy()
    active = np.arange(q.shape[0])
    for _ in range(iterations):
        tip, jac = _tool(fk, q[active], p, cache)
        res = (target[active] - tip)[:, axes]
        moving = np.max(np.abs(res), axis=1) >= REACH_TOL
        active, res, jac = active[moving], res[moving], jac[moving]
        if active.size == 0:
            break
        j = jac[:, axes, :]
        jjt = j @ j.transpose(0, 2, 1) + 1e-10 * np.eye(len(axes))
        step = (j.transpose(0, 2, 1) @ np.linalg.solve(jjt, res[:, :, None]))[:, :, 0]
        big = np.max(np.abs(step), axis=1, keepdims=True)
        step *= np.minimum(1.0, 0.5 / np.maximum(big, 1e-300))
        q[active, 3:] = np.clip(q[active, 3:] + step, lo, hi)
    tip, _ = _tool(fk, q, p, cache)
    return q, np.max(np.abs((target - tip)[:, axes]), axis=1) < REACH_TOL


def _accelerations(robot: Robot, redundancy: Redundancy | None, q: np.ndarray, accel: tuple[float, ...] | None,
                   options: Options) -> tuple[np.ndarray, np.ndarray]:
    """q̈ at rest for each pose (zero when held still; else J_a⁻¹[a; 0; 0] of the config's redundancy) and which
    poses are not singular there."""
    qdd = np.zeros_like(q)
    ok = np.ones(q.shape[0], dtype=bool)
    if accel is None:
        return qdd, ok
    if redundancy is None:
        raise ParameterError("accel: a dynamic map resolves the joints' accelerations by the config's redundancy; "
                             "this config has none (a joint trajectory)")
    a = np.asarray(accel, dtype=float)
    if a.shape != (robot.tool_coordinates,):
        raise ParameterError(f"accel: give the tool's acceleration as {robot.tool_coordinates} numbers (m/s², "
                             f"{', '.join(robot.tool_labels)}), got {a.size}")
    probe = Task(((0.0,) * (robot.n + 2),) * 2, (1.0,), tool_coordinates=robot.tool_coordinates)
    model = get_model(structure_of(robot, probe, redundancy))
    kin = model.kinematics.map(q.shape[0])(q=q.T, p=np.repeat(robot.parameter_vector()[:, None], q.shape[0], axis=1))
    ja = np.asarray(kin["ja"]).reshape(model.nq, q.shape[0], model.nq).transpose(1, 0, 2)
    ok = np.asarray(kin["det_ratio"]).ravel() >= options.singular_tol
    rhs = np.zeros(model.nq)
    rhs[:a.size] = a
    qdd[ok] = np.linalg.solve(ja[ok], np.broadcast_to(rhs, (int(ok.sum()), model.nq))[:, :, None])[:, :, 0]
    return qdd, ok


def pose_capacity(robot: Robot, q: np.ndarray, qddot: np.ndarray, options: Options) -> tuple[np.ndarray, ...]:
    """Per pose at rest with accelerations qddot: m_load (kg; inf where no counted column feels the load, 0 where
    unrealizable), the binding column (-1: none) and the reason code (OK or the first counted column's)."""
    model = get_model(motion_structure(robot))
    fn = state_function(model)
    m = q.shape[0]
    inputs = [robot.parameter_vector(), np.array([options.trial_load]), *model.limits.values(robot).values()]
    values = evaluate_columns(fn, [q.T, np.zeros_like(q).T, qddot.T, *inputs], m, model._cache)
    out = {k: v[:, 0, :].T for k, v in zip(fn.name_out(), values, strict=True)}
    c_lo, c_hi, code = out["c_lo"], out["c_hi"], out["code"].astype(int)
    counted = options.counted_mask(model.limits)
    lo, hi, cd = c_lo[:, counted], c_hi[:, counted], code[:, counted]
    bad = cd != OK
    hi_ok = np.where(bad, 0.0, hi)
    j = np.argmin(hi_ok, axis=1)
    c_max = hi_ok[np.arange(m), j]
    c_min = np.where(bad, -np.inf, lo).max(axis=1)
    load = np.where(c_min <= c_max, c_max, 0.0) * options.trial_load
    cols = np.flatnonzero(counted)
    binding = np.where(np.isfinite(c_max), cols[j], -1)
    reason = np.where(bad.any(axis=1), cd[np.arange(m), np.argmax(bad, axis=1)], OK)
    return load, binding, reason


def payload_map(robot: Robot, redundancy: Redundancy | None, options: Options | None = None,
                spec: MapSpec | None = None, *, name: str = "map") -> PayloadMap:
    """The payload map of `robot` (module docstring). `redundancy`: the config's, for a dynamic map's accelerations
    (None: held still only)."""
    spec = spec or MapSpec()
    planar = robot.urdf is None
    if planar and (spec.height is not None or spec.plane != "horizontal"):
        given = "height (--height)" if spec.height is not None else f"plane = {spec.plane!r} (--plane)"
        raise ParameterError(f"{given}: a planar arm's map is its own plane; drop it (--plane and --height choose "
                             "a URDF arm's plane)")
    if spec.height is not None and spec.plane != "horizontal":
        raise ParameterError("height (--height): the height of the horizontal plane; the vertical plane is x-z "
                             "through the base: drop --height or map --plane horizontal")
    options = (options or Options()).resolved(robot)
    model = get_model(motion_structure(robot))
    fk = _fk(model)
    p = robot.parameter_vector()
    lo, hi = _ranges(robot)
    rng = np.random.default_rng(spec.seed)
    base = np.array([robot.base.l0, 0.0, 0.0])
    qs = np.hstack([np.broadcast_to(base, (spec.samples, 3)), lo + (hi - lo) * rng.random((spec.samples, robot.n))])
    tips, _ = _tool(fk, qs, p, model._cache)
    if planar or spec.plane == "horizontal":
        axes, names = [0, 1], ("x", "y")
        fixed_axis = None if planar else 2
    else:
        axes, names, fixed_axis = [0, 2], ("x", "z"), 1
    fixed = 0.0
    if fixed_axis == 2:  # default: the median height of the sampled tool points
        fixed = spec.height if spec.height is not None else float(np.median(tips[:, 2]))
    if spec.extent is not None:
        (u0, u1), (v0, v1) = spec.extent
    else:
        (u0, v0), (u1, v1) = tips[:, axes].min(axis=0), tips[:, axes].max(axis=0)
    c = spec.cell
    u = np.arange(math.floor(u0 / c), math.ceil(u1 / c) + 1) * c
    v = np.arange(math.floor(v0 / c), math.ceil(v1 / c) + 1) * c
    if u.size * v.size > 250_000:
        raise ParameterError(f"cell: {u.size}x{v.size} cells; give a larger cell or a smaller extent")
    uu, vv = np.meshgrid(u, v)
    points = np.zeros((*uu.shape, 3))
    points[..., axes[0]], points[..., axes[1]] = uu, vv
    if fixed_axis is not None:
        points[..., fixed_axis] = fixed
    flat = points.reshape(-1, 3)
    dims = [0, 1] if planar else [0, 1, 2]
    near = np.arange(spec.samples)
    if fixed_axis is not None:  # the samples nearest the plane, enough to seed every cell from several
        keep = min(spec.samples, max(4000, spec.samples // 5))
        near = np.argpartition(np.abs(tips[:, fixed_axis] - fixed), keep - 1)[:keep]
    k = min(spec.candidates, near.size)
    a, b = flat[:, dims], tips[near][:, dims]
    d2 = (a * a).sum(axis=1)[:, None] + (b * b).sum(axis=1)[None, :] - 2 * a @ b.T  # squared distances
    nearest = near[np.argpartition(d2, k - 1, axis=1)[:, :k]]
    seeds = qs[nearest.ravel()]
    targets = np.repeat(flat, k, axis=0)
    poses, reached = _project(fk, seeds, p, targets, lo, hi, dims, model._cache)
    qdd, regular = _accelerations(robot, redundancy, poses, spec.accel, options)
    load, binding, reason = pose_capacity(robot, poses, qdd, options)
    load = np.where(reached & regular, load, -np.inf).reshape(-1, k)
    best = np.argmax(load, axis=1)
    rows = np.arange(load.shape[0])
    value = load[rows, best]
    at = rows * k + best
    columns = model.limits.columns
    cell_binding = np.array(["" if not (np.isfinite(value[i]) and binding[at[i]] >= 0) else columns[binding[at[i]]]
                             for i in rows], dtype=object)
    cell_reason = np.array([("unreachable" if value[i] == -np.inf else "unbounded" if value[i] == np.inf else
                             REASONS[int(reason[at[i]])]) for i in rows], dtype=object)
    q_best = np.where((value > -np.inf)[:, None], poses[at], np.nan)
    value = np.where(value == -np.inf, np.nan, value)
    shape = uu.shape
    counted = str(options.counted)
    return PayloadMap(u, v, points, value.reshape(shape), cell_binding.reshape(shape), cell_reason.reshape(shape),
                      q_best.reshape(*shape, -1), names, spec, counted, robot, name)
