"""Symbolic recursive Newton–Euler with gravity for a serial arm on a moving root (CasADi SX).

The classical Newton–Euler recursion in body coordinates (Luh, Walker and Paul 1980; Featherstone's RNEA with the
spatial vectors split into their angular and linear 3-vectors and classical, not spatial, accelerations): the same
recursion as the planar `dynamics.arm_newton_euler`, in three dimensions. Classical accelerations because the mass
centres' and the tool's world accelerations are outputs (the tip-over limit and the plots read them).

Forward, body i from its parent p (E = R_{p,i}ᵀ, r = joint i's origin in p, s = the axis, all in body coordinates):
    ω_i = E ω_p + s q̇_i,      α_i = E α_p + s q̈_i + ω_i × s q̇_i                        (revolute)
    a_i = E (a_p + α_p × r + ω_p × (ω_p × r)) [+ 2 ω_i × s q̇_i + s q̈_i]                 ([prismatic])
with the root's a_0 = R_0ᵀ(a_root − g): gravity enters as an upward acceleration of the root (g is the free-fall
acceleration, world frame, e.g. (0, 0, −9.81)). Mass centre c_i: a_ci = a_i + α_i × c_i + ω_i × (ω_i × c_i).
Backward, from the tool: the end effector (a point mass m_t at the tool frame's origin t: f = m_t a_t, n = t × f)
and the load (a point mass too, or a rigid body about t that adds m_L (J α + ω × J ω) to n):
    f_i = m_i a_ci + R_{i,i+1} f_{i+1},
    n_i = I_i α_i + ω_i × I_i ω_i + c_i × m_i a_ci + R_{i,i+1} n_{i+1} + r_{i+1} × R_{i,i+1} f_{i+1},
    τ_i = s·n_i (revolute) or s·f_i (prismatic).
Only products with the numeric structure are formed; CasADi differentiates nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from .urdf import Chain, ChainJoint


@dataclass(frozen=True)
class RootMotion:
    """The base_link frame's motion, all world-frame SX: rotation R (3x3, base_link to world), position (3, its
    origin), angular_velocity (3), angular_acceleration (3), acceleration (3, of its origin)."""

    rotation: ca.SX
    position: ca.SX
    angular_velocity: ca.SX
    angular_acceleration: ca.SX
    acceleration: ca.SX


def planar_root(q: ca.SX, qd: ca.SX, qdd: ca.SX, height: float | ca.SX = 0.0) -> RootMotion:
    """A root moving in the horizontal plane: q = (x, y, θ) of its origin and heading, their world rates; the origin
    at `height` above the ground (z up)."""
    c, s = ca.cos(q[2]), ca.sin(q[2])
    rotation = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
    return RootMotion(
        rotation=rotation,
        position=ca.vertcat(q[0], q[1], height),
        angular_velocity=ca.vertcat(0, 0, qd[2]),
        angular_acceleration=ca.vertcat(0, 0, qdd[2]),
        acceleration=ca.vertcat(qdd[0], qdd[1], 0),
    )


def _axis_rotation(axis: tuple[float, float, float], c: ca.SX, s: ca.SX) -> ca.SX:
    """Rodrigues, R = c·I + s·[a]× + (1 − c)·a aᵀ, entry by entry with the numeric coefficients: an axis along a
    coordinate gives the familiar sparse matrix (no 1 − (1 − c) terms)."""
    a = axis
    cross = ((0.0, -a[2], a[1]), (a[2], 0.0, -a[0]), (-a[1], a[0], 0.0))
    rows = []
    for i in range(3):
        row = []
        for j in range(3):
            outer = a[i] * a[j]
            entry = ca.SX(outer) + ((1.0 if i == j else 0.0) - outer) * c + cross[i][j] * s
            row.append(entry)
        rows.append(ca.horzcat(*row))
    return ca.vertcat(*rows)


def _joint_transform(joint: ChainJoint, q: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(R_{p,i}, r_{p,i}): joint frame i in its parent moving frame at q (origin · joint motion)."""
    origin = joint.origin_matrix()
    rot0, pos0 = ca.DM(origin[:3, :3]), ca.DM(origin[:3, 3])
    axis = ca.DM(joint.axis)
    if joint.prismatic:
        return ca.SX(rot0), pos0 + ca.mtimes(rot0, axis) * q
    return ca.mtimes(rot0, _axis_rotation(joint.axis, ca.cos(q), ca.sin(q))), ca.SX(pos0)


def _point(pos: ca.SX, rot: ca.SX, tool: np.ndarray) -> tuple[ca.SX, ca.SX]:
    return pos + ca.mtimes(rot, ca.DM(tool[:3, 3])), ca.mtimes(rot, ca.DM(tool[:3, :3]))


@dataclass(frozen=True)
class ArmKinematics:
    """World poses: each joint frame's origin (3) and rotation (3x3), joints 1..n, and the tool frame's."""

    joint_positions: tuple[ca.SX, ...]
    joint_rotations: tuple[ca.SX, ...]
    tool_position: ca.SX
    tool_rotation: ca.SX


def forward(chain: Chain, q: ca.SX, root_R: ca.SX, root_p: ca.SX) -> ArmKinematics:
    """Forward kinematics from the base_link frame's world pose (root_R, root_p)."""
    rot, pos = root_R, root_p
    positions, rotations = [], []
    for i, joint in enumerate(chain.joints):
        rel_rot, rel_pos = _joint_transform(joint, q[i])
        pos = pos + ca.mtimes(rot, rel_pos)
        rot = ca.mtimes(rot, rel_rot)
        positions.append(pos)
        rotations.append(rot)
    tool_pos, tool_rot = _point(pos, rot, chain.tool_matrix())
    return ArmKinematics(tuple(positions), tuple(rotations), tool_pos, tool_rot)


@dataclass(frozen=True)
class ArmDynamics:
    """Result of `rnea`.

    tau : (n) joint torques (N·m) or forces (N). force, moment : (3, 3) the wrench the root exerts on the arm
        (gravity included), the moment about the root frame's origin, world frame, N and N·m.
    tool_position, tool_rotation, tool_acceleration : the tool frame's world origin (m), orientation, and the
        acceleration of its origin (m/s², world, gravity not included: the real acceleration).
    tool_angular_velocity, tool_angular_acceleration : the tool's (= the last body's), world frame, rad/s, rad/s².
    com_positions, com_accelerations : per body its mass centre's world position (m) and acceleration (m/s²).
    """

    tau: ca.SX
    force: ca.SX
    moment: ca.SX
    tool_position: ca.SX
    tool_rotation: ca.SX
    tool_acceleration: ca.SX
    tool_angular_velocity: ca.SX
    tool_angular_acceleration: ca.SX
    com_positions: tuple[ca.SX, ...]
    com_accelerations: tuple[ca.SX, ...]


def body_inertial(inertia: ca.SX, i: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Body i's (mass, mass centre (3), inertia tensor about it (3x3)) from a vector of 10 per body
    (`ArmInertia.vector()` layout)."""
    v = inertia[10 * i : 10 * i + 10]
    ixx, ixy, ixz, iyy, iyz, izz = (v[4 + k] for k in range(6))
    tensor = ca.vertcat(ca.horzcat(ixx, ixy, ixz), ca.horzcat(ixy, iyy, iyz), ca.horzcat(ixz, iyz, izz))
    return v[0], v[1:4], tensor


def _transport(omega: ca.SX, alpha: ca.SX, acc: ca.SX, r: ca.SX) -> ca.SX:
    """Acceleration of a point r of a rigid frame whose origin accelerates by acc."""
    return acc + ca.cross(alpha, r) + ca.cross(omega, ca.cross(omega, r))


def rnea(chain: Chain, inertia: ca.SX, q: ca.SX, qd: ca.SX, qdd: ca.SX, root: RootMotion, gravity: ca.SX,
         tip_mass: ca.SX, tip_gyration: np.ndarray | None = None, load: ca.SX | float = 0.0) -> ArmDynamics:
    """Inverse dynamics of the arm on the moving root with gravity, a point mass `tip_mass` (the end effector) and
    a load `load` at the tool.

    inertia : (10 n) the bodies' inertials in the layout of `ArmInertia.vector()`.
    q, qd, qdd : (n) joint positions, rates, accelerations. gravity : (3) world free-fall acceleration.
    tip_gyration : (3x3) m², the load's inertia tensor per kg about its mass centre (the tool point), in the tool
        frame: the load is a rigid body of inertia load·tip_gyration, not a point (None: a point mass). The end
        effector stays a point mass. Every quantity stays affine in tip_mass and load.
    """
    n = chain.n
    R0 = root.rotation
    omega = ca.mtimes(R0.T, root.angular_velocity)
    alpha = ca.mtimes(R0.T, root.angular_acceleration)
    acc = ca.mtimes(R0.T, root.acceleration - gravity)
    rot, pos = R0, root.position
    frames, states, com_pos, com_acc, parts = [], [], [], [], []
    for i, joint in enumerate(chain.joints):
        rel_rot, rel_pos = _joint_transform(joint, q[i])
        E = rel_rot.T
        s = ca.DM(joint.axis)
        acc = ca.mtimes(E, _transport(omega, alpha, acc, rel_pos))
        omega, alpha = ca.mtimes(E, omega), ca.mtimes(E, alpha)
        if joint.prismatic:
            acc = acc + 2 * ca.cross(omega, s * qd[i]) + s * qdd[i]
        else:
            omega = omega + s * qd[i]
            alpha = alpha + s * qdd[i] + ca.cross(omega, s * qd[i])
        pos = pos + ca.mtimes(rot, rel_pos)
        rot = ca.mtimes(rot, rel_rot)
        mass, com, tensor = body_inertial(inertia, i)
        a_com = _transport(omega, alpha, acc, com)
        force = mass * a_com
        moment = ca.mtimes(tensor, alpha) + ca.cross(omega, ca.mtimes(tensor, omega)) + ca.cross(com, force)
        frames.append((rel_rot, rel_pos))
        states.append((s, force, moment))
        com_pos.append(pos + ca.mtimes(rot, com))
        com_acc.append(ca.mtimes(rot, a_com) + gravity)
        parts.append(joint.prismatic)
    tool = chain.tool_matrix()
    tool_r = ca.DM(tool[:3, 3])
    a_tool = _transport(omega, alpha, acc, tool_r)
    f = (tip_mass + load) * a_tool
    m = ca.cross(tool_r, f)
    if tip_gyration is not None:  # the load's own rotation: I α + ω × I ω about its centre, in the last body's frame
        rt = tool[:3, :3]
        per_kg = ca.DM(rt @ np.asarray(tip_gyration, dtype=float) @ rt.T)
        m = m + load * (ca.mtimes(per_kg, alpha) + ca.cross(omega, ca.mtimes(per_kg, omega)))
    tool_omega, tool_alpha = ca.mtimes(rot, omega), ca.mtimes(rot, alpha)
    taus = [None] * n
    for i in reversed(range(n)):
        s, force, moment = states[i]
        if i + 1 < n:  # bring the child's wrench into body i's frame, the moment about body i's origin
            child_rot, child_pos = frames[i + 1]
            f = ca.mtimes(child_rot, f)
            m = ca.mtimes(child_rot, m) + ca.cross(child_pos, f)
        f = f + force
        m = m + moment
        taus[i] = ca.dot(s, f) if parts[i] else ca.dot(s, m)
    first_rot, first_pos = frames[0]
    f_root = ca.mtimes(first_rot, f)
    m_root = ca.mtimes(first_rot, m) + ca.cross(first_pos, f_root)
    tool_pos, tool_rot = _point(pos, rot, tool)
    return ArmDynamics(
        tau=ca.vertcat(*taus),
        force=ca.mtimes(R0, f_root),
        moment=ca.mtimes(R0, m_root),
        tool_position=tool_pos,
        tool_rotation=tool_rot,
        tool_acceleration=ca.mtimes(rot, a_tool) + gravity,
        tool_angular_velocity=tool_omega,
        tool_angular_acceleration=tool_alpha,
        com_positions=tuple(com_pos),
        com_accelerations=tuple(com_acc),
    )
