"""A config's joint position ranges: a planar link's `range` (`config._arm`) and a URDF arm's `[arm.ranges]`, read
into `Robot.joint_ranges` (the joint-range limit, `limits.ranges`)."""

from __future__ import annotations

import math
from typing import Any

from ..errors import ConfigError
from .tables import indexed, kind, number, suggest


def joint_range(value: Any, path: str, unit: str, scale: float = 1.0) -> tuple[float, float]:
    """A joint's position range [lo, hi] (lo < hi), in `unit`, times `scale` (degrees to rad)."""
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(f"{path}: give the range as [lo, hi] ({unit}), got {kind(value)}")
    lo, hi = (number(v, indexed(path, i), unit, "any") * scale for i, v in enumerate(value))
    if not lo < hi:
        raise ConfigError(f"{path}: the range [{value[0]:g}, {value[1]:g}] must have lo < hi")
    return lo, hi


def urdf_ranges(value: Any, arm: Any) -> tuple[tuple[float, float], ...]:
    """`arm.ranges`: joint name = [lo, hi] (rad, m for a prismatic joint) replacing the URDF's range of those
    chain joints (tighter or wider); the others keep the URDF's <limit lower upper>."""
    if not isinstance(value, dict):
        raise ConfigError(f"arm.ranges: must be a table of joint name = [lo, hi] (rad or m), got {kind(value)}")
    names = [j.name for j in arm.chain.joints]
    ranges = [(lim.lower, lim.upper) if lim.lower < lim.upper else (-math.inf, math.inf) for lim in arm.limits]
    for name, pair in value.items():
        if name not in names:
            raise ConfigError(f"arm.ranges.{name}: not a moving joint of the chain; "
                              f"{suggest(name, names, 'its joints')}")
        k = names.index(name)
        ranges[k] = joint_range(pair, f"arm.ranges.{name}", "m" if arm.chain.joints[k].prismatic else "rad")
    return tuple(ranges)
