"""The load NLP's functions for one structure, every number an input (issue 12); built once, compiled, cached.

The NLP of `optim.nlp.LoadNLP` has one constraint block per grid point (the velocity and acceleration residuals,
the limits' rows, the det ratio) and one per grid interval (RK4 with its stage derivatives solved inside, and the
continuity). Each kind
is one small SX Function of its own variables, mapped over the points or intervals; its Jacobian and the Hessian
of its multiplier-weighted outputs are SX Functions of the block too, and the NLP's sparse Jacobian and Hessian
are assembled from the mapped blocks' nonzeros by constant index maps. The path correction's B-spline values are
inputs (computed from the grid times), and each interval sees only the window of coefficients whose splines are
nonzero on it, so the Jacobian keeps the banded sparsity of an NLP built with the numbers in it.

Robot parameters, motor constants, support, waypoints, durations, grid times, the start pose and the B-spline
values are the NLP's parameter vector `p`; margins and boxes are its bounds. One set of functions therefore
serves every robot and task of an `NlpStructure`; they are generated as C once, compiled (gcc -O1, `CFLAGS`) and
kept in the disk cache. A warm process finds the library by a lookup key (the structure
and the hash of the Python code that generates it) without building any graph.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import tempfile
import threading
import time
from collections.abc import Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from dlcc_sym.chain.model import Model, Structure
from dlcc_sym.limits.limits import constraint_rows
from dlcc_sym.model.correction import DEGREE, PathCorrection

log = logging.getLogger("dlcc")

NLP_VERSION = "1"
"""Bump when the generated NLP changes in a way neither the structure nor the code hash sees."""

NO_LOAD_MARGIN = 1e-7
"""The rows without the load are kept this far inside their band (in units of the band's norm, e.g. the stall
torque). Outside it the evaluator calls a point unrealizable (m_load 0, a cliff), and an optimum that rests on it —
within IPOPT's tolerance and the NLP's own discretisation, ~1e-9 — was rejected: the free-base bound of
examples/three_link.toml (-K 6 --fixed-end) fell back to the straight line that way. The rows with the load need no
margin: there a violation only lowers m_load."""

CFLAGS = ("-O1", "-fira-region=one", "-fira-algorithm=priority", "-fPIC", "-shared", "-fno-math-errno")
"""-O1, not the evaluator's -O3: the NLP's source is 2–6 MB (Hessian blocks), -O3 takes twice as long to compile and
the function evaluations are a few per cent of IPOPT's time. Register allocation is most of -O1's time on these
long straight-line functions: one region and the priority colouring compile paper Case 1's K = 4 NLP (2.4 MB) in
10.7 s instead of 14.1 s with IPOPT's time per run unchanged (0.39–0.49 s against 0.40–0.41 s, measured
alternating); -O0 compiles in 4 s but makes a run 50 % slower."""
OPTIONAL_CFLAGS = ("-fira-region=one", "-fira-algorithm=priority")
"""Flags a compiler may not know (GCC's): compiled again without them if the first build fails."""
COMPILE_ENV = "DLCC_NLP_COMPILE"
"""Set to 0 to run the NLP uncompiled (CasADi's virtual machine) and leave the cache alone (the tests do)."""
LIBRARY = "libdlcc_nlp.so"
SOURCE = "dlcc_nlp.c"
META = "meta.json"


@dataclass(frozen=True)
class NlpStructure:
    """What fixes the NLP's functions: the model structure (with its path correction), the number of constraint
    points, RK4 substeps per interval, the counted limit columns, and each interval's coefficient window."""

    model: Structure
    points: int
    substeps: int
    counted: tuple[bool, ...]
    windows: tuple[int, ...]
    width: int
    stages: bool = False
    """Every RK4 stage derivative a variable (the lifted fallback, `optim.nlp.optimize`); else solved inside."""

    @property
    def correction(self) -> PathCorrection:
        assert self.model.correction is not None
        return self.model.correction

    def description(self) -> dict[str, object]:
        s = self.model
        return {"n": s.n, "redundancy": s.redundancy.name, "segments": s.segments, "time_law": s.time_law,
                "correction": repr(s.correction), "support": repr(s.support), "points": self.points,
                "substeps": self.substeps, "counted": list(self.counted), "windows": list(self.windows),
                "width": self.width, "stages": self.stages, "version": NLP_VERSION}


def coefficient_windows(corr: PathCorrection, points: int) -> tuple[tuple[int, ...], int]:
    """Per grid interval of a uniform `points`-point grid on [0, T], the first of the `width` consecutive
    coefficients (per redundancy variable) whose shape functions may be nonzero on it, and that width.

    A cubic B-spline b_j lives on [knot_j, knot_{j+4}]; a shape is one spline or the sum of two (the tied ends).
    The intervals are widened by 1e-9 of T, so rounding of the grid times cannot leave a spline out (the values are
    checked against the window when the NLP is solved, `NlpFunctions.parameters`)."""
    nb = corr.basis_size
    knots = [0.0] * (DEGREE + 1) + list(corr.knots()) + [1.0] * (DEGREE + 1)
    shapes = [{j} for j in range(2, nb - 2)]
    if corr.free_end:
        shapes.append({nb - 2, nb - 1})
    if corr.free_start:
        shapes.insert(0, {0, 1})
    spans = []
    for i in range(points - 1):
        lo, hi = i / (points - 1) - 1e-9, (i + 1) / (points - 1) + 1e-9
        live = {j for j in range(nb) if knots[j] < hi and knots[j + DEGREE + 1] > lo}
        active = [s for s, parts in enumerate(shapes) if parts & live] or [0]
        spans.append((min(active), max(active)))
    width = min(max(b - a + 1 for a, b in spans), corr.count)
    return tuple(min(a, corr.count - width) for a, _ in spans), width


# ---------------------------------------------------------------------------------------------- layout
@dataclass
class Layout:
    """Sizes and offsets of the NLP's variables x, constraints g and parameters p (all plain ints and lists, kept
    in the cache's meta.json so that a warm process needs no graph)."""

    nq: int
    nx_task: int
    r: int
    k: int
    points: int
    substeps: int
    width: int
    free_start: bool
    n_load: int
    n_gate: int
    load_ub: list[float]
    param_sizes: dict[str, int]
    n_inst: int = 0
    stages: bool = False

    @property
    def n_stage(self) -> int:
        """Stage derivative variables per interval (lifted: all but the first, the point's own qdot)."""
        return self.nq * (4 * self.substeps - 1) if self.stages else 0

    @property
    def n_int(self) -> int:
        """Outputs of one interval block: (lifted) the RK4 stage residuals, and the continuity."""
        return self.nq * 4 * self.substeps if self.stages else self.nq

    @property
    def n_pt(self) -> int:
        return 2 * self.nq + self.n_load + self.n_gate + 1

    @property
    def n_start(self) -> int:
        return self.nx_task + 1 if self.free_start else 0

    @property
    def nvar(self) -> int:
        n = self.points
        return self.r * self.k + 1 + (self.nq if self.free_start else 0) + self.nq * (n - 1) + 2 * self.nq * n \
            + self.n_stage * (n - 1)

    @property
    def ncon(self) -> int:
        n = self.points
        return self.n_start + 2 * self.nq * n + self.n_int * (n - 1) + (self.n_load + self.n_gate + 1) * n

    @property
    def nparam(self) -> int:
        return sum(self.param_sizes.values())

    # variable offsets
    @property
    def i_load(self) -> int:
        return self.r * self.k

    @property
    def i_start(self) -> int:
        return self.r * self.k + 1

    @property
    def i_q(self) -> int:
        return self.i_start + (self.nq if self.free_start else 0)

    @property
    def i_v(self) -> int:
        return self.i_q + self.nq * (self.points - 1)

    @property
    def i_a(self) -> int:
        return self.i_v + self.nq * self.points

    @property
    def i_stage(self) -> int:
        return self.i_a + self.nq * self.points

    def q_index(self, i: int) -> np.ndarray:
        """x indices of point i's joint state; the kept start pose (a parameter) is indexed past x."""
        if i == 0:
            return np.arange(self.nq) + (self.i_start if self.free_start else self.nvar)
        return self.i_q + self.nq * (i - 1) + np.arange(self.nq)

    def window_index(self, start: int) -> np.ndarray:
        """x indices of vec(c[:, start:start + width]) (c is vec'd column by column)."""
        return np.array([(start + w) * self.r + rho for w in range(self.width) for rho in range(self.r)])

    def eq_offset(self, i: int) -> int:
        return self.n_start + i * (2 * self.nq + self.n_int)

    @property
    def g_tau(self) -> int:
        return self.eq_offset(self.points - 1) + 2 * self.nq

    @property
    def g_speed(self) -> int:
        return self.g_tau + self.n_load * self.points

    @property
    def g_det(self) -> int:
        return self.g_speed + self.n_gate * self.points

    def to_json(self) -> dict[str, object]:
        return dict(self.__dict__)


PARAM_ORDER = ("p", "limits", "waypoints", "durations", "times", "q0", "basis_point", "basis_interval")


def point_instants(times: np.ndarray, substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """The instants where the NLP evaluates the reference: the grid points, and per interval its RK4 stage instants
    in the order the interval block uses them (each computed by the same arithmetic as in the block)."""
    out = []
    for i in range(len(times) - 1):
        h = (times[i + 1] - times[i]) / substeps
        for j in range(substeps):
            t0 = times[i] + j * h
            out += ([t0] if j > 0 else []) + [t0 + h / 2, t0 + h]
    return np.asarray(times, dtype=float), np.array(out, dtype=float).reshape(len(times) - 1, 3 * substeps - 1)


# ---------------------------------------------------------------------------------------------- the blocks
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


class _Blocks:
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

        def stage(zk: ca.SX, rhs: ca.SX) -> ca.SX:
            """The stage derivative at zk: solved, or (lifted) the next variable with its residual."""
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

    def functions(self, name: str, block: tuple[ca.SX, ca.SX, ca.SX]) -> tuple[ca.Function, ...]:
        """(value, Jacobian nonzeros, triu Hessian nonzeros of lamᵀy) of one block, and their sparsities."""
        u, data, y = block
        lam = ca.SX.sym("lam", y.numel())
        jac = ca.jacobian(y, u)
        hess = ca.triu(ca.hessian(ca.dot(lam, y), u)[0])
        nz_j = ca.sparsity_cast(jac, ca.Sparsity.dense(jac.nnz(), 1))
        nz_h = ca.sparsity_cast(hess, ca.Sparsity.dense(hess.nnz(), 1))
        f = ca.Function(f"{name}_y", [u, data, *self.glob], [y])
        fj = ca.Function(f"{name}_jac", [u, data, *self.glob], [nz_j])
        fh = ca.Function(f"{name}_hess", [u, lam, data, *self.glob], [nz_h])
        return f, fj, fh, jac.sparsity(), hess.sparsity()


def _assembly(triplets: list[tuple[np.ndarray, np.ndarray, np.ndarray]], shape: tuple[int, int]
              ) -> tuple[ca.Sparsity, list[np.ndarray], np.ndarray]:
    """The sparsity of a matrix whose nonzeros are sums of source values (triplets of rows, cols, source indices),
    and how `_summed` adds them up: the nonzeros ordered by their number of sources, most first, and per level k
    the k-th source (in increasing source order) of each of the nonzeros that have more than k (a prefix of that
    order); then where each nonzero ends up in `_summed`'s concatenation."""
    rows = np.concatenate([t[0] for t in triplets])
    cols = np.concatenate([t[1] for t in triplets])
    src = np.concatenate([t[2] for t in triplets])
    order = np.lexsort((src, rows, cols))
    rows, cols, src = rows[order], cols[order], src[order]
    new = np.ones(rows.size, dtype=bool)
    new[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
    target = np.cumsum(new) - 1
    rank = np.arange(rows.size) - np.flatnonzero(new)[target]  # the source's place among its nonzero's sources
    ur, uc = rows[new], cols[new]
    colind = np.searchsorted(uc, np.arange(shape[1] + 1))
    sp = ca.Sparsity(shape[0], shape[1], colind.tolist(), ur.tolist())
    count = np.bincount(target)
    by_count = np.argsort(-count, kind="stable")
    place = np.empty_like(by_count)
    place[by_count] = np.arange(by_count.size)
    levels = []
    for k in range(int(count.max())):
        level = np.empty(int(np.sum(count > k)), dtype=int)
        level[place[target[rank == k]]] = src[rank == k]
        levels.append(level)
    done = [by_count[levels[k + 1].size if k + 1 < len(levels) else 0: levels[k].size] for k in range(len(levels))]
    where = np.empty(count.size, dtype=int)
    where[np.concatenate(done)] = np.arange(count.size)
    return sp, levels, where


def _summed(src: ca.MX, levels: list[np.ndarray], where: np.ndarray) -> ca.MX:
    """The nonzeros of `_assembly`, each its sources added in increasing source order, s_a + s_b + ...: the
    arithmetic of the product by a constant 0/1 matrix that assembled them before (casadi_mtimes adds the sources
    one after another into a zeroed entry; the values are the same, up to the sign of an exact zero), without that
    product's sparse bookkeeping (a quarter of a Hessian evaluation). Each level adds one source to the nonzeros
    that have that many; those with no more are done."""
    acc = src[levels[0].tolist()]
    done = []
    for level in levels[1:]:
        if level.size < acc.numel():
            done.append(acc[level.size:])
        acc = acc[:level.size] + src[level.tolist()]
    done.append(acc)
    return ca.vertcat(*done)[where.tolist()]


def build_functions(model: Model, st: NlpStructure) -> tuple[list[ca.Function], Layout]:
    """Every function the solver and `LoadNLP` need, as CasADi Functions, and the layout."""
    b = _Blocks(model, st)
    corr = st.correction
    n, sub, nq, width = st.points, st.substeps, model.nq, st.width
    sizes = {"p": model.params.p.numel(), "limits": sum(s.numel() for s in model.limit_symbols()),
             "waypoints": model.nx * (st.model.segments + 1), "durations": st.model.segments, "times": n,
             "q0": nq, "basis_point": 3 * width * n, "basis_interval": (3 * sub - 1) * width * (n - 1)}
    lay = Layout(nq, model.nx, b.r, corr.count, n, sub, width, corr.free_start, b.n_load, b.n_gate, b.load_ub,
                 sizes, n + (n - 1) * (3 * sub - 1), st.stages)
    x, par = ca.MX.sym("x", lay.nvar), ca.MX.sym("p", lay.nparam)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", lay.ncon)
    parts = dict(zip(PARAM_ORDER, ca.vertsplit(par, np.cumsum([0, *[sizes[k] for k in PARAM_ORDER]]).tolist()),
                     strict=True))
    limit_parts = ca.vertsplit(parts["limits"], np.cumsum([0, *[s.numel() for s in model.limit_symbols()]]).tolist())
    glob = [parts["p"], *limit_parts, ca.reshape(parts["waypoints"], model.nx, st.model.segments + 1),
            parts["durations"]]
    xe = ca.vertcat(x, parts["q0"])
    times = parts["times"].T
    pieces = []  # (functions, sparsities, U index (nu x calls), rows (ny x calls), data MX)
    win = [st.windows[min(i, n - 2)] for i in range(n)]
    idx_pt = np.stack([np.concatenate([lay.q_index(i), lay.i_v + nq * i + np.arange(nq), lay.i_a + nq * i +
                                       np.arange(nq), lay.window_index(win[i]), [lay.i_load]]) for i in range(n)], 1)
    rows_pt = np.stack([np.concatenate([lay.eq_offset(i) + np.arange(2 * nq), lay.g_tau + lay.n_load * i +
                                        np.arange(lay.n_load), lay.g_speed + lay.n_gate * i + np.arange(lay.n_gate),
                                        [lay.g_det + i]]) for i in range(n)], 1)
    data_pt = ca.vertcat(times, ca.reshape(parts["basis_point"], 3 * width, n))
    pieces.append((b.functions("point", b.point), idx_pt, rows_pt, data_pt))
    idx_int = np.stack([np.concatenate([lay.q_index(i), lay.i_v + nq * i + np.arange(nq),
                                        lay.i_stage + lay.n_stage * i + np.arange(lay.n_stage), lay.q_index(i + 1),
                                        lay.window_index(st.windows[i])]) for i in range(n - 1)], 1)
    rows_int = np.stack([lay.eq_offset(i) + 2 * nq + np.arange(lay.n_int) for i in range(n - 1)], 1)
    data_int = ca.vertcat(times[:, 0:n - 1], times[:, 1:n],
                          ca.reshape(parts["basis_interval"], (3 * sub - 1) * width, n - 1))
    pieces.append((b.functions("interval", b.interval), idx_int, rows_int, data_int))
    if b.start is not None:
        idx_s = np.concatenate([lay.q_index(0), lay.window_index(st.windows[0])])[:, None]
        rows_s = np.arange(lay.n_start)[:, None]
        data_s = ca.vertcat(times[:, 0], parts["basis_point"][:width], parts["q0"][2])  # s0 at t_0, heading
        pieces.append((b.functions("start", b.start), idx_s, rows_s, data_s))

    g_src, jac_src, hess_src = [], [], []
    g_trip, jac_trip, hess_trip = [], [], []
    off = {"g": 0, "j": 0, "h": 0}
    for (f, fj, fh, sp_j, sp_h), idx, rows, data in pieces:
        calls = idx.shape[1]
        u = ca.reshape(xe[idx.ravel(order="F").tolist()], idx.shape[0], calls)
        lam = ca.reshape(lam_g[rows.ravel(order="F").tolist()], rows.shape[0], calls)
        shared = [True] * len(glob)  # the robot's and task's numbers: one copy for every call, not one per call
        g_src.append(ca.vec(f.map(calls, [False, False, *shared], [False])(u, data, *glob)))
        jac_src.append(ca.vec(fj.map(calls, [False, False, *shared], [False])(u, data, *glob)))
        hess_src.append(ca.vec(fh.map(calls, [False, False, False, *shared], [False])(u, lam, data, *glob)))
        g_trip.append((rows.ravel(order="F"), np.zeros(rows.size, dtype=int), off["g"] + np.arange(rows.size)))
        off["g"] += rows.size
        jr, jc = (np.array(v, dtype=int) for v in sp_j.get_triplet())
        hr, hc = (np.array(v, dtype=int) for v in sp_h.get_triplet())
        for c in range(calls):
            gr, gc = rows[jr, c], idx[jc, c]
            keep = gc < lay.nvar
            jac_trip.append((gr[keep], gc[keep], off["j"] + c * jr.size + np.flatnonzero(keep)))
            a, bb = idx[hr, c], idx[hc, c]
            keep = (a < lay.nvar) & (bb < lay.nvar)
            hess_trip.append((np.minimum(a, bb)[keep], np.maximum(a, bb)[keep],
                              off["h"] + c * hr.size + np.flatnonzero(keep)))
        off["j"] += calls * jr.size
        off["h"] += calls * hr.size
    sp_g, *sum_g = _assembly(g_trip, (lay.ncon, 1))
    assert sp_g.nnz() == lay.ncon and len(sum_g[0]) == 1, "every constraint row from exactly one block"
    g = _summed(ca.vertcat(*g_src), *sum_g)
    sp_jac, *sum_jac = _assembly(jac_trip, (lay.ncon, lay.nvar))
    jac = ca.sparsity_cast(_summed(ca.vertcat(*jac_src), *sum_jac), sp_jac)
    sp_hess, *sum_hess = _assembly(hess_trip, (lay.nvar, lay.nvar))
    hess = ca.sparsity_cast(_summed(ca.vertcat(*hess_src), *sum_hess), sp_hess)  # f is linear: no lam_f term
    f = -x[lay.i_load]
    grad_f = ca.DM.zeros(lay.nvar)
    grad_f[lay.i_load] = -1.0
    xp = ["x", "p"]
    fns = [ca.Function("nlp", [x, par], [f, g], xp, ["f", "g"]),
           ca.Function("nlp_f", [x, par], [f], xp, ["f"]),
           ca.Function("nlp_g", [x, par], [g], xp, ["g"]),
           ca.Function("nlp_grad_f", [x, par], [f, grad_f], xp, ["f", "grad_f_x"]),
           ca.Function("nlp_jac_g", [x, par], [g, jac], xp, ["g", "jac_g_x"]),
           ca.Function("nlp_hess_l", [x, par, lam_f, lam_g], [hess], [*xp, "lam_f", "lam_g"],
                       ["triu_hess_gamma_x_x"]),
           # lam_p is not computed (calc_lam_p off): its gradient is not needed
           ca.Function("nlp_grad", [x, par, lam_f, lam_g], [f, g, lam_f * grad_f + ca.mtimes(jac.T, lam_g),
                                                            ca.MX(lay.nparam, 1)],
                       [*xp, "lam_f", "lam_g"], ["f", "g", "grad_gamma_x", "grad_gamma_p"]),
           b.bounds, _basis_function(corr, lay.n_inst), _guess_function(model, st, lay)]
    return fns, lay


def _basis_function(corr: PathCorrection, count: int) -> ca.Function:
    """tau (1 x count) -> the shape functions and their first two tau-derivatives, each (K x count)."""
    tau = ca.SX.sym("tau")
    shape = corr.functions(tau)
    d1 = ca.jacobian(shape, tau)
    d2 = ca.jacobian(d1, tau)
    return ca.Function("shape", [tau], [shape, d1, d2]).map("basis", "serial", count, [], [])


def _guess_function(model: Model, st: NlpStructure, lay: Layout) -> ca.Function:
    """(c, q0, p) -> the NLP variables but c and the load, by explicit RK4 integration from q0 (warm starts)."""
    c, q0, par = ca.MX.sym("c", lay.r, lay.k), ca.MX.sym("q0", lay.nq), ca.MX.sym("p", lay.nparam)
    sizes = lay.param_sizes
    parts = dict(zip(PARAM_ORDER, ca.vertsplit(par, np.cumsum([0, *[sizes[k] for k in PARAM_ORDER]]).tolist()),
                     strict=True))
    p, d, times = parts["p"], parts["durations"], parts["times"]
    w = ca.reshape(parts["waypoints"], model.nx, st.model.segments + 1)
    t_sym = ca.SX.sym("t")
    task, _ = model.task_symbols()
    _, xd, xdd = model.reference_expr(t_sym, *task)
    qdot, qddot = model.rates_expr(xd, xdd)
    rates = ca.Function("rates", [model.q, t_sym, model.params.p, *task], [qdot, qddot])
    step = model.step(st.substeps, stages=True)
    q = q0
    qs, vs, accs, stages = ([q0] if lay.free_start else []), [], [], []
    for i in range(lay.points):
        v, a = rates(q, times[i], p, w, d, c)
        vs.append(v)
        accs.append(a)
        if i == lay.points - 1:
            break
        q, ks = step(q, times[i], times[i + 1], p, w, d, c)
        qs.append(q)
        if lay.stages:
            stages.append(ks[:, 1:])  # the first stage is the point's own qdot, a variable already
    return ca.Function("guess", [c, q0, par], [ca.vertcat(*qs, *vs, *accs, *[ca.vec(s_) for s_ in stages])])


# ---------------------------------------------------------------------------------------------- cache
@dataclass
class NlpBuild:
    """Where an NLP's functions came from and what it cost (s)."""

    key: str
    path: Path | None
    cached: bool
    build_s: float = 0.0
    generate_s: float = 0.0
    compile_s: float = 0.0
    load_s: float = 0.0
    compiled: bool = True


@dataclass
class NlpFunctions:
    """The functions of one structure's NLP: a solver per IPOPT option set, the gate bounds, the B-spline values
    and the warm-start integration. `library` is the compiled library (None: uncompiled, `functions` instead)."""

    structure: NlpStructure
    layout: Layout
    bounds: ca.Function
    basis: ca.Function
    guess: ca.Function
    build: NlpBuild
    library: Path | None = None
    functions: dict[str, ca.Function] = field(default_factory=dict)
    _solvers: dict[tuple, ca.Function] = field(default_factory=dict)

    def solver(self, max_iter: int, max_seconds: float, verbose: bool = False) -> ca.Function:
        """IPOPT on this NLP (made once per option set: from the library, a load; uncompiled, a small MX graph)."""
        key = (max_iter, max_seconds, verbose)
        if key not in self._solvers:
            opts = {**IPOPT_OPTIONS, "ipopt.print_level": 5 if verbose else 0, "ipopt.max_iter": max_iter,
                    "ipopt.max_wall_time": max_seconds}
            if self.library is not None:
                self._solvers[key] = ca.nlpsol("dlcc_load", "ipopt", str(self.library), opts)
            else:
                by = self.functions
                x, par = ca.MX.sym("x", self.layout.nvar), ca.MX.sym("p", self.layout.nparam)
                f, g = by["nlp"](x, par)
                opts.update(grad_f=by["nlp_grad_f"], jac_g=by["nlp_jac_g"], hess_lag=by["nlp_hess_l"])
                self._solvers[key] = ca.nlpsol("dlcc_load", "ipopt", {"x": x, "p": par, "f": f, "g": g}, opts)
        return self._solvers[key]


def lookup_key(model: Model, st: NlpStructure, cc: str | None) -> str:
    """The index entry's name: the structure (the task expression itself, `build.structure_identity`), the
    generating code (`dlcc_sym` and `optim`), compiler, flags and CasADi: no graph needed."""
    from dlcc_sym.compiled.build import code_hash, structure_identity

    doc = {"structure": st.description(), "identity": structure_identity(model), "casadi": ca.__version__,
           "code": code_hash("optim"), "compiler": cc,
           "flags": list(CFLAGS)}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def cache_key(st: NlpStructure, source: str, cc: str) -> str:
    """Hash of the generated source, the structure, compiler, flags and CasADi (the library's folder name)."""
    doc = {"structure": st.description(), "casadi": ca.__version__, "compiler": cc, "flags": list(CFLAGS),
           "source": hashlib.sha256(source.encode()).hexdigest()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def _write_atomic(path: Path, data: str | bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


IPOPT_OPTIONS = {"print_time": False, "calc_lam_p": False, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
                 "ipopt.constr_viol_tol": 1e-10, "ipopt.mu_strategy": "adaptive",
                 # AMF ordering without MUMPS scaling: ~35 % less time per iteration on these banded KKT systems
                 "ipopt.mumps_pivot_order": 2, "ipopt.mumps_scaling": 0}

_memo: dict[NlpStructure, NlpFunctions] = {}
_building: dict[NlpStructure, Future] = {}
"""Structures being built now, by the thread that resolves the future (`nlp_functions`)."""
_lock = threading.Lock()
_warned: list[str] = []


def warn_once(message: str) -> None:
    """One warning per process that the NLP runs uncompiled (the evaluator warns for its own kernels)."""
    if not _warned:
        _warned.append(message)
        log.warning(message)


def clear_memo() -> None:
    """Forget the NLPs built or loaded in this process (the disk cache stays)."""
    _memo.clear()


def nlp_functions(model: Model, st: NlpStructure) -> NlpFunctions:
    """The NLP of `st`: from this process's memo, the disk cache, or built (and compiled into the cache); one build
    per structure at a time (another thread's, e.g. `compile_ahead`'s, is waited for)."""
    with _lock:
        if st in _memo:
            return _memo[st]
        pending = _building.get(st)
        if pending is None:
            _building[st] = mine = Future()
    if pending is not None:
        return pending.result()
    try:
        fns = _load_or_build(model, st)
    except BaseException as exc:
        with _lock:
            del _building[st]
        mine.set_exception(exc)
        raise
    with _lock:
        _memo[st] = fns
        del _building[st]
    mine.set_result(fns)
    return fns


def compile_ahead(items: Iterable[tuple[Model, NlpStructure]]) -> list[Future]:
    """Build and compile, in background threads, the NLPs of `items` that are neither in this process nor in the
    disk cache, so that their compilers run side by side, one per core (a cold Case 2 NLP is ~40 s of gcc, a
    study needs four); `nlp_functions` then waits for its structure's. Returns the started builds' futures: a
    caller that stops early cancels them (the queued ones do not run; an exiting interpreter would wait for them
    all). Nothing is started uncompiled (`DLCC_NLP_COMPILE=0`) or without a compiler: a build there is a few
    tenths of a second of CasADi, which runs under its own global lock anyway. A failed build is the caller's own
    `nlp_functions` error again."""
    from dlcc_sym.compiled.build import find_compiler

    cc = find_compiler() if os.environ.get(COMPILE_ENV, "1") != "0" else None
    if cc is None:
        return []
    started = []
    for model, st in items:
        with _lock:
            known = st in _memo or st in _building
        if known or _index_path(model, st, cc).exists():
            continue
        started.append(_ahead().submit(_quietly, model, st))
    return started


def _quietly(model: Model, st: NlpStructure) -> None:
    with contextlib.suppress(Exception):  # raised again where the structure is needed
        nlp_functions(model, st)


@functools.cache
def _ahead() -> ThreadPoolExecutor:
    from dlcc_sym.compiled.build import cores

    return ThreadPoolExecutor(cores(), thread_name_prefix="dlcc-nlp-build")


def _index_path(model: Model, st: NlpStructure, cc: str | None) -> Path:
    """The disk cache's index entry of `st` (`lookup_key`), which names its library."""
    from dlcc_sym.compiled.build import cache_dir

    return cache_dir() / "nlp" / "index" / f"{lookup_key(model, st, cc)}.json"


def _load_or_build(model: Model, st: NlpStructure) -> NlpFunctions:
    from dlcc_sym.compiled.build import _locked, cache_dir, find_compiler

    compile_ = os.environ.get(COMPILE_ENV, "1") != "0"
    cc = find_compiler() if compile_ else None
    root = cache_dir() / "nlp"
    index = _index_path(model, st, cc)
    if cc is None:
        return _build(model, st, compile_, cc, root, index)
    hit = _cached(st, root, index)
    if hit is not None:
        return hit
    with _locked(index):  # another process building the same NLP: wait for it, then take its library
        hit = _cached(st, root, index)
        return hit if hit is not None else _build(model, st, compile_, cc, root, index)


def _cached(st: NlpStructure, root: Path, index: Path) -> NlpFunctions | None:
    """The library the index entry names, loaded; None if there is none (or it is unusable)."""
    if not index.exists():
        return None
    try:
        meta = json.loads(index.read_text())
        lib = root / meta["key"] / LIBRARY
        if lib.exists():
            return _load(st, Layout(**meta["layout"]), lib, NlpBuild(meta["key"], lib, True))
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as exc:
        log.info("NLP cache entry %s unusable (%s): building", index, exc)
    return None


def _build(model: Model, st: NlpStructure, compile_: bool, cc: str | None, root: Path, index: Path
           ) -> NlpFunctions:
    from dlcc_sym.compiled.build import _run_compiler
    from dlcc_sym.errors import CodegenError

    t0 = time.perf_counter()
    fns, lay = build_functions(model, st)
    info = NlpBuild("", None, False, build_s=time.perf_counter() - t0)
    if not compile_:
        return _uncompiled(st, lay, fns, info)
    if cc is None:
        warn_once("no C compiler found (set CC, or install gcc): the optimiser's NLP runs uncompiled (slower)")
        return _uncompiled(st, lay, fns, info)
    try:
        t1 = time.perf_counter()
        cg = ca.CodeGenerator(SOURCE, {"with_header": False, "verbose": False})
        for f in fns:
            cg.add(f)
        source = cg.dump()
        key = cache_key(st, source, cc)
        info.key = key
        info.generate_s = time.perf_counter() - t1
        folder = root / key
        lib = folder / LIBRARY
        if not lib.exists():
            folder.mkdir(parents=True, exist_ok=True)
            # each file replaced whole: parallel workers compiling the same key see an old copy or a new one
            _write_atomic(folder / SOURCE, source)
            fd, tmp = tempfile.mkstemp(suffix=".so", dir=folder)
            os.close(fd)
            try:
                try:
                    _run_compiler(cc, [*CFLAGS, str(folder / SOURCE), "-o", tmp, "-lm"])
                except CodegenError:  # e.g. clang, which has no -fira-*: the plain -O1 build
                    _run_compiler(cc, [*[f for f in CFLAGS if f not in OPTIONAL_CFLAGS], str(folder / SOURCE),
                                       "-o", tmp, "-lm"])
                os.replace(tmp, lib)
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
            info.compile_s = time.perf_counter() - t1 - info.generate_s
        info.path = lib
        meta = {"key": key, "structure": st.description(), "layout": lay.to_json()}
        _write_atomic(folder / META, json.dumps(meta, indent=1) + "\n")
        index.parent.mkdir(parents=True, exist_ok=True)
        _write_atomic(index, json.dumps(meta) + "\n")
        return _load(st, lay, lib, info)
    except (CodegenError, OSError, RuntimeError) as exc:
        warn_once(f"compiling the optimiser's NLP failed ({str(exc).splitlines()[0]}): it runs uncompiled (slower)")
        return _uncompiled(st, lay, fns, info)


def _load(st: NlpStructure, lay: Layout, lib: Path, info: NlpBuild) -> NlpFunctions:
    t0 = time.perf_counter()
    out = NlpFunctions(st, lay, ca.external("gate_bounds", str(lib)), ca.external("basis", str(lib)),
                       ca.external("guess", str(lib)), info, library=lib)
    info.load_s = time.perf_counter() - t0
    return out


def _uncompiled(st: NlpStructure, lay: Layout, fns: list[ca.Function], info: NlpBuild) -> NlpFunctions:
    by = {f.name(): f for f in fns}
    info.compiled = False
    return NlpFunctions(st, lay, by["gate_bounds"], by["basis"], by["guess"], info, functions=by)
