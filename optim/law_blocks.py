"""The free-time-law NLP's functions for one structure, every number an input: its SX blocks, their derivative
blocks, and the NLP's sparse Jacobian and Hessian summed from them (`nlp_assembly.assemble`, as the load NLP's).

The NLP is posed in normalised time tau = t/T on a fixed grid tau_i = (i − 1)/(n − 1): the path parameter is the
spline law s(tau) = Σ a_j B_j(tau) (`timelaw.SplineLaw`), the redundancy variables' correction Σ c_k C_k(tau) is
today's (`correction.PathCorrection`), and T is a variable. The joint states q_i and their tau-rates
v_i = dq/dtau = T·qdot and w_i = d²q/dtau² = T²·qddot are variables at every point, tied by

    J_a v − [s'(tau)·ΔX + (0, c·C'); 0] = 0,     J_a w + (dJ_a/dtau)·v − [s''(tau)·ΔX + (0, c·C''); 0] = 0,

and each interval is RK4 in tau from (q_i, v_i) whose stage derivatives are solved inside the block (the motion in
tau does not depend on T). The limits see qdot = v/T, qddot = w/T²: every counted limit's rows at every point
(`limits.constraint_rows`, the same rows as the load NLP's), with the load m and without it, the gates within
their margin, the Hadamard ratio of J_a above a margin, and the load rows with the robot at rest in the first and
last pose. The law's coefficients are non-decreasing (enough for ds/dtau >= 0). The objective is
w_T·T − w_m·m, the weights in p: one set of functions maximises the load at a given T (T's bounds equal) and
minimises T for a given load (m's bounds equal).

The B-spline values at the instants the blocks use are data (`LawNLP` computes them from the grid), and each block
sees only the window of coefficients whose splines can be nonzero there, so the Jacobian stays banded.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from dlcc_sym.chain.model import Model, Structure
from dlcc_sym.limits.limits import constraint_rows
from dlcc_sym.limits.path import PathRows
from dlcc_sym.model.correction import DEGREE, PathCorrection
from dlcc_sym.model.timelaw import SplineLaw
from optim.nlp_assembly import assemble
from optim.nlp_blocks import CALL_STAGES_ABOVE, NO_LOAD_MARGIN, small_solve, stage_solve
from optim.nlp_build import IPOPT_OPTIONS
from optim.nlp_layout import JointStates, point_instants

PARAMS = ("p", "limits", "delta", "q0", "weights", "steps", "law_point", "law_interval", "corr_point",
          "corr_interval", "path")
"""The parameter vector's parts, in order ("path": per whole-path limit with rows its 1/b per carried column, b its
bound (`PathLimit.nlp_bounds`, τ_c² for the continuous torque), then its two rests in s; empty where none has
rows)."""


@dataclass(frozen=True)
class LawStructure:
    """What fixes the free-law NLP's functions: the model structure (a `SplineLaw`, with or without a path
    correction), the number of constraint points, RK4 substeps per interval, the counted limit columns, per
    interval the first coefficient of the law's and the correction's windows and their widths, and how many of the
    law's coefficients each end holds (their differences are not rows: a row of fixed variables alone has no
    gradient, and IPOPT's barrier cannot keep its slack off the bound)."""

    model: Structure
    points: int
    substeps: int
    counted: tuple[bool, ...]
    law_windows: tuple[int, ...]
    law_width: int
    held: int = 2
    """The law's coefficients held at each end: 1 (s(0) = 0, s(1) = 1 only), 2 (at rest), 3 (still)."""
    corr_windows: tuple[int, ...] = ()
    corr_width: int = 0
    paths: tuple[PathRows, ...] = ()
    """The whole-path limits' rows (the load NLP's `NlpStructure.paths`)."""
    open_end: bool = False
    """A singular end (`LawNLP.open_end`): the rates at t = T are the limits from the left of the approach, each
    the quadratic extrapolation of the last three points' (`END_WEIGHTS`, rows `g_end`), instead of J_a's rows
    there."""

    @property
    def law(self) -> SplineLaw:
        assert isinstance(self.model.time_law, SplineLaw)
        return self.model.time_law

    @property
    def correction(self) -> PathCorrection | None:
        return self.model.correction


def law_windows(law: SplineLaw, points: int) -> tuple[tuple[int, ...], int]:
    """Per interval of a uniform `points`-point grid on [0, 1], the first of the `width` consecutive law
    coefficients whose B-splines may be nonzero on it (B_j lives on [knot_j, knot_{j+4}]), and that width; the
    intervals are widened by 1e-9 against rounding (the values are checked against the windows, `LawNLP`)."""
    n = law.count
    knots = [0.0] * (DEGREE + 1) + list(law.knots()) + [1.0] * (DEGREE + 1)
    spans = []
    for i in range(points - 1):
        lo, hi = i / (points - 1) - 1e-9, (i + 1) / (points - 1) + 1e-9
        live = [j for j in range(n) if knots[j] < hi and knots[j + DEGREE + 1] > lo]
        spans.append((min(live), max(live)))
    width = min(max(b - a + 1 for a, b in spans), n)
    return tuple(min(a, n - width) for a, _ in spans), width


@dataclass
class LawLayout(JointStates):
    """Offsets of the variables x = (c, a, T, m, q_2..q_n, v_1..v_n, w_1..w_n) and of the rows g = per point
    (velocity, acceleration residuals, then the interval's continuity), the limits' load rows per point, the
    gates per point, the det ratio per point, the rests (first pose, last pose), the law's differences."""

    nq: int
    r: int
    k: int
    n_law: int
    points: int
    n_load: int
    n_gate: int
    load_ub: list[float]
    sizes: dict[str, int]
    held: int = 2
    n_path: int = 0
    """The whole-path limits' rows (`g_path`): per limit and carried column, with the load and without it."""
    n_end: int = 0
    """A singular end's extrapolation rows (`g_end`, `LawStructure.open_end`): v and w at t = T."""

    @property
    def i_law(self) -> int:
        return self.r * self.k

    @property
    def i_time(self) -> int:
        return self.i_law + self.n_law

    @property
    def i_load(self) -> int:
        return self.i_time + 1

    @property
    def i_q(self) -> int:
        return self.i_load + 1

    @property
    def nvar(self) -> int:
        return self.i_a + self.nq * self.points

    @property
    def start_index(self) -> int:
        """The start pose is a parameter, indexed past x."""
        return self.nvar

    def eq_offset(self, i: int) -> int:
        return 3 * self.nq * i

    @property
    def g_load(self) -> int:
        return self.eq_offset(self.points - 1) + 2 * self.nq

    @property
    def g_gate(self) -> int:
        return self.g_load + self.n_load * self.points

    @property
    def g_det(self) -> int:
        return self.g_gate + self.n_gate * self.points

    @property
    def g_rest(self) -> int:
        return self.g_det + self.points

    @property
    def g_law(self) -> int:
        return self.g_rest + 2 * self.n_load

    @property
    def n_diff(self) -> int:
        """The law's difference rows: those that involve a free coefficient."""
        return self.n_law - 2 * self.held + 1

    @property
    def g_path(self) -> int:
        return self.g_law + self.n_diff

    @property
    def g_end(self) -> int:
        return self.g_path + self.n_path

    @property
    def ncon(self) -> int:
        return self.g_end + self.n_end

    @property
    def nparam(self) -> int:
        return sum(self.sizes.values())


def stage_instants(taus: np.ndarray, substeps: int) -> np.ndarray:
    """(n − 1, 3·substeps − 1): per interval its RK4 stage instants in the order the interval block uses them
    (`nlp_layout.point_instants`, as the load NLP's)."""
    return point_instants(taus, substeps)[1]


def _functions(name: str, block: tuple[ca.SX, ca.SX, ca.SX], glob: list[ca.SX]) -> tuple:
    """(value, Jacobian nonzeros, triu Hessian nonzeros of lamᵀy) of one block, and their sparsities."""
    u, data, y = block
    lam = ca.SX.sym("lam", y.numel())
    jac = ca.jacobian(y, u)
    hess = ca.triu(ca.hessian(ca.dot(lam, y), u)[0])
    nz_j = ca.sparsity_cast(jac, ca.Sparsity.dense(jac.nnz(), 1))
    nz_h = ca.sparsity_cast(hess, ca.Sparsity.dense(hess.nnz(), 1))
    return (ca.Function(f"{name}_y", [u, data, *glob], [y]), ca.Function(f"{name}_jac", [u, data, *glob], [nz_j]),
            ca.Function(f"{name}_hess", [u, lam, data, *glob], [nz_h]), jac.sparsity(), hess.sparsity())


class _Blocks:
    """The SX blocks of one structure: a point, an interval, a rest pose, the law's differences."""

    def __init__(self, model: Model, st: LawStructure):
        nq, sub, wl, wc = model.nq, st.substeps, st.law_width, st.corr_width
        r, p = model.nr, model.params.p
        delta = ca.SX.sym("delta", model.nx)
        self.glob = [p, *model.limit_symbols(), delta]
        ja = ca.Function("ja", [model.q, p], [model.ja])
        zero = ca.SX.zeros(model.task_dim)

        def rate(aw: ca.SX, tab_l: ca.SX, cw: ca.SX, tab_c: ca.SX) -> ca.SX:
            """dX/dtau (or its derivative, with the second-derivative tables)."""
            x = ca.dot(aw, tab_l) * delta
            return x if wc == 0 else x + ca.vertcat(zero, ca.mtimes(cw, tab_c))

        # --- a point: q, v, w, the windows, T, m; data: the law's s', s'' and the correction's C', C'' there
        v, acc, big_t, m = ca.SX.sym("v", nq), ca.SX.sym("w", nq), ca.SX.sym("T"), ca.SX.sym("m")
        aw, cw = ca.SX.sym("aw", wl), ca.SX.sym("cw", r, wc)
        tab_l, tab_c = ca.SX.sym("tab_l", wl, 2), ca.SX.sym("tab_c", wc, 2)
        jdot_v = ca.substitute(ca.jtimes(ca.mtimes(model.ja, model.qd), model.q, model.qd), model.qd, v)
        vel = ca.mtimes(model.ja, v) - ca.vertcat(rate(aw, tab_l[:, 0], cw, tab_c[:, 0]), 0)
        accel = ca.mtimes(model.ja, acc) + jdot_v - ca.vertcat(rate(aw, tab_l[:, 1], cw, tab_c[:, 1]), 0)
        margin = ca.SX.sym("speed_margin")
        state = model.state_expr(v / big_t, acc / big_t**2, ca.SX(1.0))
        rows = constraint_rows(model.limits, state, list(st.counted), m, {"speed": margin},
                               no_load_margin=NO_LOAD_MARGIN)
        self.n_load, self.n_gate, self.load_ub = len(rows.load), len(rows.gate), [float(u) for u in rows.load_ub]
        self.columns = rows.columns
        self.bounds = ca.Function("gate_bounds", [*self.glob[:-1], margin],
                                  [ca.vertcat(*rows.gate_lb), ca.vertcat(*rows.gate_ub)])
        u = ca.vertcat(model.q, v, acc, aw, ca.vec(cw), big_t, m)
        y = ca.vertcat(vel, accel, *rows.load, *rows.gate, model.det_ratio)
        self.point = (u, ca.vertcat(ca.vec(tab_l), ca.vec(tab_c)), y)

        # --- an interval: q_i, v_i, q_{i+1}, the windows; data: the step and the rates' tables at the stages
        qi, vi, qn = ca.SX.sym("qi", nq), ca.SX.sym("vi", nq), ca.SX.sym("qn", nq)
        awi, cwi, step = ca.SX.sym("aw", wl), ca.SX.sym("cw", r, wc), ca.SX.sym("h")
        tl, tc = ca.SX.sym("tl", wl, 3 * sub - 1), ca.SX.sym("tc", wc, 3 * sub - 1)

        solve = stage_solve(model)
        called = solve.n_instructions() > CALL_STAGES_ABOVE  # a long chain: a call node, as the load NLP's

        def solved(z: ca.SX, j: int) -> ca.SX:
            rhs = ca.vertcat(rate(awi, tl[:, j], cwi, tc[:, j]), 0)
            return solve.call([z, rhs, p], False, True)[0] if called else small_solve(ja(z, p), rhs)

        h, z, col = step / sub, qi, 0
        for j in range(sub):  # the columns in `stage_instants`' order: (start,) half, end
            k1 = vi if j == 0 else solved(z, col)  # the point's own rate is a variable
            col += 0 if j == 0 else 1
            k2 = solved(z + h / 2 * k1, col)
            k3 = solved(z + h / 2 * k2, col)
            k4 = solved(z + h * k3, col + 1)
            col += 2
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        u_i = ca.vertcat(qi, vi, qn, awi, ca.vec(cwi))
        self.interval = (u_i, ca.vertcat(step, ca.vec(tl), ca.vec(tc)), z - qn)

        # --- the robot at rest in a pose (before t = 0, after T): the load rows at zero speed and acceleration
        zero_nq = ca.SX.zeros(nq)
        rest = constraint_rows(model.limits, model.state_expr(zero_nq, zero_nq, ca.SX(1.0)), list(st.counted), m,
                               no_load_margin=NO_LOAD_MARGIN)
        assert rest.load_ub == rows.load_ub
        self.rest = (ca.vertcat(model.q, m), ca.SX(0, 1), ca.vertcat(*rest.load))

        # --- the whole-path limits (`nlp_blocks.Blocks` has the load NLP's): per limit and carried column, a
        # point's share T·ŵ_i·(g − 1) of T_c·(mean g − 1) (`PathLimit.nlp_terms`; for the continuous torque
        # g = τ²/τ_c²), with the load and without it (data: ŵ_i/b per carried column, then ŵ_i, the trapezoid's
        # weight on the tau grid), and a rest's d·(g − 1) (data: d/b, d); each row summed over its calls, <= 0
        self.paths: dict[str, tuple[ca.SX, ca.SX, ca.SX]] = {}
        for path in st.paths:
            data = ca.SX.sym("share", path.count + 1)
            scale, weight = data[:path.count], data[path.count]
            for name, (vv, aa, u_r, factor) in (
                    (path.kind.nlp_key, (v / big_t, acc / big_t**2, ca.vertcat(model.q, v, acc, big_t, m), big_t)),
                    (f"{path.kind.nlp_key}_rest", (zero_nq, zero_nq, ca.vertcat(model.q, m), ca.SX(1.0)))):
                st_r = model.state_expr(vv, aa, ca.SX(1.0))
                y_r = factor * (path.kind.nlp_terms(path.columns, st_r, m, scale) - weight)
                self.paths[name] = (u_r, data, y_r)
        self.n_path = sum(2 * path.count for path in st.paths)

        # --- the law's coefficients non-decreasing (the differences that involve a free one)
        a, held = ca.SX.sym("a", st.law.count), st.held
        self.law = (a, ca.SX(0, 1), a[held:st.law.count - held + 1] - a[held - 1:st.law.count - held])


@dataclass
class LawFunctions:
    """The NLP of one `LawStructure`: the layout, the solver's functions (uncompiled), the gate bounds."""

    structure: LawStructure
    layout: LawLayout
    bounds: ca.Function
    functions: dict[str, ca.Function]
    columns: list[int]
    _solvers: dict[tuple, ca.Function] = field(default_factory=dict)

    def solver(self, max_iter: int, max_seconds: float, verbose: bool = False, library: Path | None = None
               ) -> ca.Function:
        """IPOPT on this NLP (made once per option set), on the virtual machine or on the compiled `library`
        (`law_cache`: the same functions in C)."""
        key = (max_iter, max_seconds, verbose, library)
        if key not in self._solvers:
            opts = {**IPOPT_OPTIONS, "ipopt.print_level": 5 if verbose else 0, "ipopt.max_iter": max_iter,
                    "ipopt.max_wall_time": max_seconds}
            if library is not None:  # nlpsol reads nlp, nlp_grad_f, nlp_jac_g and nlp_hess_l from it
                self._solvers[key] = ca.nlpsol("dlcc_law", "ipopt", str(library), opts)
                return self._solvers[key]
            by = self.functions
            x, par = ca.MX.sym("x", self.layout.nvar), ca.MX.sym("p", self.layout.nparam)
            f, g = by["nlp"](x, par)
            opts.update(grad_f=by["nlp_grad_f"], jac_g=by["nlp_jac_g"], hess_lag=by["nlp_hess_l"])
            self._solvers[key] = ca.nlpsol("dlcc_law", "ipopt", {"x": x, "p": par, "f": f, "g": g}, opts)
        return self._solvers[key]


_memo: dict[LawStructure, LawFunctions] = {}
_lock = threading.Lock()


def law_functions(model: Model, st: LawStructure) -> LawFunctions:
    """The NLP of `st`, built once per process."""
    with _lock:
        if st not in _memo:
            _memo[st] = _build(model, st)
        return _memo[st]


END_WEIGHTS = (1.0, -3.0, 3.0, -1.0)
"""A rate at t = T from the three points before it: r_n − 3·r_{n−1} + 3·r_{n−2} − r_{n−3} = 0, the parabola through
them (exact for a quadratic, error O(h³) for a smooth rate)."""


def _extrapolation(nq: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The singular end's block: v and w of points n, n − 1, n − 2, n − 3 (nq each, in that order)."""
    v, w = ca.SX.sym("v", nq, len(END_WEIGHTS)), ca.SX.sym("w", nq, len(END_WEIGHTS))
    weights = ca.DM(END_WEIGHTS)
    return ca.vertcat(ca.vec(v), ca.vec(w)), ca.SX(0, 1), ca.vertcat(ca.mtimes(v, weights), ca.mtimes(w, weights))


def _build(model: Model, st: LawStructure) -> LawFunctions:
    b = _Blocks(model, st)
    n, sub, nq, wl, wc = st.points, st.substeps, model.nq, st.law_width, st.corr_width
    r, k = model.nr, (st.correction.count if st.correction is not None else 0)
    sizes = {"p": model.params.p.numel(), "limits": sum(s.numel() for s in model.limit_symbols()),
             "delta": model.nx, "q0": nq, "weights": 2, "steps": n - 1, "law_point": 2 * wl * n,
             "law_interval": (3 * sub - 1) * wl * (n - 1), "corr_point": 2 * wc * n,
             "corr_interval": (3 * sub - 1) * wc * (n - 1), "path": sum(path.count + 2 for path in st.paths)}
    lay = LawLayout(nq, r, k, st.law.count, n, b.n_load, b.n_gate, b.load_ub, sizes, st.held, b.n_path,
                    2 * nq if st.open_end else 0)
    x, par = ca.MX.sym("x", lay.nvar), ca.MX.sym("p", lay.nparam)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", lay.ncon)
    parts = dict(zip(PARAMS, ca.vertsplit(par, np.cumsum([0, *[sizes[q] for q in PARAMS]]).tolist()), strict=True))
    limit_parts = ca.vertsplit(parts["limits"], np.cumsum([0, *[s.numel() for s in model.limit_symbols()]]).tolist())
    glob = [parts["p"], *limit_parts, parts["delta"]]
    xe = ca.vertcat(x, parts["q0"])

    def c_index(start: int) -> np.ndarray:  # vec(c[:, start:start + wc]), c vec'd column by column
        return np.array([(start + j) * r + rho for j in range(wc) for rho in range(r)], dtype=int)

    lw = [st.law_windows[min(i, n - 2)] for i in range(n)]
    cwin = [st.corr_windows[min(i, n - 2)] for i in range(n)] if wc else [0] * n
    idx_pt = np.stack([np.concatenate([lay.q_index(i), lay.i_v + nq * i + np.arange(nq), lay.i_a + nq * i +
                                       np.arange(nq), lay.i_law + lw[i] + np.arange(wl), c_index(cwin[i]),
                                       [lay.i_time, lay.i_load]]) for i in range(n)], 1)
    rows_pt = np.stack([np.concatenate([lay.eq_offset(i) + np.arange(2 * nq), lay.g_load + lay.n_load * i +
                                        np.arange(lay.n_load), lay.g_gate + lay.n_gate * i + np.arange(lay.n_gate),
                                        [lay.g_det + i]]) for i in range(n)], 1)
    data_pt = ca.vertcat(ca.reshape(parts["law_point"], 2 * wl, n), ca.reshape(parts["corr_point"], 2 * wc, n))
    cint = list(st.corr_windows) if wc else [0] * (n - 1)
    idx_int = np.stack([np.concatenate([lay.q_index(i), lay.i_v + nq * i + np.arange(nq), lay.q_index(i + 1),
                                        lay.i_law + st.law_windows[i] + np.arange(wl), c_index(cint[i])])
                        for i in range(n - 1)], 1)
    rows_int = np.stack([lay.eq_offset(i) + 2 * nq + np.arange(nq) for i in range(n - 1)], 1)
    data_int = ca.vertcat(parts["steps"].T, ca.reshape(parts["law_interval"], (3 * sub - 1) * wl, n - 1),
                          ca.reshape(parts["corr_interval"], (3 * sub - 1) * wc, n - 1))
    idx_r = np.stack([np.concatenate([lay.q_index(i), [lay.i_load]]) for i in (0, n - 1)], 1)
    rows_r = np.stack([lay.g_rest + lay.n_load * j + np.arange(lay.n_load) for j in range(2)], 1)
    idx_l = (lay.i_law + np.arange(lay.n_law))[:, None]
    rows_l = (lay.g_law + np.arange(lay.n_diff))[:, None]
    pieces = [(_functions("point", b.point, b.glob), idx_pt, rows_pt, data_pt),
              (_functions("interval", b.interval, b.glob), idx_int, rows_int, data_int),
              (_functions("rest", b.rest, b.glob), idx_r, rows_r, ca.MX(0, 2)),
              (_functions("law", b.law, b.glob), idx_l, rows_l, ca.MX(0, 1))]
    row, at = lay.g_path, 0
    for path in st.paths:  # per whole-path limit one row per carried column and side, summed over points and rests
        nc, key = path.count, path.kind.nlp_key
        scale, rests = parts["path"][at:at + nc], parts["path"][at + nc:at + nc + 2]
        share = np.full((1, n), 1.0 / (n - 1))
        share[0, [0, -1]] /= 2  # the trapezoid on the uniform tau grid: the weights sum to 1
        rows = (row + np.arange(2 * nc))[:, None]
        idx_path = np.stack([np.concatenate([lay.q_index(i), lay.i_v + nq * i + np.arange(nq), lay.i_a + nq * i +
                                             np.arange(nq), [lay.i_time, lay.i_load]]) for i in range(n)], 1)
        pieces.append((_functions(key, b.paths[key], b.glob), idx_path, np.repeat(rows, n, axis=1),
                       ca.vertcat(ca.mtimes(scale, ca.DM(share)), ca.DM(share))))
        idx_rr = np.stack([np.concatenate([lay.q_index(i), [lay.i_load]]) for i in (0, n - 1)], 1)
        pieces.append((_functions(f"{key}_rest", b.paths[f"{key}_rest"], b.glob), idx_rr,
                       np.repeat(rows, 2, axis=1), ca.vertcat(ca.mtimes(scale, rests.T), rests.T)))
        row, at = row + 2 * nc, at + nc + 2
    if st.open_end:  # v_n and w_n, each Σ_j END_WEIGHTS[j]·(point n − j's) = 0
        last = [n - 1 - j for j in range(len(END_WEIGHTS))]
        idx_e = np.concatenate([lay.i_v + nq * i + np.arange(nq) for i in last] +
                               [lay.i_a + nq * i + np.arange(nq) for i in last])[:, None]
        pieces.append((_functions("end", _extrapolation(nq), b.glob), idx_e,
                       (lay.g_end + np.arange(lay.n_end))[:, None], ca.MX(0, 1)))
    g, jac, hess = assemble(pieces, lay.nvar, lay.ncon, xe, lam_g, glob)
    w = parts["weights"]
    f = w[0] * x[lay.i_time] - w[1] * x[lay.i_load]
    grad_f = ca.MX.zeros(lay.nvar, 1)
    grad_f[lay.i_time], grad_f[lay.i_load] = w[0], -w[1]
    grad_f = ca.densify(grad_f)  # nlpsol reads the gradient as dense: a sparse one is read past its nonzeros
    xp = ["x", "p"]
    by = {fn.name(): fn for fn in (
        ca.Function("nlp", [x, par], [f, g], xp, ["f", "g"]),
        ca.Function("nlp_grad_f", [x, par], [f, grad_f], xp, ["f", "grad_f_x"]),
        ca.Function("nlp_jac_g", [x, par], [g, jac], xp, ["g", "jac_g_x"]),
        ca.Function("nlp_hess_l", [x, par, lam_f, lam_g], [hess], [*xp, "lam_f", "lam_g"],
                    ["triu_hess_gamma_x_x"]),  # f is linear: no lam_f term
        # what nlpsol reads from a compiled library besides (`law_cache`); lam_p is not computed (calc_lam_p off)
        ca.Function("nlp_f", [x, par], [f], xp, ["f"]),
        ca.Function("nlp_g", [x, par], [g], xp, ["g"]),
        ca.Function("nlp_grad", [x, par, lam_f, lam_g], [f, g, lam_f * grad_f + ca.mtimes(jac.T, lam_g),
                                                         ca.MX(lay.nparam, 1)],
                    [*xp, "lam_f", "lam_g"], ["f", "g", "grad_gamma_x", "grad_gamma_p"]))}
    return LawFunctions(st, lay, b.bounds, by, b.columns)

