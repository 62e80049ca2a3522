"""Numeric config keys by path: ``trajectory.duration``, ``motors.arm.stall_torque``, ``arm.links[1].length``.

A key is the path of a number in the config's TOML, as dlcc's error messages write it: tables by name, array
entries by a 0-based index in brackets (``arm.links[0]`` is the first link, ``trajectory.waypoints[1].x_e`` the
second waypoint's x_e) — the same paths `dlcc check` prints. Joint numbers inside key names
(``motors.joint1``) count from 1, as in the config itself.

``trajectory.duration`` is also accepted when the config times its path with ``durations`` or with ``t`` in every
waypoint: setting it scales all of them together (the time law and the path are kept).
"""

from __future__ import annotations

import copy
import math
import re
from typing import Any

from ..errors import ConfigError
from ..io.tables import suggest

DURATION = "trajectory.duration"
"""The total duration of the path, s; scales `durations` or the waypoints' `t` when those time the path."""

_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)\Z")
_INDEX = re.compile(r"\[(\d+)\]")

Path = tuple[str | int, ...]


def parse(key: str) -> Path:
    """``arm.links[1].length`` -> ("arm", "links", 1, "length"). A malformed key is a ConfigError naming it."""
    parts: list[str | int] = []
    for piece in key.strip().split("."):
        match = _PART.match(piece)
        if not match:
            raise ConfigError(f"{key}: not a config key; write it as in the config file, e.g. "
                              "trajectory.duration, motors.arm.stall_torque or arm.links[0].length")
        parts.append(match.group(1))
        parts.extend(int(i) for i in _INDEX.findall(match.group(2)))
    return tuple(parts)


def text(path: Path) -> str:
    """("arm", "links", 1, "length") -> ``arm.links[1].length``."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def _walk(data: dict[str, Any], path: Path, key: str) -> tuple[Any, str | int]:
    """The container holding the key's last part, and that part; ConfigError if the path does not exist."""
    node: Any = data
    for depth, part in enumerate(path[:-1]):
        node = _step(node, part, path[:depth], key)
    last = path[-1]
    _step(node, last, path[:-1], key)  # the value itself must exist
    return node, last


def _step(node: Any, part: str | int, parent: Path, key: str) -> Any:
    where = text(parent) or "the config"
    if isinstance(part, int):
        if not isinstance(node, list):
            raise ConfigError(f"{key}: {where} is not an array; drop the [{part}]")
        if part >= len(node):
            raise ConfigError(f"{key}: {where} has {len(node)} entries ([0] to [{len(node) - 1}]; indices count "
                              "from 0, as in dlcc's error messages)")
        return node[part]
    if not isinstance(node, dict):
        kind = "an array: give an index, e.g. [0]" if isinstance(node, list) else "a value, not a table"
        raise ConfigError(f"{key}: {where} is {kind}")
    if part not in node:
        raise ConfigError(f"{key}: {where} has no key '{part}' in this config; {suggest(part, node)} (to vary a "
                          "key left at its default, write it into the config first)")
    return node[part]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _timing(data: dict[str, Any]) -> tuple[str, Any]:
    """How the config times its path: ("duration", T), ("durations", [..]) or ("t", [t per waypoint])."""
    traj = data.get("trajectory")
    if not isinstance(traj, dict):
        raise ConfigError(f"{DURATION}: the config has no [trajectory] table")
    if "duration" in traj:
        return "duration", traj["duration"]
    if isinstance(traj.get("durations"), list):
        return "durations", traj["durations"]
    rows = traj.get("waypoints")
    if isinstance(rows, list) and rows and all(isinstance(r, dict) and "t" in r for r in rows):
        return "t", [r["t"] for r in rows]
    raise ConfigError(f"{DURATION}: the config gives no duration, durations or waypoint times")


def get(data: dict[str, Any], key: str) -> float:
    """The number at `key` (for ``trajectory.duration`` on a path timed per segment: the total). ConfigError if
    the key does not exist or does not hold a number."""
    path = parse(key)
    if text(path) == DURATION:
        kind, value = _timing(data)
        values = value if isinstance(value, list) else [value]
        if not all(_is_number(v) for v in values):
            raise ConfigError(f"{DURATION}: the config's trajectory.{kind} is not numeric")
        return float(sum(values) if kind == "durations" else values[-1])
    node, last = _walk(data, path, key)
    value = node[last]
    if not _is_number(value):
        raise ConfigError(f"{key}: holds {type(value).__name__} {value!r}, not a number; only numeric keys can vary")
    return float(value)


def is_integer(data: dict[str, Any], key: str) -> bool:
    """Whether the config gives `key` as an integer (e.g. trajectory.grid): its values must then be integral."""
    path = parse(key)
    if text(path) == DURATION:
        return False
    node, last = _walk(data, path, key)
    return isinstance(node[last], int) and not isinstance(node[last], bool)


def replace(data: dict[str, Any], values: dict[str, float]) -> dict[str, Any]:
    """A deep copy of `data` with each key set to its value (ints stay ints where the config has an int)."""
    out = copy.deepcopy(data)
    for key, value in values.items():
        path = parse(key)
        if text(path) == DURATION:
            _set_duration(out, float(value))
            continue
        node, last = _walk(out, path, key)
        node[last] = _typed(node[last], value, key)
    return out


def _typed(old: Any, value: float, key: str) -> int | float:
    if isinstance(old, int) and not isinstance(old, bool):
        if not (math.isfinite(value) and float(value).is_integer()):
            raise ConfigError(f"{key}: is an integer in the config; {value!r} is not")
        return int(value)
    return float(value)


def _set_duration(data: dict[str, Any], total: float) -> None:
    kind, value = _timing(data)
    traj = data["trajectory"]
    if kind == "duration":
        traj["duration"] = total
        return
    old = sum(value) if kind == "durations" else value[-1]
    if not old > 0:
        raise ConfigError(f"{DURATION}: the config's timing sums to {old!r}; cannot scale it")
    scale = total / old
    if kind == "durations":
        traj["durations"] = [float(v) * scale for v in value]
    else:
        for row in traj["waypoints"]:
            row["t"] = float(row["t"]) * scale


def segment_durations(data: dict[str, Any]) -> list[float]:
    """The path's segment durations, s, as the config gives them (for the minimum-duration bound)."""
    kind, value = _timing(data)
    if kind == "duration":
        segments = max(len(data["trajectory"].get("waypoints", [])) - 1, 1)
        return [float(value) / segments] * segments
    if kind == "durations":
        return [float(v) for v in value]
    return [float(b) - float(a) for a, b in zip(value, value[1:], strict=False)]


_UNITS = {
    "length": "m", "com": "m", "l0": "m", "wheel_radius": "m", "half_track": "m", "h_base": "m", "h_arm": "m",
    "margin": "m", "x_e": "m", "y_e": "m", "z_e": "m", "x_f": "m", "y_f": "m", "xyz": "m", "tool_offset": "m",
    "points": "m", "mass": "kg", "ee_mass": "kg", "trial_load": "kg", "inertia": "kg·m²", "stall_torque": "N·m",
    "no_load_speed": "rad/s", "duration": "s", "durations": "s", "t": "s", "g": "m/s²", "gravity": "m/s²",
    "grid": "points", "heading0": "rad", "residual_tol": "m or rad",
}


def unit(key: str) -> str:
    """The unit of a key's number, for axis labels: from its last name (`arm.links[0].length` -> "m"; an `_deg` key
    -> "deg", a waypoint's or q0's angle -> "rad"); "" for a key without one (mu, singular_tol) or not known."""
    names = [p for p in parse(key) if isinstance(p, str)]
    last = names[-1]
    if last.endswith("_deg"):
        return "deg"
    if last in _UNITS:
        return _UNITS[last]
    if len(names) >= 2 and names[-2] in ("waypoints", "q0") and re.fullmatch(r"theta\d+|alpha|beta|roll|pitch|yaw",
                                                                            last):
        return "rad"  # a custom task variable's unit is not known here
    return ""


def label(key: str) -> str:
    """`key [unit]`, or the key alone when it has no unit."""
    u = unit(key)
    return f"{key} [{u}]" if u else key
