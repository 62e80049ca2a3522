"""Config files: a TOML description of a robot, a task, its redundancy constraints and the options, read into a
`Case` (the schema, with every key and unit, is docs/config.md).

Reading is in two stages. `load` / `from_dict` check the file against the schema (types, units, physical ranges,
unknown keys with a "did you mean") and build the frozen dataclasses. `validate` then checks what needs the model:
every waypoint is reachable, the start configuration exists (or the given one meets the task) and is not singular.
Every problem is a `ConfigError` whose message starts with the key path at fault: ``trajectory.waypoints[1].x_e:
...``. `run` is `validate` followed by `evaluate`.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..chain.model import Model
from ..errors import ConfigError, DlccError
from ..model.kinematics import Geometry
from ..model.redundancy import (
    FAMILIES,
    ORIENTATION,
    BasePosition,
    Constraint,
    Custom,
    JointAngles,
    Redundancy,
    ToolOrientation,
)
from ..model.robot import L0_ZERO, Base, Link, Motor, Robot
from ..model.support import Support
from ..model.task import Task
from ..model.timelaw import TIME_LAWS
from ..pipeline.evaluate import (
    COUNTED_PARTS,
    Case,
    Options,
    Result,
    counted_parts,
    evaluate,
    get_model,
    singular_start,
    structure_of,
)
from ..pipeline.start_pose import gauss_newton, kinematics_at, seed_configuration, start_pose
from . import expression

DATA_DIR = Path(__file__).with_name("data")
"""The shipped config files (the paper's cases)."""

MAX_GRID = 100_000
"""Grid points; a larger grid is refused (memory grows linearly with it)."""

MAX_MAGNITUDE = 1e9
"""Larger numbers (in SI units) are refused as non-physical; they would overflow the dynamics (l², m·l², ...)."""

DEG = "_deg"
"""Suffix of a key given in degrees instead of radians."""

_MISSING: Any = object()


# ---------------------------------------------------------------- reading tables
def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__}"


def _suggest(word: str, choices: Collection[str], what: str = "known keys") -> str:
    close = difflib.get_close_matches(word, sorted(choices), n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else f"{what}: {', '.join(sorted(choices)) or '(none)'}"


def _index(path: str, i: int) -> str:
    return f"{path}[{i}]"


class _Table:
    """A TOML table at a key path that knows its allowed keys; getters check type, range and unit."""

    def __init__(self, value: Any, path: str, keys: Collection[str]) -> None:
        if not isinstance(value, dict):
            raise ConfigError(f"{path or 'the config'}: must be a table, got {_kind(value)}")
        self.data = value
        self.path = path
        for key in value:
            if key not in keys:
                hint = (f" ('{key}' is a top-level key: put it above the first [table] header)"
                        if path and key in ROOT_KEYS else "")
                raise ConfigError(f"{self.at(key)}: unknown key; {_suggest(key, keys)}{hint}")

    def at(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, what: str, default: Any = _MISSING) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise ConfigError(f"{self.at(key)}: missing; give {what}")
        return default

    def number(self, key: str, unit: str, *, sign: str = "any", default: Any = _MISSING) -> float:
        """A finite number; sign "positive" (> 0), "nonnegative" (>= 0) or "any"."""
        value = self.raw(key, f"a number in {unit}", default)
        return _number(value, self.at(key), unit, sign)

    def integer(self, key: str, what: str, default: Any = _MISSING) -> int:
        value = self.raw(key, what, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{self.at(key)}: must be an integer ({what}), got {_kind(value)} {value!r}")
        return value

    def string(self, key: str, what: str, default: Any = _MISSING, choices: Collection[str] | None = None) -> str:
        value = self.raw(key, what, default)
        if not isinstance(value, str):
            raise ConfigError(f"{self.at(key)}: must be a string ({what}), got {_kind(value)} {value!r}")
        if choices is not None and value not in choices:
            close = difflib.get_close_matches(value, list(choices), n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"{self.at(key)}: '{value}' is not one of {', '.join(choices)}{hint}")
        return value

    def boolean(self, key: str, what: str, default: Any = _MISSING) -> bool:
        value = self.raw(key, what, default)
        if not isinstance(value, bool):
            raise ConfigError(f"{self.at(key)}: must be true or false ({what}), got {_kind(value)} {value!r}")
        return value

    def array(self, key: str, what: str, default: Any = _MISSING) -> list[Any]:
        value = self.raw(key, what, default)
        if not isinstance(value, list):
            raise ConfigError(f"{self.at(key)}: must be an array ({what}), got {_kind(value)}")
        return value

    def angle(self, key: str, default: Any = _MISSING) -> float:
        """An angle given as `key` in rad or `key_deg` in degrees (not both)."""
        if key in self.data and key + DEG in self.data:
            raise ConfigError(f"{self.at(key + DEG)}: {self.at(key)} is given too; give the angle once")
        if key + DEG in self.data:
            return math.radians(_number(self.data[key + DEG], self.at(key + DEG), "deg", "any"))
        if key not in self.data and default is _MISSING:
            raise ConfigError(f"{self.at(key)}: missing; give {key} in rad or {key + DEG} in degrees")
        return self.number(key, "rad", default=default)


def _number(value: Any, path: str, unit: str, sign: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{path}: must be a number ({unit}), got {_kind(value)} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{path}: must be finite, got {value}")
    if abs(value) > MAX_MAGNITUDE:
        raise ConfigError(f"{path}: {value:g} {unit} is not physical; values are limited to ±{MAX_MAGNITUDE:g}")
    if sign == "positive" and value <= 0:
        raise ConfigError(f"{path}: must be positive ({unit}), got {value:g}")
    if sign == "nonnegative" and value < 0:
        raise ConfigError(f"{path}: must be zero or positive ({unit}), got {value:g}")
    return value


@contextmanager
def _at(path: str) -> Iterator[None]:
    """Turn a dlcc error raised by a dataclass's own validation into a ConfigError at `path`."""
    try:
        yield
    except ConfigError:
        raise
    except DlccError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


# ---------------------------------------------------------------- the schema
ROOT_KEYS = ("name", "title", "arm", "base", "motors", "redundancy", "trajectory", "options")
ARM_KEYS = ("links", "uniform", "ee_mass")
URDF_KEYS = ("urdf", "base_link", "tool_link", "locked", "tool_offset", "mount", "tool_axes", "gravity", "ee_mass",
             "load_inertia")
MOUNT_KEYS = ("xyz", "rpy", "rpy_deg", "matrix")
URDF_PREFIX = "dlcc:"
"""`arm.urdf = "dlcc:<file>"` names a URDF shipped with dlcc (dlcc_sym/data/urdf/)."""
LINK_KEYS = ("length", "mass", "com", "inertia", "uniform")
BASE_KEYS = ("l0", "mass", "inertia", "wheel_radius", "half_track", "support")
SUPPORT_KEYS = ("points", "h_base", "h_arm", "margin", "g", "mu")
MOTOR_KEYS = ("stall_torque", "no_load_speed")
CONSTRAINT_KEYS = ("family", "joints", "label", "expression", "angle", "angles", "reference", "reference_deg")
TRAJECTORY_KEYS = ("waypoints", "duration", "durations", "time_law", "grid", "include_end", "heading0",
                   "heading0" + DEG, "elbow", "q0")
OPTION_KEYS = ("counted", "trial_load", "singular_tol", "residual_tol")
CUSTOM = "custom"


def load(path: str | Path) -> Case:
    """Read and check a TOML config file (schema: docs/config.md). The case name defaults to the file stem; a
    relative `arm.urdf` path is relative to the file's folder."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read it ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return from_dict(data, name=path.stem, base_dir=path.parent)


def from_dict(data: dict[str, Any], *, name: str = "case", base_dir: str | Path | None = None) -> Case:
    """Check a parsed config (the dict `tomllib` gives) and build the Case; `base_dir` is where a relative
    `arm.urdf` path starts (default: the working directory)."""
    root = _Table(data, "", ROOT_KEYS)
    case_name = root.string("name", "the case name", name)
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", case_name):
        # it names the output files: no path separators, no spaces
        raise ConfigError(f"name: {case_name!r} must be letters, digits, '_', '-' or '.' (it names the output files)")
    title = root.string("title", "a one-line description", case_name)
    arm_value = root.raw("arm", "the [arm] table with its links (or its urdf)")
    spatial = isinstance(arm_value, dict) and "urdf" in arm_value
    if spatial:
        links, (ee_mass, extra) = [], _urdf_arm(arm_value, base_dir)
        n = extra["urdf"].n
    else:
        (links, ee_mass), extra = _arm(arm_value), {}
        n = len(links)
    base, support = _base(root.raw("base", "the [base] table"), spatial)
    motors = root.raw("motors", "the [motors] table")
    arm_motors, wheel_motors = _motors(motors, n, extra.get("urdf"))
    extra["motor_model"] = _motor_model(motors)
    with _at("arm"):  # a safety net: the values are checked above, key by key
        robot = Robot(links, base, arm_motors, wheel_motors, ee_mass=ee_mass, name=case_name, **extra)
    if support is not None:
        with _support_errors():
            robot = Robot(links, base, arm_motors, wheel_motors, ee_mass=ee_mass, name=case_name, support=support,
                          **extra)
    tool = robot.tool_labels
    redundancy = _redundancy(root.raw("redundancy", "the redundancy constraints, e.g. redundancy = "
                                      "\"base_position\""), n, tool, spatial)
    labels = tool + redundancy.labels(n)
    angular = (False,) * len(tool) + redundancy.angular(n)
    task = _trajectory(root.raw("trajectory", "the [trajectory] table with its waypoints"), n, labels, angular,
                       len(tool))
    options = _options(root.raw("options", "", {}))
    with _at("options.counted"):
        options.resolved(robot)  # tip-over and traction need a support (and mu)
    return Case(case_name, title, robot, task, redundancy, options)


def urdf_path(text: str, base_dir: str | Path | None) -> Path:
    """`arm.urdf`: "dlcc:<file>" (shipped), an absolute path, or a path relative to the config's folder."""
    if text.startswith(URDF_PREFIX):
        from ..spatial.urdf import VENDORED

        return VENDORED / text[len(URDF_PREFIX):]
    path = Path(text).expanduser()
    return path if path.is_absolute() or base_dir is None else Path(base_dir) / path


def _vector3(t: _Table, key: str, unit: str, default: Any = _MISSING) -> list[float]:
    values = t.array(key, f"three numbers ({unit})", default)
    if len(values) != 3:
        raise ConfigError(f"{t.at(key)}: give three numbers ({unit}), got {len(values)}")
    return [_number(v, _index(t.at(key), i), unit, "any") for i, v in enumerate(values)]


def _mount(value: Any) -> tuple[tuple[float, ...], ...]:
    from ..spatial.urdf import rpy_matrix

    t = _Table(value, "arm.mount", MOUNT_KEYS)
    if "matrix" in t:  # the 4x4 transform itself (results.json records it so)
        if len(t.data) > 1:
            raise ConfigError("arm.mount.matrix: give the matrix alone, or xyz and rpy")
        rows = t.array("matrix", "four rows of four numbers")
        if len(rows) != 4 or not all(isinstance(r, list) and len(r) == 4 for r in rows):
            raise ConfigError("arm.mount.matrix: give four rows of four numbers (a homogeneous transform)")
        return tuple(tuple(_number(v, f"arm.mount.matrix[{i}][{j}]", "", "any") for j, v in enumerate(r))
                     for i, r in enumerate(rows))
    xyz = _vector3(t, "xyz", "m, in the base's ground frame at G", [0.0, 0.0, 0.0])
    if "rpy" in t and "rpy_deg" in t:
        raise ConfigError("arm.mount.rpy_deg: the rotation is given twice (rpy and rpy_deg); keep one")
    rpy = _vector3(t, "rpy_deg", "deg") if "rpy_deg" in t else _vector3(t, "rpy", "rad", [0.0, 0.0, 0.0])
    if "rpy_deg" in t:
        rpy = [math.radians(v) for v in rpy]
    m = np.eye(4)
    m[:3, :3] = rpy_matrix(rpy)
    m[:3, 3] = xyz
    return tuple(tuple(float(v) for v in row) for row in m)


def _urdf_arm(value: Any, base_dir: str | Path | None) -> tuple[float, dict[str, Any]]:
    """A URDF arm's table: (ee_mass, the Robot fields urdf, mount, tool_axes, gravity)."""
    from ..spatial.urdf import load_arm

    t = _Table(value, "arm", URDF_KEYS)
    text = t.string("urdf", "the URDF file: a path relative to this file, or dlcc:<file> for a shipped one")
    base_link = t.string("base_link", "the link the arm is mounted by (the chain's root)")
    tool_link = t.string("tool_link", "the link that carries the load (the chain's end)")
    locked_raw = t.raw("locked", "joint name = value (rad or m)", {})
    if not isinstance(locked_raw, dict):
        raise ConfigError(f"arm.locked: must be a table of joint name = value (rad or m), got {_kind(locked_raw)}")
    locked = {k: _number(v, f"arm.locked.{k}", "rad or m", "any") for k, v in locked_raw.items()}
    offset = _vector3(t, "tool_offset", "m, in the tool link's frame", [0.0, 0.0, 0.0])
    axes_names = t.array("tool_axes", "the tool coordinates the task prescribes, e.g. [\"x\", \"y\", \"z\"]",
                         ["x", "y", "z"])
    axes = []
    for i, a in enumerate(axes_names):
        if a not in ("x", "y", "z") or a in axes_names[:i]:
            raise ConfigError(f"{_index('arm.tool_axes', i)}: give distinct axes among \"x\", \"y\", \"z\", got {a!r}")
        axes.append("xyz".index(a))
    if not axes:
        raise ConfigError("arm.tool_axes: give at least one of \"x\", \"y\", \"z\"")
    gravity = t.number("gravity", "m/s², free fall along −z", sign="nonnegative", default=9.81)
    ee_mass = t.number("ee_mass", "kg", sign="nonnegative", default=0.0)
    mount = _mount(t.raw("mount", "", {}))
    gyration = None
    if "load_inertia" in t:
        values = t.array("load_inertia", "the load's inertia per kg about the tool point, tool frame: ixx, ixy, ixz, "
                         "iyy, iyz, izz in m²")
        if len(values) != 6:
            raise ConfigError(f"arm.load_inertia: give six numbers (ixx, ixy, ixz, iyy, iyz, izz in m², per kg), "
                              f"got {len(values)}")
        gyration = tuple(_number(v, _index("arm.load_inertia", i), "m²", "any") for i, v in enumerate(values))
    path = urdf_path(text, base_dir)
    with _at("arm.urdf"):
        arm = load_arm(path, base_link, tool_link, locked, offset)
    return ee_mass, {"urdf": arm, "mount": mount, "tool_axes": tuple(sorted(axes)), "gravity": gravity,
                     "load_gyration": gyration}


def _arm(value: Any) -> tuple[list[Link], float]:
    arm = _Table(value, "arm", ARM_KEYS)
    uniform = arm.boolean("uniform", "uniform rods for every link", False)
    ee_mass = arm.number("ee_mass", "kg", sign="nonnegative", default=0.0)
    rows = arm.array("links", "one table per link, base to tip")
    if not rows:
        raise ConfigError("arm.links: the arm needs at least one link")
    links = []
    for i, row in enumerate(rows):
        t = _Table(row, _index("arm.links", i), LINK_KEYS)
        length = t.number("length", "m", sign="positive")
        mass = t.number("mass", "kg", sign="nonnegative")
        if t.boolean("uniform", "a uniform rod: com = length/2, inertia = mass·length²/12", uniform):
            for key in ("com", "inertia"):
                if key in t:
                    raise ConfigError(f"{t.at(key)}: given for a uniform link (com = length/2, inertia = "
                                      f"mass·length²/12); drop it or set {t.at('uniform')} = false")
            link = Link.uniform(length, mass)
        else:
            com = t.number("com", "m, from the link's joint", sign="nonnegative")
            inertia = t.number("inertia", "kg·m², about the mass centre", sign="nonnegative")
            if com > length:
                raise ConfigError(f"{t.at('com')}: {com:g} m lies beyond the link (length {length:g} m)")
            link = Link(length, mass, com, inertia)
        links.append(link)
    return links, ee_mass


def _base(value: Any, spatial: bool = False) -> tuple[Base, Support | None]:
    t = _Table(value, "base", BASE_KEYS)
    if t.data.get("l0") == 0 and not isinstance(t.data.get("l0"), bool):
        raise ConfigError(f"base.l0: must be positive, got 0: {L0_ZERO}")
    base = Base(
        l0=t.number("l0", "m, from the axle centre G forward to the arm mount F", sign="positive"),
        mass=t.number("mass", "kg", sign="nonnegative"),
        inertia=t.number("inertia", "kg·m², about G", sign="nonnegative"),
        wheel_radius=t.number("wheel_radius", "m", sign="positive"),
        half_track=t.number("half_track", "m, half the wheel distance", sign="positive"),
    )
    return base, (_support(t.raw("support", "", None), spatial) if "support" in t else None)


@contextmanager
def _support_errors() -> Iterator[None]:
    """Support's own checks name their key as `support.<key>`: the config's key is `base.support.<key>`."""
    try:
        yield
    except ConfigError:
        raise
    except DlccError as exc:
        text = str(exc)
        raise ConfigError(f"base.{text}" if text.startswith("support.") else f"base.support: {text}") from exc


def _support(value: Any, spatial: bool = False) -> Support:
    t = _Table(value, "base.support", SUPPORT_KEYS)
    rows = t.array("points", "the contact points [x, y] in m, base frame (origin G, x forward, y left)")
    points = []
    for i, row in enumerate(rows):
        at = _index("base.support.points", i)
        if not isinstance(row, list) or len(row) != 2:
            raise ConfigError(f"{at}: give [x, y] in m (base frame), got {_kind(row)} {row!r}")
        points.append((_number(row[0], f"{at}[0]", "m", "any"), _number(row[1], f"{at}[1]", "m", "any")))
    mu = t.number("mu", "the drive wheels' friction coefficient", sign="positive", default=None) \
        if "mu" in t else None
    with _support_errors():
        return Support(tuple(points), h_base=t.number("h_base", "m, height of G", sign="nonnegative",
                                                      **({"default": 0.0} if spatial else {})),
                       h_arm=t.number("h_arm", "m, height of the arm's plane", sign="nonnegative",
                                      **({"default": 0.0} if spatial else {})),
                       margin=t.number("margin", "m", sign="nonnegative", default=0.0),
                       g=t.number("g", "m/s²", sign="positive", default=9.81), mu=mu)


def _motor(value: Any, path: str) -> Motor:
    t = _Table(value, path, MOTOR_KEYS)
    return Motor(t.number("stall_torque", "N·m", sign="positive"), t.number("no_load_speed", "rad/s", sign="positive"))


def _motor_model(value: Any) -> str:
    """`motors.model`: "line" (eq 16, the default) or "box" (|tau| <= stall_torque, |speed| <= no_load_speed)."""
    if not isinstance(value, dict) or "model" not in value:
        return "line"
    return _Table({"model": value["model"]}, "motors", ["model"]).string(
        "model", "the arm motors' torque bounds: \"line\" (eq 16) or \"box\"", "line", ("line", "box"))


def _motors(value: Any, n: int, urdf: Any = None) -> tuple[list[Motor], list[Motor]]:
    """Each joint's motor: its own key (joint1.., wheel_right, wheel_left), else its group (arm, wheels), else
    `default`. A URDF arm's group `arm` defaults to "urdf": each joint's URDF effort as the stall torque and its
    velocity limit as the no-load speed."""
    joints = [f"joint{i + 1}" for i in range(n)]
    wheels = ["wheel_right", "wheel_left"]
    t = _Table(value, "motors", ["default", "arm", "wheels", "model", *joints, *wheels])
    default = _motor(t.data["default"], t.at("default")) if "default" in t else None
    group: dict[str, Motor | None] = {j: None for j in joints + wheels}
    arm = t.data.get("arm", "urdf" if urdf is not None else None)
    if arm == "urdf":
        if urdf is None:
            raise ConfigError("motors.arm: \"urdf\" takes the motors from a URDF arm's limits; this arm has no urdf")
        group.update({j: Motor(lim.effort, lim.velocity) for j, lim in zip(joints, urdf.limits, strict=True)})
    elif arm is not None:
        if isinstance(arm, list):
            if len(arm) != n:
                raise ConfigError(f"motors.arm: {len(arm)} motors for {n} arm joints; give one per joint, or one "
                                  "table for all")
            for i, (j, m) in enumerate(zip(joints, arm, strict=True)):
                group[j] = _motor(m, _index("motors.arm", i))
        else:
            group.update(dict.fromkeys(joints, _motor(arm, "motors.arm")))
    if "wheels" in t:
        group.update(dict.fromkeys(wheels, _motor(t.data["wheels"], "motors.wheels")))
    chosen = []
    for j in joints + wheels:
        if j in t:
            chosen.append(_motor(t.data[j], t.at(j)))
        elif group[j] is not None:
            chosen.append(group[j])
        elif default is not None:
            chosen.append(default)
        else:
            where = "motors.arm" if j.startswith("joint") else "motors.wheels"
            raise ConfigError(f"motors.{j}: missing; give motors.{j}, {where} or motors.default")
    return chosen[:n], chosen[n:]


# ---------------------------------------------------------------- redundancy constraints
def expression_names(n: int, spatial: bool = False) -> tuple[str, ...]:
    """The variables a custom constraint expression may use on an n-link arm (a URDF arm: no link angles phi or
    lengths, and the tool's z_e)."""
    if spatial:
        return ("x_f", "y_f", "x_g", "y_g", "x_e", "y_e", "z_e", *(f"theta{i}" for i in range(n + 1)), "l0")
    return ("x_f", "y_f", "x_g", "y_g", "x_e", "y_e", *(f"theta{i}" for i in range(n + 1)),
            *(f"phi{i}" for i in range(1, n + 1)), "l0", *(f"l{i}" for i in range(1, n + 1)))


def _environment(geo: Geometry) -> dict[str, ca.SX]:
    env = {"x_f": geo.mount[0], "y_f": geo.mount[1], "x_g": geo.centre[0], "y_g": geo.centre[1],
           "x_e": geo.tip[0], "y_e": geo.tip[1], "l0": geo.params.l0}
    env.update({f"theta{i}": th for i, th in enumerate(geo.theta)})
    if not isinstance(geo, Geometry):  # a spatial arm: the tool point in 3-D
        tool = geo.tool
        env.update(x_e=tool[0], y_e=tool[1], z_e=tool[2])
        return env
    env.update({f"phi{i + 1}": ph for i, ph in enumerate(geo.phi)})
    env.update({f"l{i + 1}": length for i, length in enumerate(geo.params.length)})
    return env


@dataclass(frozen=True)
class ParsedExpression:
    """A custom constraint's function for `constraints.Custom`: geometry -> the parsed expression's value."""

    parsed: expression.Expression

    def __call__(self, geo: Geometry) -> ca.SX:
        return self.parsed.build(_environment(geo))

    @property
    def source(self) -> str:
        """The expression's text as given in the config."""
        return self.parsed.text


_LABEL = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def _constraint(value: Any, path: str, n: int, spatial: bool = False) -> Constraint:
    families = (*FAMILIES, CUSTOM)
    if isinstance(value, str):
        if value in ("joint_angles", CUSTOM):
            raise ConfigError(f"{path}: '{value}' needs settings; give a table, e.g. {path} = "
                              + ("{family = \"joint_angles\", joints = [2]}" if value != CUSTOM else
                                 "{label = \"x_g\", expression = \"x_f - l0*cos(theta0)\"}"))
        if value not in FAMILIES:
            raise ConfigError(f"{path}: '{value}' is not a constraint family; "
                              f"{_suggest(value, families, 'families')}")
        return FAMILIES[value]()
    t = _Table(value, path, CONSTRAINT_KEYS)
    family = t.string("family", "a constraint family", CUSTOM if "expression" in t else _MISSING, families)
    allowed = {"joint_angles": {"family", "joints"}, CUSTOM: {"family", "label", "expression", "angle"},
               "tool_orientation": {"family", "angles", "reference", "reference_deg"}}
    for key in t.data:
        if key not in allowed.get(family, {"family"}):
            raise ConfigError(f"{t.at(key)}: not a setting of the '{family}' constraint")
    if family == "joint_angles":
        joints = t.array("joints", f"the joint numbers to prescribe, 1..{n}")
        seen = set()
        for i, j in enumerate(joints):
            at = _index(t.at("joints"), i)
            if isinstance(j, bool) or not isinstance(j, int):
                raise ConfigError(f"{at}: must be a joint number (integer 1..{n}), got {_kind(j)} {j!r}")
            if not 1 <= j <= n:
                raise ConfigError(f"{at}: joint {j} does not exist on a {n}-link arm (use 1..{n})")
            if j in seen:
                raise ConfigError(f"{at}: joint {j} is listed twice")
            seen.add(j)
        if not joints:
            raise ConfigError(f"{t.at('joints')}: give at least one joint")
        return JointAngles(tuple(joints))
    if family == "tool_orientation":
        angles = t.array("angles", "some of \"roll\", \"pitch\", \"yaw\" (the tool frame's Z-Y-X angles)",
                         list(ORIENTATION))
        for i, a in enumerate(angles):
            if a not in ORIENTATION or a in angles[:i]:
                raise ConfigError(f"{_index(t.at('angles'), i)}: give distinct angles among roll, pitch, yaw, "
                                  f"got {a!r}")
        if not angles:
            raise ConfigError(f"{t.at('angles')}: give at least one of roll, pitch, yaw")
        if "reference" in t and "reference_deg" in t:
            raise ConfigError(f"{t.at('reference_deg')}: the reference is given twice (reference and reference_deg)")
        if "reference_deg" in t:
            ref = [math.radians(v) for v in _vector3(t, "reference_deg", "deg, roll pitch yaw")]
        else:
            ref = _vector3(t, "reference", "rad, roll pitch yaw", [0.0, 0.0, 0.0])
        return ToolOrientation(tuple(angles), tuple(ref))
    if family == CUSTOM:
        label = t.string("label", "the name of the new task variable, used as a waypoint key")
        if not _LABEL.match(label) or label.endswith(DEG) or label == "t":
            raise ConfigError(f"{t.at('label')}: '{label}' is not a usable name (letters, digits, _; starting with "
                              f"a letter; not ending in {DEG}; not t)")
        text = t.string("expression", "an expression of the configuration, e.g. \"x_f - l0*cos(theta0)\"")
        names = expression_names(n, spatial)
        try:
            parsed = expression.parse(text, names)
        except DlccError as exc:
            raise ConfigError(f"{t.at('expression')}: {exc}") from None
        if not parsed.names - {"l0", *(f"l{i}" for i in range(1, n + 1))}:
            raise ConfigError(f"{t.at('expression')}: '{text}' does not depend on the configuration; use "
                              f"x_f, y_f, theta0..theta{n} and the like")
        angle = t.boolean("angle", "whether the variable is an angle (rad; waypoints may use the _deg key)", False)
        return Custom(ParsedExpression(parsed), (label,), (angle,))
    return FAMILIES[family]()


def _redundancy(value: Any, n: int, tool: tuple[str, ...] = ("x_e", "y_e"), spatial: bool = False) -> Redundancy:
    if isinstance(value, list):
        items = [(_index("redundancy", i), v) for i, v in enumerate(value)]
        if not items:
            raise ConfigError("redundancy: give at least one constraint")
    else:
        items = [("redundancy", value)]
    constraints = []
    seen: dict[str, str] = dict.fromkeys(tool, "the end effector")
    for path, item in items:
        if not isinstance(item, str | dict):
            raise ConfigError(f"{path}: must be a family name or a table, got {_kind(item)}")
        c = _constraint(item, path, n, spatial)
        with _at(path):
            labels = c.labels(n)
        for label in labels:
            if label in seen:
                raise ConfigError(f"{path}: the task variable '{label}' is already given by {seen[label]}")
            seen[label] = path
        constraints.append(c)
    with _at("redundancy"):
        redundancy = Redundancy(*constraints)
        redundancy.check_size(n, len(tool))
    return redundancy


# ---------------------------------------------------------------- trajectory
def _trajectory(value: Any, n: int, labels: tuple[str, ...], angular: tuple[bool, ...], tool_coordinates: int = 2
                ) -> Task:
    t = _Table(value, "trajectory", TRAJECTORY_KEYS)
    rows = t.array("waypoints", "one table per waypoint, e.g. {" + ", ".join(f"{k} = ..." for k in labels) + "}")
    if len(rows) < 2:
        raise ConfigError(f"trajectory.waypoints: give at least two waypoints (start and end), got {len(rows)}")
    keys = [*labels, *(label + DEG for label in labels), "t"]
    waypoints, stamps = [], []
    for i, row in enumerate(rows):
        w = _Table(row, _index("trajectory.waypoints", i), keys)
        for label, is_angle in zip(labels, angular, strict=True):
            if not is_angle and label + DEG in w.data:
                raise ConfigError(f"{w.at(label + DEG)}: {label} is a length, not an angle; give {label} in m")
        waypoints.append(tuple(w.angle(k) if a else w.number(k, "m") for k, a in zip(labels, angular,
                                                                                        strict=True)))
        stamps.append(w.number("t", "s", sign="nonnegative") if "t" in w else None)
    durations = _durations(t, stamps, len(rows) - 1)
    time_law = t.string("time_law", "the time law along each segment", "cubic", tuple(TIME_LAWS))
    grid = t.integer("grid", "the number of grid points", 40)
    include_end = t.boolean("include_end", "put the last grid point at the end time", False)
    if grid < (2 if include_end else 1):
        raise ConfigError(f"trajectory.grid: must be at least {2 if include_end else 1} point"
                          f"{'s with include_end' if include_end else ''}, got {grid}")
    if grid > MAX_GRID:
        raise ConfigError(f"trajectory.grid: at most {MAX_GRID} points, got {grid}")
    elbow = t.integer("elbow", "+1 or -1, the sign of the distal joint angles at the start", 1)
    if elbow not in (1, -1):
        raise ConfigError(f"trajectory.elbow: must be +1 or -1, got {elbow}")
    heading0 = t.angle("heading0", 0.0)
    q0 = None
    if "q0" in t:
        if "heading0" in t or "heading0" + DEG in t:
            raise ConfigError("trajectory.q0: q0 sets the start heading theta0 too; drop trajectory.heading0")
        names = ["x_f", "y_f", *(f"theta{i}" for i in range(n + 1))]
        q = _Table(t.data["q0"], "trajectory.q0", [*names, *(k + DEG for k in names[2:])])
        q0 = tuple([q.number("x_f", "m"), q.number("y_f", "m"), *(q.angle(k) for k in names[2:])])
        heading0 = q0[2]
    with _at("trajectory"):
        return Task(tuple(waypoints), durations, time_law=time_law, grid=grid, heading0=heading0, elbow=elbow,
                    q0=q0, include_end=include_end, tool_coordinates=tool_coordinates)


def _durations(t: _Table, stamps: list[float | None], segments: int) -> tuple[float, ...]:
    """Segment durations from exactly one of: duration (total, split equally), durations, or t per waypoint."""
    given = [k for k in ("duration", "durations") if k in t] + (["t"] if any(s is not None for s in stamps) else [])
    if not given:
        raise ConfigError("trajectory.duration: missing; give duration (s, the whole path, split equally between "
                          "segments), durations (s, one per segment) or t (s) in every waypoint")
    if len(given) > 1:
        raise ConfigError(f"trajectory.{given[1]}: the timing is given twice ({' and '.join(given)}); keep one")
    if given[0] == "duration":
        total = t.number("duration", "s", sign="positive")
        return tuple(total / segments for _ in range(segments))
    if given[0] == "durations":
        values = t.array("durations", "s, one per segment")
        if len(values) != segments:
            raise ConfigError(f"trajectory.durations: {len(values)} values for {segments} segment"
                              f"{'s' if segments > 1 else ''}; give one per segment")
        return tuple(_number(v, _index(t.at("durations"), i), "s", "positive") for i, v in enumerate(values))
    path = "trajectory.waypoints"
    for i, s in enumerate(stamps):
        if s is None:
            raise ConfigError(f"{_index(path, i)}.t: missing; with times in the waypoints give t in every one")
    if stamps[0] != 0:
        raise ConfigError(f"{_index(path, 0)}.t: the path starts at t = 0, got {stamps[0]:g} s")
    durations = []
    for i in range(1, len(stamps)):
        d = stamps[i] - stamps[i - 1]
        if not d > 0:
            raise ConfigError(f"{_index(path, i)}.t: {stamps[i]:g} s does not come after "
                              f"{_index('waypoints', i - 1)}.t = {stamps[i - 1]:g} s; times must increase")
        durations.append(d)
    return tuple(durations)


def _options(value: Any) -> Options:
    t = _Table(value, "options", OPTION_KEYS)
    defaults = Options()
    counted = t.string("counted", f"what limits the load: some of {', '.join(COUNTED_PARTS)} joined by '+'", None) \
        if "counted" in t else None
    if counted is not None:
        with _at("options.counted"):
            counted_parts(counted)
    trial_load = t.number("trial_load", "kg", sign="positive", default=defaults.trial_load)
    singular_tol = t.number("singular_tol", "|det J_a| / product of row norms", sign="nonnegative",
                            default=defaults.singular_tol)
    if singular_tol >= 1:
        raise ConfigError(f"options.singular_tol: must be below 1, got {singular_tol:g}")
    residual_tol = t.number("residual_tol", "m or rad", sign="positive", default=defaults.residual_tol)
    with _at("options"):
        return Options(counted=counted, trial_load=trial_load, singular_tol=singular_tol, residual_tol=residual_tol)


# ---------------------------------------------------------------- checks that need the model
@dataclass(frozen=True)
class Checked:
    """What `validate` found: the model, the start configuration and its singularity measure."""

    model: Model
    q0: np.ndarray
    det_ratio: float


def _unit(angular: bool, value: float) -> str:
    return f"{value:.4g} rad ({math.degrees(value):.4g} deg)" if angular else f"{value:.4g} m"


def _base_position_reach(case: Case, i: int, x: np.ndarray) -> None:
    """Geometric check when F is prescribed: the tip must lie in the annulus the arm sweeps about F."""
    labels = ("x_e", "y_e") + case.redundancy.labels(case.robot.n)
    d = math.hypot(x[0] - x[labels.index("x_f")], x[1] - x[labels.index("y_f")])
    lengths = [link.length for link in case.robot.links]
    reach = sum(lengths)
    inner = max(0.0, 2 * max(lengths) - reach)
    tol = 1e-9 * max(reach, 1.0)
    where = f"trajectory.waypoints[{i}]: unreachable: the end effector is {d:.4g} m from F"
    if d > reach + tol:
        raise ConfigError(f"{where} but the arm reaches {reach:.4g} m ({d - reach:.4g} m too far)")
    if d < inner - tol:
        raise ConfigError(f"{where} but the arm cannot fold closer than {inner:.4g} m ({inner - d:.4g} m too close)")


def closest_miss(model: Model, p: np.ndarray, x: np.ndarray, *, tol: float = 1e-10) -> np.ndarray | None:
    """h(q) − x for the closest configuration found to task vector x over all joints (theta0 free), or None if x
    is reached (within tol).

    Damped Gauss–Newton with minimum-norm steps from several headings and elbow spreads, for the waypoints after the
    start, where the heading is not known before the path is integrated.
    """
    best: np.ndarray | None = None
    for heading in np.arange(8) * (math.pi / 4):
        for spread in (1.0, -1.0, 2.0, -2.0):
            q = seed_configuration(model, p, x, heading, spread)
            for res, jac in gauss_newton(model, p, x, q, range(model.nq), iterations=60):
                if not (np.all(np.isfinite(res)) and np.all(np.isfinite(jac))):
                    break
                if np.max(np.abs(res)) < tol:
                    return None
                if best is None or np.linalg.norm(res) < np.linalg.norm(best):
                    best = res
    return best if best is not None else np.full(model.nx, np.inf)


def _constraint_key(case: Case, row: int) -> str:
    """The config key of the constraint that gives task row `row` (the first rows are the tool point's)."""
    n = case.robot.n
    constraints = case.redundancy.constraints
    first = case.robot.tool_coordinates
    for i, c in enumerate(constraints):
        if row < first + c.size(n):
            key = f"redundancy[{i}]" if len(constraints) > 1 else "redundancy"
            return f"{key}.expression" if isinstance(c, Custom) else key
        first += c.size(n)
    return "redundancy"


def _not_finite(case: Case, model: Model, p: np.ndarray, x: np.ndarray, i: int) -> None:
    """Raise the ConfigError for a task function that is not finite (it overflows, or is undefined) at waypoint
    i's first trial configuration, naming the constraint's key: an overflow is not a distance."""
    out = kinematics_at(model, seed_configuration(model, p, x, 0.0, 1.0), p)
    values, jac = out["task"].ravel(), out["ja"][: model.nx]
    bad = [j for j in range(model.nx) if not (np.isfinite(values[j]) and np.all(np.isfinite(jac[j])))] or [2]
    j = bad[0]
    label = model.task_labels[j]
    parsed = next((c.function.parsed for c in case.redundancy.constraints if isinstance(c, Custom)
                   and isinstance(c.function, ParsedExpression) and label in c.names), None)
    shown = f" '{parsed.text}'" if parsed is not None else ""
    raise ConfigError(f"{_constraint_key(case, j)}:{shown} is not finite near trajectory.waypoints[{i}] ({label} = "
                      f"{values[j]:.4g}, its derivative {', '.join(f'{d:.4g}' for d in jac[j] if not np.isfinite(d))}"
                      "): it overflows or is undefined there; rewrite it")


def validate(case: Case) -> Checked:
    """Check what needs the model: every waypoint is reachable, the start configuration exists (or the given q0
    meets the task) and J_a is not singular there. Raises ConfigError at the waypoint or key at fault."""
    with _at("redundancy"):
        model = get_model(structure_of(case.robot, case.task, case.redundancy))
    p = case.robot.parameter_vector()
    prescribed_f = any(isinstance(c, BasePosition) for c in case.redundancy.constraints)
    only_f = all(isinstance(c, BasePosition) for c in case.redundancy.constraints)
    for i, w in enumerate(case.task.waypoints):  # the start too: the first unreachable waypoint is named
        x = np.asarray(w, dtype=float)
        if prescribed_f and case.robot.urdf is None:
            _base_position_reach(case, i, x)
        if only_f:
            continue
        miss = closest_miss(model, p, x)
        if miss is not None and not np.all(np.isfinite(miss)):
            _not_finite(case, model, p, x, i)
        if miss is not None:
            largest = np.max(np.abs(miss))
            # the main misses only (least squares spreads a small share of the error onto the other variables),
            # in the order of the task vector
            parts = [f"{model.task_labels[j]} by {_unit(model.task_angular[j], abs(miss[j]))}"
                     for j in range(model.nx) if not abs(miss[j]) < 0.01 * largest]
            raise ConfigError(f"trajectory.waypoints[{i}]: unreachable: the closest configuration found misses "
                              + ", ".join(parts))
    where = "trajectory.q0" if case.task.q0 is not None else "trajectory.waypoints[0]"
    try:
        start = start_pose(model, p, case.task)
    except DlccError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except np.linalg.LinAlgError as exc:
        raise ConfigError(f"{where}: the start configuration solve failed ({exc}); an expression may be undefined "
                          "there") from None
    ratio = start.det_ratio
    if not ratio >= case.options.singular_tol:
        raise ConfigError(f"{where}: {singular_start(ratio, case.options.singular_tol, 'options.singular_tol')}")
    return Checked(model, start.q0, ratio)


def run(case: Case) -> Result:
    """`validate`, then `evaluate`: the case's Result."""
    checked = validate(case)
    return evaluate(case.robot, case.task, case.redundancy, case.options, name=case.name, model=checked.model)


NOISE = 1e-12
"""Relative size below which a solved start coordinate is rounding noise and shown as 0 (the Gauss–Newton solve
stops at ~1e-16 of the arm's reach)."""


def _denoise(value: float, scale: float) -> float:
    """0.0 for a value that is rounding noise at `scale` (m or rad), else the value."""
    return 0.0 if abs(value) < NOISE * scale else float(value)


def describe(case: Case, checked: Checked) -> str:
    """A few lines on what a config describes and where it starts, for `dlcc check`."""
    task, robot, model = case.task, case.robot, checked.model
    segs = task.segments
    arm = f"{robot.n}-link arm" if robot.urdf is None else \
        f"{robot.n}-joint URDF arm {Path(robot.urdf.path).name} ({robot.urdf.base_link} to {robot.urdf.tool_link})"
    head = (f"{case.name}: {case.title}\n"
            f"  {arm} (reach {robot.reach:.4g} m), redundancy {case.redundancy.name}, "
            f"task ({', '.join(model.task_labels)})\n"
            f"  {len(task.waypoints)} waypoints, {segs} segment{'s' if segs > 1 else ''}, {task.duration:g} s, "
            f"time law {task.time_law}, {task.grid} grid points")
    names = ["x_f", "y_f", *(f"theta{i}" for i in range(robot.n + 1))]
    q0 = [_denoise(v, robot.reach if i < 2 else 1.0) for i, v in enumerate(checked.q0)]
    start = ", ".join(f"{k} = {v:.4g} m" if i < 2 else f"{k} = {math.degrees(v):.4g} deg"
                      for i, (k, v) in enumerate(zip(names, q0, strict=True)))
    return f"{head}\n  start configuration: {start}\n  |det J_a| / row norms at the start: {checked.det_ratio:.3g}"



# ---------------------------------------------------------------- back from results.json
def from_result(entry: dict[str, Any]) -> Case:
    """The Case one entry of a results.json's "cases" was computed from, rebuilt from its `assumptions` alone
    (README.md, "results.json"): `run(from_result(entry))` recomputes it. A constraint given as a Python function
    (not as a config expression) has no recorded source and raises ConfigError."""
    a = entry["assumptions"]
    robot, task = a["robot"], a["task"]
    for i, c in enumerate(a["redundancy"]):
        if c.get("family") == CUSTOM and c.get("expression") is None:
            raise ConfigError(f"assumptions.redundancy[{i}]: a constraint given as a Python function cannot be "
                              "rebuilt from results.json; give it as a config expression")
    motors = {"arm": robot["arm_motors"], "wheel_right": robot["wheel_motors"]["right"],
              "wheel_left": robot["wheel_motors"]["left"], "model": robot.get("motor_model", "line")}
    labels = task["task_labels"]
    trajectory: dict[str, Any] = {
        "waypoints": [dict(zip(labels, w, strict=True)) for w in task["waypoints"]],
        "durations": task["durations"], "time_law": task["time_law"], "grid": task["grid"],
        "include_end": task["include_end"], "elbow": task["elbow"]}
    if task.get("q0") is None:
        trajectory["heading0"] = task["heading0"]
    else:
        names = ["x_f", "y_f", *(f"theta{i}" for i in range(len(robot["arm_motors"]) + 1))]
        trajectory["q0"] = dict(zip(names, task["q0"], strict=True))
    base = dict(robot["base"])
    if robot.get("support") is not None:
        sup = robot["support"]
        base["support"] = {k: sup[k] for k in SUPPORT_KEYS if sup.get(k) is not None}
    arm: dict[str, Any] = {"links": robot["links"], "ee_mass": robot["ee_mass"]}
    if robot.get("urdf") is not None:
        u = robot["urdf"]
        arm = {"urdf": u["urdf"], "base_link": u["base_link"], "tool_link": u["tool_link"], "locked": u["locked"],
               "tool_offset": u["tool_offset"], "mount": {"matrix": u["mount"]}, "tool_axes": u["tool_axes"],
               "gravity": u["gravity"], "ee_mass": robot["ee_mass"],
               **({} if u.get("load_inertia") is None else {"load_inertia": u["load_inertia"]})}
    data = {"name": entry["name"], "arm": arm,
            "base": base, "motors": motors, "redundancy": a["redundancy"], "trajectory": trajectory,
            "options": a["options"]}
    case = from_dict(data, name=entry["name"])
    correction = task.get("correction")
    if correction is not None:
        import dataclasses

        from ..model.correction import PathCorrection

        shape = PathCorrection(correction["coefficients"], correction["free_end"],
                               correction.get("free_start", False))
        values = tuple(tuple(row) for row in correction["values"])
        case = dataclasses.replace(case, task=dataclasses.replace(case.task, correction=shape,
                                                                  coefficients=values))
    return case
