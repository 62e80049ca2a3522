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

Per set, `model.support.piece_rows` gives one row per contact (in the order right wheel, left wheel, the casters)
of the matrix that maps (W, Q_x, Q_y) to the loads of the set's contacts and to minus the extension loads of the
others, so the set holds where every row is >= 0. Those rows are numbers of the robot (its contact points and
stiffnesses): the tail of the model input `support` (`SupportSymbols.rows`).

Within a set the friction rows are affine in the load too (the friction pyramid, k = mu/√2): |F_R| <= k·N_R,
|F_L| <= k·N_L, and the no-slip force carried by either wheel alone, |F_lat| <= k·min(N_R, N_L). So each traction
column's admissible loads are a union of intervals, one per set; `Grip.intervals` reports, per column, the first of
its runs: from its smallest admissible load c_lo up to the first load beyond which it fails (the union's component
that holds c_lo, followed from set to set), which is certain to hold throughout.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from ..model.support import caster_sets

HOLD_TOL = 1e-12
"""A contact set holds while each of its rows is above −HOLD_TOL·W0 (W0 the weight without load): where a contact's
load passes zero two sets give the same loads, and rounding must not leave neither holding."""
JOIN_TOL = 1e-9
"""Two sets' intervals that meet within this fraction of the load (plus as much in absolute units of the trial load)
are one run: their common end is computed by two formulas, equal but for rounding."""


def _interval(value: ca.SX, per_load: ca.SX, scale: ca.SX, eps: float) -> tuple[ca.SX, ca.SX]:
    """[lo, hi] of C >= 0 with value + C·per_load >= 0 (lo > hi: none); a per_load within rounding of zero
    (eps·scale, `limits.LOAD_TORQUE_EPS`) does not feel the load."""
    loaded = ca.fabs(per_load) > eps * scale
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


@dataclass(frozen=True)
class Grip:
    """One point's traction columns (right wheel, left wheel, no-slip force) on the compliant support, from the
    contact sets' rows (`piece_rows`, flattened row by row: `SupportSymbols.rows`).

    w0, q0 : the weight (N) and moment (2, N·m, base frame, about G) without load; w1, q1 : per kg of load.
    forces : per column (value, per trial load) of the right and left wheels' longitudinal forces and the no-slip
    force, N. trial_load : kg, the unit of the load coefficient C. eps : a row's load coefficient below eps times
    its scale does not feel the load (`limits.LOAD_TORQUE_EPS`).
    """

    rows: ca.SX
    contacts: int
    mu: ca.SX
    w0: ca.SX
    q0: ca.SX
    w1: ca.SX
    q1: ca.SX
    trial_load: ca.SX
    forces: tuple[tuple[ca.SX, ca.SX], ...]
    eps: float

    @cached_property
    def _pieces(self) -> list[tuple[list[ca.SX], list[ca.SX], list[ca.SX]]]:
        """Per contact set, its rows' values without load, per trial load, and their scales."""
        b0 = [self.w0, self.q0[0], self.q0[1]]
        b1 = [self.w1 * self.trial_load, self.q1[0] * self.trial_load, self.q1[1] * self.trial_load]
        width = self.contacts * 3
        out = []
        for s in range(len(caster_sets(self.contacts))):
            coef = [[self.rows[s * width + 3 * i + c] for c in range(3)] for i in range(self.contacts)]
            out.append(([sum(c * b for c, b in zip(row, b0, strict=True)) for row in coef],
                        [sum(c * b for c, b in zip(row, b1, strict=True)) for row in coef],
                        [sum(ca.fabs(c * b) for c, b in zip(row, b1, strict=True)) for row in coef]))
        return out

    def _friction(self, column: int) -> list[tuple[int, int, ca.SX, ca.SX]]:
        """The column's friction rows: (wheel, sign, F, F per trial load) for k·N_wheel − sign·F >= 0."""
        f0, f1 = self.forces[column]
        wheels = (column,) if column < 2 else (0, 1)  # the no-slip force on either wheel alone
        return [(w, sign, f0, f1) for w in wheels for sign in (1, -1)]

    def intervals(self) -> list[tuple[ca.SX, ca.SX]]:
        """Per column its certain loads (c_lo, c_hi) in units of the trial load (lo > hi: none): the first run of
        the union over the contact sets of where the set holds and the column's friction rows hold."""
        k = self.mu / np.sqrt(2)
        tol = HOLD_TOL * self.w0  # a contact at zero load on the boundary of two sets: held by both despite rounding
        per_column: list[list[tuple[ca.SX, ca.SX]]] = [[], [], []]
        for v0, v1, sc in self._pieces:
            # the set is the solution: its loads and the others' extensions >= 0
            held = [_interval(v0[i] + tol, v1[i], sc[i], self.eps) for i in range(self.contacts)]
            for col in range(3):
                rows = [_interval(k * v0[w] - sign * f0, k * v1[w] - sign * f1, k * sc[w] + ca.fabs(f1), self.eps)
                        for w, sign, f0, f1 in self._friction(col)]
                per_column[col].append(_meet(held + rows))
        return [first_run(p) for p in per_column]

    def at_rest_of_load(self) -> tuple[list[ca.SX], ca.SX]:
        """Without load: per column the smallest friction slack min(k·N − |F|) over its rows, in units of W (−1
        where no contact set holds: the ZMP outside the polygon or a drive wheel off the ground), and the normal
        loads (contacts, N; 0 where no set holds)."""
        k = self.mu / np.sqrt(2)
        tol = HOLD_TOL * self.w0
        found = ca.SX(0)
        slack = [ca.SX(-1.0)] * 3
        loads = ca.SX.zeros(self.contacts)
        for s, (v0, _, _) in zip(caster_sets(self.contacts), self._pieces, strict=True):
            held = found == 0
            for v in v0:
                held = ca.logic_and(held, v >= -tol)
            for col in range(3):
                rows = [(k * v0[w] - sign * f0) / self.w0 for w, sign, f0, _ in self._friction(col)]
                worst = rows[0]
                for r in rows[1:]:
                    worst = ca.fmin(worst, r)
                slack[col] = ca.if_else(held, worst, slack[col])
            members = ca.vertcat(*[v0[i] if i in s else ca.SX(0) for i in range(self.contacts)])
            loads = ca.if_else(held, members, loads)
            found = ca.logic_or(found, held)
        return slack, loads
