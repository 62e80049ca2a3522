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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..limits.limits import (  # noqa: F401  (the reason codes live with the limits; re-exported for the capacity's users)
    BEFORE,
    LOAD_TORQUE_EPS,
    NONFINITE,
    NOT_FOLLOWED,
    OK,
    ON_JUMP,
    REASONS,
    REST_AFTER,
    REST_BEFORE,
    SIDE_CODES,
    SINGULAR,
    intersect_function,
    jump_select_function,
)
from ..limits.path import PathCapacity
from ..limits.registry import NO_FIT, OVERSPEED  # noqa: F401  (re-exported, as the motion's codes)
from .lazy import Lazy, build

REST_NOTES = {SIDE_CODES[REST_BEFORE]: "at rest before the start", SIDE_CODES[REST_AFTER]: "at rest after the end"}
"""`Limiting.side` of the rest states -> what the reports say."""


@dataclass(frozen=True)
class Limiting:
    """Where the capacity is decided. Numbers count from 1, as everywhere a user reads them (CLI, results.json);
    `row` and `column` are the 0-based indices into the per-point arrays.

    Attributes
    ----------
    joint : int
        1-based capacity column: the motors in joint order (arm joints 1..n, wheel_right, wheel_left), then the
        support's limits (`Capacity.columns`).
    joint_name : str
        The column's name, e.g. "joint2", "wheel_left", "tipover_e3", "traction_right".
    k : int
        1-based grid point (t = t_k).
    t : float
        s, its time.
    ee_xy : tuple of float
        m, the end effector there (x, y).
    limit : str
        The limit that binds: "motor", "tipover" or "traction".
    detail : str
        For a tip-over edge its two points (base frame, m); else empty.
    side : str or None
        Which side of the point decided (`limits.SIDE_CODES`): at an acceleration jump "before" or "after"; at the
        path's ends "rest_before" (the robot at rest in the start pose before t = 0, k = 1) or "rest_after" (at rest
        in the end pose after T: k is the last grid point, t = T and ee the task's end even where the grid stops
        short of T); None where the point itself (the moving robot) decided.
    ee : tuple of float
        m, every tool coordinate the task prescribes there (a URDF arm: x, y, z).
    """

    joint: int
    joint_name: str
    k: int
    t: float
    ee_xy: tuple[float, float]
    limit: str = "motor"
    detail: str = ""
    side: str | None = None
    ee: tuple[float, ...] = ()

    @property
    def at_rest(self) -> str:
        """"at rest before the start" or "at rest after the end" where a rest state decided; else empty."""
        return REST_NOTES.get(self.side or "", "")

    @property
    def row(self) -> int:
        """0-based grid index, for indexing the per-point arrays (row k − 1)."""
        return self.k - 1

    @property
    def column(self) -> int:
        """0-based column of the per-joint arrays (joint − 1)."""
        return self.joint - 1


@dataclass(frozen=True)
class Capacity(Lazy):
    """The capacity stage's result: per point and column the interval of admissible load coefficients C
    (eqs 17–21), reduced to m_load = min C·m_l (eqs 22–25).

    Attributes
    ----------
    m_load : float
        kg, the maximum allowable load along the trajectory (0 if unrealizable, inf if nothing counted feels the
        load).
    c_max : float
        m_load / trial_load.
    c_min : float
        The smallest admissible load coefficient (> 0 only when some torque is out of its band without load).
    trial_load : float
        kg, the trial load m_l the coefficients are relative to.
    allowable : ndarray
        (m, C) kg, the largest load each column admits at each point (the paper's Figs 4/7); 0 where unrealizable.
        The columns are the motors in joint order (arm joints, wheel_right, wheel_left), then the support's limits:
        tipover_e1.. (one per support-polygon edge), traction_right, traction_left, traction_lateral (`columns`,
        `kinds`).
    code : ndarray
        (m, C) reason codes (`limits.REASONS`).
    counted : ndarray
        (C,) bool, which columns count.
    limiting : Limiting or None
        The column and point that decide m_load; None if nothing counted feels the load, or where a whole-path limit
        (`paths`: the continuous torque, its `binding` a motor and no point) decides it.
    unrealizable : list of (int, str, str)
        (k, column name, reason) for every unrealizable counted (point, column); k counts from 1.
    columns : tuple of str
        The column names.
    kinds : tuple of str
        Per column, its limit ("motor", "tipover", "traction").
    jump : ndarray or None
        (m,) bool, the points on an interior acceleration jump, where both one-sided limits were checked.
    sides : ndarray or None
        (m, C) int8, which side decided each allowable load (and code), a code of `limits.SIDE_CODES`: 0 the point
        itself; −1/+1 the side before/after an acceleration jump; −2 the robot at rest before the start (first
        point), +2 at rest after the end (last point: in the end pose q(T), also where the grid stops short of T).
    paths : tuple of PathCapacity
        The whole-path limits of the motion (`limits.path`; `registry.path_limits_for` the robot's, e.g. the
        continuous torque's `ContinuousCapacity`), in reduction order; m_load, c_max, c_min and `limiting` include
        them.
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
    columns: tuple[str, ...] = ()
    kinds: tuple[str, ...] = ()
    jump: np.ndarray | None = None
    sides: np.ndarray | None = None
    paths: tuple[PathCapacity, ...] = ()

    def path(self, key: str) -> PathCapacity | None:
        """The whole-path limit whose results.json entry is `key` (e.g. "continuous_torque"), None where the robot
        has none."""
        return next((p for p in self.paths if p.key == key), None)

    @property
    def limiting_name(self) -> str:
        """What decides m_load, as the tables name it: the limiting point's column; where a whole-path limit decides
        (no point), its own name (the continuous torque's "<motor> RMS"); "-" where nothing counted bounds the load."""
        if self.limiting is not None:
            return self.limiting.joint_name
        deciding = [p for p in self.paths if p.counted.any() and p.binding is not None]
        if not deciding or math.isinf(self.m_load):
            return "-"
        p = next((p for p in deciding if p.empty), min(deciding, key=lambda p: p.m_hi))
        return p.limiting_name(self.columns)

    @property
    def before(self) -> np.ndarray | None:
        """(m, C) bool, where the side before an acceleration jump decided the allowable load (and code)."""
        return None if self.sides is None else self.sides == BEFORE

    def side_at(self, row: int, column: int) -> str | None:
        """Which side decided the column `column` (0-based, joint − 1) at grid row `row` (0-based, k − 1):
        `Limiting.side`'s values, None where the point itself did."""
        if self.sides is None:
            return None
        return SIDE_CODES[int(self.sides[row, column])]

    def _jump_note(self, row: int, column: str) -> str:
        if column not in self.columns:
            return ""
        side = self.side_at(row, self.columns.index(column))
        if side in REST_NOTES:
            return f", {REST_NOTES[side]}"
        return "" if side is None else f", on the side {side} an acceleration jump"

    def allowable_of(self, kind: str) -> np.ndarray:
        """(m,) kg, per point the smallest allowable load over the columns of one limit (e.g. "tipover"), counted
        or not; inf where the limit has no column."""
        cols = [j for j, k in enumerate(self.kinds) if k == kind]
        return self.allowable[:, cols].min(axis=1) if cols else np.full(self.allowable.shape[0], np.inf)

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
        empty = [p.reason(self.columns, j) for p in self.paths for j in p.empty]
        if empty:
            return "unrealizable: " + "; ".join(empty)
        if self.c_min > self.c_max:
            within = "".join(f" and {p.conflict()}" for p in self.paths if p.counted.any())
            return f"unrealizable: no single load keeps every joint within its motor band{within}"
        if math.isinf(self.m_load):
            return "unbounded: no counted joint feels the load (zero load torque, e.g. a constant-speed straight path)"
        if self.c_min > 0:
            return f"realizable only with at least {self.c_min * self.trial_load:.6g} kg on board"
        return "ok"

    @property
    def allowable_min(self) -> np.ndarray:
        """(m,) kg, per point the minimum over the counted joints of the allowable load."""
        return self.allowable[:, self.counted].min(axis=1)


def with_path(cap: Capacity, cont: PathCapacity) -> Capacity:
    """`cap` with a whole-path limit reduced into it (appended to `paths`): m_load the smaller of the two, c_min
    the larger lightest load; `limiting` None where the whole-path limit decides (a column, no point: its
    `binding`)."""
    paths = (*cap.paths, cont)
    if not cont.counted.any():
        return dataclasses.replace(cap, paths=paths)
    m_l = cap.trial_load
    hi, lo = cont.m_hi, cont.m_lo
    c_max, c_min = min(cap.c_max, hi / m_l), max(cap.c_min, lo / m_l)
    binds = hi < cap.m_load or (cont.empty and cap.m_load > 0)
    m_load = 0.0 if c_min > c_max or cont.empty else min(cap.m_load, hi)
    return dataclasses.replace(cap, m_load=m_load, c_max=c_max, c_min=c_min, paths=paths,
                               limiting=None if binds else cap.limiting)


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


def effective_codes(code: np.ndarray, motion_code: np.ndarray) -> np.ndarray:
    """(m, C) reason codes: the point's motion code where it is not OK, else the column's own."""
    return np.where(motion_code[:, None] != OK, motion_code[:, None], code)


Reason = Callable[[int, int], str]
"""(column, reason code) -> the reason's text (`LimitSet.describer`; default `REASONS[code]`)."""


def unrealizable_pairs(code: np.ndarray, counted: np.ndarray, joint_names: list[str] | tuple[str, ...],
                       reason: Reason | None = None) -> list[tuple[int, str, str]]:
    """(k from 1, column name, reason) for every counted (point, column) whose effective code is not OK; `reason`
    words a (column, code) (default `REASONS`)."""
    cols = np.flatnonzero(counted)
    ks, js = np.nonzero(code[:, cols] != OK)
    if reason is None:
        return [(int(k) + 1, joint_names[cols[j]], REASONS[int(code[k, cols[j]])])
                for k, j in zip(ks, js, strict=True)]
    return [(int(k) + 1, joint_names[cols[j]], reason(int(cols[j]), int(code[k, cols[j]])))
            for k, j in zip(ks, js, strict=True)]


def jump_flags(m: int, shape: tuple[int, ...], jump: np.ndarray | None, side: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray]:
    """(m,) bool points on an interior jump and (m, C) int8 side codes (`limits.SIDE_CODES`), from the raw
    outputs `jump` (the points' flags) and `side`."""
    jump = np.zeros(m, bool) if jump is None else np.asarray(jump, dtype=float).ravel() == ON_JUMP
    sides = np.zeros(shape, np.int8) if side is None else np.asarray(side, dtype=float).astype(np.int8)
    return jump, sides


End = tuple[float, tuple[float, ...]]
"""The path's end: T (s) and the task's end tool point (m), where `Limiting` puts the rest after the end."""


def _limiting(j: int, k: int, t: float, tip: tuple[float, ...], side: str | None, columns: tuple[str, ...],
              kinds: tuple[str, ...], details: tuple[str, ...], end: End | None) -> Limiting:
    if side == SIDE_CODES[REST_AFTER] and end is not None:  # the end pose, also where the grid stops short of T
        t, tip = end
    return Limiting(j + 1, columns[j], k + 1, float(t), (float(tip[0]), float(tip[1])), kinds[j], details[j], side,
                    tuple(float(v) for v in tip))


def capacity(c_lo: np.ndarray, c_hi: np.ndarray, code: np.ndarray, motion_code: np.ndarray, counted: np.ndarray,
             trial_load: float, t: np.ndarray, tip: np.ndarray, joint_names: list[str],
             kinds: tuple[str, ...] | None = None, details: tuple[str, ...] | None = None, *,
             jump: np.ndarray | None = None, side: np.ndarray | None = None, end: End | None = None,
             reason: Reason | None = None) -> Capacity:
    """Reduce the per-(point, column) intervals to m_load (eqs 23–25). Arrays are (m, C); tip is (m, 2).

    joint_names : the column names; kinds : each column's limit (default: all "motor"); details : a description
    of each column for the `Limiting` (e.g. a support edge's two points). At the points flagged by `jump` (m,)
    the intervals are already both sides' intersection (an acceleration jump, the rests at the ends); `side`
    (m, C) says which side decided (`limits.SIDE_CODES`); `end` where the rest after the end is (T, the end
    tool point). The compiled path's `dlcc_reduce` gives the same m_load, c_max, c_min, limiting point, column
    and side (`reduced_capacity`; tested)."""
    m = code.shape[0]
    jump, sides = jump_flags(m, code.shape, jump, side)
    columns = tuple(joint_names)
    kinds = tuple(kinds) if kinds is not None else ("motor",) * len(columns)
    details = tuple(details) if details is not None else ("",) * len(columns)
    code = effective_codes(code, motion_code)
    bad = code != OK
    hi = np.where(bad, 0.0, c_hi)
    lo = np.where(bad, np.inf, c_lo)
    allowable = hi * trial_load
    cols = np.flatnonzero(counted)
    unrealizable = unrealizable_pairs(code, counted, joint_names, reason)
    if cols.size == 0:
        return Capacity(np.inf, np.inf, 0.0, trial_load, allowable, code, counted, None, unrealizable, columns, kinds,
                        jump, sides)
    sub = hi[:, cols]
    k, jj = np.unravel_index(np.argmin(sub), sub.shape)
    c_max = float(sub[k, jj])
    good = ~bad[:, cols]
    c_min = float(lo[:, cols][good].max()) if good.any() else 0.0
    m_load = c_max * trial_load if c_min <= c_max else 0.0
    j = int(cols[jj])
    cap = Capacity(m_load, c_max, c_min, trial_load, allowable, code, counted, None, unrealizable, columns, kinds,
                   jump, sides)
    if math.isinf(c_max):
        return cap
    lim = _limiting(j, int(k), float(t[k]), tuple(float(v) for v in tip[k]), cap.side_at(int(k), j), columns, kinds,
                    details, end)
    return dataclasses.replace(cap, limiting=lim)


SIDES = SIDE_CODES
"""The C reduction's side code -> `Limiting.side`."""


def reduced_capacity(summary: Any, outs: Mapping[str, np.ndarray], motion_code: np.ndarray, counted: np.ndarray,
                     trial_load: float, t: np.ndarray, joint_names: Sequence[str], kinds: tuple[str, ...],
                     details: tuple[str, ...], end: End | None = None, reason: Reason | None = None) -> Capacity:
    """The `Capacity` of the compiled reduction `summary` (`CapacityStruct`: m_load, c_max, c_min, k, joint, side,
    n_unrealizable); `outs` the kernel's outputs by name, one row per point (c_lo, c_hi, code, tip, jump, side:
    views, read when needed), the other arguments as `capacity`'s. The tables (allowable, code, unrealizable, jump,
    sides) are computed when first read."""
    columns = tuple(joint_names)
    k, j = int(summary.k), int(summary.joint)
    limiting = None
    if j >= 0 and not math.isinf(summary.c_max):
        limiting = _limiting(j, k, float(t[k]), tuple(outs["tip"][k].tolist()), SIDES[int(summary.side)], columns,
                             tuple(kinds), details, end)
    cache: dict[str, Any] = {}

    def codes() -> np.ndarray:
        if "code" not in cache:
            cache["code"] = effective_codes(outs["code"].astype(int), motion_code)
        return cache["code"]

    def flags() -> tuple[np.ndarray, np.ndarray]:
        if "flags" not in cache:
            code = outs["code"]
            cache["flags"] = jump_flags(code.shape[0], code.shape, outs["jump"], outs["side"])
        return cache["flags"]

    later: dict[str, Callable[[], Any]] = {
        "allowable": lambda: np.where(codes() != OK, 0.0, outs["c_hi"]) * trial_load,
        "code": codes,
        "unrealizable": lambda: unrealizable_pairs(codes(), counted, columns, reason) if summary.n_unrealizable else [],
        "jump": lambda: flags()[0],
        "sides": lambda: flags()[1],
    }
    ready = dict(m_load=float(summary.m_load), c_max=float(summary.c_max), c_min=float(summary.c_min),
                 trial_load=trial_load, counted=counted, limiting=limiting, columns=columns, kinds=tuple(kinds),
                 paths=())
    return build(Capacity, ready, later)


def reduced_in_c(fn: Any, motion: Any, torques: Any, c_lo: np.ndarray, c_hi: np.ndarray, code: np.ndarray,
                 side: np.ndarray, jump: np.ndarray, counted: np.ndarray, options: Any, joint_names: Sequence[str],
                 kinds: tuple[str, ...], details: tuple[str, ...], end: End | None = None,
                 reason: Reason | None = None) -> Capacity:
    """`capacity` of other intervals (m, C: c_lo, c_hi, code, side; `jump` the points' flags) on an evaluated
    motion's points, by the evaluator's own `dlcc_reduce` (`fn` its loaded `CompiledTrajectory`) over the
    motion's and torques' arrays (for its motion codes) and these intervals: the same answer (tested)."""
    m = c_lo.shape[0]
    given = {"c_lo": c_lo.T, "c_hi": c_hi.T, "code": code.T.astype(float), "side": side.T.astype(float),
             "q": motion.q.T, "qdot": motion.qdot.T, "qddot": motion.qddot.T, "tau_nl": torques.tau_nl.T,
             "tau_l": torques.tau_l.T, "residual": motion.residual[None, :],
             "det_ratio": motion.det_ratio[None, :]}  # what dlcc_reduce reads; the other outputs it does not
    outs = [np.asfortranarray(given[k], dtype=float) if k in given else np.empty((rows, m), order="F")
            for k, rows in zip(fn.name_out(), fn.output_rows, strict=True)]
    summary, motion_code = fn.reduce(outs, counted, options.singular_tol, options.residual_tol, options.trial_load)
    return reduced_capacity(summary, {"c_lo": c_lo, "c_hi": c_hi, "code": code, "side": side, "jump": jump,
                                      "tip": motion.tip}, motion_code, counted, options.trial_load, motion.t,
                            joint_names, kinds, details, end, reason)
