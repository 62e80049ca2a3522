"""A config's joint friction, `motors.friction`, read into `Robot.joint_friction` (the motor band's friction terms,
`limits.motors`): per arm joint a viscous damping (N·m·s/rad, N·s/m for a prismatic joint) and a Coulomb friction
(N·m, N), each one number for every joint or an array of one per joint.

A URDF arm's <dynamics damping friction> count only where the config asks for them (`friction = "urdf"`, or a table
on a URDF arm, whose keys replace the URDF's values and whose missing keys keep them): the shipped URDFs carry a
simulator's values (TIAGo's torso damping of 1000 N·s/m), which a payload should not take silently."""

from __future__ import annotations

import math
from typing import Any

from ..errors import ConfigError
from .tables import Table, indexed, kind, number

FRICTION_KEYS = ("damping", "coulomb")
UNITS = {"damping": "N·m·s/rad", "coulomb": "N·m"}


def joint_friction(motors: Any, n: int, urdf: Any = None, continuous: bool = False
                   ) -> tuple[tuple[float, float], ...] | None:
    """`motors.friction` of an arm of `n` joints (`urdf`: its `UrdfArm`, or None for the planar arm): per joint
    (damping, coulomb), or None where the config gives none (no friction). `continuous`: some motor has a
    continuous torque, whose RMS does not count friction (refused)."""
    if not isinstance(motors, dict) or "friction" not in motors:
        return None
    if continuous:
        raise ConfigError("motors.friction: the continuous torque's RMS does not count joint friction yet; remove "
                          "motors.friction or the motors' continuous_torque")
    value = motors["friction"]
    given = {"damping": [lim.damping for lim in urdf.limits], "coulomb": [lim.friction for lim in urdf.limits]} \
        if urdf is not None else {"damping": [0.0] * n, "coulomb": [0.0] * n}
    if value == "urdf":
        if urdf is None:
            raise ConfigError("motors.friction: \"urdf\" takes each chain joint's <dynamics damping friction>; this "
                              "arm has no urdf: give motors.friction = {damping = ..., coulomb = ...}")
        return _checked(given, urdf)
    if not isinstance(value, dict):
        raise ConfigError(f"motors.friction: must be \"urdf\" or a table {{damping = N·m·s/rad, coulomb = N·m}}, got "
                          f"{kind(value)}")
    t = Table(value, "motors.friction", FRICTION_KEYS)
    if not value:
        raise ConfigError("motors.friction: empty; give damping and/or coulomb (one number, or one per arm joint), "
                          "or remove the table")
    for key in FRICTION_KEYS:
        if key in t:
            given[key] = _per_joint(t.data[key], t.at(key), UNITS[key], n)
    return _checked(given, urdf)


def _checked(given: dict[str, list[float]], urdf: Any) -> tuple[tuple[float, float], ...]:
    """Per joint (damping, coulomb), a URDF's values checked (finite, >= 0) where they are kept."""
    for key, urdf_key in (("damping", "damping"), ("coulomb", "friction")):
        for k, v in enumerate(given[key]):
            if not (math.isfinite(v) and v >= 0):
                name = urdf.limits[k].name if urdf is not None else f"joint{k + 1}"
                raise ConfigError(f"motors.friction: the URDF's joint {name!r} has <dynamics {urdf_key}=\"{v:g}\"/>; "
                                  f"it must be finite and >= 0: give motors.friction.{key} instead")
    return tuple(zip(given["damping"], given["coulomb"], strict=True))


def _per_joint(value: Any, at: str, unit: str, n: int) -> list[float]:
    """One number >= 0 for every arm joint, or an array of n."""
    if isinstance(value, list):
        if len(value) != n:
            raise ConfigError(f"{at}: {len(value)} values for {n} arm joints; give one per joint, or one number")
        return [number(v, indexed(at, i), unit, "nonnegative") for i, v in enumerate(value)]
    return [number(value, at, unit, "nonnegative")] * n
