"""A fixed end (`--fixed-end`) that no resolution can reach regular, found before the NLP is built.

With a fixed end the whole task vector X(T) — the end effector and the redundancy variables — is fixed, and the
robot ends at rest. The base heading at t = T is not: the no-slip constraint is non-holonomic, so the heading is
the integral of the motion and every correction changes it. The end poses are the solutions q of X(q) = X(T); for
a family whose task vector does not change when the base turns about the arm mount F with the arm held in place
(θ0 → θ0 + s, θ1 → θ1 − s), these solutions come in whole circles of headings, and J_a's determinant and row norms
are the same at every heading of a circle:

- X(q + s·e) = X(q) with e = (0, 0, 1, −1, 0, …) makes the task rows A = ∂X/∂q constant along e, with equal θ0
  and θ1 columns;
- the no-slip row is J_c = −(sin θ0, −cos θ0, l0, 0, …) (`Geometry.no_slip_row`), so expanding det J_a along it,
  the x_f and y_f cofactors hold both (equal) θ0 and θ1 columns of A and vanish: det J_a = ±l0·det(A without its
  θ0 column), and |J_c| = √(1 + l0²).

So if such a family's end pose is below the NLP's singularity margin at one heading, it is at all of them, and the
NLP cannot be feasible (its end point t = T is always a constraint point). For other families (a joint angle
measured from the base, a custom expression in θ0) the heading can move the end off the singularity: there we
only warn.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from dlcc_sym.chain.model import Model

TURN = 2
"""Index of θ0 in q; the base turns about F along e = (0, 0, 1, −1, 0, …)."""
MISS_TOL = 1e-10
"""m or rad: an end pose must meet X(T) this closely."""
HEADINGS = 72
"""Headings sampled (every 5°) for families whose task vector depends on the heading."""


def turn_direction(nq: int) -> np.ndarray:
    e = np.zeros(nq)
    e[TURN], e[TURN + 1] = 1.0, -1.0
    return e


def turn_invariant(model: Model, p: np.ndarray, rng: np.random.Generator | None = None) -> bool:
    """Whether the family's task vector is unchanged when the base turns about F (A·e = 0 at random poses)."""
    rng = rng or np.random.default_rng(0)
    e = turn_direction(model.nq)
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, model.nq)
        jac = np.asarray(model.kinematics(q, p)[5])[: model.nx]
        if np.max(np.abs(jac @ e)) > 1e-9 * max(1.0, np.max(np.abs(jac))):
            return False
    return True


def solve_pose(model: Model, p: np.ndarray, x: np.ndarray, q: np.ndarray, iterations: int = 200
               ) -> tuple[np.ndarray, float]:
    """Gauss–Newton on X(q) = x over every joint but θ0 (held), from q; returns (q, max |miss|)."""
    q = np.array(q, dtype=float)
    free = [i for i in range(model.nq) if i != TURN]
    miss = math.inf
    for _ in range(iterations):
        out = model.kinematics(q, p)
        res = np.asarray(out[0]).ravel() - x
        miss = float(np.max(np.abs(res)))
        if miss < MISS_TOL or not math.isfinite(miss):
            break
        step, *_ = np.linalg.lstsq(np.asarray(out[5])[: model.nx][:, free], -res, rcond=None)
        q[free] += min(1.0, 0.5 / max(float(np.max(np.abs(step))), 1e-300)) * step
    return q, miss


def _ratio(model: Model, p: np.ndarray, q: np.ndarray) -> float:
    return float(model.kinematics(q, p)[7])


def _branch_seeds(q: np.ndarray) -> list[np.ndarray]:
    """The given pose and arm shapes spread over both elbow branches, at its heading."""
    seeds = [q]
    for elbow in (1.0, -1.0):
        for spread in (0.2, 1.0, 2.0, 2.9):
            for shoulder in (0.0, math.pi / 2, math.pi, -math.pi / 2):
                s = q.copy()
                s[TURN + 2:] = elbow * spread
                s[TURN + 1] = shoulder - q[TURN] - elbow * spread / 2
                seeds.append(s)
    return seeds


def _shape(q: np.ndarray, n: int) -> str:
    """' (the arm is straight there)' and the like when the arm's links are in line, else ''."""
    if n < 2:
        return ""
    rel = np.angle(np.exp(1j * q[TURN + 2:]))  # θ2..θn wrapped into (−π, π]
    if np.all(np.abs(rel) < 1e-3):
        return "; the arm is straight there"
    if np.all(np.minimum(np.abs(rel), math.pi - np.abs(rel)) < 1e-3):
        return "; the arm's links are in line there (folded)"
    return ""


def singular_end(model: Model, p: np.ndarray, x_end: np.ndarray, q_end: np.ndarray, margin: float,
                 progress: Callable[[str], None] | None = None) -> str | None:
    """Why no resolution can end regular at x_end (one line), or None if some end pose may be regular.

    q_end is the straight line's end pose: its heading and elbow branch seed the search. If its J_a Hadamard ratio
    is below `margin`, the other solutions at that heading (other elbow branches) are searched from spread seeds;
    if all are below too and the family is turn-invariant, the ratio is the same at every heading (module
    docstring) and the reason is returned. For other families the heading is swept and only a warning is given
    through `progress`.
    """
    x_end = np.asarray(x_end, dtype=float)
    start = np.asarray(q_end, dtype=float)
    if not np.all(np.isfinite(start)):
        return None
    first, miss = solve_pose(model, p, x_end, start)
    if miss < MISS_TOL and _ratio(model, p, first) >= margin:
        return None  # the common case: the straight line's own end is regular
    poses = [q for q, miss in (solve_pose(model, p, x_end, s) for s in _branch_seeds(start))
             if miss < MISS_TOL]
    if not poses:
        return None  # no end pose found: IPOPT's own report stands
    ratios = [_ratio(model, p, q) for q in poses]
    worst = max(ratios)
    if worst >= margin:
        return None
    if turn_invariant(model, p):
        labels = ", ".join(model.task_labels)
        values = ", ".join(f"{v:.6g}" for v in x_end)
        return (f"--fixed-end: the end task vector ({labels}) = ({values}) makes J_a singular at t = T (Hadamard "
                f"ratio {worst:.1e}, the NLP needs >= {margin:.3g}{_shape(poses[int(np.argmax(ratios))], model.n)}), "
                f"and the base heading, the one coordinate a fixed end leaves free, does not change that for "
                f"{model.structure.redundancy.name}: drop --fixed-end (the end values may then move) or move the "
                "last waypoint off the singular pose")
    if progress is not None:
        progress(_sweep_note(model, p, x_end, poses[int(np.argmax(ratios))], worst, margin))
    return None


def _sweep_note(model: Model, p: np.ndarray, x_end: np.ndarray, q: np.ndarray, worst: float, margin: float) -> str:
    """For a family whose task vector depends on the heading: what the other headings give (a warning only)."""
    swept = []
    for _ in range(1, HEADINGS):
        q = q.copy()
        q[TURN] += 2 * math.pi / HEADINGS
        q, miss = solve_pose(model, p, x_end, q)
        if miss < MISS_TOL:
            swept.append(_ratio(model, p, q))
    best = max(swept + [worst])
    if best < margin:
        return (f"warning: --fixed-end: J_a is near-singular at the end pose at every heading that meets the end "
                f"({len(swept) + 1} of {HEADINGS} tried, ratio <= {best:.1e} < {margin:.3g}); IPOPT will probably "
                "find no feasible path")
    return (f"note: --fixed-end: the straight line ends near-singular (ratio {worst:.1e} < {margin:.3g}); other "
            f"headings reach {best:.2g}, so the optimiser has to turn the base")
