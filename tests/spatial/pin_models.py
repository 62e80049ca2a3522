"""Shared pieces of the spatial tests: a random serial-arm URDF, the arm's symbolic Functions, the same arm as a
Pinocchio model (planar or free-flyer root, the joints dlcc folds locked by buildReducedModel), and the conversion
of a root motion into Pinocchio's joint coordinates."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dlcc_sym.reference import pinocchio_spatial
from dlcc_sym.spatial.rnea import RootMotion, forward, rnea
from dlcc_sym.spatial.urdf import UrdfArm

GRAVITY = np.array([0.0, 0.0, -9.81])


# --- a random URDF ------------------------------------------------------------------------------------------------


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def _inertial(rng: np.random.Generator) -> str:
    """A physical inertial: a random box's principal moments, rotated into a full tensor, at a random pose."""
    mass = rng.uniform(0.3, 3.0)
    a, b, c = rng.uniform(0.02, 0.3, 3)
    principal = mass / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    q = _rotation(rng)
    t = q @ np.diag(principal) @ q.T
    xyz, rpy = rng.uniform(-0.2, 0.2, 3), rng.uniform(-np.pi, np.pi, 3)
    return (f'<inertial><origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/><mass value="{float(mass)!r}"/>'
            f'<inertia ixx="{t[0, 0]:.17g}" ixy="{t[0, 1]:.17g}" ixz="{t[0, 2]:.17g}" iyy="{t[1, 1]:.17g}" '
            f'iyz="{t[1, 2]:.17g}" izz="{t[2, 2]:.17g}"/></inertial>')


def _v(x: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in x)


def _joint(name: str, kind: str, parent: str, child: str, rng: np.random.Generator) -> str:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    xyz, rpy = rng.uniform(-0.3, 0.3, 3), rng.uniform(-np.pi, np.pi, 3)
    limit = "" if kind == "fixed" else (
        '<limit effort="50" velocity="2"/>' if kind == "continuous" else
        '<limit effort="50" velocity="2" lower="-3" upper="3"/>')
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/><axis xyz="{_v(axis)}"/>{limit}</joint>')


def random_urdf(path: Path, n: int, rng: np.random.Generator) -> Path:
    """A serial arm of n moving joints (random kinds, axes, origins, inertials) from `base` to `tool`, with a fixed
    massive link before joint 1 (`mount`), a massive fixed child of the last link, a side branch on link 2 behind
    a revolute joint (`side_joint`, folded), and the tool link fixed on the last link."""
    kinds = rng.choice(["revolute", "continuous", "prismatic"], size=n, p=[0.5, 0.25, 0.25])
    parts = ['<link name="base"/>', f'<link name="mount">{_inertial(rng)}</link>',
             _joint("mount_joint", "fixed", "base", "mount", rng)]
    parent = "mount"
    for i, kind in enumerate(kinds):
        parts += [f'<link name="link{i + 1}">{_inertial(rng)}</link>',
                  _joint(f"joint{i + 1}", str(kind), parent, f"link{i + 1}", rng)]
        parent = f"link{i + 1}"
    parts += [f'<link name="flange">{_inertial(rng)}</link>', _joint("flange_joint", "fixed", parent, "flange", rng),
              '<link name="tool"/>', _joint("tool_joint", "fixed", "flange", "tool", rng),
              f'<link name="side">{_inertial(rng)}</link>', _joint("side_joint", "revolute", "link2", "side", rng)]
    path.write_text(f'<?xml version="1.0"?>\n<robot name="random">{"".join(parts)}</robot>\n')
    return path


# --- dlcc's Functions ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmFunctions:
    dynamics: ca.Function  # (q, qd, qdd, R, p, w, dw, a, inertia, g, m) -> tau, force, moment, tool_*, com_*
    kinematics: ca.Function  # (q, R, p) -> joints (3 x n), tool_position, tool_rotation


def arm_functions(arm: UrdfArm) -> ArmFunctions:
    n = arm.n
    q, qd, qdd = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd"))
    R = ca.SX.sym("R", 3, 3)
    p, w, dw, a, g = (ca.SX.sym(s, 3) for s in ("p", "w", "dw", "a", "g"))
    inertia, m = ca.SX.sym("inertia", 10 * n), ca.SX.sym("m")
    d = rnea(arm.chain, inertia, q, qd, qdd, RootMotion(R, p, w, dw, a), g, m)
    dyn = ca.Function("dyn", [q, qd, qdd, R, p, w, dw, a, inertia, g, m],
                      [d.tau, d.force, d.moment, d.tool_position, d.tool_rotation, d.tool_acceleration,
                       ca.horzcat(*d.com_positions), ca.horzcat(*d.com_accelerations)],
                      ["q", "qd", "qdd", "R", "p", "w", "dw", "a", "inertia", "g", "m"],
                      ["tau", "force", "moment", "tool_position", "tool_rotation", "tool_acceleration",
                       "com_positions", "com_accelerations"])
    k = forward(arm.chain, q, R, p)
    kin = ca.Function("kin", [q, R, p], [ca.horzcat(*k.joint_positions), k.tool_position, k.tool_rotation],
                      ["q", "R", "p"], ["joints", "tool_position", "tool_rotation"])
    return ArmFunctions(dyn, kin)


# --- Pinocchio ----------------------------------------------------------------------------------------------------


def reduced_model(pin: Any, path: Path, root: Any, arm: UrdfArm, folded: dict[str, float]) -> Any:
    """The URDF as Pinocchio reads it with `root`, every joint off dlcc's chain locked at `folded` (or 0)."""
    return pinocchio_spatial.reduced_model(pin, path, arm, folded, root)


def arm_q(model: Any, arm: UrdfArm, q: np.ndarray) -> np.ndarray:
    """The arm part of Pinocchio's configuration: continuous joints are (cos q, sin q)."""
    out = []
    for name, value in zip(arm.chain.names, q, strict=True):
        joint = model.joints[model.getJointId(name)]
        out += [np.cos(value), np.sin(value)] if joint.nq == 2 else [value]
    return np.array(out)


def rz(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def planar_state(base: np.ndarray, rate: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, ...]:
    """Pinocchio's planar joint from (x, y, θ) and their world rates: configuration (x, y, cos θ, sin θ), the
    velocity in the joint's local frame, and its time derivative (the joint's spatial acceleration)."""
    c, s, w = np.cos(base[2]), np.sin(base[2]), rate[2]
    v = rz(base[2]).T @ np.array([rate[0], rate[1], 0.0])
    a = rz(base[2]).T @ np.array([accel[0], accel[1], 0.0]) - np.cross([0, 0, w], v)
    return np.array([base[0], base[1], c, s]), np.array([v[0], v[1], w]), np.array([a[0], a[1], accel[2]])


def free_flyer_state(pin: Any, R: np.ndarray, p: np.ndarray, w: np.ndarray, dw: np.ndarray, a: np.ndarray,
                     pd: np.ndarray) -> tuple[np.ndarray, ...]:
    """Pinocchio's free-flyer joint from the world pose, the origin's velocity pd and acceleration a, the angular
    velocity w and acceleration dw: configuration (p, quaternion xyzw), local velocity (v, ω) and local spatial
    acceleration (Rᵀa − ω × v, Rᵀdw)."""
    quat = pin.Quaternion(R).coeffs()
    v_loc, w_loc = R.T @ pd, R.T @ w
    acc = np.concatenate([R.T @ a - np.cross(w_loc, v_loc), R.T @ dw])
    return np.concatenate([p, quat]), np.concatenate([v_loc, w_loc]), acc
