"""The spatial arm kind: a URDF chain with gravity on the differentially driven base (`arm.PlanarArm`'s sibling).

Frames: the base's ground frame sits at G (the wheel-axle midpoint) on the ground, x along the heading theta0, z up.
The chain's base_link frame is at the constant `mount` pose in that frame (4x4), so its world pose is
Rz(theta0)·mount with origin (G, 0) + Rz(theta0)·t_mount. q = (x_f, y_f, theta0, q_1..q_n): F = G + l0·(cos theta0,
sin theta0) is the base point the `base_position` family prescribes (l0 > 0, as for the planar arm), q_i the
chain's moving joints. The tool point (x_e, y_e, z_e) is the chain's tool frame origin.

Parameters p (`parameter_vector` of a URDF robot): l0, m_base, i_base, wheel_radius, half_track, m_ee (as the planar
arm's first six), g (free fall, m/s², along −z), the fixed body's 10 (base_link and the links rigidly attached to it:
they ride on the base), then 10 per moving body (`spatial.urdf.ArmInertia.vector`). m_base and i_base are the base's
mass and inertia about G *besides* the fixed body (zero when the URDF holds the whole base).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..errors import ParameterError
from ..model.arm import Balance, base_frame
from ..model.dynamics import BaseForces
from ..model.kinematics import BASE_FIELDS, BaseParams, normal, unit
from ..model.rigid import inertia_matrix
from ..model.support import SupportSymbols
from .rnea import RootMotion, body_inertial, forward, rnea

if TYPE_CHECKING:
    from .urdf import Chain

IDENTITY = tuple(tuple(1.0 if i == j else 0.0 for j in range(4)) for i in range(4))
BASE_PARAMS = BASE_FIELDS + 1
"""p's entries before the bodies: the base's (`BaseParams`), then g."""


@dataclass(frozen=True)
class SpatialParams(BaseParams):
    """The symbolic p of a spatial arm (layout: the module docstring)."""

    gravity: ca.SX
    fixed: ca.SX
    inertia: ca.SX

    @classmethod
    def create(cls, n: int) -> SpatialParams:
        p = ca.SX.sym("p", BASE_PARAMS + 10 + 10 * n)
        return cls(**BaseParams.fields(p), gravity=p[BASE_FIELDS], fixed=p[BASE_PARAMS:BASE_PARAMS + 10],
                   inertia=p[BASE_PARAMS + 10:])


def _rz(angle: ca.SX) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


@dataclass(frozen=True)
class SpatialGeometry:
    """Positions of a spatial arm on the base as expressions of q and p (the attributes `Model` and the redundancy
    families read: q, params, theta, mount, centre, tip, joints; plus the root and tool frames)."""

    q: ca.SX
    params: SpatialParams
    theta: tuple[ca.SX, ...]
    mount: ca.SX
    centre: ca.SX
    root_rotation: ca.SX
    root_position: ca.SX
    joints: tuple[ca.SX, ...]
    tool_rotation: ca.SX

    @property
    def n(self) -> int:
        return len(self.theta) - 1

    axes: tuple[int, ...] = (0, 1, 2)

    @property
    def tip(self) -> ca.SX:
        """The task's tool coordinates (`SpatialArm.axes` of the tool point)."""
        return ca.vertcat(*[self.joints[-1][i] for i in self.axes])

    @property
    def tool(self) -> ca.SX:
        """The tool point (3), world frame."""
        return self.joints[-1]

    def no_slip_row(self) -> ca.SX:
        """J_c: G's lateral velocity per unit qdot (= 0), normal(theta0)ᵀ ∂G/∂q, as for the planar arm."""
        return ca.mtimes(normal(self.theta[0]).T, ca.jacobian(self.centre, self.q))


@dataclass(frozen=True)
class SpatialWrench:
    """The arm's inverse dynamics on the base (`SpatialArm.wrench`).

    tau : joint torques/forces. f1 : (2) horizontal force the base exerts on the arm (world). n1 : its moment about
    the vertical through F. force, moment : the whole wrench the base exerts on the arm and the fixed body (world,
    the moment about the root origin), gravity included. tool_position, tool_acceleration : world, m and m/s².
    tool_rotation, tool_angular_velocity, tool_angular_acceleration : the tool frame's, world.
    """

    tau: ca.SX
    f1: ca.SX
    n1: ca.SX
    force: ca.SX
    moment: ca.SX
    root_position: ca.SX
    tool_position: ca.SX
    tool_acceleration: ca.SX
    tool_rotation: ca.SX
    tool_angular_velocity: ca.SX
    tool_angular_acceleration: ca.SX


AXES = ("x_e", "y_e", "z_e")


@dataclass(frozen=True)
class SpatialArm:
    """A serial URDF arm (`spatial.urdf.Chain`, structural) at the constant `mount` pose on the base.

    axes : which world coordinates of the tool point the task prescribes (0, 1, 2 = x, y, z; default all three).
        An arm whose tool stays in a horizontal plane (the paper's) prescribes (0, 1): its z is no task variable.
    load_gyration : the load's inertia per kg about the tool point, tool frame (ixx, ixy, ixz, iyy, iyz, izz in
        m²), or None: a point mass.
    """

    chain: Chain
    mount: tuple[tuple[float, ...], ...] = IDENTITY
    axes: tuple[int, ...] = (0, 1, 2)
    load_gyration: tuple[float, ...] | None = None
    kind = "spatial"

    def __post_init__(self) -> None:
        if not self.axes or len(set(self.axes)) != len(self.axes) or not set(self.axes) <= {0, 1, 2}:
            raise ParameterError(f"axes: give distinct tool coordinates among 0, 1, 2 (x, y, z), got {self.axes}")

    @property
    def n(self) -> int:
        return self.chain.n

    @property
    def task_dim(self) -> int:
        return len(self.axes)

    @property
    def position_labels(self) -> tuple[str, ...]:
        return tuple(AXES[i] for i in self.axes)

    def parameters(self) -> SpatialParams:
        return SpatialParams.create(self.n)

    def geometry(self, q: ca.SX, params: SpatialParams) -> SpatialGeometry:
        n = q.numel() - 3
        theta = tuple(q[2 + i] for i in range(n + 1))
        mount = q[0:2]
        centre = mount - params.l0 * unit(theta[0])
        m = np.array(self.mount, dtype=float)
        rz = _rz(theta[0])
        root_r = ca.mtimes(rz, ca.DM(m[:3, :3]))
        root_p = ca.vertcat(centre, 0) + ca.mtimes(rz, ca.DM(m[:3, 3]))
        kin = forward(self.chain, q[3:], root_r, root_p)
        joints = (root_p, *kin.joint_positions, kin.tool_position)
        return SpatialGeometry(q, params, theta, mount, centre, root_r, root_p, joints, kin.tool_rotation, self.axes)

    def root_motion(self, geo: SpatialGeometry, qd: ca.SX, qdd: ca.SX) -> RootMotion:
        """The base_link frame's world motion from the base's rates (chain rule on the root's position):
        a = J(q)·q̈ + (∂(J(q)·v)/∂q)·v at v = q̇, with v a symbol of its own while differentiating. qd is often an
        expression of q itself (q̇ = J_a⁻¹[Ẋ; 0] in the point kernels): differentiating J(q)·qd through it would add
        J·(∂q̇/∂q)·q̇, a term no rigid-body motion has."""
        q, pos = geo.q, geo.root_position
        v = ca.SX.sym("v", q.numel())
        curvature = ca.jtimes(ca.jtimes(pos, q, v), q, v)
        acc = ca.jtimes(pos, q, qdd) + ca.substitute(curvature, v, qd)
        return RootMotion(geo.root_rotation, pos, ca.vertcat(0, 0, qd[2]), ca.vertcat(0, 0, qdd[2]), acc)

    def wrench(self, geo: SpatialGeometry, qd: ca.SX, qdd: ca.SX, tip_mass: ca.SX, load: ca.SX | float = 0.0
               ) -> SpatialWrench:
        """Newton–Euler of the chain (`rnea`, gravity −g·z) plus the fixed body riding on the root; the end effector
        `tip_mass` is a point mass at the tool, the `load` there a body of `load_gyration` (or a point mass)."""
        par = geo.params
        gravity = ca.vertcat(0, 0, -par.gravity)
        root = self.root_motion(geo, qd, qdd)
        dyn = rnea(self.chain, par.inertia, geo.q[3:], qd[3:], qdd[3:], root, gravity, tip_mass, self.gyration(),
                   load)
        # the fixed body: a rigid body of the root frame
        rot, omega, alpha = root.rotation, root.angular_velocity, root.angular_acceleration
        mass, com, local = body_inertial(par.fixed, 0)
        com = ca.mtimes(rot, com)
        tensor = ca.mtimes(ca.mtimes(rot, local), rot.T)
        a_com = root.acceleration + ca.cross(alpha, com) + ca.cross(omega, ca.cross(omega, com))
        f_fixed = mass * (a_com - gravity)
        m_fixed = ca.cross(com, f_fixed) + ca.mtimes(tensor, alpha) + ca.cross(omega, ca.mtimes(tensor, omega))
        force, moment = dyn.force + f_fixed, dyn.moment + m_fixed
        d = root.position[0:2] - geo.mount
        n1 = moment[2] + d[0] * force[1] - d[1] * force[0]
        return SpatialWrench(dyn.tau, force[0:2], n1, force, moment, root.position, dyn.tool_position,
                             dyn.tool_acceleration, dyn.tool_rotation, dyn.tool_angular_velocity,
                             dyn.tool_angular_acceleration)

    def gyration(self) -> np.ndarray | None:
        """The load's inertia per kg as a 3x3 tensor (tool frame), or None."""
        return None if self.load_gyration is None else inertia_matrix(self.load_gyration)

    def balance(self, geo: SpatialGeometry, sup: SupportSymbols, base: BaseForces, arm: SpatialWrench) -> Balance:
        """The ground's reaction, W = m_base·g + F_z and the moment M about the ground point under G; ZMP − G =
        (−M_y, M_x)/W (world), from every body's weight, d'Alembert force and rate of angular momentum: the wrench
        the base passes to the arm (gravity included) plus the base's own mass at G, height h_base. Per kg of load
        at the tool: w1 = g + a_z and M1 = (tool − G) × (a − g)."""
        par = geo.params
        g = par.gravity
        ground = ca.vertcat(geo.centre, 0)
        a_g = base.a_centre
        moment = arm.moment + ca.cross(arm.root_position - ground, arm.force)
        moment = moment + sup.h_base * par.m_base * ca.vertcat(-a_g[1], a_g[0], 0)
        w0 = par.m_base * g + arm.force[2]
        per_kg = arm.tool_acceleration + ca.vertcat(0, 0, g)
        m1 = ca.cross(arm.tool_position - ground, per_kg)
        gyration = self.gyration()
        if gyration is not None:  # the load's own rate of angular momentum per kg, world frame
            rot = arm.tool_rotation
            world = ca.mtimes(ca.mtimes(rot, ca.DM(gyration)), rot.T)
            w, a = arm.tool_angular_velocity, arm.tool_angular_acceleration
            m1 = m1 + ca.mtimes(world, a) + ca.cross(w, ca.mtimes(world, w))
        heading = geo.theta[0]
        return Balance(w0, base_frame(heading, ca.vertcat(-moment[1], moment[0])), per_kg[2],
                       base_frame(heading, ca.vertcat(-m1[1], m1[0])))
