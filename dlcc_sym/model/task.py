"""The task: straight segments between task vectors X = (x_e, y_e, X_z), a time law, a grid, and the path
corrections of the redundancy variables. A plain value: it knows nothing of the model that follows it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .correction import PathCorrection
from .timelaw import SPLINE, check_spline, check_time_law

MIN_DURATION, MAX_DURATION = 1e-6, 1e6
"""s: a segment shorter than a microsecond overflows the accelerations (1/T²) into inf and NaN."""


@dataclass(frozen=True)
class Task:
    """An end-effector path with its redundancy variables: the task vector X = (x_e, y_e, X_z) moves on straight
    lines between waypoints under a time law (eqs 6–9 take X, Ẋ and Ẍ from it).

    Attributes
    ----------
    waypoints : tuple of tuple of float
        Task vectors at the segment ends, at least two: the tool point (x_e, y_e [, z_e], m), then the redundancy
        variables in the order of the `Redundancy` (m or rad).
    durations : tuple of float
        s, one per segment.
    time_law : str
        "linear", "cubic", "quintic", "trapezoid" or "spline" (with `law`), applied on every segment.
    grid : int
        Number of grid points m: t_k = (k−1)·T/m, k = 1..m (the paper's A-7 grid, without t = T), or
        (k−1)·T/(m−1) with `include_end`.
    heading0 : float
        rad, base heading θ0 at the start (the rest of the start configuration is solved for).
    elbow : int
        +1 or −1, the sign of θ2 in the start configuration (the elbow branch); a `TaskError` if the start task
        vector has no configuration on that branch.
    q0 : tuple of float or None
        The start configuration (x_f, y_f in m, θ0, the joints in rad), if given instead of solved for; it must
        meet the task at t = 0.
    include_end : bool
        Put the last grid point at t = T.
    correction : PathCorrection or None
        An optional smooth offset of the redundancy variables (B-splines, `model.correction.PathCorrection`): what
        the optimiser varies.
    coefficients : tuple of tuple of float or None
        The correction's (r x K) coefficients, one row per redundancy variable (m or rad).
    tool_coordinates : int
        How many entries at the front of each task vector are the tool point's (2: a planar arm's x_e, y_e; 3: a
        spatial arm's x_e, y_e, z_e); the rest are the redundancy variables.
    law : tuple of float or None
        With time_law "spline": the coefficients a_1..a_N (N >= 4) of s(t/T) = Σ a_j B_j(t/T) over the clamped
        uniform cubic B-splines on every segment (`timelaw.SplineLaw`); a_1 = 0, a_N = 1, s never decreasing.
    """

    waypoints: tuple[tuple[float, ...], ...]
    durations: tuple[float, ...]
    time_law: str = "cubic"
    grid: int = 40
    heading0: float = 0.0
    elbow: int = 1
    q0: tuple[float, ...] | None = None
    include_end: bool = False
    correction: PathCorrection | None = None
    coefficients: tuple[tuple[float, ...], ...] | None = None
    tool_coordinates: int = 2
    law: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        wp = tuple(tuple(float(v) for v in row) for row in self.waypoints)
        object.__setattr__(self, "waypoints", wp)
        object.__setattr__(self, "durations", tuple(float(d) for d in self.durations))
        if len(wp) < 2:
            raise ParameterError("waypoints: give at least two task vectors (start and end)")
        if len({len(r) for r in wp}) != 1:
            raise ParameterError("waypoints: every task vector must have the same length")
        if not all(math.isfinite(v) for r in wp for v in r):
            raise ParameterError("waypoints: values must be finite")
        if len(self.durations) != len(wp) - 1:
            raise ParameterError(f"durations: give one per segment ({len(wp) - 1}), got {len(self.durations)}")
        for i, d in enumerate(self.durations):
            if not (math.isfinite(d) and MIN_DURATION <= d <= MAX_DURATION):
                raise ParameterError(f"durations[{i}] must be a time between {MIN_DURATION:g} and {MAX_DURATION:g} s,"
                                     f" got {d}")
        check_time_law(self.time_law)
        if self.time_law == SPLINE:
            if self.law is None:
                raise ParameterError("law: a spline time law needs its coefficients (law = [0, ..., 1])")
            object.__setattr__(self, "law", check_spline(self.law))
        elif self.law is not None:
            raise ParameterError(f"law: coefficients given for the {self.time_law} time law; set time_law = "
                                 f"\"{SPLINE}\" or drop law")
        if isinstance(self.grid, bool) or not isinstance(self.grid, int) or self.grid < 1:
            raise ParameterError(f"grid must be a whole number of points >= 1, got {self.grid!r}")
        if self.include_end and self.grid < 2:
            raise ParameterError("grid must have at least 2 points with include_end")
        if self.elbow not in (1, -1):
            raise ParameterError(f"elbow must be +1 or -1, got {self.elbow!r}")
        if not math.isfinite(self.heading0):
            raise ParameterError("heading0 must be finite")
        if self.tool_coordinates not in (2, 3):
            raise ParameterError(f"tool_coordinates must be 2 (planar) or 3 (spatial), got {self.tool_coordinates!r}")
        if self.correction is not None:
            r, k = self.redundancy_size, self.correction.count
            c = np.asarray(self.coefficients if self.coefficients is not None else np.zeros((r, k)), dtype=float)
            if c.shape != (r, k) or not np.all(np.isfinite(c)):
                raise ParameterError(f"coefficients: give {r} rows of {k} finite values (one row per redundancy"
                                     f" variable), got shape {c.shape}")
            object.__setattr__(self, "coefficients", tuple(tuple(row) for row in c.tolist()))
        elif self.coefficients is not None:
            raise ParameterError("coefficients given without a correction")

    @property
    def duration(self) -> float:
        """T, the durations added left to right as the model adds them (`Model.reference_expr`): the grid's last
        instant must be the last segment's end to the bit (Python 3.12's `sum` rounds differently)."""
        return path_duration(self.durations)

    @property
    def redundancy_size(self) -> int:
        """How many redundancy variables each task vector holds (after the tool's `tool_coordinates`)."""
        return len(self.waypoints[0]) - self.tool_coordinates

    @property
    def segments(self) -> int:
        return len(self.durations)

    def times(self) -> np.ndarray:
        """The grid instants t_k (`grid_times` of this task alone)."""
        return grid_times(np.array([self.duration]), self.grid, np.array([self.include_end]))[0]

    def waypoint_matrix(self) -> np.ndarray:
        """(nx, segments+1), one column per waypoint: the model's `waypoints` input."""
        return np.asarray(self.waypoints, dtype=float).T

    def start_vector(self) -> np.ndarray:
        """The task vector at t = 0: the first waypoint, with a free-start correction's start offset added to the
        redundancy variables (`PathCorrection.start_value`)."""
        x0 = np.asarray(self.waypoints[0], dtype=float)
        if self.correction is not None and self.correction.free_start:
            x0 = x0.copy()
            x0[self.tool_coordinates:] += self.correction.start_value(np.asarray(self.coefficients))
        return x0


def grid_times(totals: np.ndarray, m: int, include_end: np.ndarray) -> np.ndarray:
    """(len(totals), m) s: per path duration T one row of grid instants, t = 0 .. T inclusive where `include_end`,
    else t_k = (k−1)·T/m (the paper's grid). One task's `Task.times` and a batch of tasks' (`evaluate_many`) are
    this one computation, so their instants agree to the bit."""
    totals = np.asarray(totals, dtype=float)
    rows = np.arange(m)[None, :] * (totals / m)[:, None]
    ends = np.asarray(include_end, dtype=bool)
    if ends.any():
        rows[ends] = np.linspace(np.zeros(int(ends.sum())), totals[ends], m, axis=1)
    return rows


def path_duration(durations: Sequence[float]) -> float:
    """The sum of the segment durations, added left to right from the first (the model's arithmetic)."""
    total = 0.0
    for d in durations:
        total = total + float(d)
    return total
