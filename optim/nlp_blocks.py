"""The SX blocks of the load NLP (one per grid point, one per grid interval, the rest before the start and after the
end, the free start) and their Jacobian
and Hessian blocks, with the stage solve `small_solve` (J_a's block triangular form, small blocks by their
adjugates: cheap to differentiate twice).

Each block is a small Function of its own variables, its data (grid times, B-spline values) and the robot's and
task's numbers; `optim.nlp_assembly` maps them over the points and intervals and sums their nonzeros into the
NLP's sparse Jacobian and Hessian.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca

from dlcc_sym.chain.model import Model
from dlcc_sym.limits.limits import constraint_rows
from optim.nlp_layout import NlpStructure

NO_LOAD_MARGIN = 1e-7
"""The rows without the load are kept this far inside their band (in units of the band's norm, e.g. the stall
torque). Outside it the evaluator calls a point unrealizable (m_load 0, a cliff), and an optimum that rests on it —
within IPOPT's tolerance and the NLP's own discretisation, ~1e-9 — was rejected: the free-base bound of
examples/three_link.toml (-K 6 --fixed-end) fell back to the straight line that way. The rows with the load need no
margin: there a violation only lowers m_load."""


def small_solve(a: ca.SX, b: ca.SX) -> ca.SX:
    """x with a·x = b for a small J_a, cheap to differentiate twice: forward substitution over the block triangular
    form of a's sparsity (`compiled.kernels.block_solve`), each irreducible diagonal block up to 4x4 by its adjugate
    (Cramer's rule: polynomials and one division, where a symbolic QR's square roots and divisions make the NLP's
    Hessian blocks ~10x larger), larger ones by `ca.solve`. Singular exactly when a diagonal block is."""
    nb, rowperm, colperm, rowblock, colblock, _, _ = a.sparsity().btf()
    ap, bp = a[rowperm, colperm], b[rowperm, :]
    parts: list[ca.SX] = []
    for k in range(nb):
        r0, r1, c0, c1 = rowblock[k], rowblock[k + 1], colblock[k], colblock[k + 1]
        rhs = bp[r0:r1, :]
        if c0 > 0:  # casadi's BTF is block lower triangular: subtract the known columns
            rhs = rhs - ca.mtimes(ap[r0:r1, 0:c0], ca.vertcat(*parts))
        blk = ap[r0:r1, c0:c1]
        if blk.shape[0] == 1:
            parts.append(rhs / blk)
        elif blk.shape[0] <= 4:
            parts.append(ca.mtimes(_adjugate(blk), rhs) / ca.det(blk))
        else:
            parts.append(ca.solve(blk, rhs))
    xp = ca.vertcat(*parts)
    x = ca.SX(xp.shape[0], xp.shape[1])
    x[colperm, :] = xp
    return x


def _adjugate(a: ca.SX) -> ca.SX:
    """The adjugate of a small square matrix: cofactors by `ca.det` of the minors (Laplace expansion)."""
    n = a.shape[0]
    adj = ca.SX(n, n)
    for i in range(n):
        for j in range(n):
            rows = [r for r in range(n) if r != j]
            cols = [c for c in range(n) if c != i]
            adj[i, j] = (-1) ** (i + j) * ca.det(a[rows, cols])
    return adj


CALL_STAGES_ABOVE = 600
"""SX instructions of one stage solve J_a(z)⁻¹·rhs above which the interval block calls it as a function (a call
node: its derivatives are calls of its own derivative functions, generated once) instead of inlining its seven
copies into one graph whose Hessian grows with the square of the chain. TIAGo's (1368 instructions, 10 joints): the
interval Hessian's C 19 MB → 1.1 MB, its SX 1.1 s → 0.2 s to build, at ~2x its evaluation's time; the paper's
cases (Case 1: 69) stay inline, their numbers unchanged."""


class Blocks:
    """The SX blocks of one structure (point, interval, free start) and their derivative blocks."""

    def __init__(self, model: Model, st: NlpStructure):
        self.model, self.st = model, st
        nq, nx, sub, width = model.nq, model.nx, st.substeps, st.width
        self.r = r = model.nr
        corr = st.correction
        w = ca.SX.sym("waypoints", nx, st.model.segments + 1)
        d = ca.SX.sym("durations", st.model.segments)
        self.glob = [model.params.p, *model.limit_symbols(), w, d]
        total = model.segment_edges(d)[-1][-1]
        none = ca.SX(r, corr.count)  # a structural zero: the straight line's reference alone
        t = ca.SX.sym("t")
        x_s, xd_s, xdd_s = model.reference_expr(t, w, d, none)
        ref = ca.Function("ref", [t, w, d], [x_s, xd_s, xdd_s])
        ja = ca.Function("ja", [model.q, model.params.p], [model.ja])
        p = model.params.p
        zero = ca.SX.zeros(model.task_dim)

        # --- a grid point: q, v, a, the coefficient window, the load; data: t and the window's s0, s1, s2 there
        cw = ca.SX.sym("cw", r, width)
        v, a, m = ca.SX.sym("v", nq), ca.SX.sym("a", nq), ca.SX.sym("m")
        tab = ca.SX.sym("tab", width, 3)
        _, xd, xdd = ref(t, w, d)
        xd = xd + ca.vertcat(zero, ca.mtimes(cw, tab[:, 1]) / total)
        xdd = xdd + ca.vertcat(zero, ca.mtimes(cw, tab[:, 2]) / total ** 2)
        jdot_v = ca.substitute(ca.jtimes(ca.mtimes(model.ja, model.qd), model.q, model.qd), model.qd, v)
        vel = ca.mtimes(model.ja, v) - ca.vertcat(xd, 0)
        acc = ca.mtimes(model.ja, a) + jdot_v - ca.vertcat(xdd, 0)
        margin = ca.SX.sym("speed_margin")
        rows = constraint_rows(model.limits, model.state_expr(v, a, ca.SX(1.0)), list(st.counted), m,
                               {"speed": margin}, no_load_margin=NO_LOAD_MARGIN)
        self.n_load, self.n_gate, self.load_ub = len(rows.load), len(rows.gate), [float(u) for u in rows.load_ub]
        self.bounds = ca.Function("gate_bounds", [*self.glob[:-2], margin],
                                  [ca.vertcat(*rows.gate_lb), ca.vertcat(*rows.gate_ub)])
        u = ca.vertcat(model.q, v, a, ca.vec(cw), m)
        y = ca.vertcat(vel, acc, *rows.load, *rows.gate, model.det_ratio)
        self.point = (u, ca.vertcat(t, ca.vec(tab)), y)

        # --- the robot at rest in a pose (before t = 0, after T): the load rows at zero speed and acceleration,
        # in the point's order and bounds (the gates hold at zero speed)
        zero_nq = ca.SX.zeros(nq)
        rest = constraint_rows(model.limits, model.state_expr(zero_nq, zero_nq, ca.SX(1.0)), list(st.counted), m,
                               no_load_margin=NO_LOAD_MARGIN)
        assert rest.columns == rows.columns and rest.load_ub == rows.load_ub
        self.rest = (ca.vertcat(model.q, m), ca.SX(0, 1), ca.vertcat(*rest.load))

        # --- the whole-path limits (`limits.path`: a mean over the cycle): per limit, a point's share of each of
        # its rows (`PathLimit.nlp_terms`; data: per carried column scale = w_i/(T_c·b), w_i the point's
        # trapezoidal weight, b the column's bound), and the same at rest (scale = rest/(T_c·b)). Each row is summed
        # over every call into one constraint <= 1 (`nlp_assembly.build_functions`)
        self.paths: dict[str, tuple[ca.SX, ca.SX, ca.SX]] = {}
        for path in st.paths:
            scale = ca.SX.sym("scale", path.count)
            for name, (vv, aa, u_r) in ((path.kind.nlp_key, (v, a, ca.vertcat(model.q, v, a, m))),
                                        (f"{path.kind.nlp_key}_rest", (zero_nq, zero_nq, ca.vertcat(model.q, m)))):
                st_r = model.state_expr(vv, aa, ca.SX(1.0))
                self.paths[name] = (u_r, scale, path.kind.nlp_terms(path.columns, st_r, m, scale))
        self.n_path = sum(2 * path.count for path in st.paths)

        # --- an interval: q_i, v_i, q_{i+1}, the window; data: t_i, t_{i+1}, s1 at the stages; the stage
        # derivatives solved inside (J_a(z) k = [Xdot; 0]), as in `Model.step`
        qi, qn = ca.SX.sym("qi", nq), ca.SX.sym("qn", nq)
        t1, t2 = ca.SX.sym("t1"), ca.SX.sym("t2")
        tab_i = ca.SX.sym("tab", width, 3 * sub - 1)
        cwi = ca.SX.sym("cw", r, width)
        col = iter(range(3 * sub - 1))

        def rate(tk: ca.SX) -> ca.SX:
            xdk = ref(tk, w, d)[1] + ca.vertcat(zero, ca.mtimes(cwi, tab_i[:, next(col)]) / total)
            return ca.vertcat(xdk, 0)

        h = (t2 - t1) / sub
        vi = ca.SX.sym("vi", nq)

        stage_vars = ca.SX.sym("k", nq, 4 * sub - 1)
        lifted = iter([stage_vars[:, j] for j in range(4 * sub - 1)])
        eq = []

        solve = stage_solve(model)
        self.called = solve.n_instructions() > CALL_STAGES_ABOVE and not st.stages

        def stage(zk: ca.SX, rhs: ca.SX) -> ca.SX:
            """The stage derivative at zk: solved (inline, or a call of `solve` on a long chain), or (lifted) the
            next variable with its residual."""
            if self.called:
                return solve.call([zk, rhs, p], False, True)[0]
            if not st.stages:
                return small_solve(ja(zk, p), rhs)
            k = next(lifted)
            eq.append(ca.mtimes(ja(zk, p), k) - rhs)
            return k

        z = qi
        for j in range(sub):
            t0 = t1 + j * h
            k1 = vi if j == 0 else stage(z, rate(t0))  # the point's own qdot is a variable
            r_half = rate(t0 + h / 2)
            k2 = stage(z + h / 2 * k1, r_half)
            k3 = stage(z + h / 2 * k2, r_half)
            k4 = stage(z + h * k3, rate(t0 + h))
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        u_i = ca.vertcat(qi, vi, *([ca.vec(stage_vars)] if st.stages else []), qn, ca.vec(cwi))
        self.interval = (u_i, ca.vertcat(t1, t2, ca.vec(tab_i)), ca.vertcat(*eq, z - qn))

        # --- a free start: h(q0) meets the shifted start task vector, the heading is the task's
        self.start = None
        if corr.free_start:
            q0, head = ca.SX.sym("q0", nq), ca.SX.sym("heading0")
            cws, tab_s = ca.SX.sym("cw", r, width), ca.SX.sym("tab", width)
            x0 = ref(t, w, d)[0] + ca.vertcat(zero, ca.mtimes(cws, tab_s))
            h_fn = ca.Function("h", [model.q, p], [model.h])
            self.start = (ca.vertcat(q0, ca.vec(cws)), ca.vertcat(t, tab_s, head),
                          ca.vertcat(h_fn(q0, p) - x0, q0[2] - head))

    def functions(self, name: str, block: tuple[ca.SX, ca.SX, ca.SX], prefix: str = "") -> Piece:
        """(value, Jacobian nonzeros, triu Hessian nonzeros of lamᵀy) of one block, and their sparsities; the
        Functions are named `<prefix><name>_y` etc. (a blocks library's names are its own: `nlp_cache`)."""
        u, data, y = block
        lam = ca.SX.sym("lam", y.numel())
        jac = ca.jacobian(y, u)
        hess = ca.triu(ca.hessian(ca.dot(lam, y), u)[0])
        nz_j = ca.sparsity_cast(jac, ca.Sparsity.dense(jac.nnz(), 1))
        nz_h = ca.sparsity_cast(hess, ca.Sparsity.dense(hess.nnz(), 1))
        f = ca.Function(f"{prefix}{name}_y", [u, data, *self.glob], [y])
        fj = ca.Function(f"{prefix}{name}_jac", [u, data, *self.glob], [nz_j])
        fh = ca.Function(f"{prefix}{name}_hess", [u, lam, data, *self.glob], [nz_h])
        return Piece(f, fj, fh, jac.sparsity(), hess.sparsity())


def stage_solve(model: Model) -> ca.Function:
    """(z, rhs, p) -> J_a(z)⁻¹·rhs by `small_solve`, p not differentiated (the robot's numbers are data)."""
    z, rhs = ca.SX.sym("z", model.nq), ca.SX.sym("rhs", model.nq)
    return ca.Function("stage_solve", [z, rhs, model.params.p],
                       [small_solve(ca.substitute(model.ja, model.q, z), rhs)], {"is_diff_in": [True, True, False]})


class Piece(NamedTuple):
    """One block's functions: its value y, the nonzeros of its Jacobian and of the triangle of its Hessian of
    lamᵀy, and those two sparsities."""

    y: ca.Function
    jac: ca.Function
    hess: ca.Function
    sp_jac: ca.Sparsity
    sp_hess: ca.Sparsity


@dataclass
class BlockSet:
    """The blocks' functions of one block structure (`nlp_cache.block_identity`: the same for every K, every
    number of constraint points and every refinement) and what the layout needs of them."""

    pieces: dict[str, Piece]
    """"point", "interval", "rest", with a free start "start", per whole-path limit with rows its `nlp_key` and
    `<nlp_key>_rest` (the continuous torque's "continuous", "continuous_rest")."""
    r: int
    n_load: int
    n_gate: int
    load_ub: list[float]
    bounds: ca.Function
    """The gate rows' bounds from the robot's numbers and the speed margin."""
    n_path: int = 0
    """The whole-path limits' rows (`Layout.n_path`)."""
    called: bool = False
    """The interval block calls its stage solve as a function (`CALL_STAGES_ABOVE`, a long chain)."""

    def with_library(self, library: str, names: tuple[str, ...] | None = None) -> BlockSet:
        """The same blocks with the Jacobians and Hessians of the pieces `names` (None: all) taken from a compiled
        blocks library (the values y stay CasADi's: `nlpsol` differentiates them for its own `nlp_grad`). Same
        numbers, bit for bit."""
        pieces = {name: p._replace(jac=ca.external(p.jac.name(), library), hess=ca.external(p.hess.name(), library))
                  if names is None or name in names else p for name, p in self.pieces.items()}
        return dataclasses.replace(self, pieces=pieces)


def block_set(model: Model, st: NlpStructure, prefix: str = "") -> BlockSet:
    """Every block of `st` with its derivative functions, named with `prefix`."""
    b = Blocks(model, st)
    blocks = {"point": b.point, "interval": b.interval, "rest": b.rest, "start": b.start, **b.paths}
    pieces = {name: b.functions(name, blk, prefix) for name, blk in blocks.items() if blk is not None}
    return BlockSet(pieces, b.r, b.n_load, b.n_gate, b.load_ub, b.bounds, b.n_path, b.called)

