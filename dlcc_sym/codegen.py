"""Generated C for the whole capacity pipeline: kernels, a C driver loop over the grid, the on-disk cache, export.

The pipeline is generated as five CasADi SX kernels and one hand-written C loop, so that one compiled library
serves every grid size m (map/mapaccum would fix m at generation time):

* ``setup``   (p, waypoints, durations, trial_load, stall, no_load) -> c, the trajectory-invariant values of the
  other kernels (parameter products, reciprocals, motor slopes, breakpoints), once per trajectory;
* ``point``   (q, t, p, ..., c) -> everything at one grid point: rates (eqs 8–9), det J_a, the residual, both
  Newton–Euler passes (eqs 10–15), wheel torques, speeds, and the load interval [c_lo, c_hi] with its reason code
  (eqs 16–22);
* ``fused``   the same plus the integrator step from that point (`model.hermite_step`: dt, the previous step and
  the previous point's rates as inputs) and whether that step must be an RK4 step instead (`Model.restart_expr`);
* ``substep`` the step alone, for the remaining substeps of a coarse grid; ``rk4`` one classical RK4 step.
* ``before``  (q, t, ..., the point's c_lo, c_hi, code, c) -> the load intervals from the reference's side before
  an acceleration jump, intersected with the point's (`limits.intersect_function`), and which side decided: called
  only at the points that ``point``/``fused`` flag as lying on a jump (output ``jump``).

The driver ``dlcc_trajectory(m, ...)`` walks the grid: at point k it calls ``fused`` with
dt = (t[k+1] − t[k]) / S (and ``rk4`` where a restart is due), then ``substep`` S − 1 times at ti = t[k] + i·dt,
exactly the time arithmetic of `Model.advance`, with S = `Model.substeps(m)`. Numeric parameters (robot, motors,
waypoints, durations, grid, trial load) are inputs, so the library depends on the model structure only. J_a is
solved by `block_solve` (block triangular form, then small blocks directly, QR inside larger irreducible blocks)
instead of one dense QR; see docs/design.md, "Code generation".
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import logging
import os
import re
import shutil
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import DlccError, ParameterError
from .limits import NO_FIT, NONFINITE, NOT_FOLLOWED, OK, OVERSPEED, SINGULAR, TIPOVER, TRACTION, intersect_function
from .model import MIN_TOTAL_STEPS, Model, Structure, hermite_step
from .trajectory import path_duration

log = logging.getLogger("dlcc")
log.addHandler(logging.NullHandler())

CODEGEN_VERSION = "1"
"""Bump when the generated code changes in a way the source hash would not see (it sees everything today)."""

INPUTS = ("q0", "t", "p", "waypoints", "durations", "trial_load", "stall", "no_load")
"""The inputs every structure has, in `Model.trajectory_inputs`' order; coefficients and support follow when the
structure has them."""

CACHE_FLAGS = ("-O3", "-fPIC", "-shared", "-fno-math-errno", "-fno-semantic-interposition")
"""Flags of the cached library. -fno-math-errno only lets sqrt compile to one instruction (values unchanged);
-fno-semantic-interposition lets the compiler inline CasADi's small helpers (casadi_sq, casadi_fmax...) inside the
shared library, which it must otherwise call through the PLT (about 15 ns per grid point). No -march=native and no
-ffast-math, so the compiled path gives the same bits as CasADi's virtual machine."""
OPTIONAL_FLAGS = ("-fno-semantic-interposition",)
"""Flags that only make the library faster: if the compiler rejects them, it is built without them."""
EXPORT_CFLAGS = "-O3 -Wall -Wextra"
SOURCE = "dlcc_model.c"
HEADER = "dlcc_model.h"
LIBRARY = "libdlcc_model.so"


class CodegenError(DlccError):
    """Generating, compiling or loading the C library failed."""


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


# ---------------------------------------------------------------------------------------------- kernels
@dataclass
class Kernels:
    """The SX kernels of one model structure and the sizes the C driver needs."""

    structure: Structure
    solve: str = "block"
    model: Model = field(init=False, repr=False)
    _vm: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.solve not in ("block", "qr"):
            raise ParameterError(f"solve must be 'block' or 'qr', got {self.solve!r}")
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
        return ("q", *self.model.point.name_out(), "before")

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
                    **{f"{k}_after": ca.SX.sym(f"{k}_after", self.nc) for k in ("c_lo", "c_hi", "code")})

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
        o["before"] = ca.SX.zeros(self.nc)
        return [o[k] for k in self.outputs[1:]]

    def _before_outputs(self) -> list[ca.SX]:
        """The load intervals from the side before a jump, intersected with the side after's (inputs c_lo_after,
        c_hi_after, code_after): c_lo, c_hi, code, before."""
        s = self._symbols
        fb = self.model.point_before
        o = dict(zip(fb.name_out(), fb(*[s[k] for k in fb.name_in()]), strict=True))
        return intersect_function(self.nc, self.model.limits.empty_codes)(
            s["c_lo_after"], s["c_hi_after"], s["code_after"], o["c_lo"], o["c_hi"], o["code"])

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
            "before": (["q", "t", "p", *self.task_names, "trial_load", *self.limit_inputs, "c_lo_after", "c_hi_after",
                        "code_after"], self._before_outputs(), ["c_lo", "c_hi", "code", "before"]),
        }

    @cached_property
    def _hoisted(self) -> tuple[dict[str, ca.Function], ca.Function]:
        """The kernels with their trajectory-invariant subexpressions (parameter products, reciprocals, motor
        slopes, breakpoints...) moved into one `setup` kernel, evaluated once per trajectory: its output c is an
        extra input of every kernel. `ca.extract_parametric` finds them; values are unchanged (the same operations
        on the same operands, only evaluated once)."""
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
            kernels[name] = ca.Function(f"dlcc_{name}", syms, [ca.densify(o) for o in ca.cse(part)],
                                        [*inputs, "c"], out_names)
        setup = ca.Function("dlcc_setup", invariant, [ca.vertcat(*values) if values else ca.SX(0, 1)],
                            self.invariant_inputs, ["c"])
        return kernels, setup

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
    def before(self) -> ca.Function:
        return self._hoisted[0]["before"]

    @property
    def functions(self) -> tuple[ca.Function, ...]:
        return self.setup, self.point, self.fused, self.substep, self.rk4, self.before

    def rows(self) -> list[int]:
        """Rows of each output in `outputs` order (one column per grid point)."""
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
            last = self._both_sides(list(self.point(qm, tm, p, *rest, c)), qm, tm, p, rest, c)
            outs = [ca.horzcat(q0, acc[0])] + [ca.horzcat(a, b) for a, b in zip(acc[5:], last, strict=True)]
        else:
            outs = [q0, *self._both_sides(list(self.point(q0, tg, p, *rest, c)), q0, tg, p, rest, c)]
        ins = {"q0": q0, "t": tg, **sym}
        return ca.Function(f"dlcc_vm_{m}", [ins[k] for k in self.inputs], outs, list(self.inputs), list(self.outputs))

    def _both_sides(self, outs: list[ca.MX], q: ca.MX, t: ca.MX, p: ca.MX, rest: list[ca.MX], c: ca.MX
                    ) -> list[ca.MX]:
        """A point's outputs (`outputs`[1:]) with c_lo, c_hi, code, before replaced by the `before` kernel's where
        the point flags a jump: a switch that evaluates that kernel only there, as the C driver does."""
        at = {k: i for i, k in enumerate(self.outputs[1:])}
        limits = [outs[at[k]] for k in ("c_lo", "c_hi", "code", "before")]
        new = self._jump_switch()(outs[at["jump"]], q, t, p, *rest, *limits[:3], c, limits[3])
        for k, v in zip(("c_lo", "c_hi", "code", "before"), new, strict=True):
            outs[at[k]] = v
        return outs

    def _jump_switch(self) -> ca.Function:
        """(jump, the before kernel's inputs..., before) -> the before kernel's outputs if jump, else its c_lo,
        c_hi, code inputs and before unchanged."""
        f = self.before
        ins = [ca.SX.sym(k, f.sparsity_in(i)) for i, k in enumerate(f.name_in())]
        before = ca.SX.sym("before", self.nc)
        other = ca.Function("other_side", [*ins, before], f(*ins))
        named = dict(zip(f.name_in(), ins, strict=True))
        keep = ca.Function("keep", [*ins, before], [named["c_lo_after"], named["c_hi_after"], named["code_after"],
                                                    before])
        return ca.Function.if_else("jump", other, keep)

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
    def sources(self) -> dict[str, str]:
        """The C source (CasADi's kernels + the driver) and the header, by file name."""
        cg = ca.CodeGenerator("dlcc_model", {"with_header": False, "verbose": False, "casadi_real": "double",
                                             "casadi_int": "long long int"})
        for f in self.functions:
            cg.add(f)
        kernels = cg.dump()
        return {SOURCE: _postprocess(kernels) + _driver(self), HEADER: _header(self)}

    def description(self) -> dict[str, object]:
        s = self.structure
        return {"n": s.n, "redundancy": s.redundancy.name, "task_labels": list(self.model.task_labels),
                "segments": s.segments, "time_law": s.time_law, "solve": self.solve,
                "correction": None if s.correction is None else repr(s.correction),
                "min_total_steps": MIN_TOTAL_STEPS}


_UNUSED = (
    (re.compile(r"^(static int casadi_f\d+\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
                r"casadi_real\* w, int mem\) \{)$", re.M), r"\1\n  (void)iw; (void)w; (void)mem;"),
    (re.compile(r"^(CASADI_SYMBOL_EXPORT void \w+_release\(int mem\) \{)$", re.M), r"\1\n  (void)mem;"),
)


_NULL_CHECKS = (
    (re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0"), r"arg[\1][\2]"),
    (re.compile(r"if \(res\[(\d+)\]!=0\) (res\[\1\]\[\d+\]=)"), r"\2"),
)


_TRIG = re.compile(r"^  (a\d+)=(sin|cos)\((a\d+)\);$")
_KERNEL_START = re.compile(r"^static int casadi_f\d+\(.*\{$")


_SINCOS = """
/* sin and cos of one angle in one libm call (glibc's sincos gives the same bits as sin and cos) */
#if defined(__linux__) && !defined(DLCC_NO_SINCOS)
void sincos(double x, double* s, double* c);
#define dlcc_sincos sincos
#else
static void dlcc_sincos(double x, double* s, double* c) { *s = sin(x); *c = cos(x); }
#endif
"""


def _pair_trig(code: str) -> str:
    """Compute sin(x) and cos(x) of the same x by one `dlcc_sincos` call where the first of them is needed.

    CasADi emits the two wherever their first use is; gcc fuses such a pair into one sincos call only when nothing
    separates them, and after its tail duplication of CasADi's selects it often calls sin and cos separately:
    twice the libm time. The later line then takes the stored value.
    """
    lines = code.split("\n")
    out: list[str] = []
    fresh = 0
    start = None
    moved: dict[int, str] = {}  # line index -> replacement
    for i, line in enumerate(lines):
        if _KERNEL_START.match(line):
            start = len(out)
        elif start is not None and line == "}":
            start = None
        m = _TRIG.match(line) if start is not None else None
        if i in moved:
            out.append(moved.pop(i))
            continue
        if m and m.group(1) != m.group(3):  # a line that overwrites its own argument is left alone
            res, fn, arg = m.groups()
            other = "cos" if fn == "sin" else "sin"
            for j in range(i + 1, len(lines)):
                mj = _TRIG.match(lines[j])
                if mj and mj.group(2) == other and mj.group(3) == arg:
                    sv, cv = f"dlcc_s{fresh}", f"dlcc_c{fresh}"
                    fresh += 1
                    out.insert(start + 1, f"  casadi_real {sv}, {cv};")
                    out.append(f"  dlcc_sincos({arg}, &{sv}, &{cv});")
                    line = f"  {res}={sv if fn == 'sin' else cv};"
                    moved[j] = f"  {mj.group(1)}={cv if fn == 'sin' else sv};"
                    break
                if lines[j].startswith(f"  {arg}=") or lines[j] == "}":
                    break
        out.append(line)
    code = "\n".join(out)
    if fresh:
        first = re.search(r"^static int casadi_f\d+\(", code, re.M)
        assert first is not None
        code = code[:first.start()] + _SINCOS.lstrip("\n") + "\n" + code[first.start():]
    return code


def _postprocess(code: str) -> str:
    """CasADi's generated kernels, adapted to the driver that calls them.

    * Unused calling-convention arguments are marked, so -Wall -Wextra is silent: the kernels take
      (arg, res, iw, w, mem) whether or not they use the work arrays; a `(void)x;` per unused argument is the fix
      at the source, not a pragma that would also hide warnings in the driver.
    * CasADi's convention lets a caller pass NULL for an input (read as zeros) or an output (skipped), so every
      read and write is guarded by a test. The driver always passes every pointer, and the ~330 tests per grid
      point cost about 8 ns of its ~120, so they are removed: the kernels need non-NULL arg[i] and res[i].
    * sin and cos of the same angle come from one sincos call (`_pair_trig`).
    """
    for pattern, repl in _UNUSED + _NULL_CHECKS:
        code = pattern.sub(repl, code)
    code = _pair_trig(code)
    if re.search(r"arg\[\d+\]\?|res\[\d+\]!=0", code):
        raise CodegenError("unexpected pointer test left in CasADi's generated code (a changed code generator?)")
    return f"/* generated by dlcc from CasADi {ca.__version__} kernels */\n" + code


def _c_array(values: list[int]) -> str:
    return "{" + ", ".join(str(v) for v in values) + "}"


def _signature(k: Kernels) -> str:
    extra = "".join(f", const double* {name}" for name in k.inputs[len(INPUTS):])
    return ("int dlcc_trajectory(long long m, const double* q0, const double* t, const double* p, "
            "const double* waypoints,\n                    const double* durations, double trial_load, "
            f"const double* stall, const double* no_load{extra},\n                    double* const* out)")


def _assign(values: list[str]) -> str:
    return " ".join(f"arg[{i}] = {v};" for i, v in enumerate(values))


def _header(k: Kernels) -> str:
    sizes = k.input_sizes()
    signature = _signature(k)
    coef_doc = (", coefficients (path correction, DLCC_NX-2 x K column-major)" if "coefficients" in k.task_names
                else "")
    if "support" in k.inputs:
        coef_doc += ", support (DLCC_NSUPPORT values, the order of support.Support.vector())"
    rows = k.rows()
    enum = ",\n".join(f"  DLCC_OUT_{name.upper()} = {i}" for i, name in enumerate(k.outputs))
    columns = ", ".join(k.model.limits.columns)
    return f"""/* dlcc: whole-trajectory load capacity of a wheeled mobile manipulator (generated; do not edit).
 * Model structure: {json.dumps(k.description())}
 * Arrays are column-major with one column per grid point, as the Python API's outputs (transposed).
 */
#ifndef DLCC_MODEL_H
#define DLCC_MODEL_H
#ifdef __cplusplus
extern "C" {{
#endif

#define DLCC_N {k.model.n}          /* arm links */
#define DLCC_NQ {k.nq}         /* joint vector: x_f, y_f, theta0, theta1..theta_n */
#define DLCC_NJ {k.nj}         /* motors: arm joints 1..n, wheel_right, wheel_left */
#define DLCC_NC {k.nc}         /* capacity columns: {columns} */
#define DLCC_NSUPPORT {sizes.get("support", 0)}
#define DLCC_NX {k.model.nx}         /* task vector (x_e, y_e, X_z) */
#define DLCC_NP {sizes["p"]}        /* robot parameters, order of Robot.parameter_vector() */
#define DLCC_SEGMENTS {k.structure.segments}
#define DLCC_MIN_TOTAL_STEPS {MIN_TOTAL_STEPS}
#define DLCC_N_OUT {len(k.outputs)}

/* Output index: out[DLCC_OUT_X] points to dlcc_out_rows[DLCC_OUT_X] x m doubles. */
enum dlcc_output {{
{enum}
}};
static const int dlcc_out_rows[DLCC_N_OUT] = {_c_array(rows)};

/* Evaluate the whole trajectory on the grid t[0..m-1] (s) from the start configuration q0 (DLCC_NQ):
 * p (DLCC_NP), waypoints (DLCC_NX x (DLCC_SEGMENTS+1), column-major), durations (DLCC_SEGMENTS, s),
 * trial_load (kg), stall torques and no-load speeds (DLCC_NJ each){coef_doc}. Writes out[0..DLCC_N_OUT-1]
 * (see enum dlcc_output). Returns 0, or 1 if m < 1. */
{signature};

/* Reason codes (limits.py) */
enum dlcc_code {{ DLCC_OK = {OK}, DLCC_OVERSPEED = {OVERSPEED}, DLCC_NO_FIT = {NO_FIT}, DLCC_SINGULAR = {SINGULAR},
                 DLCC_NOT_FOLLOWED = {NOT_FOLLOWED}, DLCC_NONFINITE = {NONFINITE}, DLCC_TIPOVER = {TIPOVER},
                 DLCC_TRACTION = {TRACTION} }};

typedef struct {{
  double m_load;   /* kg, the maximum allowable load (0 if unrealizable, HUGE_VAL with no counted joint) */
  double c_max;    /* m_load / trial_load */
  double c_min;    /* smallest admissible load coefficient */
  long long k;     /* 0-based grid index of the limit (-1 with no counted column) */
  int joint;       /* 0-based capacity column of the limit (a motor, then the support's columns) */
  int side;        /* at a point on an acceleration jump: -1 the side before it decided, +1 the side after; else 0 */
  long long n_unrealizable;  /* counted (point, column) pairs that are unrealizable */
}} dlcc_capacity_t;

/* Reduce dlcc_trajectory's outputs to m_load (eqs 23-25), as capacity.capacity(): counted[j] != 0 (DLCC_NC) for
 * the columns that limit the load (the paper: the arm joints), the singular and residual tolerances of Options. */
int dlcc_capacity(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                  double trial_load, dlcc_capacity_t* cap);

/* The same, also writing each point's motion code (DLCC_OK, DLCC_SINGULAR, DLCC_NOT_FOLLOWED, DLCC_NONFINITE) into
 * motion_code[0..m-1] unless it is NULL. */
int dlcc_reduce(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                double trial_load, dlcc_capacity_t* cap, long long* motion_code);

/* dlcc_trajectory then dlcc_reduce for `designs` parameter sets of this structure on grids of m points: the inputs
 * of design d follow those of design d-1 (q0 + d*DLCC_NQ, t + d*m, p + d*DLCC_NP, ..., trial_load[d]); extra[i] the
 * inputs after no_load (coefficients, support) likewise; out + d*DLCC_N_OUT its outputs, cap[d] its capacity,
 * motion_code + d*m its motion codes. Returns 0, or the first non-zero return code. */
int dlcc_many(long long designs, long long m, const double* q0, const double* t, const double* p,
              const double* waypoints, const double* durations, const double* trial_load, const double* stall,
              const double* no_load, const double* const* extra, double* const* out, const int* counted,
              double singular_tol, double residual_tol, dlcc_capacity_t* cap, long long* motion_code);

#ifdef __cplusplus
}}
#endif
#endif
"""


def _driver(k: Kernels) -> str:
    fns = k.functions
    sz_arg = max(f.sz_arg() for f in fns)
    sz_res = max(f.sz_res() for f in fns)
    sz_iw = max(f.sz_iw() for f in fns) + 1
    sz_w = max(f.sz_w() for f in fns) + 1
    nout = len(k.outputs)
    limits = k.limit_inputs  # stall, no_load[, support]: the C parameters of the same names
    task = list(k.task_names)
    sizes = k.input_sizes()
    many_extra = "".join(f", extra[{i}] + d * {sizes[name]}" for i, name in enumerate(k.inputs[len(INPUTS):]))
    return f"""
/* ---------------------------------------------------------------- dlcc driver (generated) */
#include <math.h>
#include "{HEADER}"

static long long dlcc_substeps(long long m) {{
  long long points = m > 1 ? m : 1;
  long long s = (DLCC_MIN_TOTAL_STEPS + points - 1) / points;
  return s > 1 ? s : 1;
}}

{_signature(k)} {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  casadi_real qa[DLCC_NQ], qb[DLCC_NQ], fp[DLCC_NQ], gp[DLCC_NQ], fa[DLCC_NQ], ga[DLCC_NQ];
  casadi_real dt, dtp = 0.0, ti, history = 0.0, restart, c[{max(1, k.n_invariant)}];
  casadi_real side[4][DLCC_NC];  /* the before kernel's outputs, copied into out afterwards */
  long long k, i, s;
  int r;
  if (m < 1) return 1;
  s = dlcc_substeps(m);
  {_assign(["p", *task, "&trial_load", *limits])}
  res[0] = c;
  dlcc_setup(arg, res, iw, w, 0);  /* the trajectory-invariant values, once */
  for (r = 0; r < DLCC_NQ; ++r) {{ out[0][r] = q0[r]; fp[r] = 0.0; gp[r] = 0.0; }}
  for (k = 0; k < m; ++k) {{
    double* qk = out[0] + k * DLCC_NQ;
    for (r = 1; r < {nout}; ++r) res[r - 1] = out[r] + k * dlcc_out_rows[r];
    if (k + 1 < m) {{
      dt = (t[k + 1] - t[k]) / (casadi_real)s;
      if (k == 0) dtp = dt;  /* any finite value: history 0 makes the first step an RK4 step */
      {_assign(["qk", "t + k", "&dt", "&dtp", "&history", "fp", "gp", "p", *task, "&trial_load", *limits,
                "c"])}
      res[{nout - 1}] = qa;
      res[{nout}] = &restart;
      dlcc_fused(arg, res, iw, w, 0);
      if (restart != 0.0) {{
        {_assign(["qk", "t + k", "&dt", "p", *task, "c"])}
        res[0] = qa;
        dlcc_rk4(arg, res, iw, w, 0);
      }}
      for (r = 0; r < DLCC_NQ; ++r) {{
        fp[r] = out[DLCC_OUT_QDOT][k * DLCC_NQ + r];
        gp[r] = out[DLCC_OUT_QDDOT][k * DLCC_NQ + r];
      }}
      dtp = dt;
      history = 1.0;
      for (i = 1; i < s; ++i) {{
        ti = t[k] + (casadi_real)i * dt;
        {_assign(["qa", "&ti", "&dt", "&dtp", "&history", "fp", "gp", "p", *task, "c"])}
        res[0] = qb; res[1] = &restart; res[2] = fa; res[3] = ga;
        dlcc_substep(arg, res, iw, w, 0);
        if (restart != 0.0) {{
          {_assign(["qa", "&ti", "&dt", "p", *task, "c"])}
          res[0] = qb;
          dlcc_rk4(arg, res, iw, w, 0);
        }}
        for (r = 0; r < DLCC_NQ; ++r) {{ qa[r] = qb[r]; fp[r] = fa[r]; gp[r] = ga[r]; }}
      }}
      for (r = 0; r < DLCC_NQ; ++r) qk[DLCC_NQ + r] = qa[r];
    }} else {{
      {_assign(["qk", "t + k", "p", *task, "&trial_load", *limits, "c"])}
      dlcc_point(arg, res, iw, w, 0);
    }}
    if (out[DLCC_OUT_JUMP][k] != 0.0) {{  /* on an acceleration jump: intersect with the side before it */
      casadi_real* lim[4];
      lim[0] = out[DLCC_OUT_C_LO] + k * DLCC_NC; lim[1] = out[DLCC_OUT_C_HI] + k * DLCC_NC;
      lim[2] = out[DLCC_OUT_CODE] + k * DLCC_NC; lim[3] = out[DLCC_OUT_BEFORE] + k * DLCC_NC;
      {_assign(["qk", "t + k", "p", *task, "&trial_load", *limits, "lim[0]", "lim[1]", "lim[2]", "c"])}
      for (r = 0; r < 4; ++r) res[r] = side[r];
      dlcc_before(arg, res, iw, w, 0);
      for (r = 0; r < 4 * DLCC_NC; ++r) lim[r / DLCC_NC][r % DLCC_NC] = side[r / DLCC_NC][r % DLCC_NC];
    }}
  }}
  return 0;
}}

static int dlcc_all_finite(double* const* out, long long k) {{
  static const int checked[] = {{DLCC_OUT_Q, DLCC_OUT_QDOT, DLCC_OUT_QDDOT, DLCC_OUT_TAU_NL, DLCC_OUT_TAU_L}};
  unsigned c;
  int r;
  for (c = 0; c < sizeof checked / sizeof checked[0]; ++c) {{
    const double* v = out[checked[c]] + k * dlcc_out_rows[checked[c]];
    for (r = 0; r < dlcc_out_rows[checked[c]]; ++r)
      if (!isfinite(v[r])) return 0;
  }}
  return 1;
}}

int dlcc_reduce(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                double trial_load, dlcc_capacity_t* cap, long long* motion_code) {{
  long long k;
  int j, any = 0, broken = 0, all_bad = 1;
  double lo_ok_max = -HUGE_VAL;
  cap->m_load = HUGE_VAL; cap->c_max = HUGE_VAL; cap->c_min = 0.0; cap->k = -1; cap->joint = -1;
  cap->side = 0; cap->n_unrealizable = 0;
  for (j = 0; j < DLCC_NC; ++j) any |= counted[j] != 0;
  if (m < 1) return 1;
  for (k = 0; k < m; ++k) {{
    int finite = dlcc_all_finite(out, k), motion = DLCC_OK;
    double resid = out[DLCC_OUT_RESIDUAL][k], ratio = out[DLCC_OUT_DET_RATIO][k];
    if (!finite || !isfinite(resid) || resid > residual_tol) broken = 1;  /* sticky: never back on the task */
    if (broken) motion = DLCC_NOT_FOLLOWED;
    if (!finite) motion = DLCC_NONFINITE;
    if (motion == DLCC_OK && !(ratio >= singular_tol)) motion = DLCC_SINGULAR;
    if (motion_code) motion_code[k] = motion;
    for (j = 0; j < DLCC_NC; ++j) {{
      long long at = k * DLCC_NC + j;
      int code = motion != DLCC_OK ? motion : (int)out[DLCC_OUT_CODE][at];
      double hi = code != DLCC_OK ? 0.0 : out[DLCC_OUT_C_HI][at];
      double lo = code != DLCC_OK ? HUGE_VAL : out[DLCC_OUT_C_LO][at];
      if (!counted[j]) continue;
      if (code != DLCC_OK) cap->n_unrealizable++;
      else {{ all_bad = 0; if (lo > lo_ok_max) lo_ok_max = lo; }}
      if (cap->k < 0 || hi < cap->c_max) {{
        cap->c_max = hi; cap->k = k; cap->joint = j;
        cap->side = out[DLCC_OUT_JUMP][k] == 0.0 ? 0 : out[DLCC_OUT_BEFORE][at] != 0.0 ? -1 : 1;
      }}
    }}
  }}
  if (!any) {{ cap->k = -1; cap->joint = -1; cap->side = 0; cap->c_max = HUGE_VAL; return 0; }}
  cap->c_min = all_bad ? 0.0 : lo_ok_max;  /* no admissible point: no lower bound, as capacity.capacity() */
  cap->m_load = cap->c_min <= cap->c_max ? cap->c_max * trial_load : 0.0;
  return 0;
}}

int dlcc_capacity(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                  double trial_load, dlcc_capacity_t* cap) {{
  return dlcc_reduce(m, out, counted, singular_tol, residual_tol, trial_load, cap, 0);
}}

int dlcc_many(long long designs, long long m, const double* q0, const double* t, const double* p,
              const double* waypoints, const double* durations, const double* trial_load, const double* stall,
              const double* no_load, const double* const* extra, double* const* out, const int* counted,
              double singular_tol, double residual_tol, dlcc_capacity_t* cap, long long* motion_code) {{
  long long d;
  int rc;
  (void)extra;
  for (d = 0; d < designs; ++d) {{
    double* const* o = out + d * DLCC_N_OUT;
    rc = dlcc_trajectory(m, q0 + d * DLCC_NQ, t + d * m, p + d * DLCC_NP,
                         waypoints + d * DLCC_NX * (DLCC_SEGMENTS + 1), durations + d * DLCC_SEGMENTS, trial_load[d],
                         stall + d * DLCC_NJ, no_load + d * DLCC_NJ{many_extra}, o);
    if (rc) return rc;
    rc = dlcc_reduce(m, o, counted, singular_tol, residual_tol, trial_load[d], cap + d, motion_code + d * m);
    if (rc) return rc;
  }}
  return 0;
}}
"""


# ---------------------------------------------------------------------------------------------- compiling, caching
def cache_dir() -> Path:
    """DLCC_CACHE_DIR, else $XDG_CACHE_HOME/dlcc, else ~/.cache/dlcc."""
    if os.environ.get("DLCC_CACHE_DIR"):
        return Path(os.environ["DLCC_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "dlcc"


def find_compiler() -> str | None:
    """The C compiler: $CC if set, else cc, gcc or clang on PATH; None if there is none."""
    names = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for name in names:
        path = shutil.which(name.split()[0])
        if path:
            return path
    return None


def _run_compiler(cc: str, args: list[str]) -> None:
    """One compiler invocation (tests watch this function to check the cache)."""
    proc = subprocess.run([cc, *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise CodegenError(f"the C compiler failed ({cc} {' '.join(args)}):\n{proc.stderr.strip()[:4000]}")


@dataclass
class BuildInfo:
    """Where a library came from and what building it cost (s); zeros for the phases that were skipped."""

    key: str
    path: Path
    cached: bool
    kernels_s: float = 0.0
    generate_s: float = 0.0
    compile_s: float = 0.0
    load_s: float = 0.0


def cache_key(kernels: Kernels, sources: dict[str, str], cc: str, flags: tuple[str, ...]) -> str:
    """Hash of the model structure, the generated source (hence the model code), flags, compiler and CasADi."""
    doc = {"structure": kernels.description(), "casadi": ca.__version__, "codegen": CODEGEN_VERSION,
           "compiler": cc, "flags": list(flags),
           "sources": {k: hashlib.sha256(v.encode()).hexdigest() for k, v in sorted(sources.items())}}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


_build_lock = threading.Lock()


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def build_library(kernels: Kernels, *, cc: str | None = None, flags: tuple[str, ...] = CACHE_FLAGS,
                  directory: Path | None = None) -> BuildInfo:
    """The compiled library of `kernels` in the cache, compiling it only if it is not there yet."""
    cc = cc or find_compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set CC, or install gcc)")
    t0 = time.perf_counter()
    kernels.functions  # noqa: B018  (build the SX kernels, timed apart from the code generation)
    t1 = time.perf_counter()
    sources = kernels.sources()
    key = cache_key(kernels, sources, cc, flags)
    t2 = time.perf_counter()
    folder = (directory or cache_dir()) / key
    lib = folder / LIBRARY
    info = BuildInfo(key, lib, lib.exists(), kernels_s=t1 - t0, generate_s=t2 - t1)
    if info.cached:
        return info
    with _build_lock:
        folder.mkdir(parents=True, exist_ok=True)
        # each file replaced whole: another process compiling the same key (a study's workers) reads the old copy
        # or the new one, which are the same text, never a half-written one
        for name, text in sources.items():
            _write_atomic(folder / name, text)
        _write_atomic(folder / "meta.json", json.dumps({"structure": kernels.description(), "casadi": ca.__version__,
                                                        "compiler": cc, "flags": list(flags)}, indent=1) + "\n")
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=folder)
        os.close(fd)
        try:
            try:
                _run_compiler(cc, [*flags, str(folder / SOURCE), "-o", tmp, "-lm"])
            except CodegenError:
                optional = [f for f in flags if f in OPTIONAL_FLAGS]
                if not optional:
                    raise
                # an older compiler that lacks a speed-only flag: the same library without it
                log.info("compiling again without %s", " ".join(optional))
                _run_compiler(cc, [*[f for f in flags if f not in OPTIONAL_FLAGS], str(folder / SOURCE), "-o", tmp,
                                   "-lm"])
            os.replace(tmp, lib)  # atomic: a concurrent process sees no library or a whole one
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    info.compile_s = time.perf_counter() - t2
    return info


class CompiledTrajectory:
    """The compiled whole-trajectory evaluation, called like `Model.trajectory(m)`'s Function.

    ``f(q0=..., t=..., p=..., ...)`` returns a dict of (rows, m) arrays, ``f(q0, t, ...)`` a tuple in
    `Kernels.outputs` order; one library serves every m (the grid size is read from t).
    """

    def __init__(self, kernels: Kernels, info: BuildInfo) -> None:
        self.kernels = kernels
        self.info = info
        t0 = time.perf_counter()
        self._lib = ctypes.CDLL(str(info.path))
        fn = self._lib.dlcc_trajectory
        vp = ctypes.c_void_p
        self._inputs = kernels.inputs
        extra = [vp] * (len(self._inputs) - len(INPUTS))
        fn.argtypes = [ctypes.c_longlong, vp, vp, vp, vp, vp, ctypes.c_double, vp, vp, *extra, ctypes.POINTER(vp)]
        fn.restype = ctypes.c_int
        self._fn = fn
        self._rows = kernels.rows()
        self._sizes = kernels.input_sizes()
        self._offsets = np.concatenate([[0], np.cumsum(self._rows)[:-1]]).tolist()
        self._per_point = sum(self._rows)
        reduce = self._lib.dlcc_reduce
        reduce.argtypes = [ctypes.c_longlong, ctypes.POINTER(vp), vp, ctypes.c_double, ctypes.c_double,
                           ctypes.c_double, ctypes.POINTER(CapacityStruct), vp]
        reduce.restype = ctypes.c_int
        self._reduce = reduce
        many = self._lib.dlcc_many
        many.argtypes = [ctypes.c_longlong, ctypes.c_longlong, *[vp] * 8, ctypes.POINTER(vp), ctypes.POINTER(vp), vp,
                         ctypes.c_double, ctypes.c_double, vp, vp]
        many.restype = ctypes.c_int
        self._many = many
        info.load_s = time.perf_counter() - t0

    def name_in(self) -> list[str]:
        return list(self._inputs)

    def name_out(self) -> list[str]:
        return list(self.kernels.outputs)

    def _vec(self, name: str, value: object) -> np.ndarray:
        a = np.ascontiguousarray(np.asarray(value, dtype=float).reshape(-1, order="F"))
        want = self._sizes.get(name)
        if want is not None and a.size != want:
            raise ParameterError(f"{name}: expected {want} values, got {a.size}")
        return a

    def __call__(self, *args: object, **kwargs: object) -> dict[str, np.ndarray] | tuple[np.ndarray, ...]:
        if args and kwargs:
            raise TypeError("give the inputs either by position or by name")
        named = dict(zip(self._inputs, args, strict=False)) if args else kwargs
        m = np.asarray(named.get("t", ()), dtype=float).size
        outs = self.new_outputs(m)
        self.evaluate_into(outs, **named)
        return dict(zip(self.kernels.outputs, outs, strict=True)) if kwargs else tuple(outs)

    def new_outputs(self, m: int, designs: int = 1) -> list[np.ndarray]:
        """Fresh outputs for `designs` trajectories of m points: `Kernels.outputs` order, design after design.

        One block for all outputs, each a Fortran-ordered view of its own slice: large enough for the kernel's
        transparent huge pages (numpy advises them from 4 MiB), so fresh outputs cost ~512x fewer page faults
        (at m = 1e5, ~230 -> ~170 ns per point) than one array per output. Any output kept alive keeps the
        whole block (46 doubles per grid point for Case 1); copy one out if only it is kept at a very large m.
        """
        block = np.empty(self._per_point * m * designs)
        outs = []
        for d in range(designs):
            at = d * self._per_point * m
            for r, off in zip(self._rows, self._offsets, strict=True):
                outs.append(block[at + off * m:at + (off + r) * m].reshape((r, m), order="F"))
        self._last = (block, outs, m, designs)  # `_pointers` of these outputs: from the block's address
        return outs

    def _inputs_of(self, named: dict[str, object]) -> tuple[dict[str, np.ndarray], float]:
        missing = [k for k in self._inputs if k not in named]
        unknown = [k for k in named if k not in self._inputs]
        if missing or unknown:
            raise TypeError(f"inputs: missing {missing}, unknown {unknown}; expected {list(self._inputs)}")
        vec = {k: self._vec(k, named[k]) for k in self._inputs if k != "trial_load"}
        return vec, float(np.asarray(named["trial_load"], dtype=float))

    def evaluate_reduce(self, counted: np.ndarray, singular_tol: float, residual_tol: float, **named: object
                        ) -> tuple[list[np.ndarray], CapacityStruct, np.ndarray]:
        """Evaluate into fresh outputs and reduce them in C (`dlcc_reduce`, the answer of `capacity.capacity`):
        the outputs (`Kernels.outputs` order, (rows, m) views of one block), the capacity and the per-point motion
        codes. `counted`: per capacity column, whether it counts."""
        vec, trial_load = self._inputs_of(named)
        m = vec["t"].size
        outs = self.new_outputs(m)
        ptrs = self._pointers(outs)
        self._call(outs, vec, trial_load, ptrs)
        cap = CapacityStruct()
        motion = np.empty(m, dtype=np.int64)
        rc = self._reduce(m, ptrs, _counted_vector(counted, self.kernels.nc).ctypes.data, float(singular_tol),
                          float(residual_tol), trial_load, ctypes.byref(cap), motion.ctypes.data)
        if rc != 0:
            raise CodegenError(f"dlcc_reduce returned {rc}")
        return outs, cap, motion

    def reduce(self, outs: list[np.ndarray], counted: np.ndarray, singular_tol: float, residual_tol: float,
               trial_load: float) -> tuple[CapacityStruct, np.ndarray]:
        """`dlcc_reduce` on outputs (`Kernels.outputs` order, (rows, m) Fortran-ordered float64): the capacity and
        the per-point motion codes."""
        m = outs[0].shape[1]
        for o, r in zip(outs, self._rows, strict=True):
            if o.shape != (r, m) or o.dtype != np.float64 or not o.flags.f_contiguous:
                raise ParameterError(f"outputs: need ({r}, {m}) float64 arrays in Fortran order")
        cap = CapacityStruct()
        motion = np.empty(m, dtype=np.int64)
        rc = self._reduce(m, self._pointers(outs), _counted_vector(counted, self.kernels.nc).ctypes.data,
                          float(singular_tol), float(residual_tol), float(trial_load), ctypes.byref(cap),
                          motion.ctypes.data)
        if rc != 0:
            raise CodegenError(f"dlcc_reduce returned {rc}")
        return cap, motion

    def evaluate_many(self, inputs: dict[str, np.ndarray], counted: np.ndarray, singular_tol: float,
                      residual_tol: float) -> tuple[list[list[np.ndarray]], list[CapacityStruct], np.ndarray]:
        """`evaluate_reduce` for D designs in one C call (`dlcc_many`): `inputs` by name, each (D, size) (t: (D, m),
        trial_load: (D,)). Returns per design its outputs, its capacity, and the (D, m) motion codes."""
        missing = [k for k in self._inputs if k not in inputs]
        if missing:
            raise TypeError(f"inputs: missing {missing}; expected {list(self._inputs)}")
        t = np.ascontiguousarray(inputs["t"], dtype=float)
        designs, m = t.shape
        if m < 1 or designs < 1:
            raise ParameterError("evaluate_many: give at least one design and one grid point")
        vec = {"t": t, "trial_load": np.ascontiguousarray(inputs["trial_load"], dtype=float).reshape(designs)}
        for k in self._inputs:
            if k not in vec:
                a = np.ascontiguousarray(np.asarray(inputs[k], dtype=float).reshape(designs, -1))
                if a.shape[1] != self._sizes[k]:
                    raise ParameterError(f"{k}: expected {self._sizes[k]} values per design, got {a.shape[1]}")
                vec[k] = a
        outs = self.new_outputs(m, designs)
        caps = (CapacityStruct * designs)()
        motion = np.empty((designs, m), dtype=np.int64)
        extra = [vec[k] for k in self._inputs[len(INPUTS):]]
        extra_ptrs = (ctypes.c_void_p * max(1, len(extra)))(*[a.ctypes.data for a in extra])
        rc = self._many(designs, m, *[vec[k].ctypes.data for k in INPUTS], extra_ptrs, self._pointers(outs),
                        _counted_vector(counted, self.kernels.nc).ctypes.data, float(singular_tol),
                        float(residual_tol), ctypes.addressof(caps), motion.ctypes.data)
        if rc != 0:
            raise CodegenError(f"dlcc_many returned {rc}")
        n = len(self._rows)
        return [outs[d * n:(d + 1) * n] for d in range(designs)], list(caps), motion

    def _pointers(self, outs: list[np.ndarray]) -> ctypes.Array:
        last = getattr(self, "_last", None)
        if last is not None and last[1] is outs:
            block, _, m, designs = last
            base, step = block.ctypes.data, self._per_point * m
            return (ctypes.c_void_p * len(outs))(*[base + 8 * (d * step + off * m) for d in range(designs)
                                                   for off in self._offsets])
        return (ctypes.c_void_p * len(outs))(*[o.ctypes.data for o in outs])

    def evaluate_into(self, outs: list[np.ndarray], **named: object) -> None:
        """Evaluate into preallocated outputs (`Kernels.outputs` order, each (rows, m) float64 in Fortran order).

        Reusing the buffers avoids the page faults of fresh output memory (~100 ns per grid point at m = 1e5).
        """
        vec, trial_load = self._inputs_of(named)
        m = vec["t"].size
        for o, r in zip(outs, self._rows, strict=True):
            if o.shape != (r, m) or o.dtype != np.float64 or not o.flags.f_contiguous:
                raise ParameterError(f"outputs: need ({r}, {m}) float64 arrays in Fortran order")
        self._call(outs, vec, trial_load)

    def _call(self, outs: list[np.ndarray], vec: dict[str, np.ndarray], trial_load: float,
              ptrs: ctypes.Array | None = None) -> None:
        m = vec["t"].size
        if m < 1:
            raise ParameterError("grid: the trajectory needs at least one grid point")
        rc = self._fn(m, *[vec[k].ctypes.data if k != "trial_load" else trial_load for k in self._inputs],
                      ptrs if ptrs is not None else self._pointers(outs))
        if rc != 0:
            raise CodegenError(f"dlcc_trajectory returned {rc}")


class CapacityStruct(ctypes.Structure):
    """The C `dlcc_capacity_t` (0-based k and joint; side −1 before, +1 after a jump, 0 elsewhere)."""

    _fields_ = [("m_load", ctypes.c_double), ("c_max", ctypes.c_double), ("c_min", ctypes.c_double),
                ("k", ctypes.c_longlong), ("joint", ctypes.c_int), ("side", ctypes.c_int),
                ("n_unrealizable", ctypes.c_longlong)]


_counted_vectors: dict[bytes, np.ndarray] = {}


def _counted_vector(counted: np.ndarray, nc: int) -> np.ndarray:
    """The C `counted` (int per column), built once per mask."""
    key = np.asarray(counted).tobytes()
    if key in _counted_vectors:
        c = _counted_vectors[key]
        if c.size == nc:
            return c
    c = np.ascontiguousarray(np.asarray(counted).ravel() != 0, dtype=np.intc)
    if c.size != nc:
        raise ParameterError(f"counted: expected {nc} columns, got {c.size}")
    if len(_counted_vectors) < 1024:
        _counted_vectors[key] = c
    return c


# ---------------------------------------------------------------------------------------------- process-wide state
_kernels: dict[Structure, Kernels] = {}
_compiled: dict[Structure, CompiledTrajectory] = {}
_warned = False


def kernels_for(structure: Structure) -> Kernels:
    if structure not in _kernels:
        _kernels[structure] = Kernels(structure)
    return _kernels[structure]


def compiled(structure: Structure) -> CompiledTrajectory:
    """The compiled trajectory of `structure` (built or taken from the disk cache once per process)."""
    if structure not in _compiled:
        k = kernels_for(structure)
        _compiled[structure] = CompiledTrajectory(k, build_library(k))
    return _compiled[structure]


def clear_memo() -> None:
    """Forget the libraries loaded in this process (the disk cache stays)."""
    global _warned
    _kernels.clear()
    _compiled.clear()
    _warned = False


def warn_once(message: str) -> None:
    global _warned
    if not _warned:
        _warned = True
        log.warning(message)


# ---------------------------------------------------------------------------------------------- export
def export(out: Path, kernels: Kernels, example: dict[str, object], *, case_name: str = "case1") -> list[Path]:
    """Write the C sources, header, Makefile, CMakeLists.txt and an example main.c into `out`.

    `example` holds the inputs of one evaluation (INPUTS, plus counted/singular_tol/residual_tol) that main.c
    bakes in, and prints m_load for.
    """
    out.mkdir(parents=True, exist_ok=True)
    files = dict(kernels.sources())
    files["main.c"] = _example_main(kernels, example, case_name)
    files["Makefile"] = _MAKEFILE.format(cflags=EXPORT_CFLAGS)
    files["CMakeLists.txt"] = _CMAKE
    written = []
    for name, text in files.items():
        (out / name).write_text(text)
        written.append(out / name)
    return written


def _c_doubles(values: object) -> str:
    flat = np.asarray(values, dtype=float).reshape(-1, order="F")
    return "{" + ", ".join(repr(float(v)) for v in flat) + "}"


def _example_main(k: Kernels, ex: dict[str, object], case_name: str) -> str:
    t = np.asarray(ex["t"], dtype=float).ravel()
    counted = [int(bool(c)) for c in np.asarray(ex["counted"]).ravel()]
    total = path_duration(np.asarray(ex["durations"], dtype=float).ravel())
    if "coefficients" in k.task_names:
        raise CodegenError("the example main.c covers models without a path correction")
    support = ""
    if "support" in k.inputs:
        support = f"\n  static const double support[DLCC_NSUPPORT] = {_c_doubles(ex['support'])};"
    return f"""/* Example: evaluate {case_name} of the paper with the generated library and print m_load. */
#include <stdio.h>
#include <stdlib.h>
#include "{HEADER}"

#define M {t.size}

int main(void) {{
  static const double q0[DLCC_NQ] = {_c_doubles(ex["q0"])};
  static const double p[DLCC_NP] = {_c_doubles(ex["p"])};
  static const double waypoints[DLCC_NX * (DLCC_SEGMENTS + 1)] = {_c_doubles(ex["waypoints"])};
  static const double durations[DLCC_SEGMENTS] = {_c_doubles(ex["durations"])};
  static const double stall[DLCC_NJ] = {_c_doubles(ex["stall"])};
  static const double no_load[DLCC_NJ] = {_c_doubles(ex["no_load"])};
  static const int counted[DLCC_NC] = {_c_array(counted)};{support}
  const double total = {total!r}, trial_load = {float(ex["trial_load"])!r};
  double t[M], *out[DLCC_N_OUT];
  dlcc_capacity_t cap;
  int i, k;
  for (k = 0; k < M; ++k) t[k] = k * (total / M);  /* the paper's grid t_k = (k-1) T / m, as Task.times() */
  for (i = 0; i < DLCC_N_OUT; ++i) {{
    out[i] = malloc(sizeof(double) * dlcc_out_rows[i] * M);
    if (!out[i]) return 1;
  }}
  if (dlcc_trajectory(M, q0, t, p, waypoints, durations, trial_load, stall, no_load{", support" if support else ""},
                      out)) return 1;
  if (dlcc_capacity(M, out, counted, {float(ex["singular_tol"])!r}, {float(ex["residual_tol"])!r}, trial_load, &cap))
    return 1;
  printf("m_load_kg %.17g\\n", cap.m_load);
  printf("limiting_joint %d\\nlimiting_k %lld\\n", cap.joint + 1, cap.k + 1);
  printf("end_effector %.6f %.6f\\n", out[DLCC_OUT_TIP][2 * cap.k], out[DLCC_OUT_TIP][2 * cap.k + 1]);
  for (i = 0; i < DLCC_N_OUT; ++i) free(out[i]);
  return 0;
}}
"""


_MAKEFILE = """# Builds the generated dlcc library and the example (gcc or clang; no other dependency).
CC ?= cc
CFLAGS ?= {cflags}
LDLIBS = -lm

all: example libdlcc_model.so

example: main.c dlcc_model.c dlcc_model.h
\t$(CC) $(CFLAGS) -o $@ main.c dlcc_model.c $(LDLIBS)

libdlcc_model.so: dlcc_model.c dlcc_model.h
\t$(CC) $(CFLAGS) -fPIC -shared -o $@ dlcc_model.c $(LDLIBS)

clean:
\trm -f example libdlcc_model.so

.PHONY: all clean
"""

_CMAKE = """cmake_minimum_required(VERSION 3.10)
project(dlcc_model C)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_library(dlcc_model dlcc_model.c)
target_include_directories(dlcc_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
find_library(MATH_LIBRARY m)
if(MATH_LIBRARY)
  target_link_libraries(dlcc_model PUBLIC ${MATH_LIBRARY})
endif()
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(dlcc_model PRIVATE -Wall -Wextra)
endif()
add_executable(example main.c)
target_link_libraries(example dlcc_model)
"""
