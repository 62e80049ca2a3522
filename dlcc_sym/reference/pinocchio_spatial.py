"""A Pinocchio reference for URDF robots: the whole robot as one Pinocchio model and the loop a robotics engineer
would write by hand given the motion (`pin.rnea` without and with the load at every grid point, then the load
interval per motor and point).

Needs `pin` (the `test` extra). The model: a free-flyer root at the base's ground frame under G (z up), the base's
own mass at height h_base, the URDF arm (joints off dlcc's chain locked at 0, as dlcc folds them) appended at the
mount, the end effector and the load at the tool point (a point mass, or a body of the robot's
`load_gyration`). Pinocchio's rnea then gives the wrench the
ground must supply (in the root's frame: x along the heading) and the arm's joint torques; the wheels' forces follow
from the axle's statics: F_R + F_L = f_x, b·(F_R − F_L) = m_z (about G), the no-slip force f_y; the ZMP from the
same wrench: ZMP − G = (−m_y, m_x)/f_z in the base frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..model.rigid import inertia_matrix
from ..model.robot import Robot
from .pinocchio_ref import motor_capacity


def reduced_model(pin: Any, path: Any, arm: Any, folded: dict[str, float], root: Any = None) -> Any:
    """The URDF as Pinocchio reads it (fixed base, or on the root joint `root`), every joint off dlcc's chain
    (`arm.chain`) locked at `folded` (or 0), as dlcc folds them."""
    full = pin.buildModelFromUrdf(str(path)) if root is None else pin.buildModelFromUrdf(str(path), root)
    q_lock = pin.neutral(full)
    lock = []
    for j in range(1 if root is None else 2, full.njoints):
        name = full.names[j]
        if name in arm.chain.names:
            continue
        lock.append(j)
        if name in folded:
            q_lock[full.joints[j].idx_q] = folded[name]
    return pin.buildReducedModel(full, lock, q_lock)


def build_model(robot: Robot, load: float = 0.0) -> Any:
    """The Pinocchio model of a URDF `robot`: its end effector (`ee_mass`, a point mass) and `load` kg (a body of
    the robot's `load_gyration`, or a point mass) at the tool point."""
    import pinocchio as pin

    arm = robot.urdf
    if arm is None:
        raise ValueError("pinocchio_spatial: a URDF robot is needed (pinocchio_ref models the planar arm)")
    arm_model = reduced_model(pin, arm.path, arm, dict(arm.locked))
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "ground")
    b = robot.base
    h = robot.support.h_base if robot.support is not None else 0.0
    model.appendBodyToJoint(root, pin.Inertia(b.mass, np.array([0.0, 0.0, h]), np.diag([1.0, 1.0, b.inertia])),
                            pin.SE3.Identity())
    frame = model.addFrame(pin.Frame("mount", root, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    model = pin.appendModel(model, arm_model, frame, pin.SE3(np.array(robot.mount)))
    last = model.getJointId(arm.chain.names[-1])
    tool = np.array(arm.chain.tool)  # the tool frame in the last joint's frame
    if robot.ee_mass:
        model.appendBodyToJoint(last, pin.Inertia(robot.ee_mass, tool[:3, 3], np.zeros((3, 3))), pin.SE3.Identity())
    if load:
        inertia = np.zeros((3, 3))
        if robot.load_gyration is not None:  # the load's inertia per kg (tool frame) in the last joint's frame
            inertia = load * tool[:3, :3] @ inertia_matrix(robot.load_gyration) @ tool[:3, :3].T
        model.appendBodyToJoint(last, pin.Inertia(load, tool[:3, 3], inertia), pin.SE3.Identity())
    model.gravity = pin.Motion(np.array([0.0, 0.0, -robot.gravity, 0.0, 0.0, 0.0]))
    return model


def state(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, model: Any = None) -> tuple[np.ndarray, ...]:
    """Pinocchio's (q, v, a) of the free-flyer at the ground frame under G from dlcc's (x_f, y_f, theta0, arm) and
    their rates, plus G and the base rotation: G = F − l0·e, its rates by differentiation; the free flyer's velocity
    in its own frame and its spatial acceleration (the local velocity's derivative). With `model` (`build_model`'s),
    the arm's joints are placed by name, a continuous joint's configuration as (cos q, sin q); without it the arm's
    coordinates follow the free flyer's as they are (no continuous joint)."""
    import pinocchio as pin

    l0 = robot.base.l0
    th, w, al = q[2], qd[2], qdd[2]
    e, nu = np.array([np.cos(th), np.sin(th)]), np.array([-np.sin(th), np.cos(th)])
    g = q[:2] - l0 * e
    gd = qd[:2] - l0 * w * nu
    gdd = qdd[:2] - l0 * (al * nu - w * w * e)
    c, s = np.cos(th), np.sin(th)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    v = rot.T @ np.array([*gd, 0.0])
    omega = np.array([0.0, 0.0, w])
    a = rot.T @ np.array([*gdd, 0.0]) - np.cross(omega, v)
    quat = pin.Quaternion(rot).coeffs()
    qp = np.concatenate([[g[0], g[1], 0.0], quat, q[3:]])
    vp, ap = np.concatenate([v, omega, qd[3:]]), np.concatenate([a, [0.0, 0.0, al], qdd[3:]])
    if model is not None:
        qp, vp, ap = np.concatenate([qp[:7], np.zeros(model.nq - 7)]), vp.copy(), ap.copy()
        for name, value, rate, accel in zip(robot.urdf.chain.names, q[3:], qd[3:], qdd[3:], strict=True):
            joint = model.joints[model.getJointId(name)]
            qp[joint.idx_q:joint.idx_q + joint.nq] = [np.cos(value), np.sin(value)] if joint.nq == 2 else [value]
            vp[joint.idx_v], ap[joint.idx_v] = rate, accel
    return qp, vp, ap, g, rot


def point(robot: Robot, model: Any, data: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """(arm torques, wheel torques (right, left), no-slip force, ZMP (world)) at one point of the motion."""
    import pinocchio as pin

    qp, vp, ap, g, rot = state(robot, q, qd, qdd, model)
    tau = pin.rnea(model, data, qp, vp, ap)
    f, m = tau[:3], tau[3:6]
    arm = np.array([tau[model.joints[model.getJointId(name)].idx_v] for name in robot.urdf.chain.names])
    b, r = robot.base.half_track, robot.base.wheel_radius
    right, left = (f[0] + m[2] / b) / 2, (f[0] - m[2] / b) / 2
    zmp = g + (rot[:2, :2] @ np.array([-m[1], m[0]])) / f[2]
    return arm, r * np.array([right, left]), float(f[1]), zmp


def joint_torques(robot: Robot, models: tuple[Any, Any], q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(tau without load, tau of the trial load), (m, n+2): arm joints, wheel_right, wheel_left, by `pin.rnea` at
    every point of the motion; `models` without and with the trial load."""
    n = robot.n
    out = []
    for model in models:
        data = model.createData()
        tau = np.empty((q.shape[0], n + 2))
        for k in range(q.shape[0]):
            arm, wheels, _, _ = point(robot, model, data, q[k], qdot[k], qddot[k])
            tau[k, :n], tau[k, n:] = arm, wheels
        out.append(tau)
    return out[0], out[1] - out[0]


def loop(robot: Robot, models: tuple[Any, Any], q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray,
         speeds: np.ndarray, counted: np.ndarray, trial_load: float) -> float:
    """m_load (kg) from the Pinocchio torques: per motor and point the load interval inside the motor band
    ±T_s − (T_s/w_nl)·speed, the smallest upper end over the counted motors and the points (motors only)."""
    tau_nl, tau_l = joint_torques(robot, models, q, qdot, qddot)
    return motor_capacity(robot, tau_nl, tau_l, speeds, counted, trial_load)
