"""Load capacity (paper Section 4, eqs 16–25): admissible load coefficients, m_load, the limiting joint and point.

At joint j and grid point k the load coefficient C is admissible when C ≥ 0 and
T−(k) ≤ tau_nl(k) + C·tau_l(k) ≤ T+(k), with the motor lines T± = ±T_s − (T_s/w_nl)·speed (16). That is an
interval [c_lo, c_hi] (the paper's eqs 17–21 are its upper end, with eq 21 the case where the load pulls an
out-of-band torque back in); an empty interval is the paper's "unrealizable" C = 0 (22). m_load = C_max·m_l (25)
with C_max = min over counted joints and points of c_hi (23–24), provided the intersection of all intervals is not
empty.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

# reason codes, per joint and point (codes 1-2 from the symbolic interval, the others from the motion)
OK, OVERSPEED, NO_FIT, SINGULAR, NOT_FOLLOWED, NONFINITE = range(6)
REASONS = {
    OK: "ok",
    OVERSPEED: "joint speed beyond the motor's no-load speed",
    NO_FIT: "no load C >= 0 keeps the torque within the motor band (the robot alone cannot follow the path)",
    SINGULAR: "augmented Jacobian J_a singular (|det| / product of row norms below tolerance)",
    NOT_FOLLOWED: "the joint trajectory does not follow the task (unreachable, or past a singular point)",
    NONFINITE: "non-finite value in the motion or torques",
}


LOAD_TORQUE_EPS = 1e-12
"""|tau_l| (for the trial load) below this fraction of the stall torque counts as zero."""


@cache
def interval_function(nj: int) -> ca.Function:
    """(tau_nl, tau_l, speed, stall, no_load) -> c_lo, c_hi, code, elementwise over nj joints.

    tau_l is the load torque for the trial load; an empty interval gives c_lo = +inf, c_hi = 0 and code NO_FIT,
    a speed beyond no_load gives code OVERSPEED and c_hi = 0.
    """
    tau_nl, tau_l, w, ts, wnl = (ca.SX.sym(s, nj) for s in ("tau_nl", "tau_l", "speed", "stall", "no_load"))
    v = ts / wnl * w
    to_upper = ts - v - tau_nl  # T+ − tau_nl
    to_lower = -ts - v - tau_nl  # T− − tau_nl (always below to_upper: the band is 2·T_s wide)
    # a load torque below 1e-12 of the stall torque is rounding noise (e.g. where the path's acceleration is
    # exactly zero): treat it as zero, giving an unbounded C there rather than a meaningless 1e17
    loaded = ca.fabs(tau_l) > LOAD_TORQUE_EPS * ts
    a, b = to_upper / tau_l, to_lower / tau_l  # the band's ends in units of the load torque, in either order
    inside = ca.logic_and(to_lower <= 0, to_upper >= 0)
    # without load torque: C is free if the torque is in its band and nothing fits otherwise (lo = 0 > hi = −inf)
    hi = ca.if_else(loaded, ca.fmax(a, b), ca.if_else(inside, ca.inf, -ca.inf))
    lo = ca.if_else(loaded, ca.fmax(ca.fmin(a, b), 0), 0)
    overspeed = ca.fabs(w) > wnl
    empty = lo > hi
    bad = ca.logic_or(overspeed, empty)
    code = overspeed * OVERSPEED + ca.logic_and(empty, ca.logic_not(overspeed)) * NO_FIT
    c_hi = ca.if_else(bad, 0, hi)
    c_lo = ca.if_else(bad, ca.inf, lo)
    return ca.Function("interval", [tau_nl, tau_l, w, ts, wnl], [c_lo, c_hi, code],
                       ["tau_nl", "tau_l", "speed", "stall", "no_load"], ["c_lo", "c_hi", "code"])


@cache
def intersect_function(rows: int) -> ca.Function:
    """(c_lo, c_hi, code) of the two sides of an acceleration jump -> their intersection c_lo, c_hi, code and
    `before`, elementwise over `rows` limits.

    A limit is bad (code != OK) if it is bad on either side (the code of the side "after" first), and NO_FIT if
    both sides are fine but their intervals do not overlap. `before` is 1 where the side before the jump decided
    the allowable load: its code is bad and the other's is not, or its c_hi is strictly smaller.
    """
    lo_a, hi_a, code_a, lo_b, hi_b, code_b = (ca.SX.sym(s, rows) for s in ("lo_a", "hi_a", "code_a", "lo_b", "hi_b",
                                                                           "code_b"))
    bad_a, bad_b = code_a != OK, code_b != OK
    lo, hi = ca.fmax(lo_a, lo_b), ca.fmin(hi_a, hi_b)
    code = ca.if_else(bad_a, code_a, ca.if_else(bad_b, code_b, ca.if_else(lo > hi, NO_FIT, OK)))
    bad = code != OK
    before = ca.if_else(bad_a, 0, ca.if_else(bad_b, 1, hi_b < hi_a))
    return ca.Function("intersect", [lo_a, hi_a, code_a, lo_b, hi_b, code_b],
                       [ca.if_else(bad, ca.inf, lo), ca.if_else(bad, 0, hi), code, before],
                       ["c_lo_after", "c_hi_after", "code_after", "c_lo_before", "c_hi_before", "code_before"],
                       ["c_lo", "c_hi", "code", "before"])


@cache
def jump_select_function(rows: int) -> ca.Function:
    """(jump, the side after's c_lo, c_hi, code, the side before's) -> c_lo, c_hi, code, before: the intersection
    (`intersect_function`) where jump is 1, the side after's limits (and before = 0) elsewhere."""
    jump = ca.SX.sym("jump")
    sides = [ca.SX.sym(s, rows) for s in ("lo_a", "hi_a", "code_a", "lo_b", "hi_b", "code_b")]
    both = intersect_function(rows)(*sides)
    keep = [*sides[:3], ca.SX.zeros(rows)]
    return ca.Function("jump_select", [jump, *sides], [ca.if_else(jump, x, y) for x, y in zip(both, keep, strict=True)],
                       ["jump", *intersect_function(rows).name_in()], list(intersect_function(rows).name_out()))


@dataclass(frozen=True)
class Limiting:
    """Where the capacity is decided. Numbers count from 1, as everywhere a user reads them (CLI, results.json).

    joint : 1-based position in the joint order (arm joints 1..n, then wheel_right, wheel_left).
    joint_name : e.g. "joint2", "wheel_left".
    k : 1-based grid point (t = t_k).
    t : s. ee_xy : m, the end effector there.
    side : at a point on an acceleration jump, which side of it decided ("before" or "after"); None elsewhere.
    """

    joint: int
    joint_name: str
    k: int
    t: float
    ee_xy: tuple[float, float]
    side: str | None = None

    @property
    def row(self) -> int:
        """0-based grid index, for indexing the per-point arrays (row k − 1)."""
        return self.k - 1

    @property
    def column(self) -> int:
        """0-based column of the per-joint arrays (joint − 1)."""
        return self.joint - 1


@dataclass(frozen=True)
class Capacity:
    """The capacity stage's result.

    Attributes
    ----------
    m_load : kg, the maximum allowable load along the trajectory (0 if unrealizable).
    c_max : m_load / trial_load.
    c_min : the smallest admissible load coefficient (> 0 only when some torque is out of its band without load).
    allowable : (m, J) kg, the largest load each joint admits at each point (paper's Figs 4/7); 0 where unrealizable.
    code : (m, J) reason codes (see REASONS); counted : (J,) bool, which joints count.
    limiting : the joint and point that decide m_load; None if there are no counted joints.
    unrealizable : list of (k, joint_name, reason) for every unrealizable counted (joint, point); k counts from 1.
    jump : (m,) bool, the points on an interior acceleration jump, where both one-sided limits were checked.
    before : (m, J) bool, where the side before the jump decided the allowable load (and code).
    """

    m_load: float
    c_max: float
    c_min: float
    trial_load: float
    allowable: np.ndarray
    code: np.ndarray
    counted: np.ndarray
    limiting: Limiting | None
    unrealizable: list[tuple[int, str, str]]
    jump: np.ndarray | None = None
    before: np.ndarray | None = None
    joint_names: tuple[str, ...] | None = None

    def side_at(self, row: int, column: int) -> str | None:
        """"before" or "after" where grid row `row` (0-based, k − 1) lies on an acceleration jump: which side decided
        the joint in column `column` (0-based, joint − 1); None where the point is on no jump."""
        if self.jump is None or self.before is None or not self.jump[row]:
            return None
        return "before" if self.before[row, column] else "after"

    @property
    def realizable(self) -> bool:
        return not self.unrealizable and self.c_min <= self.c_max

    @property
    def status(self) -> str:
        if self.unrealizable:
            first: dict[str, tuple[int, str]] = {}
            for k, joint, reason in self.unrealizable:
                first.setdefault(reason, (k, joint))
            points = len({k for k, _, _ in self.unrealizable})
            what = "; ".join(f"{reason} (first at k={k}, {joint}{self._jump_note(k - 1, joint)})"
                             for reason, (k, joint) in first.items())
            return f"unrealizable at {points} of {self.code.shape[0]} points: {what}"
        if self.c_min > self.c_max:
            return "unrealizable: no single load keeps every joint within its motor band"
        if math.isinf(self.m_load):
            return "unbounded: no counted joint feels the load (zero load torque, e.g. a constant-speed straight path)"
        if self.c_min > 0:
            return f"realizable only with at least {self.c_min * self.trial_load:.6g} kg on board"
        return "ok"

    def _jump_note(self, row: int, joint: str) -> str:
        if self.jump is None or not self.jump[row] or self.joint_names is None:
            return ""
        return f", on the side {self.side_at(row, self.joint_names.index(joint))} an acceleration jump"

    @property
    def allowable_min(self) -> np.ndarray:
        """(m,) kg, per point the minimum over the counted joints of the allowable load."""
        return self.allowable[:, self.counted].min(axis=1)


def point_flags(det_ratio: np.ndarray, residual: np.ndarray, finite: np.ndarray, *, singular_tol: float,
                residual_tol: float) -> np.ndarray:
    """Per-point motion code: SINGULAR, NOT_FOLLOWED (sticky once it happens), NONFINITE, or OK."""
    code = np.full(det_ratio.shape, OK)
    broken = ~finite | ~np.isfinite(residual) | (residual > residual_tol)
    if broken.any():
        broken[np.argmax(broken):] = True  # after the integration leaves the task it never comes back
    code[broken] = NOT_FOLLOWED
    code[~finite] = NONFINITE
    code[(code == OK) & ~(det_ratio >= singular_tol)] = SINGULAR
    return code


def capacity(c_lo: np.ndarray, c_hi: np.ndarray, code: np.ndarray, motion_code: np.ndarray, counted: np.ndarray,
             trial_load: float, t: np.ndarray, tip: np.ndarray, joint_names: list[str], *,
             jump: np.ndarray | None = None, before: np.ndarray | None = None) -> Capacity:
    """Reduce the per-(point, joint) intervals to m_load (eqs 23–25). Arrays are (m, J); tip is (m, 2).

    At the points flagged by `jump` (m,) the intervals are already both sides' intersection; `before` (m, J)
    says where the side before the jump decided."""
    m = code.shape[0]
    jump = np.zeros(m, bool) if jump is None else np.asarray(jump, dtype=float).ravel() != 0
    before = np.zeros(code.shape, bool) if before is None else (np.asarray(before, dtype=float) != 0) & jump[:, None]
    sides = dict(jump=jump, before=before, joint_names=tuple(joint_names))
    code = np.where(motion_code[:, None] != OK, motion_code[:, None], code)
    bad = code != OK
    hi = np.where(bad, 0.0, c_hi)
    lo = np.where(bad, np.inf, c_lo)
    allowable = hi * trial_load
    cols = np.flatnonzero(counted)
    ks, js = np.nonzero(bad[:, cols])
    unrealizable = [(int(k) + 1, joint_names[cols[j]], REASONS[int(code[k, cols[j]])])
                    for k, j in zip(ks, js, strict=True)]
    if cols.size == 0:
        return Capacity(np.inf, np.inf, 0.0, trial_load, allowable, code, counted, None, unrealizable, **sides)
    sub = hi[:, cols]
    k, jj = np.unravel_index(np.argmin(sub), sub.shape)
    c_max = float(sub[k, jj])
    good = ~bad[:, cols]
    c_min = float(lo[:, cols][good].max()) if good.any() else 0.0
    m_load = c_max * trial_load if c_min <= c_max else 0.0
    j = int(cols[jj])
    cap = Capacity(m_load, c_max, c_min, trial_load, allowable, code, counted, None, unrealizable, **sides)
    if math.isinf(c_max):
        return cap
    lim = Limiting(j + 1, joint_names[j], int(k) + 1, float(t[k]), (float(tip[k, 0]), float(tip[k, 1])),
                   cap.side_at(int(k), j))
    return dataclasses.replace(cap, limiting=lim)
