"""A config's `redundancy`: its constraints by family name or as tables, and custom constraints written as
expressions of the configuration (`ParsedExpression`, from `expression`); the keys are docs/config.md's
"Redundancy"."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import casadi as ca

from ..errors import ConfigError, DlccError
from ..model.kinematics import Geometry
from ..model.redundancy import FAMILIES, ORIENTATION, Constraint, Custom, JointAngles, Redundancy, ToolOrientation
from . import expression
from .tables import DEG, MISSING, Table, errors_at, indexed, kind, suggest, vector3

CONSTRAINT_KEYS = ("family", "joints", "label", "expression", "angle", "angles", "reference", "reference_deg")
CUSTOM = "custom"
"""The family of a constraint given as an expression."""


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


def _no_joint(at: str, j: int, n: int, urdf: Any) -> str:
    """The message for a joint number beyond the arm: how joints count (from 1) beside array keys (from 0), and for
    a URDF arm its chain's joints by number, and the locked ones that are not among them."""
    text = (f"{at}: joint {j} does not exist on {'this' if urdf else 'a'} {n}-{'joint' if urdf else 'link'} arm "
            f"(use 1..{n}): joint numbers count from 1 (joint 1 is motors.joint1), array keys from 0 "
            f"({'redundancy[0]' if urdf else 'arm.links[0]'} is the first)")
    if urdf is not None:
        text += "; the chain's joints: " + ", ".join(f"{i} {name}" for i, name in enumerate(urdf.chain.names, 1))
        held = urdf.locked_on_chain
        if held:
            text += (f"; {', '.join(f'arm.locked.{name}' for name in held)} hold{'s' if len(held) == 1 else ''} "
                     f"{'that joint' if len(held) == 1 else 'those joints'} of the chain still, so "
                     f"{'it is' if len(held) == 1 else 'they are'} not counted")
    return text


def _constraint(value: Any, path: str, n: int, spatial: bool = False, urdf: Any = None) -> Constraint:
    families = (*FAMILIES, CUSTOM)
    if isinstance(value, str):
        if value in ("joint_angles", CUSTOM):
            raise ConfigError(f"{path}: '{value}' needs settings; give a table, e.g. {path} = "
                              + ("{family = \"joint_angles\", joints = [2]}" if value != CUSTOM else
                                 "{label = \"x_g\", expression = \"x_f - l0*cos(theta0)\"}"))
        if value not in FAMILIES:
            raise ConfigError(f"{path}: '{value}' is not a constraint family; "
                              f"{suggest(value, families, 'families')}")
        return FAMILIES[value]()
    t = Table(value, path, CONSTRAINT_KEYS)
    family = t.string("family", "a constraint family", CUSTOM if "expression" in t else MISSING, families)
    allowed = {"joint_angles": {"family", "joints"}, CUSTOM: {"family", "label", "expression", "angle"},
               "tool_orientation": {"family", "angles", "reference", "reference_deg"}}
    for key in t.data:
        if key not in allowed.get(family, {"family"}):
            raise ConfigError(f"{t.at(key)}: not a setting of the '{family}' constraint")
    if family == "joint_angles":
        joints = t.array("joints", f"the joint numbers to prescribe, 1..{n}")
        seen = set()
        for i, j in enumerate(joints):
            at = indexed(t.at("joints"), i)
            if isinstance(j, bool) or not isinstance(j, int):
                raise ConfigError(f"{at}: must be a joint number (integer 1..{n}), got {kind(j)} {j!r}")
            if not 1 <= j <= n:
                raise ConfigError(_no_joint(at, j, n, urdf))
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
                raise ConfigError(f"{indexed(t.at('angles'), i)}: give distinct angles among roll, pitch, yaw, "
                                  f"got {a!r}")
        if not angles:
            raise ConfigError(f"{t.at('angles')}: give at least one of roll, pitch, yaw")
        if "reference" in t and "reference_deg" in t:
            raise ConfigError(f"{t.at('reference_deg')}: the reference is given twice (reference and reference_deg)")
        if "reference_deg" in t:
            ref = [math.radians(v) for v in vector3(t, "reference_deg", "deg, roll pitch yaw")]
        else:
            ref = vector3(t, "reference", "rad, roll pitch yaw", [0.0, 0.0, 0.0])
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


def read_redundancy(value: Any, n: int, tool: tuple[str, ...] = ("x_e", "y_e"), spatial: bool = False,
                    urdf: Any = None) -> Redundancy:
    """`redundancy`: one constraint (a family name or a table) or an array of them, for an n-joint arm whose tool
    coordinates are `tool` (a URDF arm's `urdf`: its chain names the joints in errors); no task variable given
    twice, as many task variables as the arm has joints."""
    if isinstance(value, list):
        items = [(indexed("redundancy", i), v) for i, v in enumerate(value)]
        if not items:
            raise ConfigError("redundancy: give at least one constraint")
    else:
        items = [("redundancy", value)]
    constraints = []
    seen: dict[str, str] = dict.fromkeys(tool, "the end effector")
    for path, item in items:
        if not isinstance(item, str | dict):
            raise ConfigError(f"{path}: must be a family name or a table, got {kind(item)}")
        c = _constraint(item, path, n, spatial, urdf)
        with errors_at(path):
            labels = c.labels(n)
        for label in labels:
            if label in seen:
                raise ConfigError(f"{path}: the task variable '{label}' is already given by {seen[label]}")
            seen[label] = path
        constraints.append(c)
    with errors_at("redundancy"):
        redundancy = Redundancy(*constraints)
        redundancy.check_size(n, len(tool), spatial=spatial)
    return redundancy
