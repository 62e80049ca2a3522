"""The pipeline: Robot + Task + Redundancy -> Motion -> Torques -> Capacity, in one call of one CasADi Function.

The stages are separate symbolic pieces (`trajectory`, `model`, `dynamics`, `capacity`) composed into a single
mapped Function per grid size, so a whole trajectory costs one call (and one compiled C function later).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .backend import trajectory_function
from .capacity import Capacity, capacity, point_flags
from .constraints import Redundancy
from .errors import ParameterError, TaskError
from .model import Model, Structure
from .robot import Robot
from .trajectory import Task, start_configuration

COUNTED = ("arm", "arm+wheels")


@dataclass(frozen=True)
class Options:
    """Evaluation options.

    counted : which motors limit the load, "arm" (the paper) or "arm+wheels".
    trial_load : kg, the trial load m_l used to compute tau_l; m_load does not depend on it.
    singular_tol : a point is singular when |det J_a| / (product of J_a's row norms) is below this.
    residual_tol : a point does not follow the task when max |h(q) − X(t)| exceeds this (m or rad).
    """

    counted: str = "arm"
    trial_load: float = 1.0
    singular_tol: float = 1e-4
    residual_tol: float = 1e-6

    def __post_init__(self) -> None:
        if self.counted not in COUNTED:
            raise ParameterError(f"counted must be one of {COUNTED}, got {self.counted!r}")
        if not (np.isfinite(self.trial_load) and 1e-3 <= self.trial_load <= 1e6):
            # tau_l = tau(m_ee + m_l) − tau(m_ee) loses its digits for a trial load far below the robot's masses
            raise ParameterError(f"trial_load must be a mass between 1e-3 and 1e6 kg, got {self.trial_load!r}")
        if not (0 <= self.singular_tol < 1):
            raise ParameterError(f"singular_tol must lie in [0, 1), got {self.singular_tol!r}")
        if not self.residual_tol > 0:
            raise ParameterError(f"residual_tol must be positive, got {self.residual_tol!r}")

    def counted_mask(self, n: int) -> np.ndarray:
        mask = np.zeros(n + 2, dtype=bool)
        mask[:n] = True
        if self.counted == "arm+wheels":
            mask[n:] = True
        return mask


@dataclass(frozen=True)
class Motion:
    """The resolved motion on the grid. Arrays have one row per grid point.

    t : s. q, qdot, qddot : (m, 3+n) in m, rad, /s, /s². det : det J_a. det_ratio : |det| / product of row norms.
    residual : max |h(q) − X(t)| (m or rad). tip : (m, 2) end-effector position, m. code : per-point motion code.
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
class Torques:
    """Joint torques on the grid, (m, n+2): arm joints, wheel_right, wheel_left.

    tau_nl : N·m without load (end-effector mass included). tau_l : N·m per kg of load (eq 15 divided by m_l).
    lateral_nl, lateral_l : N, the no-slip force, without load and per kg. speeds : rad/s, motor speeds.
    """

    tau_nl: np.ndarray
    tau_l: np.ndarray
    lateral_nl: np.ndarray
    lateral_l: np.ndarray
    speeds: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class Result:
    name: str
    robot: Robot
    task: Task
    redundancy: Redundancy
    options: Options
    motion: Motion
    torques: Torques
    capacity: Capacity

    @property
    def m_load(self) -> float:
        return self.capacity.m_load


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


@lru_cache(maxsize=32)
def get_model(structure: Structure) -> Model:
    """The symbolic model for a structure, built once per process."""
    return Model(structure)


def structure_of(robot: Robot, task: Task, redundancy: Redundancy) -> Structure:
    return Structure(robot.n, redundancy, task.segments, task.time_law, task.correction)


def evaluate(robot: Robot, task: Task, redundancy: Redundancy, options: Options = Options(), *,
             name: str = "case", model: Model | None = None) -> Result:
    """Maximum allowable load of `robot` along `task` with the redundancy resolved by `redundancy`."""
    model = model or get_model(structure_of(robot, task, redundancy))
    if len(task.waypoints[0]) != model.nx:
        raise ParameterError(f"waypoints: each task vector needs {model.nx} values {model.task_labels}, "
                             f"got {len(task.waypoints[0])}")
    p = robot.parameter_vector()
    q0 = start_configuration(model, p, task)
    ratio = float(model.kinematics(q0, p)[7])
    if not ratio >= options.singular_tol:
        raise TaskError(singular_start(ratio, options.singular_tol))
    ts, wnl = robot.motor_vectors()
    t = task.times()
    fn = trajectory_function(model, task.grid)
    extra = {} if task.correction is None else {"coefficients": np.array(task.coefficients)}
    out = fn(q0=q0, t=t[None, :], p=p, waypoints=task.waypoint_matrix(), durations=np.array(task.durations),
             trial_load=options.trial_load, stall=ts, no_load=wnl, **extra)
    a = {k: np.asarray(v, dtype=float).T for k, v in out.items()}  # one row per grid point
    return assemble(name, robot, task, redundancy, options, a)


def assemble(name: str, robot: Robot, task: Task, redundancy: Redundancy, options: Options,
             a: dict[str, np.ndarray]) -> Result:
    """Split the pipeline's raw outputs (one row per grid point) into the stage results."""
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
                      speeds, -ts - ts / wnl * speeds, ts - ts / wnl * speeds)
    cap = capacity(a["c_lo"], a["c_hi"], a["code"].astype(int), motion_code, options.counted_mask(robot.n), m_l,
                   t, a["tip"], robot.joint_names(), jump=a["jump"].ravel(), before=a["before"])
    return Result(name, robot, task, redundancy, options, motion, torques, cap)
