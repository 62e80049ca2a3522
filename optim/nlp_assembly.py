"""The load NLP's functions from its blocks: each block mapped over the grid points or intervals, the NLP's
sparse Jacobian and Hessian as the mapped blocks' nonzeros summed into place (`assembly`, `summed`), and the
functions `LoadNLP` needs besides the solver's (gate bounds, B-spline values, the warm-start integration).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from dlcc_sym.chain.model import Model
from dlcc_sym.model.correction import PathCorrection
from optim.nlp_blocks import BlockSet, block_set
from optim.nlp_layout import PARAM_ORDER, Layout, NlpStructure


def assembly(triplets: list[tuple[np.ndarray, np.ndarray, np.ndarray]], shape: tuple[int, int]
              ) -> tuple[ca.Sparsity, list[np.ndarray], np.ndarray]:
    """The sparsity of a matrix whose nonzeros are sums of source values (triplets of rows, cols, source indices),
    and how `summed` adds them up: the nonzeros ordered by their number of sources, most first, and per level k
    the k-th source (in increasing source order) of each of the nonzeros that have more than k (a prefix of that
    order); then where each nonzero ends up in `summed`'s concatenation."""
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


def summed(src: ca.MX, levels: list[np.ndarray], where: np.ndarray) -> ca.MX:
    """The nonzeros of `assembly`, each its sources added in increasing source order, s_a + s_b + ...: the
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


def assemble(pieces: list, nvar: int, ncon: int, xe: ca.MX, lam_g: ca.MX, glob: list[ca.MX]
             ) -> tuple[ca.MX, ca.MX, ca.MX]:
    """g, its Jacobian and the triangle of the Hessian of lamᵀg of an NLP of `nvar` variables and `ncon` rows made
    of blocks: `pieces` are (the block's value, Jacobian and Hessian functions and their sparsities, its variables'
    indices into `xe` (nu x calls; an index >= nvar reads a parameter), its rows (ny x calls), its data (MX, one
    column per call)). Each block is mapped over its calls, the robot's and task's numbers `glob` one copy for
    every call, and the nonzeros are summed into place (`assembly`, `summed`). Both NLPs (the load NLP's and the
    free time law's) are assembled here."""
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
            keep = gc < nvar
            jac_trip.append((gr[keep], gc[keep], off["j"] + c * jr.size + np.flatnonzero(keep)))
            a, bb = idx[hr, c], idx[hc, c]
            keep = (a < nvar) & (bb < nvar)
            hess_trip.append((np.minimum(a, bb)[keep], np.maximum(a, bb)[keep],
                              off["h"] + c * hr.size + np.flatnonzero(keep)))
        off["j"] += calls * jr.size
        off["h"] += calls * hr.size
    sp_g, *sum_g = assembly(g_trip, (ncon, 1))
    assert sp_g.nnz() == ncon, "every constraint row from a block (a sum over calls: the continuous torque's)"
    g = summed(ca.vertcat(*g_src), *sum_g)
    sp_jac, *sum_jac = assembly(jac_trip, (ncon, nvar))
    jac = ca.sparsity_cast(summed(ca.vertcat(*jac_src), *sum_jac), sp_jac)
    sp_hess, *sum_hess = assembly(hess_trip, (nvar, nvar))
    hess = ca.sparsity_cast(summed(ca.vertcat(*hess_src), *sum_hess), sp_hess)  # f is linear: no lam_f term
    return g, jac, hess


def build_functions(model: Model, st: NlpStructure, blocks: BlockSet | None = None
                    ) -> tuple[list[ca.Function], Layout]:
    """Every function the solver and `LoadNLP` need, as CasADi Functions, and the layout; from `blocks` (e.g.
    with a compiled library's derivatives, `BlockSet.with_library`) or blocks built here."""
    b = blocks if blocks is not None else block_set(model, st)
    corr = st.correction
    n, sub, nq, width = st.points, st.substeps, model.nq, st.width
    sizes = {"p": model.params.p.numel(), "limits": sum(s.numel() for s in model.limit_symbols()),
             "waypoints": model.nx * (st.model.segments + 1), "durations": st.model.segments, "times": n,
             "q0": nq, "basis_point": 3 * width * n, "basis_interval": (3 * sub - 1) * width * (n - 1),
             "path": sum(path.count + 2 for path in st.paths)}
    lay = Layout(nq, model.nx, b.r, corr.count, n, sub, width, corr.free_start, b.n_load, b.n_gate, b.load_ub,
                 sizes, n + (n - 1) * (3 * sub - 1), st.stages, b.n_path)
    x, par = ca.MX.sym("x", lay.nvar), ca.MX.sym("p", lay.nparam)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", lay.ncon)
    parts = dict(zip(PARAM_ORDER, ca.vertsplit(par, np.cumsum([0, *[sizes[k] for k in PARAM_ORDER]]).tolist()),
                     strict=True))
    limit_parts = ca.vertsplit(parts["limits"], np.cumsum([0, *[s.numel() for s in model.limit_symbols()]]).tolist())
    glob = [parts["p"], *limit_parts, ca.reshape(parts["waypoints"], model.nx, st.model.segments + 1),
            parts["durations"]]
    xe = ca.vertcat(x, parts["q0"], 0)  # what the blocks read: x, the kept start pose, a zero (`Layout.i_zero`)
    times = parts["times"].T
    pieces = []  # (functions, sparsities, U index (nu x calls), rows (ny x calls), data MX)
    win = [st.windows[min(i, n - 2)] for i in range(n)]
    idx_pt = np.stack([np.concatenate([lay.q_index(i), lay.i_v + nq * i + np.arange(nq), lay.i_a + nq * i +
                                       np.arange(nq), lay.window_index(win[i]), [lay.i_load]]) for i in range(n)], 1)
    rows_pt = np.stack([np.concatenate([lay.eq_offset(i) + np.arange(2 * nq), lay.g_tau + lay.n_load * i +
                                        np.arange(lay.n_load), lay.g_speed + lay.n_gate * i + np.arange(lay.n_gate),
                                        [lay.g_det + i]]) for i in range(n)], 1)
    data_pt = ca.vertcat(times, ca.reshape(parts["basis_point"], 3 * width, n))
    pieces.append((b.pieces["point"], idx_pt, rows_pt, data_pt))
    idx_int = np.stack([np.concatenate([lay.q_index(i), lay.i_v + nq * i + np.arange(nq),
                                        lay.i_stage + lay.n_stage * i + np.arange(lay.n_stage), lay.q_index(i + 1),
                                        lay.window_index(st.windows[i])]) for i in range(n - 1)], 1)
    rows_int = np.stack([lay.eq_offset(i) + 2 * nq + np.arange(lay.n_int) for i in range(n - 1)], 1)
    data_int = ca.vertcat(times[:, 0:n - 1], times[:, 1:n],
                          ca.reshape(parts["basis_interval"], (3 * sub - 1) * width, n - 1))
    pieces.append((b.pieces["interval"], idx_int, rows_int, data_int))
    idx_r = np.stack([np.concatenate([lay.q_index(i), [lay.i_load]]) for i in (0, n - 1)], 1)
    rows_r = np.stack([lay.g_rest + lay.n_load * j + np.arange(lay.n_load) for j in range(2)], 1)
    pieces.append((b.pieces["rest"], idx_r, rows_r, ca.MX(0, 2)))
    if "start" in b.pieces:
        idx_s = np.concatenate([lay.q_index(0), lay.window_index(st.windows[0])])[:, None]
        rows_s = np.arange(lay.n_start)[:, None]
        data_s = ca.vertcat(times[:, 0], parts["basis_point"][:width], parts["q0"][2])  # s0 at t_0, heading
        pieces.append((b.pieces["start"], idx_s, rows_s, data_s))

    row, at = lay.g_path, 0
    for path in st.paths:  # per whole-path limit one row per carried column and side, summed over the points and rests
        nc, key = path.count, path.kind.nlp_key
        scale, rests = parts["path"][at:at + nc], parts["path"][at + nc:at + nc + 2]
        dt = times[:, 1:] - times[:, :-1]
        weights = (ca.horzcat(0, dt) + ca.horzcat(dt, 0)) / 2  # the trapezoidal rule on the constraint grid
        rows = (row + np.arange(2 * nc))[:, None]
        idx_path = np.stack([np.concatenate([lay.q_index(i), lay.i_v + nq * i + np.arange(nq), lay.i_a + nq * i +
                                             np.arange(nq), [lay.i_load]]) for i in range(n)], 1)
        pieces.append((b.pieces[key], idx_path, np.repeat(rows, n, axis=1), ca.mtimes(scale, weights)))
        idx_rr = np.stack([np.concatenate([lay.q_index(i), [lay.i_load]]) for i in (0, n - 1)], 1)
        pieces.append((b.pieces[f"{key}_rest"], idx_rr, np.repeat(rows, 2, axis=1), ca.mtimes(scale, rests.T)))
        row, at = row + 2 * nc, at + nc + 2

    g, jac, hess = assemble(pieces, lay.nvar, lay.ncon, xe, lam_g, glob)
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


