"""Spatial serial arms: loaded from a URDF (`urdf`), their symbolic Newton–Euler with gravity on a moving root
(`rnea`). Conventions: docs/design.md, "Spatial arms: URDF and Newton–Euler"."""

from .rnea import ArmDynamics, ArmKinematics, RootMotion, forward, planar_root, rnea
from .urdf import ArmInertia, BodyInertia, Chain, ChainJoint, JointLimit, UrdfArm, UrdfError, load_arm, vendored

__all__ = [
    "ArmDynamics",
    "ArmInertia",
    "ArmKinematics",
    "BodyInertia",
    "Chain",
    "ChainJoint",
    "JointLimit",
    "RootMotion",
    "UrdfArm",
    "UrdfError",
    "forward",
    "load_arm",
    "planar_root",
    "rnea",
    "vendored",
]
