"""The base's normal loads and the drive wheels' grip, computed independently of the model: a quadratic programme
solved by scipy, linear programmes for what any distribution allows, and the traction limit found by scanning the
load. The tests hold the symbolic traction limit (`limits`) against these.

The model (docs/design.md, "Tip-over and traction"): a rigid base on compliant vertical supports, one linear spring
of stiffness k_i under each contact point r_i (base frame, origin G), and no contact pulls. For the weight W and the
moment Q about G (ZMP − G = Q/W) the normal loads N minimise the springs' elastic energy

    min Σ N_i² / (2 k_i)   s.t.   Σ N_i = W,  Σ N_i r_i = Q,  N >= 0,

whose optimality conditions are those of the rigid base settling on the springs: N_i = k_i·max(δ_i, 0) with δ the
base's (affine) deflection at r_i. Here the programme is solved through its dual by Newton's method
(`contact_loads`), not by enumerating contact sets as the model does.

The friction rule, per drive wheel by the inscribed pyramid of the cone (k = mu/√2): |F_long| <= k·N for each wheel,
and the no-slip force carried by either wheel alone (any split of it between the wheels, same sign), so
|F_lat| <= k·min(N_R, N_L). A drive wheel off the ground (its spring extended) gives no grip: then no traction
column holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

KKT_TOL = 1e-9
"""Relative tolerance of the optimality check (loads in units of W)."""


@dataclass(frozen=True)
class Loads:
    """One solution: N (N, per contact), the deflection loads k_i·δ_i (negative: the contact is lifted), and
    whether the programme was feasible (the ZMP inside the support polygon, W > 0)."""

    normal: np.ndarray
    deflection: np.ndarray
    feasible: bool


def _rows(points: np.ndarray) -> np.ndarray:
    return np.column_stack([np.ones(len(points)), points])  # a_i = (1, x_i, y_i)


def _hull(points: np.ndarray) -> np.ndarray:
    """(edges, 3) the convex hull's facets n·z + c <= 0 inside (scipy.spatial.ConvexHull)."""
    from scipy.spatial import ConvexHull

    return ConvexHull(points).equations


def contact_loads(points, stiffness, w: float, q) -> Loads:  # noqa: ANN001
    """The compliant support's normal loads for weight `w` (N) and moment `q` (2, N·m, base frame, about G).

    Solved through the programme's dual: λ (the base's deflection plane) minimises the convex, once differentiable
    φ(λ) = ½ Σ k_i max(a_i·λ, 0)² − (W, Q)·λ, and N_i = k_i max(a_i·λ, 0). Newton's method with a backtracking line
    search: φ is piecewise quadratic, so a full step that keeps the loaded contacts is the answer. Feasibility
    first: some N >= 0 in equilibrium exists when W > 0 and the ZMP Q/W lies in the contacts' convex hull
    (scipy.spatial). The answer is checked against the equilibrium (the other optimality conditions hold by
    construction: N >= 0, N_i = 0 where the spring is extended)."""
    pts = np.asarray(points, float)
    k = np.asarray(stiffness, float)
    a = _rows(pts)
    b = np.array([w, q[0], q[1]], float)
    p = len(pts)
    size = max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]))
    if w <= 0 or np.max(_hull(pts) @ np.array([q[0] / w, q[1] / w, 1.0])) > 1e-12 * size:
        return Loads(np.zeros(p), np.zeros(p), False)
    unit = np.array([1.0, size, size])  # λ scaled so that each a_i·λ term is of one size

    def phi(lam: np.ndarray) -> float:
        return 0.5 * float(k @ np.maximum(a @ lam, 0.0) ** 2) - float(b @ lam)

    lam = np.linalg.solve(a.T @ (k[:, None] * a), b)  # every spring bilateral: the start
    for _ in range(100):
        on = a @ lam > 0
        grad = a.T @ (k * np.maximum(a @ lam, 0.0)) - b
        hess = a[on].T @ (k[on, None] * a[on]) + 1e-13 * k.sum() * np.diag(unit**2)
        step = -np.linalg.solve(hess, grad)
        t, f0, slope = 1.0, phi(lam), float(grad @ step)
        noise = 1e-14 * (abs(f0) + float(np.abs(b * lam).sum()))  # φ's rounding: below it, no decrease is seen
        while phi(lam + t * step) > f0 + 1e-4 * t * slope + noise and t > 1e-12:
            t *= 0.5
        lam = lam + t * step
        if t == 1.0 and np.array_equal(a @ lam > 0, on):  # the quadratic piece was the right one: exact
            break
    defl = k * (a @ lam)
    n = np.maximum(defl, 0.0)
    if np.abs((a.T @ n - b) / unit).max() > KKT_TOL * w:
        raise RuntimeError(f"contact_loads: Newton's method did not reach equilibrium (w={w}, q={list(q)})")
    return Loads(n, defl, True)


def wheel_bounds(points, w: float, q, wheel: int) -> tuple[float, float]:  # noqa: ANN001
    """(min, max) of one contact's load over *every* nonnegative distribution with these W and Q (linear
    programmes): what no choice of the indeterminate distribution can beat."""
    from scipy.optimize import linprog

    pts = np.asarray(points, float)
    a = _rows(pts)
    b = np.array([w, q[0], q[1]], float)
    c = np.zeros(len(pts))
    c[wheel] = 1.0
    lo = linprog(c, A_eq=a.T, b_eq=b, bounds=[(0, None)] * len(pts), method="highs")
    hi = linprog(-c, A_eq=a.T, b_eq=b, bounds=[(0, None)] * len(pts), method="highs")
    if lo.status != 0 or hi.status != 0:
        return math.nan, math.nan
    return float(lo.fun), float(-hi.fun)


def best_pair(points, w: float, q, right: int, left: int) -> float:  # noqa: ANN001
    """max N_R + N_L over every nonnegative distribution (a linear programme)."""
    from scipy.optimize import linprog

    pts = np.asarray(points, float)
    a = _rows(pts)
    c = np.zeros(len(pts))
    c[[right, left]] = -1.0
    res = linprog(c, A_eq=a.T, b_eq=[w, q[0], q[1]], bounds=[(0, None)] * len(pts), method="highs")
    return float(-res.fun) if res.status == 0 else math.nan


@dataclass(frozen=True)
class PointLines:
    """One grid point's quantities as lines in the load m (kg): W = w0 + m·w1, Q = q0 + m·q1 (base frame, about G),
    the wheels' longitudinal forces f_r, f_l and the no-slip force f_lat, each (value, per kg)."""

    w: tuple[float, float]
    q0: tuple[float, float]
    q1: tuple[float, float]
    f_r: tuple[float, float]
    f_l: tuple[float, float]
    f_lat: tuple[float, float]


def point_lines(result) -> list[PointLines]:  # noqa: ANN001 (a pipeline Result with traction)
    """Per grid point of a Result, W, Q_b (base frame, about G) and the three forces as lines in the load (kg), read
    from what the Result reports (the ZMPs and weights without load and per kg, the wheels' longitudinal forces, the
    no-slip force), not from its normal loads."""
    bal, q = result.balance, result.motion.q
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    centre = q[:, :2] - result.robot.base.l0 * np.stack([c, s], axis=1)

    def base(v: np.ndarray) -> np.ndarray:
        return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=1)

    q0 = base(bal.weight_nl[:, None] * (bal.zmp_nl - centre))
    q1 = base(bal.weight_l[:, None] * (bal.zmp_load - centre))
    tq = result.torques
    return [PointLines((bal.weight_nl[k], bal.weight_l[k]), tuple(q0[k]), tuple(q1[k]),
                       (bal.wheel_force_nl[k, 0], bal.wheel_force_l[k, 0]),
                       (bal.wheel_force_nl[k, 1], bal.wheel_force_l[k, 1]), (tq.lateral_nl[k], tq.lateral_l[k]))
            for k in range(len(q))]


def grips(points, stiffness, mu: float, right: int, left: int, line: PointLines, m: float) -> dict[str, bool]:  # noqa: ANN001
    """Whether each traction column holds at load m: right, left (longitudinal), lateral (either wheel alone)."""
    w = line.w[0] + m * line.w[1]
    q = np.add(line.q0, np.multiply(m, line.q1))
    sol = contact_loads(points, stiffness, w, q)
    if not sol.feasible:
        return {"right": False, "left": False, "lateral": False}
    kmu = mu / math.sqrt(2)
    tol = 1e-12 * w

    def on(i: int) -> bool:  # a drive wheel is on the ground: loaded, or touching (its deflection zero)
        return sol.normal[i] > tol or sol.deflection[i] >= -tol

    fr, fl, flat = (f[0] + m * f[1] for f in (line.f_r, line.f_l, line.f_lat))
    nr, nl = sol.normal[right], sol.normal[left]
    both = on(right) and on(left)  # a drive wheel off the ground: the base has lost traction, in every column
    return {"right": both and kmu * nr >= abs(fr) - tol,
            "left": both and kmu * nl >= abs(fl) - tol,
            "lateral": both and kmu * min(nr, nl) >= abs(flat) - tol}


def first_interval(holds: Callable[[float], bool], top: float, steps: int = 400, tol: float = 1e-9
                   ) -> tuple[float, float]:
    """[lo, hi] of the first run of loads in [0, top] where `holds` is true, scanning `steps` loads and bisecting
    each end to `tol` (relative to top); (inf, 0) when it never holds; hi = inf when it holds up to `top`."""
    grid = np.linspace(0.0, top, steps + 1)
    vals = [holds(float(m)) for m in grid]
    if not any(vals):
        return math.inf, 0.0
    i = vals.index(True)
    lo = 0.0 if i == 0 else _edge(holds, grid[i - 1], grid[i], tol * top)
    rest = vals[i:]
    if all(rest):
        return lo, math.inf
    j = i + rest.index(False)
    return lo, _edge(holds, grid[j - 1], grid[j], tol * top)


def _edge(holds: Callable[[float], bool], a: float, b: float, tol: float) -> float:
    """Where `holds` changes between a and b (holds(a) != holds(b)), bisected to `tol`: the end on the true side."""
    side_a = holds(a)
    while b - a > tol:
        mid = 0.5 * (a + b)
        if holds(mid) == side_a:
            a = mid
        else:
            b = mid
    return a if side_a else b
