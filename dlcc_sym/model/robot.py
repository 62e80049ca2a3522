"""Robot parameters: the arm links, the differentially driven base, the motors.

All values are SI: metres, kilograms, kg·m², N·m, rad/s. The arm moves in the horizontal plane of the base (the
paper's example), so gravity acts along the joint axes and produces no joint torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ParameterError
from .arm import PlanarArm
from .rigid import inertia_matrix, inertia_violation
from .support import Support

if TYPE_CHECKING:
    from ..spatial.urdf import UrdfArm

STANDARD_GRAVITY = 9.81
"""m/s², a URDF arm's default free-fall acceleration (the support's default g: the two must agree)."""
IDENTITY = tuple(tuple(1.0 if i == j else 0.0 for j in range(4)) for i in range(4))


def _check(name: str, value: float, *, positive: bool = True, allow_zero: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    if positive and (value < 0 or (value == 0 and not allow_zero)):
        need = "non-negative" if allow_zero else "positive"
        raise ParameterError(f"{name} must be {need}, got {value!r}")


@dataclass(frozen=True)
class Link:
    """One rigid link of the planar arm (its Newton–Euler equations: eqs 10–14).

    Attributes
    ----------
    length : float
        m, joint axis to the next joint axis (or to the tip).
    mass : float
        kg.
    com : float
        m, distance of the mass centre from the link's own (proximal) joint, along the link.
    inertia : float
        kg·m², centroidal moment of inertia about the vertical axis.
    """

    length: float
    mass: float
    com: float
    inertia: float

    @classmethod
    def uniform(cls, length: float, mass: float) -> Link:
        """A slender uniform rod: com = length/2, inertia = mass·length²/12.

        Parameters
        ----------
        length : float
            m.
        mass : float
            kg.
        """
        return cls(length, mass, length / 2, mass * length**2 / 12)

    def validate(self, where: str) -> None:
        _check(f"{where}.length", self.length)
        _check(f"{where}.mass", self.mass, allow_zero=True)
        _check(f"{where}.com", self.com, allow_zero=True)
        _check(f"{where}.inertia", self.inertia, allow_zero=True)
        if self.com > self.length:
            raise ParameterError(f"{where}.com = {self.com} m lies beyond the link (length {self.length} m)")


L0_ZERO = ("l0 = 0 puts the axle centre G on the arm mount F, so the no-slip row (G cannot move sideways) "
           "constrains F's velocity alone: with base_position it repeats F's own rows and J_a is singular everywhere, "
           "and the base heading then enters the tip only through theta0 + theta1; give the distance from G forward "
           "to F (docs/design.md, \"Prescribing G\")")
"""Why l0 = 0 is refused (the reason the config and the Python API give)."""


@dataclass(frozen=True)
class Base:
    """The differentially driven base: its wheel axle's midpoint G cannot move sideways (the no-slip constraint,
    eq A-4).

    Attributes
    ----------
    l0 : float
        m, distance from G (wheel-axle midpoint, also the base mass centre) forward to the arm mount F; positive
        (with l0 = 0 the no-slip row repeats F's rows and J_a is singular everywhere).
    mass : float
        kg.
    inertia : float
        kg·m² about G (vertical axis).
    wheel_radius : float
        m.
    half_track : float
        m, half the distance between the two wheels.
    """

    l0: float
    mass: float
    inertia: float
    wheel_radius: float
    half_track: float

    def validate(self) -> None:
        if self.l0 == 0:
            raise ParameterError(f"base.l0 must be positive, got 0: {L0_ZERO}")
        _check("base.l0", self.l0)
        _check("base.mass", self.mass, allow_zero=True)
        _check("base.inertia", self.inertia, allow_zero=True)
        _check("base.wheel_radius", self.wheel_radius)
        _check("base.half_track", self.half_track)


@dataclass(frozen=True)
class Motor:
    """A DC motor's torque–speed line (eq 16): T± = ±stall_torque − (stall_torque/no_load_speed)·speed.

    Attributes
    ----------
    stall_torque : float
        N·m, k1 of the paper.
    no_load_speed : float
        rad/s, w_nl of the paper; k2 = stall_torque/no_load_speed.
    """

    stall_torque: float
    no_load_speed: float

    def validate(self, where: str) -> None:
        _check(f"{where}.stall_torque", self.stall_torque)
        _check(f"{where}.no_load_speed", self.no_load_speed)


@dataclass(frozen=True)
class Robot:
    """An arm on a differentially driven base: the paper's planar n-link arm (`links`), or a spatial serial arm
    from a URDF (`urdf`, with `links` empty).

    q = (x_f, y_f, theta0, q_1, ..., q_n): base point F, base heading, the arm's joint coordinates (relative angles
    for the planar arm). Every value is checked when the robot is made: a non-physical one raises `ParameterError`
    naming it.

    Attributes
    ----------
    links : tuple of Link
        The planar arm's links, base to tip (empty for a URDF arm).
    base : Base
        The differentially driven base.
    arm_motors : tuple of Motor
        One motor per arm joint, joint 1 first.
    wheel_motors : tuple of Motor
        The (right, left) wheel motors.
    ee_mass : float
        kg, end-effector mass, a point mass at the tip (carried in both dynamics passes, so the load's torque τ_l of
        eq 15 is the load's share alone).
    name : str
        A label for reports and figures (not compared).
    support : Support or None
        The base's ground contact and heights: enables the tip-over limit and, with a friction coefficient, the
        traction limit. None: neither (the paper's model).
    urdf : UrdfArm or None
        A spatial arm (`spatial.urdf.UrdfArm`: chain, inertials, URDF limits), or None (the planar arm).
    mount : tuple of tuple of float
        4x4, the URDF arm's base_link pose in the base's ground frame (origin G on the ground, x forward, z up).
    gravity : float
        m/s², the free-fall acceleration along −z (a URDF arm; the planar arm moves in the horizontal plane).
    tool_axes : tuple of int
        The tool point's world coordinates the task prescribes (a URDF arm; 0, 1, 2 = x, y, z).
    motor_model : str
        The arm motors' torque bounds: "line" (eq 16) or "box" (|τ| ≤ stall_torque whatever the speed, and
        |speed| ≤ no_load_speed: a URDF's effort and velocity limits read literally). The wheels keep eq 16.
    load_gyration : tuple of float or None
        A URDF arm's load as a rigid body: its inertia per kg about the tool point, tool frame (ixx, ixy, ixz, iyy,
        iyz, izz in m², the squared radii of gyration); None: a point mass.
    continuous_torque : tuple of (float or None) or None
        N·m, per motor in joint order (arm joints, wheel_right, wheel_left) the torque it may give continuously: the
        RMS of its torque over the motion (and the dwells) must not exceed it (`limits.continuous`); None for a motor
        without one (a URDF's effort is a peak torque), None for the whole tuple where no motor has one.
    dwell : tuple of float
        s, (before, after): the robot rests in the start pose before the motion and in the end pose after it, holding
        its load, in the repeated cycle whose RMS torque counts (only with a continuous torque).
    joint_ranges : tuple of (float, float) or None
        rad (m for a prismatic joint), per arm joint its position range (lo, hi), ±inf where it has none; None:
        a URDF arm's own (`<limit lower upper>` of its revolute and prismatic joints), none on a planar arm
        (`ranges`). The joint-range limit keeps every joint inside (`limits.ranges`).
    joint_friction : tuple of (float, float) or None
        Per arm joint (damping d, N·m·s/rad or N·s/m for a prismatic joint; Coulomb friction f, N·m or N), both
        >= 0: the motor then supplies tau + d·qdot + f·sign(qdot), and its usable torque lines shift
        (`limits.limits.friction_shift`). None: no friction (the paper's model).
    """

    links: tuple[Link, ...]
    base: Base
    arm_motors: tuple[Motor, ...]
    wheel_motors: tuple[Motor, Motor]
    ee_mass: float = 0.0
    name: str = field(default="robot", compare=False)
    support: Support | None = None
    urdf: UrdfArm | None = None
    mount: tuple[tuple[float, ...], ...] = IDENTITY
    gravity: float = STANDARD_GRAVITY
    tool_axes: tuple[int, ...] = (0, 1, 2)
    motor_model: str = "line"
    load_gyration: tuple[float, ...] | None = None
    continuous_torque: tuple[float | None, ...] | None = None
    dwell: tuple[float, float] = (0.0, 0.0)
    joint_ranges: tuple[tuple[float, float], ...] | None = None
    joint_friction: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "links", tuple(self.links))
        object.__setattr__(self, "arm_motors", tuple(self.arm_motors))
        object.__setattr__(self, "wheel_motors", tuple(self.wheel_motors))
        if self.urdf is not None:
            self._check_urdf()
        elif self.load_gyration is not None:
            raise ParameterError("load_gyration: the planar arm's load is a point mass; a load's inertia needs a URDF "
                                 "arm")
        elif len(self.links) < 1:
            raise ParameterError("links: the arm needs at least one link")
        for i, link in enumerate(self.links):
            link.validate(f"links[{i}]")
        self.base.validate()
        if len(self.arm_motors) != self.n:
            raise ParameterError(
                f"arm_motors: {len(self.arm_motors)} motors given for {self.n} arm joints; give one per joint"
            )
        if self.motor_model not in ("line", "box"):
            raise ParameterError(f"motor_model must be 'line' (eq 16) or 'box', got {self.motor_model!r}")
        for i, motor in enumerate(self.arm_motors):
            motor.validate(f"arm_motors[{i}]")
        if len(self.wheel_motors) != 2:
            raise ParameterError(f"wheel_motors: give exactly two (right, left), got {len(self.wheel_motors)}")
        for side, motor in zip(("right", "left"), self.wheel_motors, strict=True):
            motor.validate(f"wheel_motors.{side}")
        _check("ee_mass", self.ee_mass, allow_zero=True)
        self._check_continuous()
        if self.support is not None and not isinstance(self.support, Support):
            raise ParameterError(f"support must be a dlcc Support, got {type(self.support).__name__}")
        if self.support is not None and self.support.mu is not None:
            self.support.contact_order(self.base.half_track)  # traction needs the wheels and a caster: check now
        if self.joint_ranges is not None:
            self._check_ranges()
        if self.joint_friction is not None:
            self._check_friction()

    def _check_friction(self) -> None:
        pairs = tuple((float(d), float(f)) for d, f in self.joint_friction)  # type: ignore[union-attr]
        object.__setattr__(self, "joint_friction", pairs)
        if len(pairs) != self.n:
            raise ParameterError(f"joint_friction: {len(pairs)} (damping, friction) pairs given for {self.n} arm "
                                 "joints; give one per joint")
        for k, pair in enumerate(pairs, start=1):
            for what, v in zip(("damping", "friction"), pair, strict=True):
                if not math.isfinite(v) or v < 0:
                    raise ParameterError(f"joint_friction: joint {k}'s {what} {v:g} must be finite and >= 0")
        if self.continuous_torque is not None:
            raise ParameterError("joint_friction: the continuous torque's RMS does not count joint friction yet; "
                                 "give the motors' continuous_torque or the joints' friction, not both")

    def friction(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(damping, Coulomb friction) per arm joint (`joint_friction`), or None without friction."""
        if self.joint_friction is None:
            return None
        d, f = np.array(self.joint_friction, dtype=float).reshape(self.n, 2).T
        return d.copy(), f.copy()

    def _check_ranges(self) -> None:
        ranges = tuple((float(lo), float(hi)) for lo, hi in self.joint_ranges)  # type: ignore[union-attr]
        object.__setattr__(self, "joint_ranges", ranges)
        if len(ranges) != self.n:
            raise ParameterError(f"joint_ranges: {len(ranges)} ranges given for {self.n} arm joints; give one per "
                                 "joint (-inf, inf where a joint has none)")
        for k, (lo, hi) in enumerate(ranges, start=1):
            if math.isnan(lo) or math.isnan(hi) or not lo < hi or lo == math.inf or hi == -math.inf:
                raise ParameterError(f"joint_ranges: joint {k}'s range ({lo:g}, {hi:g}) must have lo < hi")

    def _check_continuous(self) -> None:
        dwell = tuple(self.dwell)
        if len(dwell) != 2:
            raise ParameterError(f"dwell: give (before, after) in s, got {len(dwell)} values")
        for side, v in zip(("before", "after"), dwell, strict=True):
            _check(f"dwell.{side}", v, allow_zero=True)
        object.__setattr__(self, "dwell", tuple(float(v) for v in dwell))
        if self.continuous_torque is None:
            return
        values = tuple(self.continuous_torque)
        if len(values) != self.n + 2:
            raise ParameterError(f"continuous_torque: give one value (or None) per motor, {self.n + 2} in joint order "
                                 f"(arm joints, wheel_right, wheel_left), got {len(values)}")
        for name, v in zip(self.joint_names(), values, strict=True):
            if v is not None:
                _check(f"continuous_torque.{name}", v)
        values = tuple(None if v is None else float(v) for v in values)
        object.__setattr__(self, "continuous_torque", values if any(v is not None for v in values) else None)

    def continuous_vector(self) -> np.ndarray | None:
        """N·m, the continuous torques in joint order (NaN for a motor without one); None where no motor has one."""
        if self.continuous_torque is None:
            return None
        return np.array([np.nan if v is None else v for v in self.continuous_torque], dtype=float)

    def _check_urdf(self) -> None:
        if self.links:
            raise ParameterError("links: a URDF arm takes its links from the URDF; give no planar links")
        mount = np.asarray(self.mount, dtype=float)
        if mount.shape != (4, 4) or not np.all(np.isfinite(mount)):
            raise ParameterError("mount must be a finite 4x4 homogeneous transform")
        rot = mount[:3, :3]
        if not (np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) and np.linalg.det(rot) > 0
                and np.allclose(mount[3], [0, 0, 0, 1])):
            raise ParameterError("mount: its rotation part must be a proper rotation and its last row 0 0 0 1")
        _check("gravity", self.gravity, allow_zero=True)
        if self.load_gyration is not None:
            g = np.asarray(self.load_gyration, dtype=float)
            if g.shape != (6,) or not np.all(np.isfinite(g)):
                raise ParameterError("load_gyration: give six finite numbers (ixx, ixy, ixz, iyy, iyz, izz, m²)")
            tensor = inertia_matrix(g)
            amount, why = inertia_violation(tensor)
            if amount > 1e-12 * max(float(np.max(np.abs(np.linalg.eigvalsh(tensor)))), 1e-300):
                raise ParameterError(f"load_gyration: not a rigid body's inertia: the tensor {why} (per kg)")
        if self.support is not None and self.support.h_arm != 0:
            raise ParameterError(f"support.h_arm = {self.support.h_arm}: a URDF arm's bodies sit where the URDF and "
                                 "the mount put them; h_arm (the planar arm's height) is unused: give 0")
        if self.support is not None and self.support.g != self.gravity:
            raise ParameterError(f"support.g = {self.support.g} differs from the robot's gravity {self.gravity}: "
                                 "a URDF arm's weight and the tip-over limit must use the same g")

    @property
    def arm_kind(self):  # noqa: ANN201 (None or a spatial.SpatialArm)
        """The model's arm kind (`Structure.arm`): None for the planar arm, a `SpatialArm` for a URDF arm."""
        return None if self.urdf is None else self.urdf.arm_kind(self)

    @property
    def tool_labels(self) -> tuple[str, ...]:
        """The task's tool coordinates: x_e, y_e for the planar arm; a URDF arm's `tool_axes` of x_e, y_e, z_e."""
        return tuple((self.arm_kind or PlanarArm(self.n)).position_labels)

    @property
    def tool_coordinates(self) -> int:
        """How many tool coordinates the task prescribes (`Task.tool_coordinates`): 2 for the planar arm."""
        return 2 if self.urdf is None else len(self.tool_axes)

    @property
    def arm_mass(self) -> float:
        """kg, the arm's moving bodies (a URDF arm: with the fixed body on the base) without the end effector."""
        if self.urdf is not None:
            return self.urdf.inertia.total_mass + self.urdf.fixed_inertia.mass
        return float(sum(link.mass for link in self.links))

    def support_vector(self) -> np.ndarray:
        """The model input `support` (`Support.vector`); an error without a support."""
        if self.support is None:
            raise ParameterError("this robot has no support polygon (Robot.support)")
        return self.support.vector(self.base.half_track)

    @property
    def n(self) -> int:
        """Number of arm joints."""
        return self.urdf.n if self.urdf is not None else len(self.links)

    @property
    def reach(self) -> float:
        """m, the arm's full reach from its first joint (a URDF arm: the joint origins' distances and the tool's, an
        upper bound)."""
        if self.urdf is not None:
            chain = self.urdf.chain
            steps = [j.origin_matrix()[:3, 3] for j in chain.joints[1:]] + [chain.tool_matrix()[:3, 3]]
            return float(sum(np.linalg.norm(v) for v in steps))
        return float(sum(link.length for link in self.links))

    @property
    def motors(self) -> tuple[Motor, ...]:
        """All motors in joint order: arm joints 1..n, then wheel_right, wheel_left."""
        return self.arm_motors + self.wheel_motors

    def joint_names(self) -> list[str]:
        return [f"joint{i + 1}" for i in range(self.n)] + ["wheel_right", "wheel_left"]

    def parameter_vector(self) -> np.ndarray:
        """The numeric parameters in the order of `kinematics.ParamSymbols` (model input `p`); a URDF arm's in the
        order of `spatial.kind.SpatialParams`."""
        b = self.base
        values = [b.l0, b.mass, b.inertia, b.wheel_radius, b.half_track, self.ee_mass]
        if self.urdf is not None:
            return np.concatenate([values, [self.gravity], self.urdf.fixed_inertia.vector(),
                                   self.urdf.inertia.vector()]).astype(float)
        for link in self.links:
            values += [link.length, link.mass, link.com, link.inertia]
        return np.asarray(values, dtype=float)

    def ranges(self) -> np.ndarray:
        """(n, 2) each arm joint's position range (lo, hi), rad (m for a prismatic joint), ±inf where it has none:
        `joint_ranges`, else a URDF arm's <limit lower upper> (revolute and prismatic joints; continuous: none)."""
        if self.joint_ranges is not None:
            return np.array(self.joint_ranges, dtype=float).reshape(self.n, 2)
        if self.urdf is not None:
            return np.array([(lim.lower, lim.upper) if lim.lower < lim.upper else (-math.inf, math.inf)
                             for lim in self.urdf.limits], dtype=float).reshape(self.n, 2)
        return np.tile([-math.inf, math.inf], (self.n, 1))

    def motor_vectors(self) -> tuple[np.ndarray, np.ndarray]:
        """(stall torques, no-load speeds) in joint order (arm joints, wheel_right, wheel_left)."""
        ts = np.array([m.stall_torque for m in self.motors], dtype=float)
        wnl = np.array([m.no_load_speed for m in self.motors], dtype=float)
        return ts, wnl
