"""Rigid-body numbers that the robot's own checks and the URDF reader share: URDF's roll-pitch-yaw rotation, an
inertia tensor from its six entries, and how far a tensor is from one a mass distribution can have."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def inertia_matrix(i6: Sequence[float]) -> np.ndarray:
    """The symmetric 3x3 tensor of ixx, ixy, ixz, iyy, iyz, izz (URDF's order)."""
    ixx, ixy, ixz, iyy, iyz, izz = (float(x) for x in i6)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def inertia_violation(tensor: np.ndarray) -> tuple[float, str]:
    """How far (kg·m²) a tensor is from a physical one (positive semidefinite, I1 + I2 >= I3), and why."""
    moments = np.linalg.eigvalsh(tensor)
    listed = ", ".join(f"{m:.6g}" for m in moments)
    if moments[0] < 0:
        return -float(moments[0]), f"is not positive semidefinite (principal moments {listed} kg·m²)"
    deficit = float(moments[2] - moments[0] - moments[1])
    return max(deficit, 0.0), (f"has principal moments {listed} kg·m² that violate the triangle inequality "
                               "I1 + I2 >= I3: no mass distribution has them")
