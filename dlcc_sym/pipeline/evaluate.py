"""The pipeline: Robot + Task + Redundancy -> Motion -> Torques -> Capacity, in one call of one CasADi Function.

The stages are separate symbolic pieces (`start_pose`, `model`, `dynamics`, `capacity`) composed into a single
mapped Function per grid size, so a whole trajectory costs one call (and one compiled C function later).
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from ..chain.model import Model
from ..chain.structure import RobotArrays, get_model, motion_structure, range_bounds, robot_arrays, structure_of
from ..compiled import runtime
from ..compiled.backend import backend_name, trajectory_function
from ..compiled.runtime import CompiledTrajectory
from ..errors import ParameterError, TaskError
from ..limits.limits import LimitSet
from ..limits.registry import COUNTED_PARTS, limits_for, part_owner
from ..model.joint_trajectory import JointTrajectory
from ..model.redundancy import Redundancy
from ..model.robot import Robot
from ..model.support import Edge
from ..model.task import Task
from ..model.uncertainty import Uncertainty
from .capacity import Capacity, capacity, point_flags, reduced_capacity
from .lazy import Lazy, build
from .path_limits import end_pose, path_capacity
from .start_pose import start_cache_generation, start_pose

COUNTED = ("arm", "arm+wheels")
"""The motor choices of the paper's model (no support)."""


def counted_parts(counted: str) -> tuple[str, ...]:
    """'arm+wheels+tipover' -> ("arm", "wheels", "tipover"), in COUNTED_PARTS order; a ParameterError otherwise."""
    parts = [p.strip() for p in str(counted).split("+")]
    unknown = [p for p in parts if p not in COUNTED_PARTS]
    if unknown or not parts or len(set(parts)) != len(parts):
        raise ParameterError(f"counted must join some of {', '.join(COUNTED_PARTS)} with '+' (e.g. 'arm+tipover'), "
                             f"each once, got {counted!r}")
    return tuple(p for p in COUNTED_PARTS if p in parts)


@dataclass(frozen=True)
class Options:
    """Evaluation options.

    Attributes
    ----------
    counted : str or None
        What limits the load, parts of COUNTED_PARTS joined by '+': "arm" (the paper), "arm+wheels",
        "arm+tipover", "arm+wheels+tipover+traction"... None (the default): "arm", plus "tipover" when the robot
        has a support polygon and "traction" when it also has a friction coefficient (`resolved`).
    trial_load : float
        kg, the trial load m_l used to compute τ_l (eq 15); m_load does not depend on it. Between 1e-3 and 1e6.
    singular_tol : float
        A point is singular when |det J_a| / (product of J_a's row norms) is below this (in [0, 1)).
    residual_tol : float
        m or rad, a point does not follow the task when max |h(q) − X(t)| exceeds this (from there on, the path is
        "not followed").
    """

    counted: str | None = None
    trial_load: float = 1.0
    singular_tol: float = 1e-4
    residual_tol: float = 1e-6

    def __post_init__(self) -> None:
        if self.counted is not None:
            object.__setattr__(self, "counted", "+".join(counted_parts(self.counted)))
        if not (np.isfinite(self.trial_load) and 1e-3 <= self.trial_load <= 1e6):
            # tau_l = tau(m_ee + m_l) − tau(m_ee) loses its digits for a trial load far below the robot's masses
            raise ParameterError(f"trial_load must be a mass between 1e-3 and 1e6 kg, got {self.trial_load!r}")
        if not (0 <= self.singular_tol < 1):
            raise ParameterError(f"singular_tol must lie in [0, 1), got {self.singular_tol!r}")
        if not self.residual_tol > 0:
            raise ParameterError(f"residual_tol must be positive, got {self.residual_tol!r}")

    def resolved(self, robot: Robot) -> Options:
        """These options with `counted` made explicit for `robot` and checked against it."""
        limits = limits_for(robot)
        if self.counted is None:
            return dataclasses.replace(self, counted="+".join(limits.default_parts))
        for part in counted_parts(self.counted):
            if part not in limits.parts:  # a limit that does not apply to this robot
                raise ParameterError(f"counted: '{part}' needs {part_owner(part).needs}")
        return self

    def counted_mask(self, limits: LimitSet) -> np.ndarray:
        """Which of `limits`' capacity columns count (`LimitSet.counted`: each limit names its columns' parts; the
        default (None) as `resolved` makes it: the arm, and the support's limits wherever the model has them)."""
        return limits.counted(None if self.counted is None else counted_parts(self.counted))


@dataclass(frozen=True)
class Motion(Lazy):
    """The resolved motion on the grid (eqs 8–9). Arrays have one row per grid point.

    Attributes
    ----------
    t : ndarray
        (m,) s, the grid times.
    q, qdot, qddot : ndarray
        (m, 3+n): the configuration (x_f, y_f in m, θ0 and the joints in rad) and its first and second time
        derivatives (/s, /s²).
    det : ndarray
        (m,) det J_a.
    det_ratio : ndarray
        (m,) |det J_a| / product of its row norms (the singularity measure, `Options.singular_tol`).
    residual : ndarray
        (m,) max |h(q) − X(t)|, m or rad (`Options.residual_tol`).
    tip : ndarray
        (m, 2) end-effector position, m ((m, 3) for a URDF arm).
    code : ndarray
        (m,) per-point motion code: ok, singular, not followed, non-finite (`limits.REASONS`).
    """

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray
    det: np.ndarray
    det_ratio: np.ndarray
    residual: np.ndarray
    tip: np.ndarray
    code: np.ndarray


@dataclass(frozen=True)
class Torques(Lazy):
    """Joint torques on the grid, (m, n+2): arm joints, then wheel_right, wheel_left (eqs 10–15).

    Attributes
    ----------
    tau_nl : ndarray
        N·m, the torques without load (the end-effector mass included).
    tau_l : ndarray
        N·m per kg of load: eq 15's τ_l divided by the trial load m_l.
    lateral_nl, lateral_l : ndarray
        (m,) N, the wheels' lateral (no-slip) force, without load and per kg of load.
    speeds : ndarray
        rad/s, the motor speeds.
    lower, upper : ndarray
        N·m, each motor's torque band at its speed (eq 16's T− and T+).
    """

    tau_nl: np.ndarray
    tau_l: np.ndarray
    lateral_nl: np.ndarray
    lateral_l: np.ndarray
    speeds: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class Balance(Lazy):
    """The base's balance on its support (only with a support polygon). Arrays have one row per grid point. The
    ZMP with a load m_L is (W0·zmp_nl + m_L·w1·zmp_load) / (W0 + m_L·w1), W0 = `weight_nl`, w1 = `weight_l`.

    Attributes
    ----------
    zmp_nl : ndarray
        (m, 2) m, the zero-moment point without load, world frame.
    zmp_load : ndarray
        (m, 2) m, the load's own ZMP (a planar arm: tip − h_arm·a_tip/g).
    weight_nl : ndarray
        (m,) N, the ground's normal force without load (M·g for a planar arm, M the robot's mass; a spatial arm's
        vertical accelerations change it).
    weight_l : ndarray
        (m,) N per kg of load (g + the tool's vertical acceleration).
    robot_mass : float
        kg, M.
    l0 : float
        m, G to F (to place G from q).
    edges : tuple of Edge
        The support polygon's edges (base frame).
    normal_nl : ndarray or None
        With traction: (m, contacts) N, the normal loads without load of a rigid base on compliant supports (right
        wheel, left wheel, then the casters in the order of the support's points: `Support.contact_order`); 0 where
        no contact set holds (the ZMP outside the polygon or a drive wheel off the ground). With a load they are
        piecewise affine in it (docs/design.md, "Tip-over and traction"): no per-kg part.
    wheel_force_nl, wheel_force_l : ndarray or None
        With traction: (m, 2) N, the right and left wheels' longitudinal ground forces, without load and per kg.
    """

    zmp_nl: np.ndarray
    zmp_load: np.ndarray
    weight_nl: np.ndarray
    weight_l: np.ndarray
    robot_mass: float
    l0: float
    edges: tuple[Edge, ...]
    normal_nl: np.ndarray | None = None
    wheel_force_nl: np.ndarray | None = None
    wheel_force_l: np.ndarray | None = None

    def zmp(self, load: float | np.ndarray) -> np.ndarray:
        """(m, 2) m, the ZMP with `load` kg at the tip (one value, or one per point), world frame."""
        m_l = np.broadcast_to(np.asarray(load, dtype=float), self.zmp_nl.shape[:1])[:, None]
        w0, w1 = self.weight_nl[:, None], m_l * self.weight_l[:, None]
        return (w0 * self.zmp_nl + w1 * self.zmp_load) / (w0 + w1)

    def edge_distance(self, q: np.ndarray, load: float | np.ndarray) -> np.ndarray:
        """(m, E) m, how far the ZMP with `load` kg (one value, or one per point) lies inside each edge (negative:
        outside, the robot tips); q is the motion's (m, 3+n) joint trajectory."""
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        rel = self.zmp(load) - (q[:, :2] - self.l0 * np.stack([c, s], axis=1))  # relative to G
        xb, yb = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
        return np.stack([e.offset - (e.normal[0] * xb + e.normal[1] * yb) for e in self.edges], axis=1)


@dataclass(frozen=True)
class Case:
    """A named problem: a robot, a task, its redundancy constraints and the options (what a config file holds). A
    joint trajectory (`JointTrajectory`) gives the motion itself: its redundancy is None. `uncertainty`: the
    tolerances of a guaranteed load (`pipeline.guaranteed`), or None."""

    name: str
    title: str
    robot: Robot
    task: Task | JointTrajectory
    redundancy: Redundancy | None
    options: Options
    uncertainty: Uncertainty | None = None


@dataclass(frozen=True)
class Positions:
    """Where the mechanism is at each grid point, for the figures (`Result.positions`).

    joints : (m, n+1, 2) F, P_2..P_n, tip (a URDF arm: (m, n+2, 2), its root, joints and tool point, seen from
    above). mount : (m, 2) F. centre : (m, 2) G. theta0 : (m,) the base heading. commanded_tip : (m, 2) the
    end-effector position the task commands at each grid time. joints3 : a URDF arm's (m, n+2, 3) joints in 3-D
    (None for the planar arm). All in m and rad.
    """

    joints: np.ndarray
    mount: np.ndarray
    centre: np.ndarray
    theta0: np.ndarray
    commanded_tip: np.ndarray
    joints3: np.ndarray | None = None


@dataclass(frozen=True)
class Result:
    """The evaluation of one case: its inputs and the three stages (`evaluate` returns it).

    Attributes
    ----------
    name : str
        The case name.
    robot : Robot
    task : Task or JointTrajectory
        The path; a `JointTrajectory` for a motion given joint by joint (`pipeline.joint_motion`).
    redundancy : Redundancy or None
        None along a joint trajectory.
    options : Options
        The options as resolved for the robot (`counted` explicit).
    motion : Motion
        q, q̇, q̈, det J_a on the grid (eqs 8–9).
    torques : Torques
        Torques without load and per kg of load, the motor speeds and bands (eqs 10–16).
    capacity : Capacity
        m_load, where it is decided, the allowable load per point and column (eqs 17–25).
    balance : Balance or None
        The ZMP and (with traction) the wheel forces; None without a support polygon.
    """

    name: str
    robot: Robot
    task: Task | JointTrajectory
    redundancy: Redundancy | None
    options: Options
    motion: Motion
    torques: Torques
    capacity: Capacity
    balance: Balance | None = None

    @property
    def m_load(self) -> float:
        """kg, the maximum allowable load along the trajectory (`Capacity.m_load`)."""
        return self.capacity.m_load

    @cached_property
    def positions(self) -> Positions:
        """The mechanism's positions on the grid, computed on first read: the model's `kinematics` and
        `reference` Functions, each mapped over the grid in one call."""
        return positions_of(self)


def positions_of(result: Result) -> Positions:
    """`Result.positions`, computed (along a joint trajectory the commanded tip is the tip itself)."""
    task = result.task
    given_motion = isinstance(task, JointTrajectory)
    model = get_model(motion_structure(result.robot) if given_motion else
                      structure_of(result.robot, task, result.redundancy))
    q, t = result.motion.q, result.motion.t
    m = q.shape[0]
    kin = model.kinematics.map(m)(q=q.T, p=result.robot.parameter_vector())
    if given_motion:
        x = kin["tip"]
    else:
        given = {"waypoints": task.waypoint_matrix(), "durations": np.array(task.durations)}
        if task.correction is not None:
            given["coefficients"] = np.array(task.coefficients)
        if task.law is not None:
            given["law"] = np.array(task.law)
        x = model.reference.map(t.size)(t=t[None, :], **given)["x"]
    raw = np.asarray(kin["joints"], dtype=float)  # (dim, m·count): each point's joints side by side
    dim = raw.shape[0]
    joints = raw.reshape(dim, m, raw.shape[1] // max(m, 1)).transpose(1, 2, 0)
    return Positions(joints=joints[..., :2], mount=np.asarray(kin["mount"], dtype=float).T,
                     centre=np.asarray(kin["centre"], dtype=float).T, theta0=q[:, 2].copy(),
                     commanded_tip=np.asarray(x, dtype=float)[:2].T, joints3=joints if dim == 3 else None)


DEPENDENT_RATIO = 1e-12
"""A start det ratio below this is zero to rounding: the constraints are dependent rows, not a nearby singularity."""


def singular_start(ratio: float, tol: float, tol_name: str = "Options.singular_tol") -> str:
    """The message for a singular start configuration (det ratio `ratio` below `tol`)."""
    why = ("J_a is singular to rounding: the constraints and the no-slip row are dependent, at every configuration "
           "if a constraint prescribes the axle centre G (or F with l0 = 0; docs/design.md, \"Prescribing G\"), or "
           "the start pose is exactly singular (a stretched or folded arm)" if ratio < DEPENDENT_RATIO else
           "the constraints do not fix the motion there (e.g. a stretched or folded arm with F prescribed)")
    return (f"the start configuration is singular: |det J_a| / (product of its row norms) = {ratio:.3g}, below "
            f"{tol_name} = {tol:g}; {why}")


def trajectory_inputs(robot: Robot, task: Task, options: Options, q0: np.ndarray, arrays: RobotArrays | None = None
                      ) -> dict[str, np.ndarray]:
    """The numeric inputs of `Model.trajectory` (and of the compiled kernels), by name; `arrays`: the robot's
    (`robot_arrays`), if already at hand."""
    p, limits = robot_arrays(robot) if arrays is None else arrays
    return dict(q0=q0, t=task.times()[None, :], p=p, **task_inputs(task), trial_load=options.trial_load, **limits)


def task_inputs(task: Task) -> dict[str, np.ndarray]:
    """The task's numeric inputs of the model's Functions by name: waypoints, durations, with a path correction
    its coefficients, with a spline time law its coefficients ("law")."""
    ins = {"waypoints": task.waypoint_matrix(), "durations": np.array(task.durations)}
    if task.correction is not None:
        ins["coefficients"] = np.array(task.coefficients)
    if task.law is not None:
        ins["law"] = np.array(task.law)
    return ins


def check_task(model: Model, task: Task, where: str = "") -> None:
    """The task vectors fit the model: their length and how many of their entries are the tool point's."""
    if len(task.waypoints[0]) != model.nx:
        raise ParameterError(f"{where}waypoints: each task vector needs {model.nx} values {model.task_labels}, "
                             f"got {len(task.waypoints[0])}")
    if task.tool_coordinates != model.task_dim:
        kind = "a spatial" if model.arm.kind == "spatial" else "a planar"
        raise ParameterError(f"{where}task.tool_coordinates = {task.tool_coordinates}, but {kind} arm's tool point has "
                             f"{model.task_dim} coordinates")


def hold(robot: Robot, q: np.ndarray, redundancy: Redundancy, options: Options = Options(), *,
         name: str = "hold", grid: int = 2) -> Result:
    """The static capacity: `robot` held still at configuration q, a path whose waypoints are both the task vector
    h(q), so every speed and acceleration is zero (the load then meets gravity alone, for a URDF arm)."""
    q = np.asarray(q, dtype=float)
    nx = robot.n + 2
    probe = Task(((0.0,) * nx,) * 2, (1.0,), tool_coordinates=robot.tool_coordinates)
    model = get_model(structure_of(robot, probe, redundancy))
    if q.shape != (model.nq,):
        raise ParameterError(f"hold: q needs {model.nq} values (x_f, y_f, theta0, the arm's joints), got {q.size}")
    x = tuple(float(v) for v in np.asarray(model.kinematics(q, robot.parameter_vector())[0]).ravel())
    task = Task((x, x), (1.0,), grid=grid, q0=tuple(float(v) for v in q), heading0=float(q[2]),
                tool_coordinates=robot.tool_coordinates)
    return evaluate(robot, task, redundancy, options, name=name, model=model)


@dataclass
class Prepared:
    """What `evaluate` derives from its arguments before the trajectory call, checked: the model, the resolved
    options, the numeric inputs (read-only arrays, `trajectory_inputs`), the counted columns, the motors' vectors.
    Kept per identical argument objects (`prepare`), so a loop over the same robot and task pays it once."""

    args: tuple  # the argument objects themselves: kept alive, their ids stay theirs while remembered
    model: Model
    options: Options
    inputs: dict[str, np.ndarray]
    counted: np.ndarray
    motors: tuple[np.ndarray, np.ndarray]
    generation: int
    packed: dict = field(default_factory=dict)  # per compiled trajectory object: its packed inputs
    function: tuple = ()  # (backend name, runtime.memo_generation(), the trajectory function)

    def trajectory_function(self) -> object:
        """`backend.trajectory_function` for this model and grid, fetched again when the backend is switched
        (DLCC_BACKEND) or the loaded libraries are forgotten (`runtime.clear_memo`)."""
        name, generation = backend_name(), runtime.memo_generation()
        if self.function[:2] != (name, generation):
            self.function = (name, generation, trajectory_function(self.model, self.inputs["t"].shape[1], name))
        return self.function[2]

    @property
    def t(self) -> np.ndarray:
        return self.inputs["t"][0]


PREPARED_SIZE = 64
_prepared: OrderedDict[tuple[int, ...], Prepared] = OrderedDict()


def _read_only(a: object) -> np.ndarray:
    out = np.asarray(a, dtype=float)  # `trajectory_inputs` made it (or it is the start cache's read-only q0)
    out.setflags(write=False)
    return out


def prepare(robot: Robot, task: Task, redundancy: Redundancy, options: Options, model: Model | None = None, *,
            remember: bool = True, resolved: bool = False, arrays: RobotArrays | None = None) -> Prepared:
    """The checked arguments of `evaluate`: the same errors as evaluating (bad waypoints, options that do not fit
    the robot, an unreachable or singular start). Remembered per argument objects (the last PREPARED_SIZE; the
    arguments are frozen dataclasses, so the same objects give the same answer) until the start configurations
    are forgotten (`trajectory.clear_start_cache`); not remembered with `remember=False`. `resolved`: the options
    are already `Options.resolved` for this robot; `arrays`: the robot's `robot_arrays`, if at hand."""
    key = (id(robot), id(task), id(redundancy), id(options), id(model))
    hit = _prepared.get(key)
    generation = start_cache_generation()
    if hit is not None and hit.generation == generation:
        return hit
    model = model or get_model(structure_of(robot, task, redundancy))
    resolved = options if resolved else options.resolved(robot)
    check_task(model, task)
    arrays = robot_arrays(robot, model) if arrays is None else arrays
    start = start_pose(model, arrays[0], task, ranges=range_bounds(model, robot))
    if not start.det_ratio >= resolved.singular_tol:
        raise TaskError(singular_start(start.det_ratio, resolved.singular_tol))
    inputs = trajectory_inputs(robot, task, resolved, start.q0, arrays)
    if remember:  # shared by later calls: nobody may change them
        inputs = {k: v if k == "trial_load" else _read_only(v) for k, v in inputs.items()}
    prep = Prepared((robot, task, redundancy, options, model), model, resolved, inputs,
                    counted_columns(resolved, model.limits), (inputs["stall"], inputs["no_load"]),
                    generation)
    if remember:
        _prepared[key] = prep
        if len(_prepared) > PREPARED_SIZE:
            _prepared.popitem(last=False)
    return prep


def evaluate(robot: Robot, task: Task, redundancy: Redundancy, options: Options = Options(), *,
             name: str = "case", model: Model | None = None) -> Result:
    """The maximum allowable load of `robot` along `task`, with the redundancy resolved by `redundancy`.

    Solves the start configuration, resolves the motion on the task's grid (eqs 8–9), computes the torques with
    and without the load (eqs 10–15), each counted limit's interval of admissible loads per point (eq 16's motor
    bands, eqs 17–25; tip-over and traction with a support) and their minimum, m_load. Runs the compiled C of the
    model's structure (built once, then from the disk cache), or CasADi's VM without a compiler: the same bits.

    Parameters
    ----------
    robot : Robot
    task : Task
        The path; its waypoints hold the tool point, then the redundancy variables.
    redundancy : Redundancy
        The constraints that resolve the redundancy.
    options : Options
        What is counted, the trial load, the tolerances.
    name : str
        The result's name (tables, results.json).
    model : Model or None
        The model of the structure, if the caller has it (else `get_model`).

    Returns
    -------
    Result
        `result.m_load` (kg; 0 where unrealizable, inf where nothing counted feels the load) and where it is
        decided (`result.capacity.limiting`: column, 1-based point k, time, end effector).

    Raises
    ------
    ParameterError
        A non-physical parameter, or options that do not fit the robot.
    TaskError
        The start cannot be reached or is singular.
    """
    prep = prepare(robot, task, redundancy, options, model)
    fn = prep.trajectory_function()
    if isinstance(fn, CompiledTrajectory):  # the reduction in C, the outputs handed out as views
        packed = prep.packed.get(fn)
        if packed is None:
            packed = prep.packed[fn] = fn.pack(prep.inputs)
        a, summary, motion_code = fn.evaluate_packed(packed, prep.counted, prep.options.singular_tol,
                                                     prep.options.residual_tol)
        return assemble_reduced(name, robot, task, redundancy, prep.options, prep.model, prep.t, prep.motors,
                                prep.counted, a, summary, motion_code)
    out = fn(**prep.inputs)
    a = {k: np.asarray(v, dtype=float).T for k, v in out.items()}  # one row per grid point
    return assemble(name, robot, task, redundancy, prep.options, a, prep.model)


def _reasons(limits: LimitSet, model: Model, robot: Robot, task: Task, t: np.ndarray, q: np.ndarray
             ) -> Callable[[int, int], str]:
    """The reasons' texts (`LimitSet.describer`), with the end pose as the rest pose off the grid (where the grid
    stops short of T: `end_pose`, integrated only if a text asks for it)."""
    return limits.describer(robot, q, lambda: end_pose(model, robot, task, t, q)[None, :])


@lru_cache(maxsize=256)
def counted_columns(options: Options, limits: LimitSet) -> np.ndarray:
    """`Options.counted_mask`, made once per (options, limits) and read-only."""
    mask = options.counted_mask(limits)
    mask.setflags(write=False)
    return mask


def assemble_reduced(name: str, robot: Robot, task: Task, redundancy: Redundancy, options: Options, model: Model,
                     t: np.ndarray, motors: tuple[np.ndarray, np.ndarray], counted: np.ndarray,
                     a: dict[str, np.ndarray], summary: object, motion_code: np.ndarray) -> Result:
    """`assemble` for the compiled path, whose C reduction gave the capacity (`summary`) and the motion codes: the
    same Result, its arrays views of the kernel's outputs (`a`: one row per grid point), the derived tables
    computed when first read. `options` resolved for the robot, `motors` its (stall, no-load) vectors, `counted`
    the counted columns."""
    limits = model.limits
    m_l = options.trial_load
    motion = build(Motion, dict(t=t, code=motion_code), dict(
        q=lambda: a["q"], qdot=lambda: a["qdot"], qddot=lambda: a["qddot"], det=lambda: a["det"].ravel(),
        det_ratio=lambda: a["det_ratio"].ravel(), residual=lambda: a["residual"].ravel(), tip=lambda: a["tip"]))
    ts, wnl = motors
    torques = build(Torques, {}, dict(
        tau_nl=lambda: a["tau_nl"], speeds=lambda: a["speeds"], tau_l=lambda: a["tau_l"] / m_l,
        lateral_nl=lambda: a["lateral_nl"].ravel(), lateral_l=lambda: a["lateral_l"].ravel() / m_l,
        lower=lambda: limits.motor_bounds(ts, wnl, a["speeds"], robot.friction())[0],
        upper=lambda: limits.motor_bounds(ts, wnl, a["speeds"], robot.friction())[1]))
    cap = reduced_capacity(summary, a, motion_code, counted, m_l, t, limits.columns, limits.kinds,
                           _column_details(robot, limits.kinds), path_end(task), _reasons(limits, model, robot, task, t,
                                                                                          a["q"]))
    cap = path_capacity(cap, model, robot, task, t, a["q"], a["tau_nl"], a["tau_l"] / m_l)
    return Result(name, robot, task, redundancy, options, motion, torques, cap, _balance(robot, a, m_l, lazy=True))


def assemble(name: str, robot: Robot, task: Task, redundancy: Redundancy, options: Options,
             a: dict[str, np.ndarray], model: Model | None = None) -> Result:
    """Split the pipeline's raw outputs (one row per grid point) into the stage results."""
    model = model or get_model(structure_of(robot, task, redundancy))
    options = options.resolved(robot)
    t = task.times()
    m_l = options.trial_load
    finite = np.all(np.isfinite(np.hstack([a["q"], a["qdot"], a["qddot"], a["tau_nl"], a["tau_l"]])), axis=1)
    motion_code = point_flags(a["det_ratio"].ravel(), a["residual"].ravel(), finite,
                              singular_tol=options.singular_tol, residual_tol=options.residual_tol)
    motion = Motion(t, a["q"], a["qdot"], a["qddot"], a["det"].ravel(), a["det_ratio"].ravel(),
                    a["residual"].ravel(), a["tip"], motion_code)
    ts, wnl = robot.motor_vectors()
    speeds = a["speeds"]
    torques = Torques(a["tau_nl"], a["tau_l"] / m_l, a["lateral_nl"].ravel(), a["lateral_l"].ravel() / m_l,
                      speeds, *model.limits.motor_bounds(ts, wnl, speeds, robot.friction()))
    limits = model.limits
    cap = capacity(a["c_lo"], a["c_hi"], a["code"].astype(int), motion_code,
                   options.counted_mask(limits), m_l, t, a["tip"], list(limits.columns),
                   limits.kinds, column_details(robot, limits.kinds), jump=a["jump"].ravel(), side=a["side"],
                   end=path_end(task), reason=_reasons(limits, model, robot, task, t, a["q"]))
    cap = path_capacity(cap, model, robot, task, t, a["q"], torques.tau_nl, torques.tau_l)
    return Result(name, robot, task, redundancy, options, motion, torques, cap, _balance(robot, a, m_l))


def path_end(task: Task) -> tuple[float, tuple[float, ...]]:
    """T (s) and the task's end tool point (m): where the robot rests after the end (`Limiting` of that rest)."""
    return task.duration, task.waypoints[-1][:task.tool_coordinates]


def column_details(robot: Robot, kinds: tuple[str, ...]) -> tuple[str, ...]:
    """Per capacity column, what a user needs to find it: a tip-over edge's two points; else empty."""
    edges = iter(robot.support.edges if robot.support is not None else ())
    return tuple(f"edge {next(edges).name} m (base frame)" if kind == "tipover" else "" for kind in kinds)


def _column_details(robot: Robot, kinds: tuple[str, ...]) -> tuple[str, ...]:
    return column_details(robot, kinds) if robot.support is not None else ("",) * len(kinds)


def _balance(robot: Robot, a: dict[str, np.ndarray], m_l: float, *, lazy: bool = False) -> Balance | None:
    sup = robot.support
    if sup is None:
        return None
    mass = robot.base.mass + robot.ee_mass + robot.arm_mass
    ready = dict(zmp_nl=a["zmp_nl"], zmp_load=a["zmp_load"], weight_nl=a["weight_nl"].ravel(),
                 weight_l=a["weight_l"].ravel(), robot_mass=mass, l0=robot.base.l0, edges=sup.edges)
    later = dict.fromkeys(("normal_nl", "wheel_force_nl", "wheel_force_l"), lambda: None)
    if "normal_nl" in a:
        later = dict(normal_nl=lambda: a["normal_nl"],
                     wheel_force_nl=lambda: a["wheel_force_nl"], wheel_force_l=lambda: a["wheel_force_l"] / m_l)
    if lazy:
        return build(Balance, ready, later)
    return Balance(**ready, **{k: f() for k, f in later.items()})
