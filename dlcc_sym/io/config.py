"""Config files: a TOML description of a robot, a task, its redundancy constraints and the options, read into a
`Case` (the schema, with every key and unit, is docs/config.md).

Reading is in two stages. `load` / `from_dict` check the file against the schema (types, units, physical ranges,
unknown keys with a "did you mean") and build the frozen dataclasses. `validate` then checks what needs the model:
every waypoint is reachable, the start configuration exists (or the given one meets the task) and is not singular.
Every problem is a `ConfigError` whose message starts with the key path at fault: ``trajectory.waypoints[1].x_e:
...``. `run` is `validate` followed by `evaluate`.

This module holds the schema (the tables and keys, read by `tables.Table`); the `redundancy` key is read by
`constraints`, the checks that need the model are `checks` (`validate` is offered here too), and
`report.from_result` rebuilds a Case from a results.json entry.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, DlccError, ParameterError
from ..limits.registry import COUNTED_PARTS
from ..model.joint_trajectory import JointTrajectory
from ..model.rigid import rpy_matrix
from ..model.robot import L0_ZERO, Base, Link, Motor, Robot
from ..model.support import Support
from ..model.task import Task
from ..model.timelaw import LAW_NAMES, SAMPLES, SPLINE, check_spline, samples_to_spline
from ..pipeline.evaluate import Case, Options, Result, counted_parts, evaluate
from ..pipeline.guaranteed import check as check_uncertainty
from ..pipeline.joint_motion import evaluate_motion
from .checks import validate
from .constraints import read_redundancy
from .joint_friction import joint_friction
from .joint_ranges import joint_range, urdf_ranges
from .tables import DEG, ROOT_KEYS, Table, errors_at, indexed, kind, number, vector3
from .uncertainty import read_uncertainty

__all__ = ["DATA_DIR", "MAX_GRID", "from_dict", "load", "run", "urdf_path", "validate"]

DATA_DIR = Path(__file__).with_name("data")
"""The shipped config files (the paper's cases)."""

MAX_GRID = 100_000
"""Grid points; a larger grid is refused (memory grows linearly with it)."""


# ---------------------------------------------------------------- the schema
ARM_KEYS = ("links", "uniform", "ee_mass")
URDF_KEYS = ("urdf", "base_link", "tool_link", "locked", "tool_offset", "mount", "tool_axes", "gravity", "ee_mass",
             "load_inertia", "ranges")
MOUNT_KEYS = ("xyz", "rpy", "rpy_deg", "matrix")
URDF_PREFIX = "dlcc:"
"""`arm.urdf = "dlcc:<file>"` names a URDF shipped with dlcc (dlcc_sym/data/urdf/)."""
LINK_KEYS = ("length", "mass", "com", "inertia", "uniform", "range", "range" + DEG)
BASE_KEYS = ("l0", "mass", "inertia", "wheel_radius", "half_track", "support")
SUPPORT_KEYS = ("points", "h_base", "h_arm", "margin", "g", "mu", "stiffness")
MOTOR_KEYS = ("stall_torque", "no_load_speed", "continuous_torque")
TRAJECTORY_KEYS = ("waypoints", "duration", "durations", "time_law", "law", "grid", "include_end", "heading0",
                   "heading0" + DEG, "elbow", "q0")
OPTION_KEYS = ("counted", "trial_load", "singular_tol", "residual_tol")


def load(path: str | Path) -> Case:
    """Read and check a TOML config file (every key: docs/config.md).

    Parameters
    ----------
    path : str or Path
        The file. A relative `arm.urdf` path in it is relative to the file's folder.

    Returns
    -------
    Case
        Its name (default: the file's stem), title, robot, task, redundancy and options.

    Raises
    ------
    ConfigError
        One line naming the key at fault and the problem.
    """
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


def from_dict(data: dict[str, Any], *, name: str = "case", base_dir: str | Path | None = None,
              motion: Any = None) -> Case:
    """Check a parsed config (the dict `tomllib` gives) and build the Case; `base_dir` is where a relative
    `arm.urdf` or `trajectory.file` path starts (default: the working directory). `motion`: a `JointTrajectory`
    that is the case's motion (the config then has no [trajectory] and no redundancy)."""
    root = Table(data, "", ROOT_KEYS)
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
        links, ee_mass, ranges = _arm(arm_value)
        extra = {} if ranges is None else {"joint_ranges": ranges}
        n = len(links)
    base, support = _base(root.raw("base", "the [base] table"), spatial)
    motors = root.raw("motors", "the [motors] table")
    arm_motors, wheel_motors, continuous = _motors(motors, n, extra.get("urdf"))
    extra["motor_model"] = _motor_model(motors)
    if continuous is not None:  # only then: a robot without one is the robot it always was
        extra["continuous_torque"], extra["dwell"] = continuous
    if (friction := joint_friction(motors, n, extra.get("urdf"), continuous is not None)) is not None:
        extra["joint_friction"] = friction
    with errors_at("arm"):  # a safety net: the values are checked above, key by key
        robot = Robot(links, base, arm_motors, wheel_motors, ee_mass=ee_mass, name=case_name, **extra)
    if support is not None:
        with _support_errors():
            robot = Robot(links, base, arm_motors, wheel_motors, ee_mass=ee_mass, name=case_name, support=support,
                          **extra)
    tool = robot.tool_labels
    trajectory = root.raw("trajectory", "the [trajectory] table with its waypoints (or its file)") \
        if motion is None else {}
    if motion is not None:
        task, redundancy = motion, None
    elif isinstance(trajectory, dict) and "file" in trajectory:  # a joint trajectory: the motion is given
        from .trajectory import from_table

        if "redundancy" in root:
            raise ConfigError("redundancy: a joint trajectory (trajectory.file) gives every joint; drop redundancy")
        task, redundancy = from_table(trajectory, robot, base_dir), None
    else:
        redundancy = read_redundancy(root.raw("redundancy", "the redundancy constraints, e.g. redundancy = "
                                              "\"base_position\""), n, tool, spatial, extra.get("urdf"))
        labels = tool + redundancy.labels(n)
        angular = (False,) * len(tool) + redundancy.angular(n)
        task = _trajectory(trajectory, n, labels, angular, len(tool))
    options = _options(root.raw("options", "", {}))
    with errors_at("options.counted"):
        options.resolved(robot)  # tip-over and traction need a support (and mu)
    uncertainty = None
    if "uncertainty" in root:
        uncertainty = read_uncertainty(root.raw("uncertainty", "the tolerances"), n)
        try:
            check_uncertainty(robot, task, options, uncertainty)
        except DlccError as exc:
            raise ConfigError(str(exc)) from exc
    return Case(case_name, title, robot, task, redundancy, options, uncertainty)


def urdf_path(text: str, base_dir: str | Path | None) -> Path:
    """`arm.urdf`: "dlcc:<file>" (shipped), "erd:<name>" (a robot of the example-robot-data package,
    `spatial.robots`), an absolute path, or a path relative to the config's folder."""
    if text.startswith("erd:"):
        from ..spatial.robots import resolve

        return resolve(text)
    if text.startswith(URDF_PREFIX):
        from ..spatial.urdf import VENDORED

        return VENDORED / text[len(URDF_PREFIX):]
    path = Path(text).expanduser()
    return path if path.is_absolute() or base_dir is None else Path(base_dir) / path


def _urdf_file(text: str, base_dir: str | Path | None) -> Path:
    """The file `arm.urdf` names, or a ConfigError that says where it was looked for and lists the shipped ones."""
    from ..spatial.urdf import VENDORED

    path = urdf_path(text, base_dir)
    if path.is_file():
        return path
    shipped = sorted(URDF_PREFIX + p.name for p in VENDORED.glob("*.urdf"))
    listed = f"shipped: {', '.join(shipped)}"
    if text.startswith(URDF_PREFIX):
        close = difflib.get_close_matches(text, shipped, n=1, cutoff=0.6)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise ConfigError(f"arm.urdf: '{text}' does not ship with dlcc; {hint}{listed}")
    relative = "" if Path(text).expanduser().is_absolute() else \
        " (relative to the config's folder)" if base_dir is not None else " (relative to the working directory)"
    hint = f"; did you mean '{URDF_PREFIX}{Path(text).name}'?" if URDF_PREFIX + Path(text).name in shipped else ""
    raise ConfigError(f"arm.urdf: no such file '{text}'{relative}; give the path of a .urdf file (xacro must be "
                      f"expanded) or a shipped one ({listed}){hint}")


def _mount(value: Any) -> tuple[tuple[float, ...], ...]:
    t = Table(value, "arm.mount", MOUNT_KEYS)
    if "matrix" in t:  # the 4x4 transform itself (results.json records it so)
        if len(t.data) > 1:
            raise ConfigError("arm.mount.matrix: give the matrix alone, or xyz and rpy")
        rows = t.array("matrix", "four rows of four numbers")
        if len(rows) != 4 or not all(isinstance(r, list) and len(r) == 4 for r in rows):
            raise ConfigError("arm.mount.matrix: give four rows of four numbers (a homogeneous transform)")
        return tuple(tuple(number(v, f"arm.mount.matrix[{i}][{j}]", "", "any") for j, v in enumerate(r))
                     for i, r in enumerate(rows))
    xyz = vector3(t, "xyz", "m, in the base's ground frame at G", [0.0, 0.0, 0.0])
    if "rpy" in t and "rpy_deg" in t:
        raise ConfigError("arm.mount.rpy_deg: the rotation is given twice (rpy and rpy_deg); keep one")
    rpy = vector3(t, "rpy_deg", "deg") if "rpy_deg" in t else vector3(t, "rpy", "rad", [0.0, 0.0, 0.0])
    if "rpy_deg" in t:
        rpy = [math.radians(v) for v in rpy]
    m = np.eye(4)
    m[:3, :3] = rpy_matrix(rpy)
    m[:3, 3] = xyz
    return tuple(tuple(float(v) for v in row) for row in m)


def _urdf_arm(value: Any, base_dir: str | Path | None) -> tuple[float, dict[str, Any]]:
    """A URDF arm's table: (ee_mass, the Robot fields urdf, mount, tool_axes, gravity)."""
    from ..spatial.urdf import load_arm, source

    t = Table(value, "arm", URDF_KEYS)
    text = t.string("urdf", "the URDF file: a path relative to this file, dlcc:<file> for a shipped one, or "
                    "erd:<name> for a robot of example-robot-data")
    base_link = t.string("base_link", "the link the arm is mounted by (the chain's root)")
    tool_link = t.string("tool_link", "the link that carries the load (the chain's end)")
    locked_raw = t.raw("locked", "joint name = value (rad or m)", {})
    if not isinstance(locked_raw, dict):
        raise ConfigError(f"arm.locked: must be a table of joint name = value (rad or m), got {kind(locked_raw)}")
    locked = {k: number(v, f"arm.locked.{k}", "rad or m", "any") for k, v in locked_raw.items()}
    offset = vector3(t, "tool_offset", "m, in the tool link's frame", [0.0, 0.0, 0.0])
    axes_names = t.array("tool_axes", "the tool coordinates the task prescribes, e.g. [\"x\", \"y\", \"z\"]",
                         ["x", "y", "z"])
    axes = []
    for i, a in enumerate(axes_names):
        if a not in ("x", "y", "z") or a in axes_names[:i]:
            raise ConfigError(f"{indexed('arm.tool_axes', i)}: give distinct axes among \"x\", \"y\", \"z\", got {a!r}")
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
        gyration = tuple(number(v, indexed("arm.load_inertia", i), "m²", "any") for i, v in enumerate(values))
    path = _urdf_file(text, base_dir)
    try:
        arm = load_arm(path, base_link, tool_link, locked, offset)
    except DlccError as exc:  # every message starts with the key at fault: arm.urdf, arm.base_link, arm.locked.<j>
        text = str(exc).removeprefix(f"{source(path)}: ")
        raise ConfigError(f"arm.{getattr(exc, 'key', 'urdf')}: {text}") from exc
    extra = {"urdf": arm, "mount": mount, "tool_axes": tuple(sorted(axes)), "gravity": gravity,
             "load_gyration": gyration}
    if "ranges" in t:
        extra["joint_ranges"] = urdf_ranges(t.raw("ranges", ""), arm)
    return ee_mass, extra


def _arm(value: Any) -> tuple[list[Link], float, tuple[tuple[float, float], ...] | None]:
    arm = Table(value, "arm", ARM_KEYS)
    uniform = arm.boolean("uniform", "uniform rods for every link", False)
    ee_mass = arm.number("ee_mass", "kg", sign="nonnegative", default=0.0)
    rows = arm.array("links", "one table per link, base to tip")
    if not rows:
        raise ConfigError("arm.links: the arm needs at least one link")
    links, ranges = [], []
    for i, row in enumerate(rows):
        t = Table(row, indexed("arm.links", i), LINK_KEYS)
        if "range" in t and "range" + DEG in t:
            raise ConfigError(f"{t.at('range')}: give range (rad) or range{DEG} (degrees), not both")
        if "range" in t or "range" + DEG in t:
            key = "range" if "range" in t else "range" + DEG
            ranges.append(joint_range(t.raw(key, ""), t.at(key), "rad" if key == "range" else "deg",
                                       1.0 if key == "range" else math.pi / 180))
        else:
            ranges.append((-math.inf, math.inf))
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
    return links, ee_mass, tuple(ranges) if any(math.isfinite(lo) or math.isfinite(hi) for lo, hi in ranges) else None


def _base(value: Any, spatial: bool = False) -> tuple[Base, Support | None]:
    t = Table(value, "base", BASE_KEYS)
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
    t = Table(value, "base.support", SUPPORT_KEYS)
    rows = t.array("points", "the contact points [x, y] in m, base frame (origin G, x forward, y left)")
    points = []
    for i, row in enumerate(rows):
        at = indexed("base.support.points", i)
        if not isinstance(row, list) or len(row) != 2:
            raise ConfigError(f"{at}: give [x, y] in m (base frame), got {kind(row)} {row!r}")
        points.append((number(row[0], f"{at}[0]", "m", "any"), number(row[1], f"{at}[1]", "m", "any")))
    mu = t.number("mu", "the drive wheels' friction coefficient", sign="positive", default=None) \
        if "mu" in t else None
    stiffness = None
    if "stiffness" in t and mu is None:
        raise ConfigError("base.support.stiffness: only the traction limit's normal loads use it; give "
                          "base.support.mu too, or drop stiffness")
    if "stiffness" in t:
        values = t.array("stiffness", "one vertical stiffness per contact point, in the order of points (N/m; only "
                                      "their ratios matter)")
        stiffness = tuple(number(v, indexed("base.support.stiffness", i), "N/m", "positive")
                          for i, v in enumerate(values))
    if spatial and "h_arm" in t:
        raise ConfigError("base.support.h_arm: a URDF arm's bodies sit where the URDF and arm.mount put them; h_arm "
                          "(the planar arm's height) is unused: drop it")
    with _support_errors():
        return Support(tuple(points), h_base=t.number("h_base", "m, height of G", sign="nonnegative",
                                                      **({"default": 0.0} if spatial else {})),
                       h_arm=t.number("h_arm", "m, height of the arm's plane", sign="nonnegative",
                                      **({"default": 0.0} if spatial else {})),
                       margin=t.number("margin", "m", sign="nonnegative", default=0.0),
                       g=t.number("g", "m/s²", sign="positive", default=9.81), mu=mu, stiffness=stiffness)


def _motor(value: Any, path: str) -> Motor:
    t = Table(value, path, MOTOR_KEYS)
    return Motor(t.number("stall_torque", "N·m", sign="positive"), t.number("no_load_speed", "rad/s", sign="positive"))


def _motor_model(value: Any) -> str:
    """`motors.model`: "line" (eq 16, the default) or "box" (|tau| <= stall_torque, |speed| <= no_load_speed)."""
    if not isinstance(value, dict) or "model" not in value:
        return "line"
    return Table({"model": value["model"]}, "motors", ["model"]).string(
        "model", "the arm motors' torque bounds: \"line\" (eq 16) or \"box\"", "line", ("line", "box"))


def _continuous(value: Any, path: str, count: int) -> list[float] | None:
    """A motor table's `continuous_torque` (N·m > 0): one number, or (a group's) an array of `count`."""
    if not isinstance(value, dict) or "continuous_torque" not in value:
        return None
    at, v = f"{path}.continuous_torque", value["continuous_torque"]
    if isinstance(v, list):
        if len(v) != count:
            raise ConfigError(f"{at}: {len(v)} values for {count} motors; give one per motor, or one number")
        return [number(x, indexed(at, i), "N·m", "positive") for i, x in enumerate(v)]
    return [number(v, at, "N·m", "positive")] * count


def _motors(value: Any, n: int, urdf: Any = None) -> tuple[list[Motor], list[Motor], tuple | None]:
    """Each joint's motor: its own key (joint1.., wheel_right, wheel_left), else its group (arm, wheels), else
    `default`. A URDF arm's group `arm` defaults to "urdf": each joint's URDF effort as the stall torque and its
    velocity limit as the no-load speed; a joint without <limit> needs its own key or `default`. Each motor's
    continuous torque comes from the most specific of those tables that gives one (an `arm` table with only
    `continuous_torque` keeps a URDF arm's peaks); with any, the third value is (continuous torques, dwell)."""
    joints = [f"joint{i + 1}" for i in range(n)]
    wheels = ["wheel_right", "wheel_left"]
    t = Table(value, "motors", ["default", "arm", "wheels", "model", "dwell", "friction", *joints, *wheels])
    default = _motor(t.data["default"], t.at("default")) if "default" in t else None
    group: dict[str, Motor | None] = {j: None for j in joints + wheels}
    arm = t.data.get("arm", "urdf" if urdf is not None else None)
    cont: dict[str, float | None] = {j: None for j in joints + wheels}
    arm_items = [(f"arm[{i}]", [j]) for i, j in enumerate(joints)] if isinstance(arm, list) and len(arm) == n else []
    for key, names in (("default", joints + wheels), ("arm", joints), *arm_items, ("wheels", wheels),
                       *((j, [j]) for j in joints + wheels)):  # the most specific last
        table = arm[int(key[4:-1])] if key.startswith("arm[") else t.data.get(key)
        given = _continuous(table, f"motors.{key}", len(names))
        if given is not None:
            cont.update(zip(names, given, strict=True))
    if isinstance(arm, dict) and urdf is not None and set(arm) == {"continuous_torque"}:
        arm = "urdf"  # the peaks from the URDF, the continuous torques from here
    unlimited: dict[str, str] = {}  # joint key -> its URDF name, for the joints whose URDF gives no <limit>
    if isinstance(arm, str) and arm != "urdf":
        raise ConfigError(f"motors.arm: {arm!r} is not a motor; give \"urdf\" (a URDF arm's effort and velocity "
                          "limits) or a table {stall_torque = N·m, no_load_speed = rad/s}")
    if arm == "urdf":
        if urdf is None:
            raise ConfigError("motors.arm: \"urdf\" takes the motors from a URDF arm's limits; this arm has no urdf")
        for j, lim in zip(joints, urdf.limits, strict=True):
            if lim.given:
                group[j] = Motor(lim.effort, lim.velocity)
            else:
                unlimited[j] = lim.name
    elif arm is not None:
        if isinstance(arm, list):
            if len(arm) != n:
                raise ConfigError(f"motors.arm: {len(arm)} motors for {n} arm joints; give one per joint, or one "
                                  "table for all")
            for i, (j, m) in enumerate(zip(joints, arm, strict=True)):
                group[j] = _motor(m, indexed("motors.arm", i))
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
        elif j in unlimited:
            raise ConfigError(f"motors.{j}: missing, and the URDF's joint {j[5:]} ({unlimited[j]!r}) has no <limit> "
                              f"to take it from; give motors.{j} = {{stall_torque = ..., no_load_speed = ...}} or "
                              "motors.default")
        else:
            where = "motors.arm" if j.startswith("joint") else "motors.wheels"
            raise ConfigError(f"motors.{j}: missing; give motors.{j}, {where} or motors.default")
    if "dwell" in t and not any(v is not None for v in cont.values()):
        raise ConfigError("motors.dwell: counts only in the RMS of a continuous torque; give some motor a "
                          "continuous_torque (e.g. motors.arm.continuous_torque) or remove it")
    if not any(v is not None for v in cont.values()):
        return chosen[:n], chosen[n:], None
    dwell = t.array("dwell", "[before, after] in s", [0.0, 0.0])
    if len(dwell) != 2:
        raise ConfigError(f"motors.dwell: give [before, after] in s, got {len(dwell)} values")
    rest = tuple(number(v, indexed("motors.dwell", i), "s", "nonnegative") for i, v in enumerate(dwell))
    return chosen[:n], chosen[n:], (tuple(cont[j] for j in joints + wheels), rest)


# ---------------------------------------------------------------- trajectory
def _trajectory(value: Any, n: int, labels: tuple[str, ...], angular: tuple[bool, ...], tool_coordinates: int = 2
                ) -> Task:
    t = Table(value, "trajectory", TRAJECTORY_KEYS)
    rows = t.array("waypoints", "one table per waypoint, e.g. {" + ", ".join(f"{k} = ..." for k in labels) + "}")
    if len(rows) < 2:
        raise ConfigError(f"trajectory.waypoints: give at least two waypoints (start and end), got {len(rows)}")
    keys = [*labels, *(label + DEG for label in labels), "t"]
    waypoints, stamps = [], []
    for i, row in enumerate(rows):
        w = Table(row, indexed("trajectory.waypoints", i), keys)
        for label, is_angle in zip(labels, angular, strict=True):
            if not is_angle and label + DEG in w.data:
                raise ConfigError(f"{w.at(label + DEG)}: {label} is a length, not an angle; give {label} in m")
        waypoints.append(tuple(w.angle(k) if a else w.number(k, "m") for k, a in zip(labels, angular,
                                                                                        strict=True)))
        stamps.append(w.number("t", "s", sign="nonnegative") if "t" in w else None)
    durations = _durations(t, stamps, len(rows) - 1)
    time_law, law = _time_law(t)
    grid = t.integer("grid", "the number of grid points", 40)
    include_end = t.boolean("include_end", "put the last grid point at the end time", False)
    if grid < 2:  # one point is t = 0 alone: the rest of the trajectory would go unchecked
        raise ConfigError(f"trajectory.grid: must be at least 2 points, got {grid}"
                          + (": one point checks t = 0 only, not the trajectory (the paper's grid has 40)"
                             if grid == 1 else ""))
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
        q = Table(t.data["q0"], "trajectory.q0", [*names, *(k + DEG for k in names[2:])])
        q0 = tuple([q.number("x_f", "m"), q.number("y_f", "m"), *(q.angle(k) for k in names[2:])])
        heading0 = q0[2]
    with errors_at("trajectory"):
        return Task(tuple(waypoints), durations, time_law=time_law, grid=grid, heading0=heading0, elbow=elbow,
                    q0=q0, include_end=include_end, tool_coordinates=tool_coordinates, law=law)


def _time_law(t: Table) -> tuple[str, tuple[float, ...] | None]:
    """trajectory.time_law and, for a spline law (given by its coefficients or by samples of s), its
    coefficients (`timelaw.check_spline`, `timelaw.samples_to_spline`)."""
    time_law = t.string("time_law", "the time law along each segment", "cubic", (*LAW_NAMES, SAMPLES))
    if time_law not in (SPLINE, SAMPLES):
        if "law" in t:
            raise ConfigError(f"{t.at('law')}: only with time_law = \"{SPLINE}\" (B-spline coefficients) or "
                              f"\"{SAMPLES}\" (samples of s); drop it for the {time_law} law")
        return time_law, None
    what = ("the B-spline coefficients of s(t/T), from 0 to 1" if time_law == SPLINE else
            "s at equally spaced t/T from 0 to 1, e.g. [0, 0.1, 0.5, 0.9, 1]")
    values = [number(v, indexed(t.at("law"), i), "", "any") for i, v in enumerate(t.array("law", what))]
    try:
        law = check_spline(values, t.at("law")) if time_law == SPLINE else samples_to_spline(values, t.at("law"))
    except ParameterError as exc:  # already at the key
        raise ConfigError(str(exc)) from None
    return SPLINE, law


def _durations(t: Table, stamps: list[float | None], segments: int) -> tuple[float, ...]:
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
        return tuple(number(v, indexed(t.at("durations"), i), "s", "positive") for i, v in enumerate(values))
    path = "trajectory.waypoints"
    for i, s in enumerate(stamps):
        if s is None:
            raise ConfigError(f"{indexed(path, i)}.t: missing; with times in the waypoints give t in every one")
    if stamps[0] != 0:
        raise ConfigError(f"{indexed(path, 0)}.t: the path starts at t = 0, got {stamps[0]:g} s")
    durations = []
    for i in range(1, len(stamps)):
        d = stamps[i] - stamps[i - 1]
        if not d > 0:
            raise ConfigError(f"{indexed(path, i)}.t: {stamps[i]:g} s does not come after "
                              f"{indexed('waypoints', i - 1)}.t = {stamps[i - 1]:g} s; times must increase")
        durations.append(d)
    return tuple(durations)


def _options(value: Any) -> Options:
    t = Table(value, "options", OPTION_KEYS)
    defaults = Options()
    counted = t.string("counted", f"what limits the load: some of {', '.join(COUNTED_PARTS)} joined by '+'", None) \
        if "counted" in t else None
    if counted is not None:
        with errors_at("options.counted"):
            counted_parts(counted)
    trial_load = t.number("trial_load", "kg", sign="positive", default=defaults.trial_load)
    singular_tol = t.number("singular_tol", "|det J_a| / product of row norms", sign="nonnegative",
                            default=defaults.singular_tol)
    if singular_tol >= 1:
        raise ConfigError(f"options.singular_tol: must be below 1, got {singular_tol:g}")
    residual_tol = t.number("residual_tol", "m or rad", sign="positive", default=defaults.residual_tol)
    with errors_at("options"):
        return Options(counted=counted, trial_load=trial_load, singular_tol=singular_tol, residual_tol=residual_tol)


# ---------------------------------------------------------------- checks that need the model


def run(case: Case) -> Result:
    """`validate` (every waypoint reachable, the start pose solved and not singular), then `evaluate`.

    Parameters
    ----------
    case : Case
        From `load`, `from_dict` or `from_result`.

    Returns
    -------
    Result
        The case's result, named after the case.

    Raises
    ------
    ConfigError
        At the waypoint or key at fault.
    """
    checked = validate(case)
    if isinstance(case.task, JointTrajectory):
        return evaluate_motion(case.robot, case.task, case.options, name=case.name)
    return evaluate(case.robot, case.task, case.redundancy, case.options, name=case.name, model=checked.model)
