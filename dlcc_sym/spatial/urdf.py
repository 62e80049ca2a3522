"""A serial arm from a URDF: the moving joints from a base link to a tool link, their composite inertias, limits.

Parsed with `urdf_parser_py` (ROS's own parser: two small dependencies, lxml and pyyaml, and it never touches
meshes). What is structural (the symbolic model depends on it) lives in `Chain`, frozen and hashable; what is
numeric (masses, mass centres, inertia tensors, limits) lives in `ArmInertia` and `JointLimit`, so one symbolic
model serves every value.

Frames. Joint k's frame is its URDF child link's frame (the URDF joint origin), moving with q_k. Every joint that
does not move in the model is folded into constant transforms at its value: fixed joints; joints in `locked`
(e.g. TIAGo's torso_lift_joint); joints off the base-to-tool path (TIAGo's head and wheels, Panda's fingers) at
their `locked` value or 0, a mimic joint off the path at multiplier·value(master) + offset. A mimic joint on the
path, or an off-path mimic of a moving joint, is refused unless locked.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError, ParameterError
from ..model.rigid import inertia_matrix, inertia_violation, rpy_matrix

if TYPE_CHECKING:
    from ..model.robot import Robot
    from .kind import SpatialArm

Mat4 = tuple[tuple[float, float, float, float], ...]
MOVING = ("revolute", "continuous", "prismatic")
SNAP = 1e-15  # rounding-level entries of a transform (cos(pi/2) = 6e-17) become exact 0 / +-1: sparser SX


VENDORED = Path(__file__).resolve().parent / "data"
"""The URDFs shipped with dlcc (TIAGo, Panda; README.md there says where from)."""


def vendored(name: str) -> Path:
    """The path of a URDF shipped with dlcc: 'tiago', 'tiago_no_hand', 'panda'."""
    path = VENDORED / f"{name}.urdf"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in VENDORED.glob("*.urdf")))
        raise UrdfError(f"no URDF {name!r} ships with dlcc; it ships: {known}")
    return path


class UrdfError(ConfigError):
    """A URDF cannot give the requested arm: missing file or link, no chain, a joint the model cannot take.

    key : the key of the config's [arm] table at fault ("urdf", "base_link", "tool_link", "locked.<joint>",
        "tool_offset"); the config names it as arm.<key>.
    """

    def __init__(self, message: str, key: str = "urdf") -> None:
        super().__init__(message)
        self.key = key


def source(path: str | Path) -> str:
    """How a URDF file is named at the start of load_arm's messages ("urdf 'panda.urdf'")."""
    return f"urdf {Path(path).name!r}"


def _snap(values: np.ndarray) -> np.ndarray:
    out = np.array(values, dtype=float)
    for target in (0.0, 1.0, -1.0):
        out[np.abs(out - target) < SNAP] = target
    return out


def _as_mat4(m: np.ndarray) -> Mat4:
    return tuple(tuple(float(v) for v in row) for row in _snap(m))


@dataclass(frozen=True)
class ChainJoint:
    """One moving joint of the chain.

    name : the URDF joint name. kind : 'revolute' | 'continuous' | 'prismatic'.
    axis : unit 3-vector in the joint's frame. origin : 4x4, the previous moving joint's frame (for joint 1 the
        base_link frame) to this joint's frame at q = 0, fixed and locked joints folded in.
    """

    name: str
    kind: str
    axis: tuple[float, float, float]
    origin: Mat4

    @property
    def prismatic(self) -> bool:
        return self.kind == "prismatic"

    def origin_matrix(self) -> np.ndarray:
        return np.array(self.origin, dtype=float)


@dataclass(frozen=True)
class Chain:
    """The structure of a serial arm: moving joints base to tool, and the tool frame (4x4, last joint's frame to
    the tool frame, tool_offset included). Frozen and hashable: a cache key for the symbolic model."""

    joints: tuple[ChainJoint, ...]
    tool: Mat4

    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def tool_matrix(self) -> np.ndarray:
        return np.array(self.tool, dtype=float)


INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass(frozen=True)
class BodyInertia:
    """A rigid body's inertial: mass (kg), mass centre (m, 3), inertia tensor about the mass centre (kg·m²; ixx, ixy,
    ixz, iyy, iyz, izz as in URDF), both in the frame of the joint that carries the body.

    `vector()` layout (10): mass, com x, y, z, ixx, ixy, ixz, iyy, iyz, izz.
    """

    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0,) * 6

    def vector(self) -> np.ndarray:
        return np.array([self.mass, *self.com, *self.inertia], dtype=float)

    @classmethod
    def from_vector(cls, v: Sequence[float]) -> BodyInertia:
        v = [float(x) for x in v]
        if len(v) != 10:
            raise ParameterError(f"a body's inertial vector has 10 entries (mass, com 3, inertia 6), got {len(v)}")
        return cls(v[0], (v[1], v[2], v[3]), (v[4], v[5], v[6], v[7], v[8], v[9]))

    def matrix(self) -> np.ndarray:
        """The 3x3 inertia tensor about the mass centre."""
        return inertia_matrix(self.inertia)


@dataclass(frozen=True)
class ArmInertia:
    """The composite inertial of each moving body (joint order): every link rigidly attached after that joint.

    `vector()` (model input, 10 per body, body 1 first): each body's `BodyInertia.vector()`.
    """

    bodies: tuple[BodyInertia, ...]

    def vector(self) -> np.ndarray:
        return np.concatenate([b.vector() for b in self.bodies]) if self.bodies else np.zeros(0)

    @classmethod
    def from_vector(cls, v: Sequence[float]) -> ArmInertia:
        v = np.asarray(v, dtype=float).ravel()
        if v.size % 10:
            raise ParameterError(f"the arm's inertial vector has 10 entries per body, got {v.size}")
        return cls(tuple(BodyInertia.from_vector(v[i : i + 10]) for i in range(0, v.size, 10)))

    @property
    def total_mass(self) -> float:
        return float(sum(b.mass for b in self.bodies))


@dataclass(frozen=True)
class JointLimit:
    """A moving joint's URDF limits. effort : N·m (N for prismatic). velocity : rad/s (m/s). lower, upper : rad (m),
    ±inf for a continuous joint. A joint without <limit> has effort and velocity None (its motor must come from
    elsewhere: the config's motors) and the range ±inf. damping : N·m·s/rad (N·s/m), friction : N·m (N), its
    <dynamics damping friction> (0 where absent; counted only where a config asks: `motors.friction`)."""

    name: str
    effort: float | None
    velocity: float | None
    lower: float
    upper: float
    damping: float = 0.0
    friction: float = 0.0

    @property
    def given(self) -> bool:
        """Whether the URDF gives the joint's effort and velocity."""
        return self.effort is not None and self.velocity is not None


@dataclass(frozen=True)
class UrdfArm:
    """A serial arm from a URDF: `chain` (structure), `inertia` and `fixed_inertia` (numbers), `limits`.

    notes : what was tolerated while loading (a negligible non-physical link inertia), for the user to see.
    locked_on_chain : the locked joints between base_link and tool_link (they are not among the chain's joints).
    fixed_inertia : base_link and every link rigidly attached to it before the first moving joint (with TIAGo's
        torso locked: the mobile base, wheels, torso, head), in the base_link frame; it rides on the mobile base.
    """

    chain: Chain
    inertia: ArmInertia
    fixed_inertia: BodyInertia
    limits: tuple[JointLimit, ...]
    base_link: str
    tool_link: str
    locked: tuple[tuple[str, float], ...] = ()
    tool_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    notes: tuple[str, ...] = field(default=(), compare=False)
    name: str = field(default="urdf", compare=False)
    path: str = field(default="", compare=False)
    locked_on_chain: tuple[str, ...] = field(default=(), compare=False)

    @property
    def n(self) -> int:
        return self.chain.n

    def effort(self) -> np.ndarray:
        """The URDF's effort limits, NaN where a joint has no <limit>."""
        return np.array([math.nan if lim.effort is None else lim.effort for lim in self.limits])

    def velocity(self) -> np.ndarray:
        """The URDF's velocity limits, NaN where a joint has no <limit>."""
        return np.array([math.nan if lim.velocity is None else lim.velocity for lim in self.limits])

    def arm_kind(self, robot: Robot) -> SpatialArm:
        """The model's arm kind for `robot`, which carries this arm (`Robot.arm_kind`): the chain at the robot's
        mount, with its tool axes and load inertia."""
        from .kind import SpatialArm

        return SpatialArm(self.chain, tuple(tuple(float(v) for v in row) for row in robot.mount),
                          tuple(robot.tool_axes), robot.load_gyration)


# --- transforms ---------------------------------------------------------------------------------------------------


def _pose(origin: Any) -> np.ndarray:
    t = np.eye(4)
    if origin is not None:
        if origin.rpy is not None:
            t[:3, :3] = rpy_matrix(origin.rpy)
        if origin.xyz is not None:
            t[:3, 3] = [float(v) for v in origin.xyz]
    return t


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def _motion(kind: str, axis: np.ndarray, value: float) -> np.ndarray:
    t = np.eye(4)
    if kind in ("revolute", "continuous"):
        t[:3, :3] = axis_rotation(axis, value)
    elif kind == "prismatic":
        t[:3, 3] = axis * value
    return t  # fixed, floating, planar: folded at the identity


def _axis(joint: Any, where: str) -> np.ndarray:
    axis = np.array([1.0, 0.0, 0.0] if joint.axis is None else [float(v) for v in joint.axis])
    norm = float(np.linalg.norm(axis))
    if not math.isfinite(norm) or norm == 0:
        raise UrdfError(f"{where}: joint '{joint.name}' has a zero or non-finite axis {list(axis)}")
    return _snap(axis / norm)


# --- parsing ------------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _quiet_parser() -> Iterator[None]:
    """urdf_parser_py prints every tag it does not know (Gazebo, transmissions) to stderr: silence it here."""
    from urdf_parser_py.xml_reflection import core

    saved = core.on_error
    core.on_error = lambda message: None
    try:
        yield
    finally:
        core.on_error = saved


def _parse(path: Path) -> Any:
    if not path.is_file():
        raise UrdfError(f"{source(path)}: no such file ({path}); give the path of a .urdf file (xacro must be "
                        "expanded)")
    from urdf_parser_py.urdf import URDF

    try:
        with _quiet_parser():
            return URDF.from_xml_string(path.read_bytes())
    except Exception as exc:  # the parser raises its own ParseError, lxml's, AssertionError ...
        detail = " ".join(str(exc).split())
        raise UrdfError(f"{source(path)}: cannot be parsed: {detail}") from exc


def _link_names(robot: Any) -> str:
    names = [link.name for link in robot.links]
    shown = ", ".join(names[:60]) + (f", ... ({len(names)} in all)" if len(names) > 60 else "")
    return shown


def _path_joints(robot: Any, base_link: str, tool_link: str, where: str) -> list[Any]:
    links = {link.name for link in robot.links}
    for key, name in (("base_link", base_link), ("tool_link", tool_link)):
        if name not in links:
            raise UrdfError(f"{where}: {key} {name!r} is not a link of the URDF; its links: {_link_names(robot)}",
                            key)
    parent_joint = {j.child: j for j in robot.joints}
    path, link = [], tool_link
    while link != base_link:
        if link not in parent_joint:
            raise UrdfError(f"{where}: tool_link {tool_link!r} is not a descendant of base_link {base_link!r}; "
                            f"the tool link's ancestors: {_ancestors(parent_joint, tool_link)}", "tool_link")
        joint = parent_joint[link]
        path.append(joint)
        link = joint.parent
    return path[::-1]


def _ancestors(parent_joint: Mapping[str, Any], link: str) -> str:
    chain = [link]
    while chain[-1] in parent_joint and len(chain) < 1000:
        chain.append(parent_joint[chain[-1]].parent)
    return " <- ".join(chain)


def _subtree_joints(robot: Any, base_link: str) -> list[Any]:
    children: dict[str, list[Any]] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)
    out, stack = [], [base_link]
    while stack:
        for j in children.get(stack.pop(), []):
            out.append(j)
            stack.append(j.child)
    return out


def _check_locked(locked: Mapping[str, float], subtree: list[Any], where: str) -> dict[str, float]:
    by_name = {j.name: j for j in subtree}
    values = {}
    for name, value in locked.items():
        if name not in by_name:
            known = ", ".join(j.name for j in subtree if j.type != "fixed")
            raise UrdfError(f"{where}: locked joint {name!r} is not a joint after base_link; "
                            f"its moving joints: {known}", f"locked.{name}")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise UrdfError(f"{where}: locked joint {name!r} needs a finite number (rad or m), got {value!r}",
                            f"locked.{name}")
        joint = by_name[name]
        lim = joint.limit
        if joint.type in ("revolute", "prismatic") and lim is not None and lim.lower < lim.upper and not (
            lim.lower <= value <= lim.upper
        ):
            raise UrdfError(f"{where}: locked joint {name!r} = {value} lies outside its URDF range "
                            f"[{lim.lower}, {lim.upper}]", f"locked.{name}")
        values[name] = float(value)
    return values


def _folded_value(joint: Any, locked: Mapping[str, float], by_name: Mapping[str, Any], moving: set[str],
                  where: str) -> float:
    if joint.name in locked:
        return locked[joint.name]
    if joint.mimic is None:
        return 0.0
    master = joint.mimic.joint
    if master in moving:
        raise UrdfError(f"{where}: joint {joint.name!r} mimics the chain joint {master!r}, so its links move with it: "
                        f"dlcc cannot fold it; lock {master!r} (locked = {{{master} = ...}})")
    value = _folded_value(by_name[master], locked, by_name, moving, where) if master in by_name else 0.0
    multiplier = 1.0 if joint.mimic.multiplier is None else joint.mimic.multiplier
    offset = 0.0 if joint.mimic.offset is None else joint.mimic.offset
    return multiplier * value + offset


# --- inertia ------------------------------------------------------------------------------------------------------


def _link_inertial(link: Any, where: str) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, mass centre, inertia tensor about it) in the link's frame; the mass checked here, the tensor later."""
    inertial = link.inertial
    if inertial is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    mass = float(inertial.mass or 0.0)
    if not math.isfinite(mass) or mass < 0:
        raise ParameterError(f"{where}: link {link.name!r} has mass {mass} kg; a mass must be finite and non-negative")
    pose = _pose(inertial.origin)
    tensor = np.zeros((3, 3)) if inertial.inertia is None else inertia_matrix(
        [getattr(inertial.inertia, k) or 0.0 for k in INERTIA_KEYS])
    if not np.all(np.isfinite(tensor)):
        raise ParameterError(f"{where}: link {link.name!r} has a non-finite inertia tensor")
    return mass, pose[:3, 3], pose[:3, :3] @ tensor @ pose[:3, :3].T


PHYSICAL_TOL = 1e-9  # relative: rounding in the URDF's printed digits
NEGLIGIBLE = 1e-6  # relative to the body a link joins: TIAGo's 1e-6 kg antenna dummies have non-PSD tensors


def _check_tensors(links: list[tuple[str, np.ndarray]], body: BodyInertia, where: str, notes: list[str]) -> None:
    """Every link's tensor physical, or its defect negligible against the body it joins (noted); the body strictly."""
    scale = float(np.max(np.abs(np.linalg.eigvalsh(body.matrix())))) if body.mass >= 0 else 0.0
    for name, tensor in links:
        amount, why = inertia_violation(tensor)
        own = float(np.max(np.abs(np.linalg.eigvalsh(tensor))))
        if amount <= PHYSICAL_TOL * own:
            continue
        if amount > NEGLIGIBLE * scale:
            raise ParameterError(f"{where}: link {name!r}: the inertia tensor {why}; fix its <inertia> in the URDF")
        notes.append(f"link {name!r}: the inertia tensor {why}; tolerated, {amount:.3g} kg·m² is negligible "
                     "against the body it belongs to")
    amount, why = inertia_violation(body.matrix())
    if amount > PHYSICAL_TOL * scale:
        raise ParameterError(f"{where}: the links rigidly joined as one body ({', '.join(n for n, _ in links)}): the "
                             f"composite inertia tensor {why}; fix their <inertia> in the URDF")


def _composite(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> BodyInertia:
    """Sum of inertials (mass, centre, tensor about it; one frame), by the parallel-axis theorem."""
    mass = sum(m for m, _, _ in parts)
    centre = sum((m * c for m, c, _ in parts), np.zeros(3)) / mass if mass > 0 else np.zeros(3)
    tensor = np.zeros((3, 3))
    for m, c, t in parts:
        d = c - centre
        tensor += t + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    tensor = (tensor + tensor.T) / 2
    i6 = (tensor[0, 0], tensor[0, 1], tensor[0, 2], tensor[1, 1], tensor[1, 2], tensor[2, 2])
    return BodyInertia(float(mass), tuple(float(v) for v in centre), tuple(float(v) for v in i6))


# --- the arm ------------------------------------------------------------------------------------------------------


def _limit(joint: Any, k: int, where: str) -> JointLimit:
    """Joint k's limits; without <limit>, none (the motor must come from the config: `config._motors` says so)."""
    unit, speed = ("N", "m/s") if joint.type == "prismatic" else ("N·m", "rad/s")
    dyn = _dynamics(joint)
    lim = joint.limit
    if lim is None:
        return JointLimit(joint.name, None, None, -math.inf, math.inf, *dyn)
    for key, value, what in (("effort", lim.effort, unit), ("velocity", lim.velocity, speed)):
        if value is None or not math.isfinite(value) or value <= 0:
            raise UrdfError(f"{where}: joint {k} ({joint.name!r}) has <limit {key}=\"{value}\"/>; dlcc needs a "
                            f"positive {key} ({what}) for the motor model: set it in the URDF")
    if joint.type == "continuous":
        return JointLimit(joint.name, float(lim.effort), float(lim.velocity), -math.inf, math.inf, *dyn)
    return JointLimit(joint.name, float(lim.effort), float(lim.velocity), float(lim.lower), float(lim.upper), *dyn)


def _dynamics(joint: Any) -> tuple[float, float]:
    """The joint's <dynamics damping friction>, 0 where absent (checked where a config counts them:
    `io.joint_friction`)."""
    dyn = getattr(joint, "dynamics", None)
    values = (None if dyn is None else getattr(dyn, key, None) for key in ("damping", "friction"))
    damping, friction = (0.0 if v is None else float(v) for v in values)
    return damping, friction


def load_arm(path: str | Path, base_link: str, tool_link: str, locked: Mapping[str, float] | None = None,
             tool_offset: Sequence[float] = (0.0, 0.0, 0.0)) -> UrdfArm:
    """The serial arm of the URDF at `path` from `base_link` to `tool_link`.

    locked : joint name -> value (rad or m) for joints held still (on the path or off it).
    tool_offset : m, the tool point in the tool link's frame (the load sits there).
    Raises UrdfError (a ConfigError) for a missing file, unknown links, no chain or a joint it cannot take, and
    ParameterError for non-physical inertials.
    """
    path = Path(path)
    where = source(path)
    robot = _parse(path)
    locked = dict(locked or {})
    offset = np.array([float(v) for v in tool_offset])
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise UrdfError(f"{where}: tool_offset needs three finite numbers (m, in the tool link's frame), "
                        f"got {list(tool_offset)}", "tool_offset")
    path_joints = _path_joints(robot, base_link, tool_link, where)
    subtree = _subtree_joints(robot, base_link)
    locked = _check_locked(locked, subtree, where)
    moving = [j for j in path_joints if j.type in MOVING and j.name not in locked]
    for j in path_joints:
        if j.name in locked:
            continue
        if j.type in ("floating", "planar"):
            raise UrdfError(f"{where}: joint {j.name!r} on the chain is {j.type}; dlcc takes revolute, continuous and "
                            "prismatic joints: lock it or choose another base_link")
        if j.mimic is not None and j.type != "fixed":
            raise UrdfError(f"{where}: joint {j.name!r} on the chain mimics {j.mimic.joint!r}; dlcc does not couple "
                            f"joints: lock it (locked = {{{j.name} = ...}})")
    if not moving:
        raise UrdfError(f"{where}: no moving joint between base_link {base_link!r} and tool_link {tool_link!r}")
    moving_names = {j.name for j in moving}
    by_name = {j.name: j for j in robot.joints}
    link_of = {link.name: link for link in robot.links}

    # Every link of base_link's subtree: its body (0 = base_link's, k = after moving joint k) and pose in that body.
    body_of, pose_of = {base_link: 0}, {base_link: np.eye(4)}
    parts: list[list[tuple[float, np.ndarray, np.ndarray]]] = [[] for _ in range(len(moving) + 1)]
    tensors: list[list[tuple[str, np.ndarray]]] = [[] for _ in range(len(moving) + 1)]
    origins: dict[str, np.ndarray] = {}
    for j in subtree:  # parents come before children (depth-first from base_link)
        parent_pose = pose_of[j.parent]
        joint_pose = parent_pose @ _pose(j.origin)
        if j.name in moving_names:
            origins[j.name] = joint_pose
            body_of[j.child] = 1 + [m.name for m in moving].index(j.name)
            pose_of[j.child] = np.eye(4)
        else:
            value = _folded_value(j, locked, by_name, moving_names, where)
            body_of[j.child] = body_of[j.parent]
            motion = _motion(j.type, _axis(j, where), value) if j.type in MOVING else np.eye(4)
            pose_of[j.child] = joint_pose @ motion
    for link_name, body in body_of.items():
        mass, centre, tensor = _link_inertial(link_of[link_name], where)
        pose = pose_of[link_name]
        parts[body].append((mass, pose[:3, :3] @ centre + pose[:3, 3], pose[:3, :3] @ tensor @ pose[:3, :3].T))
        tensors[body].append((link_name, tensor))

    joints = tuple(ChainJoint(j.name, j.type, tuple(float(v) for v in _axis(j, where)), _as_mat4(origins[j.name]))
                   for j in moving)
    tool = pose_of[tool_link].copy()
    tool[:3, 3] += tool[:3, :3] @ offset
    chain = Chain(joints, _as_mat4(tool))
    bodies = tuple(_composite(p) for p in parts)
    notes: list[str] = []
    for body, links in zip(bodies, tensors, strict=True):
        _check_tensors(links, body, where, notes)
    limits = tuple(_limit(j, k + 1, where) for k, j in enumerate(moving))
    return UrdfArm(chain=chain, inertia=ArmInertia(bodies[1:]), fixed_inertia=bodies[0], limits=limits,
                   base_link=base_link, tool_link=tool_link, locked=tuple(sorted(locked.items())),
                   tool_offset=tuple(float(v) for v in offset), notes=tuple(notes), name=robot.name or path.stem,
                   path=str(path), locked_on_chain=tuple(j.name for j in path_joints if j.name in locked))
