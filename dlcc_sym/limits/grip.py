"""The drive wheels' grip on a compliant support: the normal loads of a rigid base on vertical springs with lift-off,
piecewise affine in the load, and the part of the admissible loads that is certain (docs/design.md, "Tip-over and
traction").

The normal loads N minimise the springs' elastic energy Σ N_i²/(2 k_i) subject to equilibrium (Σ N_i = W,
Σ N_i r_i = Q, base frame, about G) and N >= 0. On a *contact set* S (the contacts that bear) the optimality
conditions are linear: N_i = k_i a_i·λ for i in S, λ = M_S⁻¹ (W, Q), M_S = Σ_S k_i a_i a_iᵀ, a_i = (1, x_i, y_i),
and the set is the solution exactly where every N_i >= 0 (i in S) and every other contact's spring is extended,
k_j a_j·λ <= 0 (j not in S). W and Q are affine in the load, so on each set the loads are affine in it and the
set's loads form an interval. Every set here holds both drive wheels (a drive wheel off the ground gives no grip)
and at least one caster; a set whose contacts lie on one line is never the solution (a set with one more contact
at zero load is, docs/design.md) and is given rows that never hold.

Per set, `piece_rows` gives one row per contact (in the order right wheel, left wheel, the casters) of the matrix
that maps (W, Q_x, Q_y) to the loads of the set's contacts and to minus the extension loads of the others, so the set
holds where every row is >= 0. Those rows are numbers of the robot (its contact points and stiffnesses): a model
input, `contacts`.

Within a set the friction rows are affine in the load too (the friction pyramid, k = mu/√2): |F_R| <= k·N_R,
|F_L| <= k·N_L, and the no-slip force carried by either wheel alone, |F_lat| <= k·min(N_R, N_L). So each traction
column's admissible loads are a union of intervals, one per set; `grip_intervals` reports, per column, the first of
its runs: from its smallest admissible load c_lo up to the first load beyond which it fails (the union's component
that holds c_lo, followed from set to set), which is certain to hold throughout.
"""

from __future__ import annotations

from itertools import combinations

import casadi as ca
import numpy as np

from .limits import LOAD_TORQUE_EPS

COLLINEAR_TOL = 1e-9
"""A contact set whose every triangle has an area below this fraction of the support's squared size lies on one line
(its equilibrium does not fix the loads): it is never taken as the solution."""
JOIN_TOL = 1e-9
"""Two sets' intervals that meet within this fraction of the load (plus as much in absolute units of the trial load)
are one run: their common end is computed by two formulas, equal but for rounding."""


def caster_sets(contacts: int) -> tuple[tuple[int, ...], ...]:
    """The contact sets, each the two drive wheels (0, 1) and a nonempty set of the casters 2..contacts−1, in the
    order of their bit masks."""
    casters = range(2, contacts)
    return tuple((0, 1, *(c for c in casters if mask >> (c - 2) & 1)) for mask in range(1, 2 ** (contacts - 2)))


def contacts_size(contacts: int) -> int:
    """The length of the model input `contacts` for a support of `contacts` points (`piece_rows`)."""
    return len(caster_sets(contacts)) * contacts * 3


def piece_rows(points: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """(sets, contacts, 3) rows per contact set (`caster_sets`), points (contacts, 2) in the order right wheel, left
    wheel, casters (m, base frame), stiffness (contacts,) any common unit (only ratios matter): row i maps (W, Q_x,
    Q_y) to contact i's load where it is in the set, and to minus its extension load k_i a_i·λ where it is not."""
    pts = np.asarray(points, float)
    k = np.asarray(stiffness, float)
    p = len(pts)
    a = np.column_stack([np.ones(p), pts])
    size = max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]))
    out = []
    for s in caster_sets(p):
        idx = list(s)
        area = max(abs(np.linalg.det(a[list(t)])) for t in combinations(idx, 3))
        if area <= COLLINEAR_TOL * size**2:
            out.append(np.tile([-1.0, 0.0, 0.0], (p, 1)))  # −W >= 0: never
            continue
        m = a[idx].T @ (k[idx, None] * a[idx])
        rows = k[:, None] * (a @ np.linalg.inv(m))  # k_i a_iᵀ M⁻¹: the load or the extension load
        sign = np.where(np.isin(np.arange(p), idx), 1.0, -1.0)
        out.append(sign[:, None] * rows)
    return np.asarray(out)


def _interval(value: ca.SX, per_load: ca.SX, scale: ca.SX) -> tuple[ca.SX, ca.SX]:
    """[lo, hi] of C >= 0 with value + C·per_load >= 0 (lo > hi: none); a per_load within rounding of zero
    (LOAD_TORQUE_EPS·scale) does not feel the load."""
    loaded = ca.fabs(per_load) > LOAD_TORQUE_EPS * scale
    end = -value / per_load
    hi = ca.if_else(loaded, ca.if_else(per_load < 0, end, ca.inf), ca.if_else(value >= 0, ca.inf, -ca.inf))
    lo = ca.if_else(loaded, ca.if_else(per_load > 0, ca.fmax(end, 0), 0), 0)
    return lo, hi


def _meet(rows: list[tuple[ca.SX, ca.SX]]) -> tuple[ca.SX, ca.SX]:
    lo, hi = rows[0]
    for a, b in rows[1:]:
        lo, hi = ca.fmax(lo, a), ca.fmin(hi, b)
    return lo, hi


def first_run(pieces: list[tuple[ca.SX, ca.SX]]) -> tuple[ca.SX, ca.SX]:
    """(c_lo, c_hi) of the union of the intervals `pieces` ((lo, hi), lo > hi: empty): its smallest point and the
    end of the run of overlapping (or meeting, JOIN_TOL) intervals that holds it; (inf, −inf) when all are empty.
    Branch-free: every sweep over the pieces extends the run by at least one piece, so as many sweeps as pieces
    reach its end."""
    lo = ca.SX(ca.inf)
    for a, b in pieces:
        lo = ca.if_else(a <= b, ca.fmin(lo, a), lo)
    end = lo
    for _ in range(len(pieces)):
        for a, b in pieces:
            reach = ca.logic_and(a <= b, a <= end + JOIN_TOL * (1 + ca.fabs(end)))
            end = ca.if_else(ca.logic_and(reach, b > end), b, end)
    return lo, ca.if_else(lo == ca.inf, -ca.inf, end)


def grip_intervals(rows: ca.SX, contacts: int, mu: ca.SX, w0: ca.SX, q0: ca.SX, w1: ca.SX, q1: ca.SX,
                   trial_load: ca.SX, forces: list[tuple[ca.SX, ca.SX]]) -> tuple[list[ca.SX], list[ca.SX]]:
    """Per traction column (right, left, lateral) its (c_lo, c_hi) in units of the trial load (lo > hi: none).

    rows : the input `contacts` (`piece_rows`, flattened row by row). w0, q0 : the weight (N) and moment (2, N·m,
    base frame, about G) without load; w1, q1 : per kg of load. forces : per column (value, per trial load) of the
    right and left wheels' longitudinal forces and the no-slip force, N."""
    k = mu / np.sqrt(2)
    b0 = [w0, q0[0], q0[1]]
    b1 = [w1 * trial_load, q1[0] * trial_load, q1[1] * trial_load]
    (fr0, fr1), (fl0, fl1), (ft0, ft1) = forces
    per_column: list[list[tuple[ca.SX, ca.SX]]] = [[], [], []]
    width = contacts * 3
    for s in range(len(caster_sets(contacts))):
        coef = [[rows[s * width + 3 * i + c] for c in range(3)] for i in range(contacts)]
        v0 = [sum(c * b for c, b in zip(row, b0, strict=True)) for row in coef]
        v1 = [sum(c * b for c, b in zip(row, b1, strict=True)) for row in coef]
        sc = [sum(ca.fabs(c * b) for c, b in zip(row, b1, strict=True)) for row in coef]
        held = [_interval(v0[i], v1[i], sc[i]) for i in range(contacts)]  # the set is the solution

        def friction(i: int, f0: ca.SX, f1: ca.SX, v0=v0, v1=v1, sc=sc) -> list[tuple[ca.SX, ca.SX]]:  # noqa: ANN001
            # k·N_i − F >= 0 and k·N_i + F >= 0
            return [_interval(k * v0[i] - sign * f0, k * v1[i] - sign * f1, k * sc[i] + ca.fabs(f1))
                    for sign in (1, -1)]

        per_column[0].append(_meet(held + friction(0, fr0, fr1)))
        per_column[1].append(_meet(held + friction(1, fl0, fl1)))
        per_column[2].append(_meet(held + friction(0, ft0, ft1) + friction(1, ft0, ft1)))
    lo, hi = zip(*(first_run(p) for p in per_column), strict=True)
    return list(lo), list(hi)

