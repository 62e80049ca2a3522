"""Whole-path limits: a bound on the load that only the whole motion decides (the RMS of a motor's torque over the
cycle), beside the per-point limits of `limits.limits`.

A per-point limit gives every grid point its admissible load interval, and the capacity is their meet. A whole-path
limit instead reduces a motion's per-point outputs (`PathMotion`) to one admissible load interval per column it
follows (`PathCapacity`): a binding column and no binding point. The capacity reduction, the reports and the figure
read a `PathCapacity` through this interface only, so a new whole-path limit is a subclass of `PathLimit` in a
module of its own, a line in `registry.PATH_LIMIT_TYPES`, its config keys and its test (docs/design.md, "Adding a
limit", says what else it still touches: the exported C's `dlcc_continuous`).

The optimisers (the load NLP, the free time law's) carry a whole-path limit that bounds a *mean over the cycle*,
mean g(state, load) <= 1 per row, the form the continuous torque has (g = τ²/τ_c²): the limit says which columns
carry rows (`nlp_columns`), the point's share of each row (`nlp_terms`) and the bounds and rests that make its
scales (`nlp_bounds`, `rests`); the NLPs sum the shares over the constraint points (the trapezoid's weights) and the
two rests (their durations), and loop over the robot's whole-path limits (`PathRows`) without naming one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from ..model.robot import Robot
    from .limits import PointState


@dataclass(frozen=True)
class PathMotion:
    """A motion's per-point outputs, as a whole-path limit reads them.

    Attributes
    ----------
    t : ndarray
        (m,) s, the grid instants, on the cycle's clock (a joint trajectory's shifted to start at 0).
    duration : float
        s, T: the motion spans [0, T].
    tau_nl, tau_l : ndarray
        (m, n+2) N·m and N·m per kg of load: every motor's torque without load and the load's share, joint order.
    counted : ndarray
        (n+2,) bool, which motors' columns count (`Options.counted`).
    rest_torques : callable
        () -> ((2, n+2) N·m, (2, n+2) N·m per kg): every motor's torque holding the start pose and the end pose at
        rest, without load and per kg of load (computed when first asked: `pipeline.path_limits`).
    """

    t: np.ndarray
    duration: float
    tau_nl: np.ndarray
    tau_l: np.ndarray
    counted: np.ndarray
    rest_torques: Callable[[], tuple[np.ndarray, np.ndarray]]


class PathCapacity:
    """What a whole-path limit admits on one motion, per column it follows (for the continuous torque: the motors
    in joint order). The capacity reduction (`pipeline.capacity.with_path`) reads `counted`, `m_hi`, `m_lo`,
    `empty`, `binding`; the reports and the figure the rest."""

    key = "path_limit"
    """Its entry in results.json."""
    counted: np.ndarray
    """(columns,) bool, the columns whose bound counts."""
    binding: int | None
    """0-based column of the smallest counted largest load (None: none counted, or none bounds the load)."""

    @property
    def m_hi(self) -> float:
        """kg, the heaviest load every counted column admits (inf where none bounds it)."""
        raise NotImplementedError

    @property
    def m_lo(self) -> float:
        """kg, the lightest load every counted column admits (inf where one admits none)."""
        raise NotImplementedError

    @property
    def empty(self) -> list[int]:
        """0-based counted columns that admit no load at all."""
        raise NotImplementedError

    def reason(self, columns: tuple[str, ...], j: int) -> str:
        """Why column j (0-based; `columns` the capacity's names) admits no load."""
        raise NotImplementedError

    def conflict(self) -> str:
        """The status's words when its interval and the per-point limits' do not meet ("... and <this>")."""
        raise NotImplementedError

    def limiting_name(self, columns: tuple[str, ...]) -> str:
        """The table's limiting column where this limit decides m_load."""
        raise NotImplementedError

    def line(self, columns: tuple[str, ...], m_load: float) -> str:
        """The table's line under the case: this limit on the motion at the load m_load (kg)."""
        raise NotImplementedError

    def as_dict(self, columns: tuple[str, ...], m_load: float, decides: bool) -> dict[str, Any]:
        """Its results.json entry, with everything a reader needs to recompute it from the file; `decides`: it
        decides m_load."""
        raise NotImplementedError

    def figure_lines(self) -> list[tuple[int, float, str, bool]]:
        """The allowable-load figure's horizontal lines over the whole motion: (column, kg, label after the
        column's name, counted) per finite bound."""
        raise NotImplementedError


class PathLimit:
    """One kind of whole-path limit: whether and with what numbers it applies to a robot (`for_robot`, from the
    robot's config-derived values), and its reduction of a motion (`reduce`). Its columns are the capacity's first
    columns (the motors) and count as those do (`Options.counted`'s parts of the motor columns)."""

    name = "path_limit"

    @classmethod
    def for_robot(cls, robot: Robot) -> PathLimit | None:
        """This limit with its numbers for `robot`, or None where it does not apply to it."""
        raise NotImplementedError

    def reduce(self, motion: PathMotion) -> PathCapacity:
        """The admissible loads of `motion`, per column."""
        raise NotImplementedError

    # --- the optimisers' rows (module docstring): a mean over the cycle, per carried column with the load and
    # without it
    nlp_key = "path_limit"
    """Its rows' name in the optimisers: their blocks `<nlp_key>` and `<nlp_key>_rest`, the NLP structure's
    entry."""

    def nlp_columns(self, counted: tuple[bool, ...]) -> tuple[bool, ...]:
        """Per column, whether the optimisers carry its rows, given the counted capacity columns `counted` (its
        columns are the first ones); () where none does (the NLPs then have no rows of it)."""
        return ()

    @classmethod
    def nlp_terms(cls, columns: tuple[bool, ...], s: PointState, load: ca.SX, scale: ca.SX) -> ca.SX:
        """A state's share of each row: per carried column (`columns`) `scale` (one per carried column: the state's
        weight in the cycle over the column's bound b) times the quantity whose mean over the cycle b bounds (τ² for
        the continuous torque), with the load `load` (kg) on board, then the same without it (2·count rows).
        Symbolic, the same for every robot of a structure."""
        raise NotImplementedError

    def nlp_bounds(self, columns: tuple[bool, ...]) -> np.ndarray:
        """Per carried column the bound b of the quantity's mean (`nlp_terms`; g = quantity/b)."""
        raise NotImplementedError

    @property
    def rests(self) -> tuple[float, float]:
        """s, the cycle's time at rest before the start and after the end (the rests' weights in the mean)."""
        return (0.0, 0.0)


@dataclass(frozen=True)
class PathRows:
    """A whole-path limit's rows in an optimiser: its kind and, per column, whether it carries rows (a structure
    without numbers, so the NLPs of robots with other bounds share their functions)."""

    kind: type[PathLimit]
    columns: tuple[bool, ...]

    @property
    def count(self) -> int:
        """The carried columns (each gives two rows: with the load and without it)."""
        return sum(self.columns)

    def limit(self, robot: Robot) -> PathLimit:
        """`robot`'s limit of this kind (with its numbers: `nlp_bounds`, `rests`)."""
        lim = self.kind.for_robot(robot)
        assert lim is not None, f"{self.kind.name}: rows for a robot it does not apply to"
        return lim
