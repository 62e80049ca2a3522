"""The SX kernels of one model structure (setup, point, fused, substep, rk4, other), the symbolic block solve
of J_a, and the same kernels looped on CasADi's virtual machine (the fallback without a C compiler).

See the package docstring for what each kernel computes; `csource` turns them into C.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca

from ..chain.model import Model, Structure
from ..chain.steps import hermite_step, min_total_steps
from ..errors import ParameterError
from ..limits.limits import intersect_function
from . import trig

INPUTS = ("q0", "t", "p", "waypoints", "durations", "trial_load", "stall", "no_load")
"""The inputs every structure has, in `Model.trajectory_inputs`' order; coefficients and support follow when the
structure has them."""


# ---------------------------------------------------------------------------------------------- symbolic solve
def block_solve(a: ca.SX, b: ca.SX) -> ca.SX:
    """x with a·x = b, by forward substitution over the block triangular form of a's sparsity.

    `ca.solve` on SX permutes to block triangular form but then factorises the whole matrix by one dense QR. J_a is
    mostly known rows (x_f, y_f, angles) and one no-slip row, so its blocks are small: Case 1 splits into
    1+1+1+2, Case 2 into 1+4. Each irreducible diagonal block is solved by `ca.solve` (QR, no pivoting needed), a
    1×1 block by one division. The matrix is singular exactly when a diagonal block is, so this is as robust as the
    dense QR and several times cheaper.
    """
    sp = a.sparsity()
    nb, rowperm, colperm, rowblock, colblock, _, _ = sp.btf()
    ap = a[rowperm, colperm]
    bp = b[rowperm, :]
    parts: list[ca.SX] = []
    for k in range(nb):
        r0, r1 = rowblock[k], rowblock[k + 1]
        c0, c1 = colblock[k], colblock[k + 1]
        rhs = bp[r0:r1, :]
        if c0 > 0:  # casadi's BTF is block lower triangular: subtract the known columns
            rhs = rhs - ca.mtimes(ap[r0:r1, 0:c0], ca.vertcat(*parts))
        blk = ap[r0:r1, c0:c1]
        parts.append(_solve_block(blk, rhs))
    xp = ca.vertcat(*parts)
    x = ca.SX(xp.shape[0], xp.shape[1])
    x[colperm, :] = xp
    return x


def _solve_block(blk: ca.SX, rhs: ca.SX) -> ca.SX:
    """One irreducible diagonal block: 1x1 by a division, 2x2 by Cramer's rule (the same determinant for every
    right-hand side, e.g. qdot's and qddot's, shared by `ca.cse`), larger blocks by `ca.solve` (QR)."""
    n = blk.shape[0]
    if n == 1:
        return rhs / blk
    if n == 2:
        det = blk[0, 0] * blk[1, 1] - blk[0, 1] * blk[1, 0]
        return ca.vertcat((blk[1, 1] * rhs[0, :] - blk[0, 1] * rhs[1, :]) / det,
                          (blk[0, 0] * rhs[1, :] - blk[1, 0] * rhs[0, :]) / det)
    return ca.solve(blk, rhs)


def _elements(outs: list[ca.SX]) -> list[ca.SX]:
    return [o.nz[i] for o in outs for i in range(o.nnz())]


def _frontier(seq: list[ca.SX], post: list[ca.SX]) -> list[ca.SX]:
    """The nodes of `post`'s graph that `seq`'s graph computes too, where `post`'s graph first meets them (no node
    below another), without leaves (inputs, constants): the values post can take from seq instead of recomputing.
    In a deterministic order (the walk's), so the generated source is the same in every process."""
    shared: set[int] = set()
    stack = _elements(seq)
    while stack:
        e = stack.pop()
        h = e.element_hash()
        if h in shared or e.is_leaf():
            continue
        shared.add(h)
        stack.extend(e.dep(i) for i in range(e.n_dep()))
    found: dict[int, ca.SX] = {}
    seen: set[int] = set()
    stack = _elements(post)[::-1]
    while stack:
        e = stack.pop()
        h = e.element_hash()
        if h in seen or e.is_leaf():
            continue
        seen.add(h)
        if h in shared:
            found[h] = e
        else:
            stack.extend(e.dep(i) for i in reversed(range(e.n_dep())))
    return list(found.values())


# ---------------------------------------------------------------------------------------------- kernels
@dataclass
class Kernels:
    """The SX kernels of one model structure and the sizes the C driver needs."""

    structure: Structure
    solve: str = "block"
    trig: str = "poly"
    """"poly": every sin/cos is `trig.sincos`'s arithmetic (the C, the VM and the lanes); "libm": CasADi's sin/cos
    (Model.trajectory's bits, for tests of the loop)."""
    model: Model = field(init=False, repr=False)
    _vm: dict = field(default_factory=dict, init=False, repr=False)
    _fused_graph: tuple = field(default=(), init=False, repr=False, compare=False)
    known: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """`rows` and `outputs` read from the disk cache's index (`build.build_library`): a cached library is called
    without building the SX kernels."""

    def __post_init__(self) -> None:
        if self.solve not in ("block", "qr"):
            raise ParameterError(f"solve must be 'block' or 'qr', got {self.solve!r}")
        if self.trig not in ("poly", "libm"):
            raise ParameterError(f"trig must be 'poly' or 'libm', got {self.trig!r}")
        lin = block_solve if self.solve == "block" else ca.solve
        self.model = Model(self.structure, linear_solve=lin)

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nj(self) -> int:
        return self.model.n + 2

    @property
    def nc(self) -> int:
        """Columns of the capacity table: the motors, then the support's limits (`Model.limits.columns`)."""
        return len(self.model.limits.columns)

    @cached_property
    def outputs(self) -> tuple[str, ...]:
        """The outputs of `Model.trajectory(m)`, in its order; the C driver writes them in the same order."""
        if "outputs" in self.known:
            return tuple(self.known["outputs"])
        return ("q", *self.model.point.name_out())

    @cached_property
    def _symbols(self) -> dict[str, ca.SX]:
        m = self.model
        task, names = m.task_symbols()
        nq = self.nq
        return dict(q=m.q, t=ca.SX.sym("t"), dt=ca.SX.sym("dt"), dt_prev=ca.SX.sym("dt_prev"),
                    history=ca.SX.sym("history"), qdot_prev=ca.SX.sym("qdot_prev", nq),
                    qddot_prev=ca.SX.sym("qddot_prev", nq), p=m.params.p, **dict(zip(names, task, strict=True)),
                    trial_load=ca.SX.sym("trial_load"),
                    **dict(zip(m.limit_names, m.limit_symbols(), strict=True)),
                    **{f"{k}_point": ca.SX.sym(f"{k}_point", self.nc) for k in ("c_lo", "c_hi", "code", "side")})

    @cached_property
    def task_names(self) -> list[str]:
        """waypoints, durations and, with a path correction, coefficients: the reference's inputs."""
        return self.model.task_symbols()[1]

    @property
    def inputs(self) -> tuple[str, ...]:
        """The whole-trajectory inputs, in `Model.trajectory(m)`'s order."""
        return tuple(self.model.trajectory_inputs)

    @property
    def limit_inputs(self) -> list[str]:
        """stall, no_load and, with a support, support: the limits' inputs (`Model.limit_names`)."""
        return self.model.limit_names

    def _point_outputs(self) -> list[ca.SX]:
        s = self._symbols
        o = dict(zip(self.model.point.name_out(), self.model.point(*[s[k] for k in self.model.point.name_in()]),
                     strict=True))
        return [o[k] for k in self.outputs[1:]]

    def _other_outputs(self) -> list[ca.SX]:
        """The load intervals of a point's other side (`Model.point_other`: before a jump, or at rest at the path's
        ends), intersected with the point's (inputs c_lo_point, c_hi_point, code_point, side_point): c_lo, c_hi,
        code, side."""
        s = self._symbols
        fo = self.model.point_other
        o = dict(zip(fo.name_out(), fo(*[s[k] for k in fo.name_in()]), strict=True))
        lims = ("c_lo", "c_hi", "code", "side")
        return intersect_function(self.nc, self.model.limits.empty_codes)(*[s[f"{k}_point"] for k in lims],
                                                                          *[o[k] for k in lims])

    def _next(self, qdot: ca.SX, qddot: ca.SX) -> list[ca.SX]:
        """The two-step Hermite step from (q, t) given the rates there, and whether an RK4 step must replace it."""
        s = self._symbols
        q_next = hermite_step(s["q"], qdot, qddot, s["qdot_prev"], s["qddot_prev"], s["dt"], s["dt_prev"])
        restart = self.model.restart_expr(s["t"], s["dt"], s["dt_prev"], s["history"], s["durations"])
        return [q_next, restart]

    @property
    def invariant_inputs(self) -> list[str]:
        """The inputs that stay fixed along a trajectory: robot, task, trial load and motors."""
        return ["p", *self.task_names, "trial_load", *self.limit_inputs]

    def _raw(self) -> dict[str, tuple[list[str], list[ca.SX], list[str]]]:
        """Each kernel's inputs, output expressions and output names, before hoisting."""
        s = self._symbols
        task = [s[k] for k in self.task_names]
        steps = ["q", "t", "dt", "dt_prev", "history", "qdot_prev", "qddot_prev"]
        point = self._point_outputs()
        qdot, qddot = self.model.rates_at()(s["q"], s["t"], s["p"], *task)
        rk4 = self.model.restart_step(s["q"], s["t"], s["dt"], *task)
        return {
            "point": (["q", "t", "p", *self.task_names, "trial_load", *self.limit_inputs], point,
                      list(self.outputs[1:])),
            "fused": ([*steps, "p", *self.task_names, "trial_load", *self.limit_inputs],
                      point + self._next(point[0], point[1]), list(self.outputs[1:]) + ["q_next", "restart"]),
            "substep": ([*steps, "p", *self.task_names], [*self._next(qdot, qddot), qdot, qddot],
                        ["q_next", "restart", "qdot", "qddot"]),
            "rk4": (["q", "t", "dt", "p", *self.task_names], [rk4], ["q_next"]),
            "other": (["q", "t", "p", *self.task_names, "trial_load", *self.limit_inputs, "c_lo_point", "c_hi_point",
                       "code_point", "side_point"], self._other_outputs(), ["c_lo", "c_hi", "code", "side"]),
        }

    @cached_property
    def _hoisted(self) -> tuple[dict[str, ca.Function], ca.Function]:
        """The kernels with their trajectory-invariant subexpressions (parameter products, reciprocals, motor
        slopes, breakpoints...) moved into one `setup` kernel, evaluated once per trajectory: its output c is an
        extra input of every kernel. `ca.extract_parametric` finds them; values are unchanged (the same operations
        on the same operands, only evaluated once). Then every sin/cos becomes `trig.sincos`'s arithmetic (after
        all differentiation: the derivatives are CasADi's), so the VM, the C and the lanes compute the same IEEE
        operations and no kernel calls libm's trig."""
        s = self._symbols
        raw = self._raw()
        flat = [e for _, outs, _ in raw.values() for e in outs]
        invariant = [s[k] for k in self.invariant_inputs]
        rewritten, symbols, values = ca.extract_parametric(flat, invariant)
        c = ca.SX.sym("c", len(symbols))
        if symbols:
            rewritten = ca.substitute(rewritten, [ca.vertcat(*symbols)], [c])
        kernels, at = {}, 0
        for name, (inputs, outs, out_names) in raw.items():
            part = rewritten[at:at + len(outs)]
            at += len(outs)
            syms = [s[k] for k in inputs] + [c]
            # dense outputs: the C driver copies whole columns, and a structurally zero entry (e.g. qddot under
            # the linear time law) would otherwise shift the nonzeros
            dense = [ca.densify(o) for o in ca.cse(part)]
            f = ca.Function(f"dlcc_{name}", syms, dense, [*inputs, "c"], out_names)
            if self.trig == "poly" and trig.has_trig(f):
                syms, dense = trig.rewritten(f)
                f = ca.Function(f.name(), syms, dense, f.name_in(), f.name_out())
            kernels[name] = f
            if name == "fused":  # cut later (`_cut`), on the (rewritten) fused's own nodes
                self._fused_graph = (syms, [*inputs, "c"], dense, out_names)
        setup = ca.Function("dlcc_setup", invariant, [ca.vertcat(*values) if values else ca.SX(0, 1)],
                            self.invariant_inputs, ["c"])
        return kernels, trig.rewrite(setup) if self.trig == "poly" else setup

    @cached_property
    def _cut(self) -> dict[str, ca.Function]:
        """`step` and `post` (`_split`), made when first needed: only the C source uses them, not the virtual
        machine (a cold run evaluates there while the library compiles)."""
        self._hoisted  # noqa: B018  (keeps fused's graph)
        return self._split(*self._fused_graph)

    @staticmethod
    def _split(syms: list[ca.SX], names: list[str], outs: list[ca.SX], out_names: list[str]
               ) -> dict[str, ca.Function]:
        """`fused` cut in two on its own expression nodes: `step` (qdot, qddot, the step and its restart flag, and
        `cut`: the values the point outputs share with them) and `post` (the point outputs from det on, and `cut`).

        The integration needs only `step`; the point outputs are independent across grid points, so the C driver
        computes them in lanes from `post`'s instructions with the `cut` values loaded instead of recomputed
        (`lanes.emit_kernel(cut=...)`). Both are built on fused's nodes themselves, not rebuilt, so each value is
        computed by the same operations on the same operands as in fused: the bits cannot differ.
        """
        at = {name: i for i, name in enumerate(out_names)}
        seq = [outs[at[k]] for k in ("qdot", "qddot", "q_next", "restart")]
        point = outs[at["qddot"] + 1:at["q_next"]]
        cut = _frontier(seq, point)
        cut_out = ca.vertcat(*cut) if cut else ca.SX(0, 1)
        return {"step": ca.Function("dlcc_step", syms, [*seq, cut_out], names, ["qdot", "qddot", "q_next", "restart",
                                                                               "cut"]),
                "post": ca.Function("dlcc_post", syms, [*point, cut_out], names,
                                    [*out_names[at["qddot"] + 1:at["q_next"]], "cut"])}

    @property
    def n_invariant(self) -> int:
        """Number of hoisted trajectory-invariant values (the size of the kernels' input c)."""
        return self.setup.size1_out(0)

    @property
    def setup(self) -> ca.Function:
        return self._hoisted[1]

    @property
    def point(self) -> ca.Function:
        return self._hoisted[0]["point"]

    @property
    def fused(self) -> ca.Function:
        return self._hoisted[0]["fused"]

    @property
    def substep(self) -> ca.Function:
        return self._hoisted[0]["substep"]

    @property
    def rk4(self) -> ca.Function:
        return self._hoisted[0]["rk4"]

    @property
    def other(self) -> ca.Function:
        return self._hoisted[0]["other"]

    @property
    def step(self) -> ca.Function:
        """fused's step alone, with the values the point outputs share with it (`_split`)."""
        return self._cut["step"]

    @property
    def post(self) -> ca.Function:
        """fused's point outputs from det on, given the `cut` values (`_split`): only emitted as lanes."""
        return self._cut["post"]

    @property
    def functions(self) -> tuple[ca.Function, ...]:
        """The scalar kernels of the C source (`post` is emitted as lanes only)."""
        return self.setup, self.point, self.fused, self.substep, self.rk4, self.other, self.step

    def rows(self) -> list[int]:
        """Rows of each output in `outputs` order (one column per grid point)."""
        if "rows" in self.known:
            return list(self.known["rows"])
        return [self.nq] + [self.point.size1_out(i) for i in range(self.point.n_out())]

    def input_sizes(self) -> dict[str, int]:
        s = self._symbols
        sizes = {"q0": self.nq, "p": s["p"].numel()}
        sizes.update({k: s[k].numel() for k in [*self.task_names, *self.limit_inputs]})
        return sizes

    def op_counts(self) -> dict[str, int]:
        """Number of elementary SX instructions of each kernel (a proxy of its cost)."""
        return {f.name(): f.n_instructions() for f in self.functions}

    # ------------------------------------------------------------------ virtual machine
    def vm_trajectory(self, m: int) -> ca.Function:
        """The same kernels and loop as the C driver, as one CasADi MX Function on an m-point grid.

        Inputs and outputs as `Model.trajectory(m)`; evaluated by CasADi's virtual machine, bit-for-bit the compiled
        library's numbers (the fallback without a C compiler, and the benchmark's VM path).
        """
        if m < 1:
            raise ParameterError("grid: the trajectory needs at least one grid point")
        if m not in self._vm:
            self._vm[m] = self._vm_trajectory(m)
        return self._vm[m]

    def _vm_trajectory(self, m: int) -> ca.Function:
        S = self.model.substeps(m)
        sx = self._symbols
        sym = {k: ca.MX.sym(k, sx[k].sparsity()) for k in self.invariant_inputs}
        q0, tg = ca.MX.sym("q0", self.nq), ca.MX.sym("t", 1, m)
        p, task = sym["p"], [sym[k] for k in self.task_names]
        rest = [*task, sym["trial_load"], *[sym[k] for k in self.limit_inputs]]
        c = self.setup(*[sym[k] for k in self.invariant_inputs])
        if m > 1:
            q, fp, gp = (ca.MX.sym(k, self.nq) for k in ("q", "qdot_prev", "qddot_prev"))
            dtp, hist, ta, tb = (ca.MX.sym(k) for k in ("dt_prev", "history", "ta", "tb"))
            cs = ca.MX.sym("c", c.sparsity())
            dt = (tb - ta) / S  # the C driver's time arithmetic, op for op
            res = self.fused(q, ta, dt, dtp, hist, fp, gp, p, *rest, cs)
            outs_k, (q_h, restart) = self._both_sides(list(res[:-2]), q, ta, p, rest, cs), res[-2:]
            choose = self._restart_switch()
            qn = choose(restart, q, ta, dt, p, *task, cs, q_h)
            f, g = outs_k[0], outs_k[1]
            for i in range(1, S):
                ti = ta + i * dt
                q_h, restart, f, g = self.substep(qn, ti, dt, dt, 1, f, g, p, *task, cs)
                qn = choose(restart, qn, ti, dt, p, *task, cs, q_h)
            interval = ca.Function("interval", [q, fp, gp, dtp, hist, ta, tb, p, *rest, cs],
                                   [qn, f, g, dt, ca.MX(1), *outs_k])
            zero = ca.MX.zeros(self.nq)
            dt0 = (tg[0, 1] - tg[0, 0]) / S
            acc = interval.mapaccum("integrate", m - 1, 5)(q0, zero, zero, dt0, 0, tg[:, :-1], tg[:, 1:], p, *rest,
                                                            c)
            qm, tm = acc[0][:, -1], tg[:, -1]
            carry = [acc[k][:, -1] for k in range(1, 5)]
            last = self._both_sides(list(self.point(qm, tm, p, *rest, c)), qm, tm, p, rest, c)
            outs = [ca.horzcat(q0, acc[0])] + [ca.horzcat(a, b) for a, b in zip(acc[5:], last, strict=True)]
        else:
            qm, tm = q0, tg
            zero = ca.MX.zeros(self.nq)
            carry = [zero, zero, ca.MX(0), ca.MX(0)]  # the C driver's state before any step
            last = self._both_sides(list(self.point(q0, tg, p, *rest, c)), q0, tg, p, rest, c)
            outs = [q0, *last]
        at = {k: i for i, k in enumerate(self.outputs)}
        lims = ("c_lo", "c_hi", "code", "side")
        total, tail = self.model.tail_expr(tm, sym["durations"])
        new = self._tail_switch(S)(tail, qm, *carry, tm, total, p, *rest, c, *[last[at[k] - 1] for k in lims])
        for k, v in zip(lims, new, strict=True):
            outs[at[k]] = ca.horzcat(outs[at[k]][:, :m - 1], v) if m > 1 else v
        ins = {"q0": q0, "t": tg, **sym}
        return ca.Function(f"dlcc_vm_{m}", [ins[k] for k in self.inputs], outs, list(self.inputs), list(self.outputs))

    def _both_sides(self, outs: list[ca.MX], q: ca.MX, t: ca.MX, p: ca.MX, rest: list[ca.MX], c: ca.MX
                    ) -> list[ca.MX]:
        """A point's outputs (`outputs`[1:]) with c_lo, c_hi, code, side replaced by the `other` kernel's where the
        point flags a second side: a switch that evaluates that kernel only there, as the C driver does."""
        at = {k: i for i, k in enumerate(self.outputs[1:])}
        lims = ("c_lo", "c_hi", "code", "side")
        new = self._jump_switch()(outs[at["jump"]], q, t, p, *rest, *[outs[at[k]] for k in lims], c)
        for k, v in zip(lims, new, strict=True):
            outs[at[k]] = v
        return outs

    def _jump_switch(self) -> ca.Function:
        """(jump, the other kernel's inputs...) -> the other kernel's outputs if jump is nonzero, else its
        c_lo_point, c_hi_point, code_point, side_point inputs unchanged."""
        f = self.other
        ins = [ca.SX.sym(k, f.sparsity_in(i)) for i, k in enumerate(f.name_in())]
        other = ca.Function("other_side", ins, f(*ins))
        named = dict(zip(f.name_in(), ins, strict=True))
        keep = ca.Function("keep", ins, [named[f"{k}_point"] for k in ("c_lo", "c_hi", "code", "side")])
        return ca.Function.if_else("jump", other, keep)

    def _tail_switch(self, substeps: int) -> ca.Function:
        """(tail, q, qdot_prev, qddot_prev, dt_prev, history, t, T, p, task..., trial_load, limits..., c, the last
        point's c_lo, c_hi, code, side) -> those limits, where `tail` (`Model.tail_expr`) intersected with the rest
        after the end in the pose q(T): one more interval of `substeps` steps from the last point (t, its q and the
        state the integration carries), then the other kernel at T; the C driver's tail, op for op, evaluated only
        where it is due."""
        sx = self._symbols
        ins = {k: ca.MX.sym(k, sx[k].sparsity()) for k in ("q", "qdot_prev", "qddot_prev", "dt_prev", "history", "t")}
        ins["total"] = ca.MX.sym("total")
        ins.update({k: ca.MX.sym(k, sx[k].sparsity()) for k in self.invariant_inputs})
        ins["c"] = ca.MX.sym("c", self.n_invariant)
        ins.update({f"{k}_point": ca.MX.sym(f"{k}_point", self.nc) for k in ("c_lo", "c_hi", "code", "side")})
        task = [ins[k] for k in self.task_names]
        p, cs, t0 = ins["p"], ins["c"], ins["t"]
        dt = (ins["total"] - t0) / substeps
        q, f, g, dtp, hist = (ins[k] for k in ("q", "qdot_prev", "qddot_prev", "dt_prev", "history"))
        choose = self._restart_switch()
        for i in range(substeps):
            ti = t0 + i * dt
            q_h, restart, f, g = self.substep(q, ti, dt, dtp, hist, f, g, p, *task, cs)
            q = choose(restart, q, ti, dt, p, *task, cs, q_h)
            dtp, hist = dt, 1
        lims = [ins[f"{k}_point"] for k in ("c_lo", "c_hi", "code", "side")]
        rest = [ins[k] for k in self.invariant_inputs[1:]]
        with_rest = ca.Function("end_rest", list(ins.values()), self.other(q, ins["total"], p, *rest, *lims, cs))
        keep = ca.Function("keep", list(ins.values()), lims)
        return ca.Function.if_else("tail", with_rest, keep)

    def _restart_switch(self) -> ca.Function:
        """(restart, q, t, dt, p, task..., c, q_hermite) -> the RK4 step if restart else q_hermite, evaluating
        only the chosen branch (a Switch; an inline short-circuit if_else would copy the whole history per
        branch)."""
        ins = [ca.SX.sym(k, self.rk4.sparsity_in(i)) for i, k in enumerate(self.rk4.name_in())]
        q_h = ca.SX.sym("q_hermite", self.nq)
        rk4 = ca.Function("restart", [*ins, q_h], [self.rk4(*ins)])
        keep = ca.Function("hermite", [*ins, q_h], [q_h])
        return ca.Function.if_else("choose", rk4, keep)

    # ------------------------------------------------------------------ C sources
    def description(self) -> dict[str, object]:
        s = self.structure
        return {"n": s.n, "redundancy": s.redundancy.name, "task_labels": list(self.model.task_labels),
                "segments": s.segments, "time_law": s.time_law if isinstance(s.time_law, str) else repr(s.time_law),
                "solve": self.solve,
                "correction": None if s.correction is None else repr(s.correction),
                "min_total_steps": min_total_steps(s.segments)}

