"""The whole-path limits of an evaluated motion (`limits.path`, the robot's from `registry.path_limits_for`: the
continuous torque): the motion they read (`PathMotion`, with the holding torques at rest) and their reduction into
the capacity, from the per-point torques that every evaluation path gives (the compiled kernels, the VM, a joint
trajectory's state Function), so every path counts them from the same numbers.

The holding torques are the model's own Newton–Euler (`Model.dynamics`) at zero rates in the start pose q(0) and the
end pose q(T): without load at the end-effector mass, and the load's share per kg (the load at the tool point; at
rest only its weight acts, so a load's inertia does not enter). Where the grid stops short of T, q(T) is the
evaluator's integrator (`Model.advance`'s steps, `guaranteed_library.end_pose`) restarted at the next-to-last point
and carried through the last interval to T: the kernels' own end pose integrates from q(0) over the whole grid, and
the two agree to within a tenth of the integrator's own error (Case 1's stretched arm: 2e-10 to 3e-9 rad, where
both are 2e-9 to 8e-8 from the closed form θ2(T) = 0; elsewhere 1e-10 and below), at two intervals' cost (the
whole grid again took 9 ms of Case 1's 21 ms evaluation with continuous torques, 198 ms at 10⁴ points; this 3 ms
and 0.3 ms). Not an RK4 step from the last point: its last stage, at T, reads the task's
rate there, zero where the motion ends at rest, which at a singular end pose (Case 1's stretched arm, where the
joint rates stay finite as the task rate vanishes) misses θ2(T) = 0 by 1.8e-3 rad.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from ..chain.model import Model, Structure
from ..chain.steps import JUMP_TOL
from ..chain.structure import get_model
from ..limits.path import PathMotion
from ..limits.registry import path_limits_for
from ..model.joint_trajectory import JointTrajectory
from ..model.robot import Robot
from ..model.task import Task
from . import guaranteed_library
from .capacity import Capacity, with_path


@lru_cache(maxsize=16)
def _substep(structure: Structure) -> ca.Function:
    return guaranteed_library.substep_function(get_model(structure))


def end_pose(model: Model, robot: Robot, task: Task | JointTrajectory, t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """q(T): the last grid point's q where the grid reaches T (a joint trajectory's last sample always does), else
    the evaluator's steps from the next-to-last point (a restart there) over the last interval and one more, to T
    (the module docstring)."""
    if isinstance(task, JointTrajectory):
        return np.asarray(q[-1], dtype=float)
    total = task.duration
    if not t[-1] < total - JUMP_TOL * total:
        return np.asarray(q[-1], dtype=float)
    given = {"waypoints": task.waypoint_matrix(), "durations": np.array(task.durations)}
    if task.correction is not None:
        given["coefficients"] = np.array(task.coefficients)
    if task.law is not None:
        given["law"] = np.array(task.law)
    ref = [given[k] for k in model.task_symbols()[1]]
    back = min(2, t.size)
    out = guaranteed_library.end_pose(_substep(model.structure), model.substeps(t.size),
                                      np.asarray(q[-back], dtype=float), np.asarray(t[-back:], dtype=float), total,
                                      robot.parameter_vector(), ref)
    return np.asarray(out, dtype=float).ravel()


def holding_torques(model: Model, robot: Robot, poses: np.ndarray, trial_load: float) -> tuple[np.ndarray, np.ndarray]:
    """(len(poses), n+2) N·m without load and N·m per kg of load: every motor's torque holding `poses` at rest."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    zero = np.zeros_like(poses.T)
    p = robot.parameter_vector()
    dyn = model.dynamics.map(poses.shape[0])
    nl = np.asarray(dyn(poses.T, zero, zero, p, robot.ee_mass)[0], dtype=float).T
    full = np.asarray(dyn(poses.T, zero, zero, p, robot.ee_mass + trial_load)[0], dtype=float).T
    return nl, (full - nl) / trial_load


def path_capacity(cap: Capacity, model: Model, robot: Robot, task: Task | JointTrajectory, t: np.ndarray,
                  q: np.ndarray, tau_nl: np.ndarray, tau_l: np.ndarray) -> Capacity:
    """`cap` with the robot's whole-path limits reduced into it (unchanged for a robot without any): the
    per-point torques (m, n+2) without load and per kg of load on the grid `t`, q the motion's (m, nq)."""
    limits = path_limits_for(robot)
    if not limits:
        return cap
    if isinstance(task, JointTrajectory):  # its samples span the motion: [t_1, t_m] is the cycle's [0, T]
        t = np.asarray(t, dtype=float) - float(t[0])
        duration = float(t[-1])
    else:
        duration = task.duration
    rest: list[tuple[np.ndarray, np.ndarray]] = []

    def rest_torques() -> tuple[np.ndarray, np.ndarray]:
        if not rest:
            rest.append(holding_torques(model, robot, np.stack([q[0], end_pose(model, robot, task, t, q)]),
                                        cap.trial_load))
        return rest[0]

    nm = robot.n + 2
    motion = PathMotion(t, duration, tau_nl, tau_l, np.asarray(cap.counted[:nm], dtype=bool), rest_torques)
    for limit in limits:
        cap = with_path(cap, limit.reduce(motion))
    return cap
