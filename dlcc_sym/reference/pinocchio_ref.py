"""A Pinocchio reference for the benchmark: the planar robot as a Pinocchio model, and the loop a robotics engineer
would write by hand given the motion (`pin.rnea` without and with the load at every grid point, then the load
interval per motor and point).

Needs `pin` (`pip install pin`, the package of the `test` extra). The model: a planar root joint at F (x_f, y_f,
theta0; Pinocchio's planar velocity is in the base frame), the base body's mass at G = F − l0·e, then one revolute-z
joint per arm link, the end effector (and the load) a point mass at the tip. Wheel torques follow from the root
joint's wrench as in `dynamics.base_newton_euler`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..model.robot import Robot


def available() -> bool:
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        return False
    return True


def build_model(robot: Robot, tip_mass: float) -> Any:
    """The Pinocchio model of `robot` with `tip_mass` kg at the tip (end effector plus load)."""
    import pinocchio as pin

    model = pin.Model()
    model.gravity = pin.Motion.Zero()  # the plane is horizontal: gravity does no work
    b = robot.base
    base = model.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(base, _inertia(pin, b.mass, -b.l0, b.inertia), pin.SE3.Identity())
    parent, at = base, 0.0
    for i, link in enumerate(robot.links):
        place = pin.SE3(np.eye(3), np.array([at, 0.0, 0.0]))
        parent = model.addJoint(parent, pin.JointModelRZ(), place, f"joint{i + 1}")
        model.appendBodyToJoint(parent, _inertia(pin, link.mass, link.com, link.inertia), pin.SE3.Identity())
        at = link.length
    model.appendBodyToJoint(parent, _inertia(pin, tip_mass, at, 0.0), pin.SE3.Identity())
    return model


def _inertia(pin: Any, mass: float, x: float, izz: float) -> Any:
    return pin.Inertia(mass, np.array([x, 0.0, 0.0]), np.diag([0.0, 0.0, izz]))


def _local(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pinocchio's configuration, velocity and acceleration of the planar root joint from (x, y, theta) rates in
    the world frame: the velocity rotated into the base frame, and its time derivative."""
    c, s, w = np.cos(q[2]), np.sin(q[2]), qd[2]
    vx, vy = c * qd[0] + s * qd[1], -s * qd[0] + c * qd[1]
    ax = c * qdd[0] + s * qdd[1] + w * (-s * qd[0] + c * qd[1])
    ay = -s * qdd[0] + c * qdd[1] + w * (-c * qd[0] - s * qd[1])
    qp = np.concatenate([[q[0], q[1], c, s], q[3:]])
    return qp, np.concatenate([[vx, vy, w], qd[3:]]), np.concatenate([[ax, ay, qdd[2]], qdd[3:]])


def joint_torques(robot: Robot, models: tuple[Any, Any], q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(tau without load, tau of the trial load), (m, n+2): arm joints, wheel_right, wheel_left, by `pin.rnea` at
    every point of the motion (q, qdot, qddot as `Motion`'s); `models` without and with the trial load."""
    import pinocchio as pin

    b, n = robot.base, robot.n
    out = []
    for model in models:
        data = model.createData()
        tau = np.empty((q.shape[0], n + 2))
        for k in range(q.shape[0]):
            g = pin.rnea(model, data, *_local(q[k], qdot[k], qddot[k]))
            fx, fy, mz = g[0], g[1], g[2]  # the root wrench in the base frame at F
            turning = (mz + b.l0 * fy) / b.half_track
            tau[k, :n] = g[3:]
            tau[k, n] = b.wheel_radius * (fx + turning) / 2
            tau[k, n + 1] = b.wheel_radius * (fx - turning) / 2
        out.append(tau)
    return out[0], out[1] - out[0]


def loop(robot: Robot, models: tuple[Any, Any], q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray,
         speeds: np.ndarray, counted: np.ndarray, trial_load: float) -> float:
    """m_load (kg) from the Pinocchio torques: per motor and point the load interval inside the motor band
    ±T_s − (T_s/w_nl)·speed, the smallest upper end over the counted motors and the points."""
    tau_nl, tau_l = joint_torques(robot, models, q, qdot, qddot)
    return motor_capacity(robot, tau_nl, tau_l, speeds, counted, trial_load)


def motor_capacity(robot: Robot, tau_nl: np.ndarray, tau_l: np.ndarray, speeds: np.ndarray, counted: np.ndarray,
                   trial_load: float) -> float:
    """m_load (kg) from joint torques without load and per trial load (one row per point), computed here by hand
    (not by the pipeline): per motor and point the load interval inside the motor band ±T_s − (T_s/w_nl)·speed, the
    smallest upper end over the counted motors and the points."""
    ts, wnl = robot.motor_vectors()
    upper, lower = ts - ts / wnl * speeds, -ts - ts / wnl * speeds
    with np.errstate(divide="ignore", invalid="ignore"):
        hi = np.where(tau_l > 0, (upper - tau_nl) / tau_l, np.where(tau_l < 0, (lower - tau_nl) / tau_l, np.inf))
    return float(np.min(hi[:, counted[: robot.n + 2]]) * trial_load)
