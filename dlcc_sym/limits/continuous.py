"""The continuous torque: the RMS of each motor's torque over the cycle, a whole-path limit.

A motor's peak torque (the stall torque of eq 16, a URDF's effort) bounds its torque at every instant; its
continuous torque bounds the root-mean-square over the motion, which is what heats it. The time average is stated
exactly: over the cycle of length T_c = dwell_before + T + dwell_after,

    mean(τ²) = (Σ_k w_k τ_k² + dwell_before·τ_rest(0)² + dwell_after·τ_rest(T)²) / T_c,

with w_k the trapezoidal rule's weights on the grid instants t_1..t_m over [0, T] (`weights`: (t_2 − t_1)/2 at the
first point, (t_{k+1} − t_{k−1})/2 inside, (t_m − t_{m−1})/2 at the last; where the grid stops short of T, the
paper's t_k = (k − 1)·T/m, the last interval [t_m, T] is closed by the last point's torque held over it, so the
weights always sum to T) and τ_rest the holding torque at rest in the start and the end pose (zero rates: gravity
alone, which a planar arm's joints and the wheels on flat ground do not feel).

With the load m, τ = τ_nl + m·τ_l at every instant (eq 15, τ_l per kg), so mean(τ²) = a·m² + b·m + c is a quadratic
in m and the loads with mean(τ²) <= τ_c² are one interval, computed exactly (`quadratic_interval`, no search). Its
lower end is positive where the robot alone overheats the motor and the load's torque opposes its own. It is not a
per-point limit: it has no binding point, only a binding motor (`ContinuousCapacity.binding`): the one
`PathLimit` (`ContinuousTorque`), whose `ContinuousCapacity` the capacity, the reports and the figure read as a
`PathCapacity`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..jsonable import array as _arr
from ..jsonable import number as _num
from .limits import LOAD_TORQUE_EPS
from .path import PathCapacity, PathLimit, PathMotion

if TYPE_CHECKING:
    from ..model.robot import Robot
    from .limits import PointState

REASON = "the RMS of its torque over the cycle exceeds its continuous torque for every load"

RULE = ("per motor, mean(tau^2) = (sum_k weights_s[k]·tau_k^2 + dwell_s[0]·hold_start^2 + dwell_s[1]·"
        "hold_end^2) / cycle_s with tau = tau_nl + m·tau_l (this entry's per-point tau_nl and tau_l, the "
        "holding torques hold_tau_nl + m·hold_tau_l at rest in the start and end pose); a load m is "
        "admissible where mean(tau^2) <= continuous_Nm^2; weights: the trapezoidal rule on the grid over "
        "[0, T], the last point held over [t_m, T] where the grid stops short of T")
"""results.json's words for recomputing the entry (`ContinuousCapacity.as_dict`)."""


def weights(t: np.ndarray, duration: float) -> np.ndarray:
    """(m,) s, the trapezoidal rule's weights on the grid instants `t` over [0, duration] (module docstring): they
    sum to `duration` (to rounding). One point: the whole duration on it."""
    t = np.asarray(t, dtype=float)
    w = np.zeros(t.size)
    if t.size == 1:
        w[0] = duration
        return w
    dt = np.diff(t)
    w[:-1] += dt / 2
    w[1:] += dt / 2
    w[-1] += max(duration - t[-1], 0.0)  # the grid stops short of T: the last torque held over [t_m, T]
    return w


def quadratic_interval(a: float, b: float, c: float, limit: float) -> tuple[float, float]:
    """[lo, hi] of the loads m >= 0 with a·m² + b·m + c <= limit² (lo > hi: none). `a` counts as zero where
    sqrt(a) <= LOAD_TORQUE_EPS·limit (the load's RMS torque per kg is rounding noise), as the per-point bands'
    load torques do; the roots by the cancellation-free pair q/a, d/q."""
    d = c - limit * limit
    if not math.sqrt(max(a, 0.0)) > LOAD_TORQUE_EPS * limit:
        return (0.0, math.inf) if d <= 0 else (math.inf, 0.0)
    disc = b * b - 4 * a * d
    if disc < 0:
        return math.inf, 0.0
    q = -(b + math.copysign(math.sqrt(disc), b)) / 2
    r1 = q / a
    r2 = d / q if q != 0 else 0.0
    lo, hi = min(r1, r2), max(r1, r2)
    if hi < 0:
        return math.inf, 0.0
    return max(lo, 0.0), hi





@dataclass(frozen=True)
class ContinuousCapacity(PathCapacity):
    """The continuous-torque limit of one motion, per motor in joint order (arm joints, wheel_right, wheel_left).

    Attributes
    ----------
    continuous : ndarray
        (n+2,) N·m, the continuous torques (NaN: none).
    weights : ndarray
        (m,) s, the grid points' weights (`weights`).
    dwell : tuple of float
        s, (before, after) at rest.
    hold_nl, hold_l : ndarray
        (2, n+2) N·m and N·m per kg, the holding torques at rest in the start pose (row 0) and the end pose (row 1),
        without load and the load's share.
    cycle : float
        s, T_c = dwell before + T + dwell after.
    coefficients : ndarray
        (n+2, 3): per motor mean(τ²) = a·m² + b·m + c (N·m², m in kg).
    rms_nl : ndarray
        (n+2,) N·m, the RMS torque without load (sqrt c).
    lo, hi : ndarray
        (n+2,) kg, the admissible loads per motor (lo > hi: none; [0, inf] for a motor without a continuous torque).
    counted : ndarray
        (n+2,) bool, the motors whose continuous torque counts (one given, and its column counted).
    binding : int or None
        0-based motor of the smallest counted hi (None: none counted, or every counted hi infinite).
    """

    continuous: np.ndarray
    weights: np.ndarray
    dwell: tuple[float, float]
    hold_nl: np.ndarray
    hold_l: np.ndarray
    cycle: float
    coefficients: np.ndarray
    rms_nl: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    counted: np.ndarray
    binding: int | None

    key = "continuous_torque"

    @property
    def m_hi(self) -> float:
        """kg, the heaviest load every counted motor's continuous torque admits (inf where none bounds it)."""
        return float(self.hi[self.counted].min()) if self.counted.any() else math.inf

    @property
    def m_lo(self) -> float:
        """kg, the lightest load every counted motor's continuous torque admits (0 unless the robot alone overheats
        a motor; inf where one admits none)."""
        return float(self.lo[self.counted].max()) if self.counted.any() else 0.0

    @property
    def empty(self) -> list[int]:
        """0-based counted motors that admit no load at all."""
        return [int(j) for j in np.flatnonzero(self.counted & (self.lo > self.hi))]

    def rms(self, load: float) -> np.ndarray:
        """(n+2,) N·m, the RMS torque of every motor with `load` kg on board."""
        a, b, c = self.coefficients.T
        return np.sqrt(np.maximum(a * load * load + b * load + c, 0.0))

    def reason(self, columns: tuple[str, ...], j: int) -> str:
        return (f"{columns[j]}: the RMS of its torque over the cycle ({self.rms_nl[j]:.6g} N·m without load) exceeds "
                f"its continuous torque {self.continuous[j]:.6g} N·m for every load")

    def conflict(self) -> str:
        return "every counted motor's RMS torque within its continuous torque"

    def limiting_name(self, columns: tuple[str, ...]) -> str:
        return f"{columns[self.binding]} RMS"

    def line(self, columns: tuple[str, ...], m_load: float) -> str:
        """The cycle, and per motor with a continuous torque its RMS without load and at m_load against it, and
        the loads it admits."""
        rms = self.rms(m_load if math.isfinite(m_load) else 0.0)
        before, after = self.dwell
        parts = []
        for j in np.flatnonzero(np.isfinite(self.continuous)):
            upto = "none" if self.lo[j] > self.hi[j] else f"{self.lo[j]:.3f}..{self.hi[j]:.3f} kg"
            parts.append(f"{columns[j]} {self.rms_nl[j]:.3f} (no load) / {rms[j]:.3f} (at m_load) of "
                         f"{self.continuous[j]:.3f} N·m, admits {upto}{'' if self.counted[j] else ' (not counted)'}")
        return (f"continuous torque, RMS over the {self.cycle:.3g} s cycle ({before:g} s at rest, "
                f"{self.cycle - before - after:.3g} s moving, {after:g} s at rest): " + "; ".join(parts))

    def as_dict(self, columns: tuple[str, ...], m_load: float, decides: bool) -> dict[str, Any]:
        """Per motor its continuous torque, RMS and loads, with the weights, dwells and holding torques to
        recompute them from the file's per-point torques (`RULE`)."""
        at_load = self.rms(m_load if math.isfinite(m_load) else 0.0)
        motors = [{"joint": columns[j], "continuous_Nm": _num(c) if np.isfinite(c) else None,
                   "counted": bool(self.counted[j]), "rms_nl_Nm": float(self.rms_nl[j]),
                   "rms_at_m_load_Nm": float(at_load[j]), "min_load_kg": _num(self.lo[j]),
                   "max_load_kg": _num(self.hi[j])} for j, c in enumerate(self.continuous)]
        return {"rule": RULE, "weights_s": _arr(self.weights), "dwell_s": list(self.dwell),
                "cycle_s": self.cycle, "hold_tau_nl": _arr(self.hold_nl), "hold_tau_l": _arr(self.hold_l),
                "motors": motors, "binding": None if self.binding is None else columns[self.binding],
                "decides_m_load": decides}

    def figure_lines(self) -> list[tuple[int, float, str, bool]]:
        return [(int(j), float(self.hi[j]), f"continuous torque (RMS over the cycle) ≤ {self.hi[j]:.4g} kg",
                 bool(self.counted[j])) for j in np.flatnonzero(np.isfinite(self.continuous) & np.isfinite(self.hi))]


def weighted_sum(w: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per column Σ_k w_k·x_k·y_k, the terms in row-major order and summed down the columns: the same bits
    whatever the operands' memory order (a matrix product's BLAS kernel sums in an order that depends on the
    operands' layout, and the evaluator's compiled path and CasADi's virtual machine hand back the same torques in
    different layouts)."""
    return np.ascontiguousarray(w[:, None] * x * y).sum(axis=0)


def continuous_capacity(tau_nl: np.ndarray, tau_l: np.ndarray, hold_nl: np.ndarray, hold_l: np.ndarray,
                        t: np.ndarray, duration: float, continuous: np.ndarray, dwell: tuple[float, float],
                        counted: np.ndarray) -> ContinuousCapacity:
    """The continuous-torque limit from the per-point torques (m, n+2) without load and per kg of load, the holding
    torques at rest (2, n+2) in the start and end pose, the grid `t` over [0, duration], the continuous torques
    (n+2, NaN: none), the dwells and which motors' columns count."""
    w = weights(t, duration)
    before, after = dwell
    cycle = before + duration + after
    rest = np.array([before, after])
    nl, ld = np.ascontiguousarray(tau_nl, dtype=float), np.ascontiguousarray(tau_l, dtype=float)
    hn, hl = np.ascontiguousarray(hold_nl, dtype=float), np.ascontiguousarray(hold_l, dtype=float)
    a = (weighted_sum(w, ld, ld) + weighted_sum(rest, hl, hl)) / cycle
    b = 2 * (weighted_sum(w, nl, ld) + weighted_sum(rest, hn, hl)) / cycle
    c = (weighted_sum(w, nl, nl) + weighted_sum(rest, hn, hn)) / cycle
    cont = np.asarray(continuous, dtype=float)
    lo, hi = np.zeros(cont.size), np.full(cont.size, math.inf)
    for j, limit in enumerate(cont):
        if np.isfinite(limit):
            lo[j], hi[j] = quadratic_interval(float(a[j]), float(b[j]), float(c[j]), float(limit))
    use = np.asarray(counted, dtype=bool) & np.isfinite(cont)
    binding = None
    if use.any():
        j = int(np.flatnonzero(use)[np.argmin(hi[use])])
        binding = j if math.isfinite(hi[j]) or lo[j] > hi[j] else None
    return ContinuousCapacity(cont, w, (float(before), float(after)), hn, hl, float(cycle),
                              np.stack([a, b, c], axis=1), np.sqrt(np.maximum(c, 0.0)), lo, hi, use, binding)


@dataclass(frozen=True)
class ContinuousTorque(PathLimit):
    """The continuous torque as a whole-path limit: per motor in joint order its continuous torque (N·m, NaN: none)
    and the dwells at rest (s, before and after), from `Robot.continuous_torque` and `Robot.dwell`."""

    continuous: tuple[float, ...]
    dwell: tuple[float, float]

    name = "continuous_torque"

    @classmethod
    def for_robot(cls, robot: Robot) -> ContinuousTorque | None:
        cont = robot.continuous_vector()
        if cont is None:
            return None
        return cls(tuple(float(v) for v in cont), (float(robot.dwell[0]), float(robot.dwell[1])))

    nlp_key = "continuous"

    def nlp_columns(self, counted: tuple[bool, ...]) -> tuple[bool, ...]:
        """The counted motors with a continuous torque."""
        return tuple(bool(c and np.isfinite(v)) for c, v in zip(counted, self.continuous, strict=False))

    @classmethod
    def nlp_terms(cls, columns: tuple[bool, ...], s: PointState, load: ca.SX, scale: ca.SX) -> ca.SX:
        """scale·(tau_nl + m·tau_l)² per carried motor, then scale·tau_nl² (g = τ²/τ_c², `nlp_bounds` τ_c²)."""
        motors = [j for j, c in enumerate(columns) if c]
        loaded = ca.vertcat(*[s.tau_nl[j] + load * s.tau_l[j] for j in motors])
        bare = ca.vertcat(*[s.tau_nl[j] for j in motors])
        return ca.vertcat(scale * loaded * loaded, scale * bare * bare)

    def nlp_bounds(self, columns: tuple[bool, ...]) -> np.ndarray:
        """τ_c² per carried motor (N²·m²)."""
        return np.asarray(self.continuous)[[j for j, c in enumerate(columns) if c]] ** 2

    @property
    def rests(self) -> tuple[float, float]:
        return self.dwell

    def reduce(self, motion: PathMotion) -> ContinuousCapacity:
        nm = len(self.continuous)
        if self.dwell[0] or self.dwell[1]:
            hold_nl, hold_l = motion.rest_torques()
        else:  # no dwell: the rests weigh nothing
            hold_nl = hold_l = np.zeros((2, nm))
        return continuous_capacity(motion.tau_nl[:, :nm], motion.tau_l[:, :nm], hold_nl[:, :nm], hold_l[:, :nm],
                                   motion.t, motion.duration, np.array(self.continuous), self.dwell,
                                   np.asarray(motion.counted[:nm], dtype=bool))
