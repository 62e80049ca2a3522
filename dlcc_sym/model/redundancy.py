"""Redundancy-resolving task functions X_z = g(q) (paper eq 6).

A constraint is a small object that turns the model's `Geometry` into a vector of extra task variables. A
`Redundancy` stacks constraints until they resolve all n extra degrees of freedom (3 + n joints, 2 end-effector
coordinates, 1 no-slip row). To add a constraint family, subclass `Constraint` here; nothing else changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca

from ..errors import ParameterError
from .kinematics import Geometry
from .rigid import rpy_matrix


class Constraint:
    """One or more extra task variables as functions of the configuration."""

    name: str = "constraint"
    planar_only: bool = False
    """The constraint reads the planar arm's absolute link angles (`Geometry.phi`): no spatial arm has them."""
    spatial_only: bool = False
    """The constraint reads a spatial arm's tool frame (`SpatialGeometry.tool_rotation`)."""

    def labels(self, n: int) -> tuple[str, ...]:
        """Names of the task variables, e.g. ("x_f", "y_f")."""
        raise NotImplementedError

    def angular(self, n: int) -> tuple[bool, ...]:
        """Which of the variables are angles (rad), for display and degree input."""
        return tuple(False for _ in self.labels(n))

    def expression(self, geo: Geometry) -> ca.SX:
        """X_z as a column expression of geo.q and geo.params."""
        raise NotImplementedError

    def size(self, n: int) -> int:
        return len(self.labels(n))

    def settings(self, n: int) -> dict[str, Any]:
        """The constraint as a config table (docs/config.md, `redundancy`): enough to rebuild it."""
        return {"family": self.name}


@dataclass(frozen=True)
class BasePosition(Constraint):
    """The paper's Case 1: prescribe the arm mount F = (x_f, y_f), in m."""

    name = "base_position"

    def labels(self, n: int) -> tuple[str, ...]:
        return ("x_f", "y_f")

    def expression(self, geo: Geometry) -> ca.SX:
        return geo.mount


@dataclass(frozen=True)
class ElbowAndToolAngle(Constraint):
    """The paper's Case 2 (eq 29): the tool angle α = θ0 + … + θn and the elbows β_i = π − θ_i, i = 2..n (rad).

    For n = 2 this is the paper's (α, β); for n links it gives n variables (`alpha`, `beta2` … `betaN`). Planar
    arms only.
    """

    name = "elbow_and_tool_angle"
    planar_only = True

    def labels(self, n: int) -> tuple[str, ...]:
        if n < 2:
            raise ParameterError("elbow_and_tool_angle needs an arm of at least two links")
        return ("alpha",) + (("beta",) if n == 2 else tuple(f"beta{i}" for i in range(2, n + 1)))

    def angular(self, n: int) -> tuple[bool, ...]:
        return tuple(True for _ in self.labels(n))

    def expression(self, geo: Geometry) -> ca.SX:
        return ca.vertcat(geo.phi[-1], *[math.pi - geo.theta[i] for i in range(2, geo.n + 1)])


@dataclass(frozen=True)
class ToolAngle(Constraint):
    """The absolute tool angle α = θ0 + … + θn (rad; planar arms only)."""

    name = "tool_angle"
    planar_only = True

    def labels(self, n: int) -> tuple[str, ...]:
        return ("alpha",)

    def angular(self, n: int) -> tuple[bool, ...]:
        return (True,)

    def expression(self, geo: Geometry) -> ca.SX:
        return geo.phi[-1]


@dataclass(frozen=True)
class JointAngles(Constraint):
    """Prescribe relative arm joint angles θ_i (rad), variables `theta2`, ….

    Attributes
    ----------
    joints : tuple of int
        The joints, numbered from 1 (joint 1 is the arm's first).
    """

    joints: tuple[int, ...] = (2,)
    name = "joint_angles"

    def labels(self, n: int) -> tuple[str, ...]:
        for j in self.joints:
            if not 1 <= j <= n:
                raise ParameterError(f"joint_angles: joint {j} does not exist on a {n}-link arm (use 1..{n})")
        return tuple(f"theta{j}" for j in self.joints)

    def angular(self, n: int) -> tuple[bool, ...]:
        return tuple(True for _ in self.joints)

    def expression(self, geo: Geometry) -> ca.SX:
        return ca.vertcat(*[geo.theta[j] for j in self.joints])

    def settings(self, n: int) -> dict[str, Any]:
        return {"family": self.name, "joints": list(self.joints)}


@dataclass(frozen=True)
class Custom(Constraint):
    """A user constraint: `function(geo)` returns a CasADi expression of the geometry, differentiated by CasADi
    for J_a.

    Example: ``Custom(lambda g: ca.norm_2(g.tip - g.mount), ("reach",))`` keeps the distance from the mount F to
    the end effector prescribed (with `ToolAngle` it resolves a 2-link arm). Prescribing the axle centre G cannot
    work: its rows and the no-slip row are dependent everywhere (docs/design.md, "Prescribing G").

    A config file's expression (`io.constraints.ParsedExpression`) carries its text as `function.source`; `settings`
    records it. A Python function has no such text and is recorded by its labels only.

    Attributes
    ----------
    function : callable
        `function(geo)` → an SX expression with one entry per name, from the geometry `geo`: `geo.q`, `geo.mount`
        (F), `geo.centre` (G), `geo.tip`, `geo.theta`, `geo.phi` (absolute link angles), `geo.params`.
    names : tuple of str
        The task variables' names (the waypoint keys).
    angles : tuple of bool or None
        Which variables are angles (rad; shown in degrees); None: none.
    """

    function: Callable[[Geometry], ca.SX] = lambda g: g.mount
    names: tuple[str, ...] = ("x_f", "y_f")
    angles: tuple[bool, ...] | None = None
    name = "custom"

    def labels(self, n: int) -> tuple[str, ...]:
        return tuple(self.names)

    def angular(self, n: int) -> tuple[bool, ...]:
        return tuple(self.angles) if self.angles is not None else tuple(False for _ in self.names)

    def expression(self, geo: Geometry) -> ca.SX:
        expr = ca.SX(self.function(geo))
        if expr.numel() != len(self.names):
            raise ParameterError(
                f"custom constraint returns {expr.numel()} values but names {len(self.names)}: {self.names}"
            )
        return ca.vec(expr)

    def settings(self, n: int) -> dict[str, Any]:
        source = getattr(self.function, "source", None)
        angles = list(self.angular(n))
        if source is not None and len(self.names) == 1:
            return {"family": self.name, "label": self.names[0], "expression": source, "angle": angles[0]}
        return {"family": self.name, "labels": list(self.names), "angles": angles, "expression": None,
                "note": "a Python function: its source is not recorded"}


ORIENTATION = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class ToolOrientation(Constraint):
    """A spatial arm's tool orientation relative to a reference: some of the roll, pitch, yaw (Z-Y-X angles, rad)
    of R_refᵀ·R, R the tool frame's world rotation and R_ref = Rz(y)·Ry(p)·Rx(r) of `reference` (URDF's rpy):
    yaw = atan2(E10, E00), pitch = atan2(−E20, hypot(E00, E10)), roll = atan2(E21, E22) of E = R_refᵀ R. The angles
    are defined away from pitch = ±90° and jump by 2π at ±180°: choose the reference near the orientations the path
    takes (a tool pointing down: reference (π, 0, 0)), so that they stay near 0."""

    angles: tuple[str, ...] = ORIENTATION
    reference: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name = "tool_orientation"
    spatial_only = True

    def labels(self, n: int) -> tuple[str, ...]:
        if not self.angles or len(set(self.angles)) != len(self.angles) or not set(self.angles) <= set(ORIENTATION):
            raise ParameterError(f"tool_orientation: angles must be distinct among roll, pitch, yaw, got "
                                 f"{list(self.angles)}")
        return tuple(f"{a}_e" for a in self.angles)

    def angular(self, n: int) -> tuple[bool, ...]:
        return tuple(True for _ in self.angles)

    def expression(self, geo: Geometry) -> ca.SX:
        e = ca.mtimes(ca.DM(rpy_matrix(self.reference)).T, geo.tool_rotation)
        value = {"yaw": ca.atan2(e[1, 0], e[0, 0]), "pitch": ca.atan2(-e[2, 0], ca.hypot(e[0, 0], e[1, 0])),
                 "roll": ca.atan2(e[2, 1], e[2, 2])}
        return ca.vertcat(*[value[a] for a in self.angles])

    def settings(self, n: int) -> dict[str, Any]:
        return {"family": self.name, "angles": list(self.angles), "reference": list(self.reference)}


FAMILIES: dict[str, type[Constraint]] = {
    "base_position": BasePosition,
    "elbow_and_tool_angle": ElbowAndToolAngle,
    "tool_angle": ToolAngle,
    "joint_angles": JointAngles,
    "tool_orientation": ToolOrientation,
}


@dataclass(frozen=True)
class Redundancy:
    """The redundancy constraints X_z = g(q) (eq 6), stacked in order: with the end effector and the no-slip row
    they square the augmented Jacobian J_a, so together they give exactly n task variables for an n-link planar arm
    (n − 1 for a URDF arm, whose tool point has three coordinates).

    Parameters
    ----------
    *constraints : Constraint or sequence of Constraint
        The built-in families (`BasePosition`, `ElbowAndToolAngle`, `ToolAngle`, `JointAngles`, and
        `ToolOrientation` for a URDF arm) or `Custom` expressions. Their variables follow the tool point's in
        every waypoint, in this order.
    """

    constraints: tuple[Constraint, ...]

    def __init__(self, *constraints: Constraint | Sequence[Constraint]) -> None:
        flat: list[Constraint] = []
        for c in constraints:
            flat.extend(c if isinstance(c, list | tuple) else [c])
        if not flat:
            raise ParameterError("redundancy: give at least one constraint")
        object.__setattr__(self, "constraints", tuple(flat))

    @property
    def name(self) -> str:
        return "+".join(c.name for c in self.constraints)

    def labels(self, n: int) -> tuple[str, ...]:
        return tuple(label for c in self.constraints for label in c.labels(n))

    def angular(self, n: int) -> tuple[bool, ...]:
        return tuple(a for c in self.constraints for a in c.angular(n))

    def check_size(self, n: int, task_dim: int, *, spatial: bool) -> None:
        """The constraints fit the arm and square J_a: 3 + n joints − task_dim tool coordinates − 1 no-slip row.

        spatial : a URDF arm (whatever its tool axes: one whose task is the tool's x, y still has no planar link
            angles), else the planar arm."""
        if spatial:
            for c in self.constraints:
                if c.planar_only:
                    raise ParameterError(f"redundancy '{c.name}' reads the planar arm's link angles; a URDF arm "
                                         "takes base_position, joint_angles, tool_orientation (angles = [\"yaw\"] "
                                         "for the tool's heading) or a custom expression")
        else:
            for c in self.constraints:
                if c.spatial_only:
                    raise ParameterError(f"redundancy '{c.name}' reads a spatial arm's tool frame; a planar arm "
                                         "takes tool_angle for its tool's orientation")
        r, need = len(self.labels(n)), n + 2 - task_dim
        if r != need:
            arm = f"a {n}-joint spatial arm" if spatial else f"a {n}-link arm"
            raise ParameterError(
                f"redundancy '{self.name}' gives {r} task variables but {arm} on a differential base needs"
                f" exactly {need} (3 + {n} joints − {task_dim} tool coordinates − 1 no-slip constraint)"
            )

    def expression(self, geo: Geometry) -> ca.SX:
        return ca.vertcat(*[c.expression(geo) for c in self.constraints])
