"""The limits dlcc knows, in the order of a model's capacity columns, and a robot's limit set: each limit decides
whether it applies to a robot and with what shape (`Limit.for_robot`). A new limit is added to `LIMIT_TYPES`; a new
whole-path limit (`limits.path`) to `PATH_LIMIT_TYPES`."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .continuous import ContinuousTorque
from .limits import Limit, LimitSet, number_reasons, reason_code
from .motors import MotorBand, NoLoadSpeed
from .path import PathLimit, PathRows
from .ranges import JointRange
from .tipover import TipOver
from .traction import Traction

if TYPE_CHECKING:
    from ..model.robot import Robot

LIMIT_TYPES: tuple[type[Limit], ...] = (MotorBand, NoLoadSpeed, TipOver, Traction, JointRange)
"""Every kind of limit, in column order."""

PATH_LIMIT_TYPES: tuple[type[PathLimit], ...] = (ContinuousTorque,)
"""Every kind of whole-path limit, in the order the capacity reduces them (`pipeline.path_limits`). Their columns
are the motors', counted as those are: they add no part to `COUNTED_PARTS`."""

number_reasons(LIMIT_TYPES)  # each limit's reason codes, numbered in this order (`limits.CODES`, the C enum)
NO_FIT, OVERSPEED = reason_code("NO_FIT"), reason_code("OVERSPEED")
"""The motors' codes, which the capacity's figures, the guaranteed load and the numpy reference read by name."""

COUNTED_PARTS: tuple[str, ...] = tuple(dict.fromkeys(p for kind in LIMIT_TYPES for p in kind.all_parts))
"""What can limit the load (`Options.counted`'s parts): the arm motors, the wheel motors, the ZMP in the support
polygon, the wheels' friction, the joints' ranges."""


def limits_for(robot: Robot) -> LimitSet:
    """The limits that apply to `robot`, each with its shape (`Limit.for_robot`): a model `Structure`'s limit set."""
    found = (kind.for_robot(robot) for kind in LIMIT_TYPES)
    return LimitSet(tuple(lim for lim in found if lim is not None), robot.n)


def path_limits_for(robot: Robot) -> tuple[PathLimit, ...]:
    """The whole-path limits that apply to `robot`, each with its numbers (`PathLimit.for_robot`)."""
    found = (kind.for_robot(robot) for kind in PATH_LIMIT_TYPES)
    return tuple(lim for lim in found if lim is not None)


def part_owner(part: str) -> type[Limit]:
    """The kind of limit whose columns count as `part` (one of `COUNTED_PARTS`)."""
    return next(kind for kind in LIMIT_TYPES if part in kind.all_parts)


def path_rows(robot: Robot, counted: tuple[bool, ...]) -> tuple[PathRows, ...]:
    """The optimisers' rows of `robot`'s whole-path limits given the counted capacity columns: per limit that
    carries any (`PathLimit.nlp_columns`), its kind and columns, in `PATH_LIMIT_TYPES`' order."""
    found = ((type(lim), lim.nlp_columns(counted)) for lim in path_limits_for(robot))
    return tuple(PathRows(kind, columns) for kind, columns in found if any(columns))
