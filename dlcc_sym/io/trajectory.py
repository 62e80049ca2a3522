"""Joint trajectory files: CSV, JSON and the YAML (or JSON) of a ROS trajectory message, read into `Samples` and,
for a robot, into a `JointTrajectory` (docs/trajectories.md).

* CSV: a header row, then one row per sample. The time column is ``t`` (or ``time``), s; a position column is a
  joint's name, its velocity ``NAME.vel`` and acceleration ``NAME.acc`` (optional).
* JSON: ``{"t": [...], "positions": {NAME: [...]}, "velocities": {...}, "accelerations": {...}}``; or a dlcc
  results.json with one case (its t, q, qdot, qddot); or a ROS message as below.
* ROS (``.yaml``, ``.yml`` or JSON): a ``trajectory_msgs/JointTrajectory`` (``joint_names``, ``points[]`` with
  ``positions``, optional ``velocities``, ``accelerations``, and ``time_from_start`` as ROS 2's ``{sec, nanosec}``,
  ROS 1's ``{secs, nsecs}`` or seconds), as ``ros2 topic echo`` prints it, or a ``moveit_msgs/RobotTrajectory``
  (``joint_trajectory`` and ``multi_dof_joint_trajectory``, whose planar or floating base joint gives ``transforms``
  and, for a planar joint, ``velocities`` as twists), also inside a ``trajectory`` key (a DisplayTrajectory's list
  of one, or an action goal's).
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, DlccError
from ..model.joint_trajectory import SLIP_TOL, JointTrajectory, Samples, from_samples
from ..model.robot import Robot
from ..pipeline.evaluate import Case

TIME_COLUMNS = ("t", "time")
VEL, ACC = ".vel", ".acc"
FILE_KEYS = ("file", "grid", "slip_tol", "project_base", "ignore")
"""The [trajectory] keys of a config whose motion is a joint trajectory file."""


def _fail(source: str, what: str) -> ConfigError:
    return ConfigError(f"{source}: {what}")


def _float(value: Any, source: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise _fail(source, f"{where}: not a number ({value!r})") from None
    value = float(value)
    if not math.isfinite(value):
        raise _fail(source, f"{where}: must be finite, got {value}")
    return value


# ---------------------------------------------------------------------------------------------------- CSV
def read_csv(path: Path) -> Samples:
    source = str(path)
    with open(path, newline="", encoding="utf-8") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 2:
        raise _fail(source, "give a header row of joint names and at least one row of samples")
    head = [h.strip() for h in rows[0]]
    if len(set(head)) != len(head):
        raise _fail(source, f"the header repeats '{next(h for h in head if head.count(h) > 1)}'")
    times = [h for h in head if h in TIME_COLUMNS]
    if len(times) != 1:
        raise _fail(source, "the header needs one time column, 't' (s)")
    data = np.empty((len(rows) - 1, len(head)))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(head):
            raise _fail(source, f"row {i + 2} has {len(row)} values for {len(head)} columns")
        for j, v in enumerate(row):
            data[i, j] = _float(v.strip(), source, f"row {i + 2}, column '{head[j]}'")
    cols = {h: data[:, j] for j, h in enumerate(head)}
    pos = {h: v for h, v in cols.items() if h not in times and not h.endswith((VEL, ACC))}
    vel = {h[:-len(VEL)]: v for h, v in cols.items() if h.endswith(VEL)}
    acc = {h[:-len(ACC)]: v for h, v in cols.items() if h.endswith(ACC)}
    for name in [*vel, *acc]:
        if name not in pos:
            raise _fail(source, f"'{name}' has rates but no position column")
    return Samples(cols[times[0]], pos, vel, acc, source)


# ---------------------------------------------------------------------------------------------------- ROS messages
def _duration(value: Any, source: str, where: str) -> float:
    """time_from_start: ROS 2 {sec, nanosec}, ROS 1 {secs, nsecs}, or seconds."""
    if isinstance(value, dict):
        for s_key, ns_key in (("sec", "nanosec"), ("secs", "nsecs")):
            if s_key in value:
                return _float(value[s_key], source, where) + _float(value.get(ns_key, 0), source, where) * 1e-9
        raise _fail(source, f"{where}: give {{sec, nanosec}} (ROS 2), {{secs, nsecs}} (ROS 1) or seconds")
    return _float(value, source, where)


def _values(point: dict, key: str, n: int, source: str, where: str) -> list[float] | None:
    v = point.get(key)
    if v is None or (isinstance(v, list) and not v):
        return None
    if not isinstance(v, list) or len(v) != n:
        raise _fail(source, f"{where}.{key}: give one value per joint name ({n})")
    return [_float(x, source, f"{where}.{key}") for x in v]


def _joint_trajectory(msg: dict, source: str, where: str) -> tuple[np.ndarray, dict, dict, dict]:
    names = msg.get("joint_names")
    points = msg.get("points")
    if not isinstance(names, list) or not isinstance(points, list) or not points:
        raise _fail(source, f"{where}: a JointTrajectory needs joint_names and points")
    n = len(names)
    t = np.array([_duration(p.get("time_from_start", 0), source, f"{where}.points[{i}].time_from_start")
                  for i, p in enumerate(points)])
    out: list[dict[str, np.ndarray]] = []
    for key in ("positions", "velocities", "accelerations"):
        rows = [_values(p, key, n, source, f"{where}.points[{i}]") for i, p in enumerate(points)]
        given = [r is not None for r in rows]
        if key == "positions" and not all(given):
            raise _fail(source, f"{where}.points[{given.index(False)}].positions: missing")
        if any(given) and not all(given):
            raise _fail(source, f"{where}.points[{given.index(False)}].{key}: missing while other points give them; "
                        "give them in every point or in none")
        out.append({str(name): np.array([r[j] for r in rows]) for j, name in enumerate(names)} if all(given) else {})
    return t, out[0], out[1], out[2]


def _multi_dof(msg: dict, source: str, where: str) -> tuple[np.ndarray, dict, dict, dict]:
    """A MultiDOFJointTrajectory's joints as columns J/x, J/y, J/theta (the transform's yaw; a planar joint's
    velocities and accelerations: the twists' linear x, y and angular z, as MoveIt writes the variable rates)."""
    names = msg.get("joint_names") or []
    points = msg.get("points") or []
    t = np.array([_duration(p.get("time_from_start", 0), source, f"{where}.points[{i}].time_from_start")
                  for i, p in enumerate(points)])
    pos: dict[str, list[float]] = {}
    vel: dict[str, list[float]] = {}
    acc: dict[str, list[float]] = {}
    for i, p in enumerate(points):
        at = f"{where}.points[{i}]"
        transforms = p.get("transforms") or []
        if len(transforms) != len(names):
            raise _fail(source, f"{at}.transforms: give one per joint name ({len(names)})")
        for name, tf in zip(names, transforms, strict=True):
            tr, rot = tf.get("translation", {}), tf.get("rotation", {})
            x, y, z = (_float(tr.get(k, 0), source, f"{at}.translation.{k}") for k in "xyz")
            qx, qy, qz, qw = (_float(rot.get(k, 1 if k == "w" else 0), source, f"{at}.rotation.{k}") for k in "xyzw")
            if abs(qx) > 1e-9 or abs(qy) > 1e-9:
                raise _fail(source, f"{at}: the joint '{name}' tilts (rotation x or y nonzero); the base turns about "
                            "the vertical only")
            yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
            for k, v in (("x", x), ("y", y), ("theta", yaw), ("z", z)):
                pos.setdefault(f"{name}/{k}", []).append(v)
        for key, into in (("velocities", vel), ("accelerations", acc)):
            twists = p.get(key) or []
            if not twists:
                continue
            if len(twists) != len(names):
                raise _fail(source, f"{at}.{key}: give one twist per joint name ({len(names)})")
            for name, tw in zip(names, twists, strict=True):
                lin, ang = tw.get("linear", {}), tw.get("angular", {})
                for k, v in (("x", lin.get("x", 0)), ("y", lin.get("y", 0)), ("theta", ang.get("z", 0))):
                    into.setdefault(f"{name}/{k}", []).append(_float(v, source, f"{at}.{key}"))
    for name in names:
        z = np.array(pos.pop(f"{name}/z"))
        if np.ptp(z) > 1e-9:
            raise _fail(source, f"{where}: the joint '{name}' moves vertically; the base stays on the ground")
    for key, got in (("velocities", vel), ("accelerations", acc)):
        if got and any(len(v) != len(points) for v in got.values()):
            raise _fail(source, f"{where}: {key} in some points only; give them in every point or in none")
    arrays = [{k: np.array(v) for k, v in d.items()} for d in (pos, vel, acc)]
    return t, arrays[0], arrays[1], arrays[2]


def from_message(msg: Any, source: str) -> Samples:
    """`Samples` from a ROS JointTrajectory or RobotTrajectory as a parsed dict (see the module docstring)."""
    if isinstance(msg, dict) and "trajectory" in msg and "joint_names" not in msg:
        inner = msg["trajectory"]
        if isinstance(inner, list):
            if len(inner) != 1:
                raise _fail(source, f"trajectory: {len(inner)} trajectories; give one")
            inner = inner[0]
        return from_message(inner, source)
    if not isinstance(msg, dict):
        raise _fail(source, "not a trajectory message (a mapping with joint_names and points)")
    parts = []
    if "joint_names" in msg:
        parts.append(_joint_trajectory(msg, source, "trajectory"))
    else:
        jt, md = msg.get("joint_trajectory"), msg.get("multi_dof_joint_trajectory")
        if jt is None and md is None:
            raise _fail(source, "not a trajectory message: no joint_names, joint_trajectory or "
                        "multi_dof_joint_trajectory")
        if jt is not None and jt.get("points"):
            parts.append(_joint_trajectory(jt, source, "joint_trajectory"))
        if md is not None and md.get("points"):
            parts.append(_multi_dof(md, source, "multi_dof_joint_trajectory"))
    if not parts:
        raise _fail(source, "the trajectory has no points")
    t = parts[0][0]
    for other in parts[1:]:
        if other[0].shape != t.shape or np.max(np.abs(other[0] - t)) > 1e-9:
            raise _fail(source, "joint_trajectory and multi_dof_joint_trajectory have different times")
    merged = [{k: v for part in parts for k, v in part[i].items()} for i in (1, 2, 3)]
    return Samples(t, *merged, source=source)


# ---------------------------------------------------------------------------------------------------- JSON, files
def _from_results(doc: dict, source: str) -> Samples:
    cases = doc["cases"]
    if len(cases) != 1:
        raise _fail(source, f"a results.json with {len(cases)} cases; give a file with one")
    c = cases[0]
    q = np.asarray(c["q"], dtype=float)
    urdf = c.get("assumptions", {}).get("robot", {}).get("urdf")
    arm = list(urdf["joints"]) if urdf else [f"theta{i + 1}" for i in range(q.shape[1] - 3)]
    names = ["x_f", "y_f", "theta0", *arm]
    cols = [{n: np.asarray(c[key], dtype=float)[:, i] for i, n in enumerate(names)} for key in ("q", "qdot", "qddot")]
    return Samples(np.asarray(c["t"], dtype=float), *cols, source=source)


def _from_json(doc: Any, source: str) -> Samples:
    if isinstance(doc, dict) and "cases" in doc:
        return _from_results(doc, source)
    if isinstance(doc, dict) and "positions" in doc and "t" in doc:
        def cols(key: str) -> dict[str, np.ndarray]:
            value = doc.get(key, {})
            if not isinstance(value, dict):
                raise _fail(source, f"{key}: give a mapping of joint name to values")
            return {str(k): np.array([_float(x, source, f"{key}.{k}") for x in v]) for k, v in value.items()}

        return Samples(np.array([_float(x, source, "t") for x in doc["t"]]), cols("positions"), cols("velocities"),
                       cols("accelerations"), source)
    return from_message(doc, source)


def read(path: str | Path) -> Samples:
    """The samples of a trajectory file, by its suffix: .csv, .json, .yaml or .yml."""
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise _fail(source, "no such file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            return read_csv(path)
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(source, f"cannot read it ({exc})") from None
    if suffix == ".json":
        try:
            return _from_json(json.loads(text), source)
        except json.JSONDecodeError as exc:
            raise _fail(source, f"not valid JSON: {exc}") from None
    if suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise _fail(source, "reading YAML needs PyYAML (pip install pyyaml)") from None
        try:
            docs = [d for d in yaml.safe_load_all(text) if d is not None]
        except yaml.YAMLError as exc:
            raise _fail(source, f"not valid YAML: {' '.join(str(exc).split())}") from None
        if len(docs) != 1:
            raise _fail(source, f"{len(docs)} YAML documents (messages); give one")
        return _from_json(docs[0], source)
    raise _fail(source, f"unknown format '{suffix}'; give .csv, .json, .yaml or .yml")


def load(path: str | Path, robot: Robot, *, grid: int | None = None, slip_tol: float = SLIP_TOL,
         project: bool = False, ignore: tuple[str, ...] = ()) -> JointTrajectory:
    """The `JointTrajectory` of `robot` in a trajectory file (`read`, then `joint_trajectory.from_samples`)."""
    samples = read(path)
    try:
        return from_samples(samples, robot, grid=grid, slip_tol=slip_tol, project=project, ignore=ignore)
    except ConfigError:
        raise
    except DlccError as exc:
        raise ConfigError(str(exc)) from None


def from_table(value: dict[str, Any], robot: Robot, base_dir: str | Path | None, where: str = "trajectory"
               ) -> JointTrajectory:
    """A config's [trajectory] table that names a file (`FILE_KEYS`): file (relative to the config's folder), grid
    (resample the spline on this many points), slip_tol (m/s), project_base, ignore (columns to drop)."""
    for key in value:
        if key not in FILE_KEYS:
            close = difflib.get_close_matches(key, FILE_KEYS, n=1, cutoff=0.6)
            hint = f"did you mean '{close[0]}'?" if close else f"with a file: {', '.join(FILE_KEYS)}"
            raise ConfigError(f"{where}.{key}: not a key of a trajectory file's table; {hint}")
    text = value["file"]
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"{where}.file: give the trajectory file's path (relative to this config)")
    path = Path(text).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    grid = value.get("grid")
    if grid is not None and (isinstance(grid, bool) or not isinstance(grid, int) or grid < 2):
        raise ConfigError(f"{where}.grid: give a whole number of points >= 2, got {grid!r}")
    slip_tol = value.get("slip_tol", SLIP_TOL)
    if isinstance(slip_tol, bool) or not isinstance(slip_tol, int | float) or not slip_tol > 0:
        raise ConfigError(f"{where}.slip_tol: give a positive speed in m/s, got {slip_tol!r}")
    project = value.get("project_base", False)
    if not isinstance(project, bool):
        raise ConfigError(f"{where}.project_base: must be true or false, got {project!r}")
    ignore = value.get("ignore", [])
    if not isinstance(ignore, list) or not all(isinstance(n, str) for n in ignore):
        raise ConfigError(f"{where}.ignore: give a list of column names")
    return load(path, robot, grid=grid, slip_tol=float(slip_tol), project=project, ignore=tuple(ignore))


def with_motion(case: Case, path: str | Path, *, grid: int | None = None, slip_tol: float = SLIP_TOL,
                project: bool = False, ignore: tuple[str, ...] = ()) -> Case:
    """`case` with its motion replaced by the joint trajectory in `path` (`dlcc run --trajectory`): the robot and
    options stay, the task and the redundancy give way to the file."""
    motion = load(path, case.robot, grid=grid, slip_tol=slip_tol, project=project, ignore=ignore)
    return dataclasses.replace(case, task=motion, redundancy=None)
