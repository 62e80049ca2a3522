"""Load capacity (paper Section 4, eqs 16–25): admissible load coefficients, m_load, the limiting joint and point.

At joint j and grid point k the load coefficient C is admissible when C ≥ 0 and
T−(k) ≤ tau_nl(k) + C·tau_l(k) ≤ T+(k), with the motor lines T± = ±T_s − (T_s/w_nl)·speed (16). That is an
interval [c_lo, c_hi] (the paper's eqs 17–21 are its upper end, with eq 21 the case where the load pulls an
out-of-band torque back in); an empty interval is the paper's "unrealizable" C = 0 (22). m_load = C_max·m_l (25)
with C_max = min over counted joints and points of c_hi (23–24), provided the intersection of all intervals is not
empty.
"""

from __future__ import annotations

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


@dataclass(frozen=True)
class Limiting:
    """Where the capacity is decided. Numbers count from 1, as everywhere a user reads them (CLI, results.json).

    joint : 1-based position in the joint order (arm joints 1..n, then wheel_right, wheel_left).
    joint_name : e.g. "joint2", "wheel_left".
    k : 1-based grid point (t = t_k).
    t : s. ee_xy : m, the end effector there.
    """

    joint: int
    joint_name: str
    k: int
    t: float
    ee_xy: tuple[float, float]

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
            what = "; ".join(f"{reason} (first at k={k}, {joint})" for reason, (k, joint) in first.items())
            return f"unrealizable at {points} of {self.code.shape[0]} points: {what}"
        if self.c_min > self.c_max:
            return "unrealizable: no single load keeps every joint within its motor band"
        if math.isinf(self.m_load):
            return "unbounded: no counted joint feels the load (zero load torque, e.g. a constant-speed straight path)"
        if self.c_min > 0:
            return f"realizable only with at least {self.c_min * self.trial_load:.6g} kg on board"
        return "ok"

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
             trial_load: float, t: np.ndarray, tip: np.ndarray, joint_names: list[str]) -> Capacity:
    """Reduce the per-(point, joint) intervals to m_load (eqs 23–25). Arrays are (m, J); tip is (m, 2)."""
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
        return Capacity(np.inf, np.inf, 0.0, trial_load, allowable, code, counted, None, unrealizable)
    sub = hi[:, cols]
    k, jj = np.unravel_index(np.argmin(sub), sub.shape)
    c_max = float(sub[k, jj])
    good = ~bad[:, cols]
    c_min = float(lo[:, cols][good].max()) if good.any() else 0.0
    m_load = c_max * trial_load if c_min <= c_max else 0.0
    j = int(cols[jj])
    lim = None if math.isinf(c_max) else Limiting(j + 1, joint_names[j], int(k) + 1, float(t[k]),
                                                  (float(tip[k, 0]), float(tip[k, 1])))
    return Capacity(m_load, c_max, c_min, trial_load, allowable, code, counted, lim, unrealizable)
