"""The arm kinds: what the model needs from an arm, whatever its kind.

`Model` is written once for every arm on the differentially driven base; an arm kind gives it

* `parameters()`: the symbolic parameter vector p (its layout is the robot's `parameter_vector()`),
* `geometry(q, params)`: the mechanism's positions as expressions of q = (x_f, y_f, theta0, q_1..q_n): `mount` F and
  `centre` G (planar, 2), `theta` (theta0, q_1..q_n), `tip` (the tool point, `task_dim` coordinates), `joints`,
  and `no_slip_row()`,
* `wrench(geo, qd, qdd, tip_mass)`: the arm's inverse dynamics with the base motion prescribed: the joint torques
  `tau` and what the base's own Newton–Euler equations need, `f1` (the horizontal force the base exerts on the arm,
  world frame) and `n1` (its moment about the vertical through F),
* `balance(geo, support, base, arm)`: the weight W and the gravito-inertial moment about G for the tip-over and
  traction limits (`limits.Balance`).

`PlanarArm` is the paper's arm in the horizontal plane; `spatial.SpatialArm` a URDF chain with gravity.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .dynamics import ArmWrench, BaseForces, arm_newton_euler
from .kinematics import Geometry, ParamSymbols, unit
from .support import SupportSymbols


def base_frame(heading: ca.SX, v: ca.SX) -> ca.SX:
    """A world-frame horizontal vector in the base frame (x along the heading, y to the left)."""
    e = unit(heading)
    return ca.vertcat(e[0] * v[0] + e[1] * v[1], -e[1] * v[0] + e[0] * v[1])


@dataclass(frozen=True)
class Balance:
    """W = w0 + m·w1 (N), the weight the ground carries, and Q_b = q0 + m·q1 (N·m, base frame), the gravito-inertial
    moment vector about G rotated so that ZMP − G = Q_b / W, without load and per kg of load at the tip."""

    w0: ca.SX
    q0: ca.SX
    w1: ca.SX
    q1: ca.SX


@dataclass(frozen=True)
class PlanarArm:
    """The paper's planar n-link arm of revolute joints in the horizontal plane (gravity along the joint axes)."""

    n: int
    kind = "planar"
    task_dim = 2
    position_labels = ("x_e", "y_e")

    def parameters(self) -> ParamSymbols:
        return ParamSymbols.create(self.n)

    def geometry(self, q: ca.SX, params: ParamSymbols) -> Geometry:
        return Geometry.create(q, params)

    def wrench(self, geo: Geometry, qd: ca.SX, qdd: ca.SX, tip_mass: ca.SX, load: ca.SX | float = 0.0
               ) -> ArmWrench:
        """The end effector `tip_mass` and the `load`: both point masses at the tip."""
        return arm_newton_euler(geo, qd, qdd, tip_mass + load)

    def balance(self, geo: Geometry, sup: SupportSymbols, base: BaseForces, arm: ArmWrench) -> Balance:
        """Q = Σ m_i (g (r_i − G) − z_i a_i) over the base (at G, height h_base), the links' mass centres, the
        end-effector mass and the load (at the tip, height h_arm): weights and d'Alembert forces, no moment about
        horizontal axes (every body moves in the plane h_arm and turns about z only)."""
        par = geo.params
        g, centre = sup.g, geo.centre
        q0 = -sup.h_base * par.m_base * base.a_centre  # the base's weight acts at G itself: no moment about G
        mass = par.m_base + par.m_ee
        for i in range(geo.n):
            q0 = q0 + par.mass[i] * (g * (geo.coms[i] - centre) - sup.h_arm * arm.a_com[i])
            mass = mass + par.mass[i]
        per_kg = g * (geo.tip - centre) - sup.h_arm * arm.a_tip
        q0 = q0 + par.m_ee * per_kg
        heading = geo.theta[0]
        return Balance(g * mass, base_frame(heading, q0), g, base_frame(heading, per_kg))
