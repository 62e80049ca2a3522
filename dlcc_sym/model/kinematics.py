"""Symbolic kinematics of the planar mobile manipulator (paper Section 2, Appendix A).

Everything is a CasADi SX expression of the joint vector q and the parameter vector p, built once per model
structure (number of links, redundancy constraints). Numeric values enter only as Function inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca


def unit(angle: ca.SX) -> ca.SX:
    """Unit vector (cos a, sin a)."""
    return ca.vertcat(ca.cos(angle), ca.sin(angle))


def normal(angle: ca.SX) -> ca.SX:
    """Unit vector (−sin a, cos a), the in-plane normal to `unit(a)`."""
    return ca.vertcat(-ca.sin(angle), ca.cos(angle))


def cross2(a: ca.SX, b: ca.SX) -> ca.SX:
    """z-component of the cross product of two planar vectors."""
    return a[0] * b[1] - a[1] * b[0]


BASE_FIELDS = 6
"""p's first entries, every arm kind's: l0, m_base, i_base, wheel_radius, half_track, m_ee."""


@dataclass(frozen=True)
class BaseParams:
    """The symbolic parameter vector p and the base's entries at its front (`Robot.parameter_vector()`), shared by
    every arm kind's parameters (`ParamSymbols`, `spatial.kind.SpatialParams`)."""

    p: ca.SX
    l0: ca.SX
    m_base: ca.SX
    i_base: ca.SX
    wheel_radius: ca.SX
    half_track: ca.SX
    m_ee: ca.SX

    @staticmethod
    def fields(p: ca.SX) -> dict[str, ca.SX]:
        """The base fields of p, by name (p[0 .. BASE_FIELDS − 1])."""
        return dict(p=p, l0=p[0], m_base=p[1], i_base=p[2], wheel_radius=p[3], half_track=p[4], m_ee=p[5])


@dataclass(frozen=True)
class ParamSymbols(BaseParams):
    """The symbolic parameter vector p of the planar arm; its order is `Robot.parameter_vector()`."""

    length: tuple[ca.SX, ...]
    mass: tuple[ca.SX, ...]
    com: tuple[ca.SX, ...]
    inertia: tuple[ca.SX, ...]

    @classmethod
    def create(cls, n: int) -> ParamSymbols:
        p = ca.SX.sym("p", BASE_FIELDS + 4 * n)
        link = [p[BASE_FIELDS + 4 * i : BASE_FIELDS + 4 * i + 4] for i in range(n)]
        return cls(
            **BaseParams.fields(p),
            length=tuple(v[0] for v in link),
            mass=tuple(v[1] for v in link),
            com=tuple(v[2] for v in link),
            inertia=tuple(v[3] for v in link),
        )


@dataclass(frozen=True)
class Geometry:
    """Positions and angles of the mechanism as expressions of q and p.

    Attributes
    ----------
    q : (3+n) joint vector (x_f, y_f, theta0, theta1..theta_n).
    theta : (theta0, theta1, ..., theta_n) as separate expressions.
    phi : absolute link angles phi_i = theta0 + theta1 + ... + theta_i, i = 1..n.
    mount : F, the arm mount.
    centre : G = F − l0·(cos theta0, sin theta0), wheel-axle midpoint and base mass centre.
    joints : joint positions P_1 = F, ..., P_n; then the tip P_{n+1}.
    coms : link mass centres.
    """

    q: ca.SX
    params: ParamSymbols
    theta: tuple[ca.SX, ...]
    phi: tuple[ca.SX, ...]
    mount: ca.SX
    centre: ca.SX
    joints: tuple[ca.SX, ...]
    coms: tuple[ca.SX, ...]

    @property
    def n(self) -> int:
        return len(self.phi)

    @property
    def tip(self) -> ca.SX:
        return self.joints[-1]

    @classmethod
    def create(cls, q: ca.SX, params: ParamSymbols) -> Geometry:
        n = q.numel() - 3
        theta = tuple(q[2 + i] for i in range(n + 1))
        phi = []
        acc = theta[0]
        for i in range(1, n + 1):
            acc = acc + theta[i]
            phi.append(acc)
        mount = q[0:2]
        centre = mount - params.l0 * unit(theta[0])
        joints = [mount]
        coms = []
        for i in range(n):
            coms.append(joints[-1] + params.com[i] * unit(phi[i]))
            joints.append(joints[-1] + params.length[i] * unit(phi[i]))
        return cls(q, params, theta, tuple(phi), mount, centre, tuple(joints), tuple(coms))

    def no_slip_row(self) -> ca.SX:
        """J_c: lateral velocity of G per unit qdot, = 0 by the no-side-slip constraint (eq 3, A-4).

        Derived from the geometry, not typed in: J_c = normal(theta0)ᵀ ∂G/∂q, which is
        −(sin θ0, −cos θ0, l0, 0, ...), the paper's A-4 up to sign.
        """
        return ca.mtimes(normal(self.theta[0]).T, ca.jacobian(self.centre, self.q))
