"""The capacity pipeline in plain numpy: an independent implementation of the kinematics, rates, Newton–Euler
passes and capacity intervals, written from the equations and not from the CasADi model.

It is the benchmark's baseline and a cross-check of the symbolic model. Everything per grid point is vectorised
over the grid (arrays of shape (m, ...)); the trajectory resolution is the evaluator's scheme (two-step Hermite steps
with RK4 restarts, `Model.advance`; `Model.substeps(m)` steps per interval, the same time arithmetic), which is
sequential by nature and runs as a Python loop over the steps. J_a's derivative is written out by hand: the task
variables of every built-in redundancy family are linear in q, so only the tip rows and the no-slip row contribute
to Jdot_a·qdot.

`trajectory(structure, q0, t, p, waypoints, durations, trial_load, stall, no_load[, coefficients])` returns the
outputs of `Model.trajectory(m)` by name, each (rows, m).
"""

from __future__ import annotations

import math

import numpy as np

from ..chain.model import Structure
from ..chain.steps import JUMP_TOL, RESTART_RATIO, WINDOW_MARGIN, substeps
from ..errors import ParameterError
from ..limits.limits import AFTER, AT_END, AT_START, BEFORE, NO_SIDE, ON_JUMP, REST_AFTER, REST_BEFORE
from ..model.correction import PathCorrection
from ..model.redundancy import BasePosition, ElbowAndToolAngle, JointAngles, ToolAngle
from ..model.timelaw import TRAPEZOID_ACCEL_FRACTION
from ..pipeline.capacity import NO_FIT, OK, OVERSPEED


# ------------------------------------------------------------------------------------------ time law, reference
def profile(law: str, tau: np.ndarray, active: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s, ds/dtau, d²s/dtau² of the time law; s clipped to [0, 1] outside the segment, its rates those of the piece
    flagged in `active` (one flag array per piece: the trapezoid's accelerating, cruising, braking; one for the
    other laws), zero where none is (the caller decides ownership on the instants)."""
    x = np.clip(tau, 0.0, 1.0)
    if law == "linear":
        s, rates = x, [(np.ones_like(x), np.zeros_like(x))]
    elif law == "cubic":
        s, rates = 3 * x**2 - 2 * x**3, [(6 * x - 6 * x**2, 6 - 12 * x)]
    elif law == "quintic":
        s = 10 * x**3 - 15 * x**4 + 6 * x**5
        rates = [(30 * x**2 - 60 * x**3 + 30 * x**4, 60 * x - 180 * x**2 + 120 * x**3)]
    elif law == "trapezoid":
        a = TRAPEZOID_ACCEL_FRACTION
        v = 1.0 / (1.0 - a)
        rise, cruise = x < a, x <= 1 - a
        s = np.where(rise, v * x**2 / (2 * a), np.where(cruise, v * (x - a / 2), 1 - v * (1 - x) ** 2 / (2 * a)))
        one = np.ones_like(x)
        rates = [(v * x / a, v / a * one), (v * one, 0 * one), (v * (1 - x) / a, -v / a * one)]
    else:
        raise ParameterError(f"time_law '{law}' is unknown")
    ds, dds = np.zeros_like(x), np.zeros_like(x)
    for on, (r1, r2) in zip(active, rates, strict=True):
        ds, dds = np.where(on, r1, ds), np.where(on, r2, dds)
    return s, ds, dds


def edges(law: str, d: np.ndarray) -> list[list[float]]:
    """Per segment: its start, the law's knees, its end (the model's `segment_edges`, the same arithmetic)."""
    a = TRAPEZOID_ACCEL_FRACTION
    knees = (a, 1.0 - a) if law == "trapezoid" else ()
    out, start = [], 0.0
    for di in d:
        end = start + float(di)
        out.append([start, *[start + f * float(di) for f in knees], end])
        start = end
    return out


def owners(law: str, t: np.ndarray, d: np.ndarray, side: str = "after") -> list[list[np.ndarray]]:
    """Per segment and piece, where it owns the instants t: [start, end) on the side "after" (the path's last
    piece [start, T]), (start, end] on the side "before", each edge widened by JUMP_TOL·T against rounding."""
    e = edges(law, d)
    tol = JUMP_TOL * e[-1][-1]
    out = []
    for i, seg in enumerate(e):
        row = []
        for j, (lo, hi) in enumerate(zip(seg[:-1], seg[1:], strict=True)):
            if side == "before":
                row.append((t > lo + tol) & (t <= hi + tol))
            elif i == len(e) - 1 and j == len(seg) - 2:
                row.append((t >= lo - tol) & (t <= hi + tol))
            else:
                row.append((t >= lo - tol) & (t < hi - tol))
        out.append(row)
    return out


def on_jump(law: str, t: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Where t lies on an interior waypoint or knee, up to JUMP_TOL·T (the model's `jumps_expr`)."""
    e = edges(law, d)
    inner = [b for seg in e for b in seg[1:-1]] + [seg[0] for seg in e[1:]]
    tol = JUMP_TOL * e[-1][-1]
    return np.any([np.abs(t - b) <= tol for b in inner], axis=0) if inner else np.zeros(t.shape, bool)


def sides(law: str, t: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Each point's second side (the model's `sides_expr`): AT_START at t = 0, AT_END at T (the robot at rest
    outside the path), ON_JUMP on an interior jump, NO_SIDE elsewhere; each up to JUMP_TOL·T."""
    total = edges(law, d)[-1][-1]
    tol = JUMP_TOL * total
    return np.where(np.abs(t) <= tol, AT_START, np.where(np.abs(t - total) <= tol, AT_END,
                                                         np.where(on_jump(law, t, d), ON_JUMP, NO_SIDE)))


def _rates(law: str, tau: float, piece: int | None) -> tuple[float, float]:
    """ds/dtau and d²s/dtau² of `profile` at one scalar tau on the given piece (None: not owned; the integrator's
    hot path)."""
    if piece is None:
        return 0.0, 0.0
    tau = min(max(tau, 0.0), 1.0)
    if law == "linear":
        return 1.0, 0.0
    if law == "cubic":
        return 6 * tau - 6 * tau**2, 6 - 12 * tau
    if law == "quintic":
        return 30 * tau**2 - 60 * tau**3 + 30 * tau**4, 60 * tau - 180 * tau**2 + 120 * tau**3
    a = TRAPEZOID_ACCEL_FRACTION
    v = 1.0 / (1.0 - a)
    return ((v * tau / a, v / a), (v, 0.0), (v * (1 - tau) / a, -v / a))[piece]


def breakpoints(law: str, d: np.ndarray) -> np.ndarray:
    """Where the reference's acceleration jumps: every segment start, the trapezoid's knees, the path's end."""
    e = edges(law, d)
    return np.array([b for seg in e for b in seg[:-1]] + [e[-1][-1]])


def reference(law: str, t: np.ndarray, w: np.ndarray, d: np.ndarray, correction: PathCorrection | None = None,
              c: np.ndarray | None = None, side: str = "after") -> tuple[np.ndarray, ...]:
    """X, Xdot, Xddot, each (m, nx), on straight segments between the columns of w with durations d, plus the path
    correction of the redundancy variables (coefficients c, r x K) if there is one; at a jump the one-sided limits
    of `side` ("after" or "before", see `owners`)."""
    t = np.asarray(t, dtype=float).ravel()
    x = np.repeat(w[None, :, 0], t.size, axis=0)
    xd = np.zeros_like(x)
    xdd = np.zeros_like(x)
    e = edges(law, d)
    for i, own in enumerate(owners(law, t, d, side)):
        s, ds, dds = profile(law, (t - e[i][0]) / d[i], own)
        delta = w[:, i + 1] - w[:, i]
        x = x + s[:, None] * delta
        xd = xd + (ds / d[i])[:, None] * delta
        xdd = xdd + (dds / d[i] ** 2)[:, None] * delta
    start = e[-1][-1]
    if correction is not None:
        if c is None:
            raise ParameterError("this structure has a path correction: give its coefficients")
        for full, offset in zip((x, xd, xdd), correction_offsets(correction, t, start, c), strict=True):
            full[:, 2:] += offset
    return x, xd, xdd


def bspline(tau: np.ndarray, count: int, degree: int = 3) -> list[np.ndarray]:
    """Values, first and second derivatives, each (len(tau), count), of the `count` clamped uniform B-splines of
    `degree` on [0, 1]: Cox–de Boor for the values, the derivative recursion
    B'_{i,p} = p (B_{i,p−1} / (t_{i+p} − t_i) − B_{i+1,p−1} / (t_{i+p+1} − t_{i+1})) for the rates."""
    inner = count - degree - 1
    knots = np.r_[np.zeros(degree + 1), (np.arange(inner) + 1) / (inner + 1), np.ones(degree + 1)]
    tau = np.asarray(tau, dtype=float).ravel()
    last = len(knots) - degree - 2  # the interval that also holds tau = 1
    levels = [np.column_stack([((tau >= lo) & ((tau <= hi) if i == last else (tau < hi))) & (hi > lo)
                               for i, (lo, hi) in enumerate(zip(knots[:-1], knots[1:], strict=True))]).astype(float)]
    for p in range(1, degree + 1):
        prev, cur = levels[-1], np.zeros((tau.size, len(knots) - p - 1))
        for i in range(cur.shape[1]):
            if knots[i + p] > knots[i]:
                cur[:, i] += (tau - knots[i]) / (knots[i + p] - knots[i]) * prev[:, i]
            if knots[i + p + 1] > knots[i + 1]:
                cur[:, i] += (knots[i + p + 1] - tau) / (knots[i + p + 1] - knots[i + 1]) * prev[:, i + 1]
        levels.append(cur)

    def rate(p: int, r: int) -> np.ndarray:  # r-th derivative of the degree-p basis
        if r == 0:
            return levels[p]
        lower, out = rate(p - 1, r - 1), np.zeros((tau.size, len(knots) - p - 1))
        for i in range(out.shape[1]):
            if knots[i + p] > knots[i]:
                out[:, i] += p * lower[:, i] / (knots[i + p] - knots[i])
            if knots[i + p + 1] > knots[i + 1]:
                out[:, i] -= p * lower[:, i + 1] / (knots[i + p + 1] - knots[i + 1])
        return out

    return [rate(degree, r) for r in range(3)]


def correction_offsets(correction: PathCorrection, t: np.ndarray, total: float, c: np.ndarray
                       ) -> tuple[np.ndarray, ...]:
    """The path correction of the redundancy variables and its two rates, each (m, r), for coefficients c (r, K).

    Shapes as documented in `correction.py`: with a free end the clamped cubic basis of K + 3 functions without
    its first two and with its last two summed; with a fixed end that of K + 4 without the first and last two; a
    free start puts the basis' first two, summed, in front (one coefficient more).
    Before t = 0 and after T the shapes are those at the path's ends."""
    k = correction.coefficients
    tau = np.clip(np.asarray(t, dtype=float).ravel() / total, 0.0, 1.0)
    count = k + (3 if correction.free_end else 4)
    shapes = []
    for b in bspline(tau, count):
        parts = [b[:, 2:-2]]
        if correction.free_end:
            parts.append(b[:, -2:-1] + b[:, -1:])
        if correction.free_start:
            parts.insert(0, b[:, 0:1] + b[:, 1:2])
        shapes.append(np.column_stack(parts))
    return shapes[0] @ c.T, shapes[1] @ c.T / total, shapes[2] @ c.T / total**2


def correction_knots(correction: PathCorrection, total: float) -> np.ndarray:
    """Interior knot instants of the correction's basis (its third derivative jumps there)."""
    inner = correction.coefficients + (3 if correction.free_end else 4) - 4
    return (np.arange(inner) + 1) / (inner + 1) * total


# ------------------------------------------------------------------------------------------ kinematics
class Kinematics:
    """The mechanism's geometry for a batch of configurations q (m, 3+n) and the parameter vector p."""

    def __init__(self, structure: Structure, p: np.ndarray) -> None:
        self.n = structure.n
        self.nq = self.n + 3
        self.structure = structure
        p = np.asarray(p, dtype=float).ravel()
        self.l0, self.m_base, self.i_base, self.radius, self.half_track, self.m_ee = p[:6]
        link = p[6:].reshape(self.n, 4)
        self.length, self.mass, self.com, self.inertia = link.T
        self._task_rows = self._redundancy_rows()

    def _redundancy_rows(self) -> list[tuple[np.ndarray, float]]:
        """(row, offset) per redundancy variable: X_z = row·q + offset (all built-in families are linear in q)."""
        n, rows = self.n, []
        for c in self.structure.redundancy.constraints:
            if isinstance(c, BasePosition):
                rows += [(np.eye(self.nq)[0], 0.0), (np.eye(self.nq)[1], 0.0)]
            elif isinstance(c, ElbowAndToolAngle):
                rows.append((np.r_[0.0, 0.0, np.ones(n + 1)], 0.0))
                rows += [(-np.eye(self.nq)[2 + i], math.pi) for i in range(2, n + 1)]
            elif isinstance(c, ToolAngle):
                rows.append((np.r_[0.0, 0.0, np.ones(n + 1)], 0.0))
            elif isinstance(c, JointAngles):
                rows += [(np.eye(self.nq)[2 + j], 0.0) for j in c.joints]
            else:
                raise ParameterError(f"the numpy pipeline supports the built-in redundancy families only, not "
                                     f"'{c.name}'")
        return rows

    def angles(self, q: np.ndarray) -> np.ndarray:
        """(m, n) absolute link angles phi_i = theta0 + ... + theta_i."""
        return np.cumsum(q[:, 2:], axis=1)[:, 1:]

    def tip(self, q: np.ndarray) -> np.ndarray:
        phi = self.angles(q)
        return q[:, 0:2] + np.stack([np.cos(phi) @ self.length, np.sin(phi) @ self.length], axis=1)

    def task(self, q: np.ndarray) -> np.ndarray:
        """h(q) = (tip, X_z), (m, nx)."""
        z = [q @ row + off for row, off in self._task_rows]
        return np.column_stack([self.tip(q), *z])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_a (m, nq, nq): tip rows, redundancy rows, the no-slip row (eqs 5, A-4)."""
        m, n = q.shape[0], self.n
        phi = self.angles(q)
        ls, lc = self.length * np.sin(phi), self.length * np.cos(phi)
        # d tip / d theta_j = sum over links i >= j of l_i (−sin phi_i, cos phi_i); theta0 moves every link
        tail_s = np.cumsum(ls[:, ::-1], axis=1)[:, ::-1]
        tail_c = np.cumsum(lc[:, ::-1], axis=1)[:, ::-1]
        ja = np.zeros((m, self.nq, self.nq))
        ja[:, 0, 0] = 1.0
        ja[:, 1, 1] = 1.0
        ja[:, 0, 2] = -tail_s[:, 0]
        ja[:, 1, 2] = tail_c[:, 0]
        ja[:, 0, 3:] = -tail_s
        ja[:, 1, 3:] = tail_c
        for r, (row, _) in enumerate(self._task_rows):
            ja[:, 2 + r, :] = row
        th0 = q[:, 2]
        ja[:, -1, 0] = -np.sin(th0)
        ja[:, -1, 1] = np.cos(th0)
        ja[:, -1, 2] = -self.l0
        assert n + 3 == 2 + len(self._task_rows) + 1
        return ja

    def jdot_qdot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Jdot_a·qdot (m, nq): the tip's centripetal terms and the no-slip row's; the redundancy rows are linear."""
        phi = self.angles(q)
        omega = np.cumsum(qd[:, 2:], axis=1)[:, 1:]
        w2l = omega**2 * self.length
        out = np.zeros_like(q)
        out[:, 0] = -np.sum(w2l * np.cos(phi), axis=1)
        out[:, 1] = -np.sum(w2l * np.sin(phi), axis=1)
        th0, w0 = q[:, 2], qd[:, 2]
        out[:, -1] = -w0 * (np.cos(th0) * qd[:, 0] + np.sin(th0) * qd[:, 1])
        return out


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.solve(a, b[..., None])[..., 0]


def _unit(a: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _normal(a: np.ndarray) -> np.ndarray:
    return np.stack([-np.sin(a), np.cos(a)], axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


# ------------------------------------------------------------------------------------------ dynamics
def newton_euler(kin: Kinematics, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tip_mass: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tau (m, n+2): arm joints then wheels, lateral force (m,), wheel speeds (m, 2)) (eqs 10–14, base NE)."""
    n = kin.n
    phi = kin.angles(q)
    omega, alpha = qd[:, 2].copy(), qdd[:, 2].copy()
    a_joint = qdd[:, 0:2].copy()
    a_com, alphas = [], []
    for i in range(n):
        omega = omega + qd[:, 3 + i]
        alpha = alpha + qdd[:, 3 + i]
        rel = alpha[:, None] * _normal(phi[:, i]) - (omega**2)[:, None] * _unit(phi[:, i])
        a_com.append(a_joint + kin.com[i] * rel)
        a_joint = a_joint + kin.length[i] * rel
        alphas.append(alpha)
    f = tip_mass * a_joint
    moment = np.zeros(q.shape[0])
    tau = np.zeros((q.shape[0], n + 2))
    for i in reversed(range(n)):
        e = _unit(phi[:, i])
        force = kin.mass[i] * a_com[i]
        moment = moment + kin.inertia[i] * alphas[i] + _cross(kin.com[i] * e, force) + _cross(kin.length[i] * e, f)
        f = f + force
        tau[:, i] = moment
    th0 = q[:, 2]
    e, nrm = _unit(th0), _normal(th0)
    w0, a0 = qd[:, 2], qdd[:, 2]
    a_centre = qdd[:, 0:2] - kin.l0 * (a0[:, None] * nrm - (w0**2)[:, None] * e)
    push = kin.m_base * a_centre + f
    total = np.sum(e * push, axis=1)
    lateral = np.sum(nrm * push, axis=1)
    turning = (kin.i_base * a0 + moment + _cross(kin.l0 * e, f)) / kin.half_track
    tau[:, n] = kin.radius * (total + turning) / 2
    tau[:, n + 1] = kin.radius * (total - turning) / 2
    v = np.sum(e * qd[:, 0:2], axis=1)
    speeds = np.stack([v + kin.half_track * w0, v - kin.half_track * w0], axis=1) / kin.radius
    return tau, lateral, speeds


# ------------------------------------------------------------------------------------------ capacity
def intervals(tau_nl: np.ndarray, tau_l: np.ndarray, speed: np.ndarray, stall: np.ndarray, no_load: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """c_lo, c_hi, code per (point, joint) (eqs 16–22), as `limits.LimitSet.intervals` computes the motors' columns
    (written again here, independently: this module is the cross-check)."""
    upper = stall - stall / no_load * speed
    lower = -stall - stall / no_load * speed
    inside = (tau_nl >= lower) & (tau_nl <= upper)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (upper - tau_nl) / tau_l
        b = (lower - tau_nl) / tau_l
    pos, neg = tau_l > 0, tau_l < 0
    hi = np.where(pos, a, np.where(neg, b, np.where(inside, np.inf, -np.inf)))
    lo = np.fmax(np.where(pos, b, np.where(neg, a, np.where(inside, 0.0, np.inf))), 0.0)
    code = np.where(np.abs(speed) > no_load, OVERSPEED, np.where(lo > hi, NO_FIT, OK))
    bad = code > 0
    return np.where(bad, np.inf, lo), np.where(bad, 0.0, hi), code.astype(float)


def intersect(lo_a: np.ndarray, hi_a: np.ndarray, code_a: np.ndarray, side_a: np.ndarray, lo_b: np.ndarray,
              hi_b: np.ndarray, code_b: np.ndarray, side_b: float) -> tuple[np.ndarray, ...]:
    """A point's intervals and its other side's intersected: c_lo, c_hi, code, side (as `limits.intersect_function`:
    side_b where the other side decided)."""
    bad_a, bad_b = code_a != OK, code_b != OK
    lo, hi = np.fmax(lo_a, lo_b), np.fmin(hi_a, hi_b)
    code = np.where(bad_a, code_a, np.where(bad_b, code_b, np.where(lo > hi, NO_FIT, OK)))
    bad = code != OK
    other = np.where(bad_a, False, np.where(bad_b, True, hi_b < hi_a))
    return np.where(bad, np.inf, lo), np.where(bad, 0.0, hi), code.astype(float), np.where(other, side_b, side_a)


# ------------------------------------------------------------------------------------------ the pipeline
def integrate(kin: Kinematics, law: str, q0: np.ndarray, t: np.ndarray, w: np.ndarray, d: np.ndarray,
              correction: PathCorrection | None = None, c: np.ndarray | None = None) -> np.ndarray:
    """q on the grid (m, nq) from qdot = J_a⁻¹ [Xdot; 0] (eq 8), `substeps(m, segments)` steps per interval; where
    the grid stops short of T, also q(T) (m + 1 rows), by one more interval of as many steps.

    Each step is the two-step Hermite step: the cubic through (qdot, qddot) at the previous and the current step
    point, integrated over the next step, with qddot from eq 9. Where there is no previous point, the step size
    changes by more than 2x, or an acceleration jump of the reference (or a path correction's knot) lies in
    [t − dt_prev, t + dt), it is one classical RK4 step instead.
    """
    m = t.size
    S = substeps(m, d.size)
    L = kin.length
    ja = kin.jacobian(np.asarray(q0, dtype=float)[None, :])[0]  # the constant rows stay; the rest is refreshed
    rhs = np.zeros(kin.nq)
    deltas = [(w[:, i + 1] - w[:, i]) / d[i] for i in range(d.size)]
    e = edges(law, d)
    total = e[-1][-1]
    tol = JUMP_TOL * total
    jumps = breakpoints(law, d)
    if correction is not None:
        jumps = np.concatenate([jumps, correction_knots(correction, total)])

    def refresh(q: np.ndarray) -> None:
        # scalar version of `Kinematics.jacobian`: one point per call, so no batching overhead
        phi = np.cumsum(q[2:])[1:]
        tail_s = np.cumsum((L * np.sin(phi))[::-1])[::-1]
        tail_c = np.cumsum((L * np.cos(phi))[::-1])[::-1]
        ja[0, 2], ja[1, 2] = -tail_s[0], tail_c[0]
        ja[0, 3:], ja[1, 3:] = -tail_s, tail_c
        ja[-1, 0], ja[-1, 1] = -math.sin(q[2]), math.cos(q[2])

    def piece(i: int, ti: float, side: str) -> int | None:
        seg = e[i]
        for j in range(len(seg) - 1):
            lo, hi = seg[j], seg[j + 1]
            if side == "before":
                owns = lo + tol < ti <= hi + tol
            elif i == d.size - 1 and j == len(seg) - 2:
                owns = lo - tol <= ti <= hi + tol
            else:
                owns = lo - tol <= ti < hi - tol
            if owns:
                return j
        return None

    def task_rates(ti: float, side: str = "after") -> tuple[np.ndarray, np.ndarray]:
        xd, xdd = np.zeros(kin.nq - 1), np.zeros(kin.nq - 1)
        for i in range(d.size):
            ds, dds = _rates(law, (ti - e[i][0]) / d[i], piece(i, ti, side))
            xd += ds * deltas[i]
            xdd += dds / d[i] * deltas[i]
        if correction is not None:
            _, zd, zdd = correction_offsets(correction, np.array([ti]), total, c)
            xd[2:] += zd[0]
            xdd[2:] += zdd[0]
        return xd, xdd

    def f(q: np.ndarray, ti: float, side: str = "after") -> np.ndarray:
        refresh(q)
        rhs[:-1] = task_rates(ti, side)[0]
        return np.linalg.solve(ja, rhs)

    def fg(q: np.ndarray, ti: float) -> tuple[np.ndarray, np.ndarray]:
        refresh(q)
        xd, xdd = task_rates(ti)
        qd = np.linalg.solve(ja, np.r_[xd, 0.0])
        qdd = np.linalg.solve(ja, np.r_[xdd, 0.0] - kin.jdot_qdot(q[None, :], qd[None, :])[0])
        return qd, qdd

    def rk4(q: np.ndarray, ti: float, h: float, k1: np.ndarray | None = None) -> np.ndarray:
        k1 = f(q, ti) if k1 is None else k1
        k2 = f(q + h / 2 * k1, ti + h / 2)
        k3 = f(q + h / 2 * k2, ti + h / 2)
        k4 = f(q + h * k3, ti + h, "before")
        return q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    qs = np.empty((m + 1, kin.nq))
    q = np.asarray(q0, dtype=float).copy()
    qs[0] = q
    fp = gp = np.zeros(kin.nq)
    dtp, history = 0.0, False
    # the grid's intervals, then (where the grid stops short of T) one more to T: the end pose of the rest after it
    tail = bool(t[-1] < total - tol)
    for k in range(m - 1 + tail):
        t0, t1 = float(t[k]), float(t[k + 1]) if k + 1 < m else total
        dt = (t1 - t0) / S
        for i in range(S):
            ti = t0 + i * dt
            qd, qdd = fg(q, ti)
            smooth = history and 0 < dt <= RESTART_RATIO * dtp and 0 < dtp <= RESTART_RATIO * dt
            # the window [t − dt_prev, t + dt), a margin of a step further back and short of its end: against the
            # rounding of the step times, a breakpoint on the previous step point counts, one on the next not
            window = (jumps >= ti - dtp * (1 + WINDOW_MARGIN)) & (jumps < ti + dt * (1 - WINDOW_MARGIN))
            smooth = smooth and not np.any(window)
            if smooth:
                rho = dt / dtp
                q = (q + dt * (qd + (rho**2 + rho**3 / 2) * (fp - qd))
                     + dt**2 * ((rho / 3 + rho**2 / 4) * gp + (0.5 + 2 * rho / 3 + rho**2 / 4) * qdd))
            else:  # RK4, split at a breakpoint strictly inside the step; each last stage from the left
                inside = jumps[(jumps > ti + dt * WINDOW_MARGIN) & (jumps < ti + dt * (1 - WINDOW_MARGIN))]
                if inside.size:
                    cut = float(inside.min())
                    q = rk4(rk4(q, ti, cut - ti, qd), cut, ti + dt - cut)
                else:
                    q = rk4(q, ti, dt, qd)
            fp, gp, dtp, history = qd, qdd, dt, True
        qs[k + 1] = q
    return qs if tail else qs[:m]


def points(kin: Kinematics, law: str, q: np.ndarray, t: np.ndarray, w: np.ndarray, d: np.ndarray,
           trial_load: float, stall: np.ndarray, no_load: np.ndarray, correction: PathCorrection | None = None,
           c: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Everything per grid point from the configurations q (m, nq), vectorised over the grid; (m, rows) arrays."""
    m = q.shape[0]
    x, xd, xdd = reference(law, t, w, d, correction, c)
    zero = np.zeros((m, 1))
    ja = kin.jacobian(q)
    qdot = _solve(ja, np.hstack([xd, zero]))
    qddot = _solve(ja, np.hstack([xdd, zero]) - kin.jdot_qdot(q, qdot))
    det = np.linalg.det(ja)
    ratio = np.abs(det) / np.prod(np.linalg.norm(ja, axis=2), axis=1)
    residual = np.max(np.abs(kin.task(q) - x), axis=1)
    tau_nl, lat_nl, wheel = newton_euler(kin, q, qdot, qddot, kin.m_ee)
    tau_all, lat_all, _ = newton_euler(kin, q, qdot, qddot, kin.m_ee + trial_load)
    tau_l = tau_all - tau_nl
    speeds = np.hstack([qdot[:, 3:], wheel])
    c_lo, c_hi, code = intervals(tau_nl, tau_l, speeds, stall, no_load)
    flag = sides(law, np.asarray(t, dtype=float).ravel(), d)
    side = np.where(flag == ON_JUMP, float(AFTER), 0.0)[:, None] * np.ones_like(c_lo)
    k = np.flatnonzero(flag == ON_JUMP)
    if k.size:  # the points on an acceleration jump: the limits from the other side too, intersected
        _, xd_b, xdd_b = reference(law, np.asarray(t, dtype=float).ravel()[k], w, d, correction, c, side="before")
        qdot_b = _solve(ja[k], np.hstack([xd_b, zero[k]]))
        qddot_b = _solve(ja[k], np.hstack([xdd_b, zero[k]]) - kin.jdot_qdot(q[k], qdot_b))
        lo_b, hi_b, code_b = _limits_at(kin, q[k], qdot_b, qddot_b, trial_load, stall, no_load)
        c_lo[k], c_hi[k], code[k], side[k] = intersect(c_lo[k], c_hi[k], code[k], side[k], lo_b, hi_b, code_b, BEFORE)
    for end, code_b_side in ((AT_START, REST_BEFORE), (AT_END, REST_AFTER)):
        k = np.flatnonzero(flag == end)
        if k.size:  # the robot at rest in this pose before the start or after the end: every rate zero
            rest = np.zeros((k.size, kin.nq))
            lo_b, hi_b, code_b = _limits_at(kin, q[k], rest, rest, trial_load, stall, no_load)
            c_lo[k], c_hi[k], code[k], side[k] = intersect(c_lo[k], c_hi[k], code[k], side[k], lo_b, hi_b, code_b,
                                                           code_b_side)
    return dict(q=q, qdot=qdot, qddot=qddot, det=det[:, None], det_ratio=ratio[:, None],
                residual=residual[:, None], tau_nl=tau_nl, tau_l=tau_l, lateral_nl=lat_nl[:, None],
                lateral_l=(lat_all - lat_nl)[:, None], speeds=speeds, tip=kin.tip(q), c_lo=c_lo, c_hi=c_hi,
                code=code, jump=flag[:, None].astype(float), side=side)


def _limits_at(kin: Kinematics, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray, trial_load: float,
               stall: np.ndarray, no_load: np.ndarray) -> tuple[np.ndarray, ...]:
    """c_lo, c_hi, code at the poses q with the rates qdot, qddot (another side of the points)."""
    nl, _, wheel = newton_euler(kin, q, qdot, qddot, kin.m_ee)
    loaded, _, _ = newton_euler(kin, q, qdot, qddot, kin.m_ee + trial_load)
    return intervals(nl, loaded - nl, np.hstack([qdot[:, 3:], wheel]), stall, no_load)


def trajectory(structure: Structure, q0: np.ndarray, t: np.ndarray, p: np.ndarray, waypoints: np.ndarray,
               durations: np.ndarray, trial_load: float, stall: np.ndarray, no_load: np.ndarray,
               coefficients: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The outputs of `Model.trajectory(m)` by name, each (rows, m) like the CasADi Function's; `coefficients`
    (r x K) are those of the structure's path correction, if it has one."""
    kin = Kinematics(structure, p)
    t = np.asarray(t, dtype=float).ravel()
    w = np.asarray(waypoints, dtype=float).reshape(kin.n + 2, structure.segments + 1, order="F")
    d = np.asarray(durations, dtype=float).ravel()
    stall = np.asarray(stall, dtype=float).ravel()
    no_load = np.asarray(no_load, dtype=float).ravel()
    corr = structure.correction
    c = None
    if corr is not None:
        if coefficients is None:
            raise ParameterError("this structure has a path correction: give its coefficients")
        c = np.asarray(coefficients, dtype=float).reshape(kin.n, corr.count, order="F")
    q = integrate(kin, structure.time_law, np.asarray(q0, dtype=float).ravel(), t, w, d, corr, c)
    out = points(kin, structure.time_law, q[:t.size], t, w, d, float(trial_load), stall, no_load, corr, c)
    if q.shape[0] > t.size:  # the rest after the end, in q(T): intersected into the last point
        rest = np.zeros((1, kin.nq))
        lo_b, hi_b, code_b = _limits_at(kin, q[-1:], rest, rest, float(trial_load), stall, no_load)
        k = slice(t.size - 1, t.size)
        out["c_lo"][k], out["c_hi"][k], out["code"][k], out["side"][k] = intersect(
            out["c_lo"][k], out["c_hi"][k], out["code"][k], out["side"][k], lo_b, hi_b, code_b, REST_AFTER)
    return {k: np.ascontiguousarray(v.T) for k, v in out.items()}
