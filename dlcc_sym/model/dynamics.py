"""Inverse dynamics: recursive Newton–Euler for the arm (eqs 10–14) and the base's Newton–Euler equations.

The arm moves in the horizontal plane, so gravity (vertical) produces no joint torque and drops out; vectors are
written in the world frame, which for a planar chain is the paper's recursion with R_i^{i+1} applied implicitly.
The base motion is prescribed by q, qdot, qddot; the wheels' longitudinal forces and the lateral (no-slip) force
follow from the base's own Newton–Euler equations with the arm's reaction at F. Wheel inertia is neglected.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .kinematics import Geometry, cross2, normal, unit


@dataclass(frozen=True)
class ArmWrench:
    """Result of the arm's Newton–Euler pass.

    tau : arm joint torques (n), N·m.
    f1 : force the base exerts on link 1 at F (2), N.
    n1 : moment the base exerts on link 1 about F, N·m (= tau[0] for a revolute joint).
    a_com : the links' mass-centre accelerations (2 each), m/s², world frame. a_tip : the tip's.
    """

    tau: ca.SX
    f1: ca.SX
    n1: ca.SX
    a_com: tuple[ca.SX, ...]
    a_tip: ca.SX


def arm_newton_euler(geo: Geometry, qd: ca.SX, qdd: ca.SX, tip_mass: ca.SX) -> ArmWrench:
    """Recursive Newton–Euler (eqs 10–14) with the base motion prescribed and a point mass at the tip.

    Forward: omega_i, alpha_i and the acceleration of every joint and mass centre, starting from F's acceleration
    (xddot_f, yddot_f). Backward: f_i = f_{i+1} + m_i a_ci (12), n_i = n_{i+1} + I_i alpha_i + (c_i − P_i) x m_i a_ci
    + (P_{i+1} − P_i) x f_{i+1} (13), tau_i = n_i·z (14); f_{n+1} = tip_mass·a_tip, n_{n+1} = 0.
    """
    n = geo.n
    par = geo.params
    omega, alpha = qd[2], qdd[2]
    a_joint = qdd[0:2]
    a_com, alphas = [], []
    for i in range(n):
        omega = omega + qd[3 + i]
        alpha = alpha + qdd[3 + i]
        # acceleration of a point at distance d along link i, relative to the link's joint: d·(alpha ν − omega² e)
        relative = alpha * normal(geo.phi[i]) - omega**2 * unit(geo.phi[i])
        a_com.append(a_joint + par.com[i] * relative)
        a_joint = a_joint + par.length[i] * relative
        alphas.append(alpha)
    a_tip = a_joint
    f = tip_mass * a_tip
    moment = ca.SX(0)
    taus = [None] * n
    for i in reversed(range(n)):
        force_i = par.mass[i] * a_com[i]
        r_com = geo.coms[i] - geo.joints[i]
        r_next = geo.joints[i + 1] - geo.joints[i]
        moment = moment + par.inertia[i] * alphas[i] + cross2(r_com, force_i) + cross2(r_next, f)
        f = f + force_i
        taus[i] = moment
    return ArmWrench(tau=ca.vertcat(*taus), f1=f, n1=moment, a_com=tuple(a_com), a_tip=a_tip)


@dataclass(frozen=True)
class BaseForces:
    """Result of the base's Newton–Euler equations.

    right, left : longitudinal wheel-ground forces, N. lateral : the no-slip force along the axle, N.
    wheel_torques : (right, left) = wheel_radius·force, N·m. wheel_speeds : (right, left) wheel rates, rad/s.
    a_centre : G's acceleration (2), m/s², world frame.
    """

    right: ca.SX
    left: ca.SX
    lateral: ca.SX
    wheel_torques: ca.SX
    wheel_speeds: ca.SX
    a_centre: ca.SX


def base_newton_euler(geo: Geometry, qd: ca.SX, qdd: ca.SX, arm: ArmWrench) -> BaseForces:
    """The base as a rigid body at G under the wheel forces and the arm's reaction (−f1, −n1) at F.

    m_b a_G = (F_R + F_L) e + F_lat ν − f1;  I_b theta0ddot = b (F_R − F_L) − n1 − (F − G) x f1,
    with e the heading, ν the left normal, b the half track; the right wheel sits at G − b ν.
    """
    par = geo.params
    th0 = geo.theta[0]
    e, nrm = unit(th0), normal(th0)
    w0, a0 = qd[2], qdd[2]
    a_centre = qdd[0:2] - par.l0 * (a0 * nrm - w0**2 * e)
    push = par.m_base * a_centre + arm.f1
    total = ca.dot(e, push)
    lateral = ca.dot(nrm, push)
    turning = (par.i_base * a0 + arm.n1 + cross2(geo.mount - geo.centre, arm.f1)) / par.half_track
    right = (total + turning) / 2
    left = (total - turning) / 2
    v = ca.dot(e, qd[0:2])  # G's forward speed equals F's: F − G lies along e
    speeds = ca.vertcat(v + par.half_track * w0, v - par.half_track * w0) / par.wheel_radius
    return BaseForces(right, left, lateral, par.wheel_radius * ca.vertcat(right, left), speeds, a_centre)
