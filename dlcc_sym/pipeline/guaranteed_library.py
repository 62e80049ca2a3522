"""The guaranteed load's Functions of one structure, compiled: the per-point sensitivities of every row to the
inertial parameters, the integrator's substep (for the end pose q(T)), the points' sides and the rates before a
jump (`guaranteed.Functions`), generated to C once per structure and kept in the disk cache like the evaluator's
kernels (`compiled.function_cache`), compiled in the background meanwhile, the same Functions on CasADi's virtual
machine until the library is there (the same numbers: -ffp-contract=off). `COMPILE_ENV` = 0 keeps them on the
virtual machine (the test suite, where each structure is new to a fresh cache)."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..chain.model import Model, Structure
from ..chain.steps import hermite_step
from ..compiled import function_cache
from ..compiled.build import structure_identity
from ..errors import ParameterError

COMPILE_ENV = "DLCC_GUARANTEED_COMPILE"
"""0: the guaranteed load's Functions stay on CasADi's virtual machine (no C compile); 1 (default): compiled."""
NAMES = ("sensitivity", "substep", "sides", "rates_before", "intersect")
KIND = "guaranteed load's sensitivities"
WORST_KIND = "guaranteed load's worst case"
BLOCKS = (1024, 256, 64, 16)
"""Columns per call of a compiled Function's block twins (`call`): its maps over these many columns are generated
into the library, loops in C, where CasADi's own map over an external pays ~0.4 µs a column; a call takes the
largest blocks that fit, the last one padded (`_plan`)."""
MAPPED = {"sensitivity": 3, "sides": 1, "rates_before": 2, "intersect": 8, "worst": 3}
"""Per Function called over many states, how many of its first inputs are mapped (the rest are given once)."""


def compile_enabled() -> bool:
    value = os.environ.get(COMPILE_ENV, "1").strip()
    if value not in ("0", "1", ""):
        raise ParameterError(f"{COMPILE_ENV} must be 0 or 1, got {value!r}")
    return value != "0"


def substep_function(model: Model) -> ca.Function:
    """One step of the evaluator's integrator, `Model.advance`'s loop body: (q, qdot_prev, qddot_prev, dt_prev,
    history, ti, dt, p, task...) -> (q_next, qdot, qddot, dt, history_next), a `hermite_step`, an RK4 step where
    `Model.restart_expr` says so (a Switch: only the chosen branch is evaluated, the RK4 step's four rates only at
    a restart). `Model.advance(S)` is S of these at ti = t0 + i·dt, dt = (t1 − t0)/S, so the same time arithmetic
    in numpy gives its q to the bit (tests/pipeline/test_guaranteed_library.py)."""
    task, names = model.task_symbols()
    p = model.params.p
    fp, gp = ca.SX.sym("qdot_prev", model.nq), ca.SX.sym("qddot_prev", model.nq)
    dtp, hist, ti, dt = (ca.SX.sym(k) for k in ("dt_prev", "history", "ti", "dt"))
    sx = [model.q, fp, gp, dtp, hist, ti, dt, p, *task]
    in_names = ["q", "qdot_prev", "qddot_prev", "dt_prev", "history", "ti", "dt", "p", *names]
    f, g = model.rates_at()(model.q, ti, p, *task)
    hermite = ca.Function("hermite", sx, [hermite_step(model.q, f, g, fp, gp, dt, dtp), f, g,
                                          model.restart_expr(ti, dt, dtp, hist, task[1])])
    q_h = ca.SX.sym("q_hermite", model.nq)
    rk4 = ca.Function("restart", [model.q, ti, dt, p, *task, q_h], [model.restart_step(model.q, ti, dt, *task)])
    keep = ca.Function("keep", [model.q, ti, dt, p, *task, q_h], [q_h])
    choose = ca.Function.if_else("choose", rk4, keep)
    mx = [ca.MX.sym(k, v.sparsity()) for k, v in zip(in_names, sx, strict=True)]
    q_next, qdot, qddot, restart = hermite(*mx)
    q = choose(restart, mx[0], mx[5], mx[6], mx[7], *mx[8:], q_next)
    return ca.Function("substep", mx, [q, qdot, qddot, mx[6], ca.MX(1)], in_names,
                       ["q_next", "qdot", "qddot", "dt_next", "history_next"])


def renamed(f: ca.Function, name: str) -> ca.Function:
    """The Function `f` (SX or MX) under another name (its C symbol), the same operations."""
    ins = f.sx_in() if f.is_a("SXFunction") else f.mx_in()
    return ca.Function(name, ins, f.call(ins), f.name_in(), f.name_out())


_identities: dict[Structure, dict[str, object]] = {}
_ready: dict[tuple, dict[str, ca.Function]] = {}


def _identity(structure: Structure, model: Model) -> dict[str, object]:
    """What the library depends on (`build.structure_identity`: the task expression as text, built once)."""
    if structure not in _identities:
        _identities[structure] = {"structure": structure_identity(model), "names": list(NAMES)}
    return _identities[structure]


def library_names(names: tuple[str, ...]) -> tuple[str, ...]:
    """The library's Functions: `names`, then the block twins of those in `MAPPED` and the substep's."""
    return (*names, *(f"{k}_block{b}" for k in names if k in MAPPED or k == "substep" for b in BLOCKS))


def _make(functions: dict[str, ca.Function] | Callable[[], dict[str, ca.Function]], names: tuple[str, ...]
          ) -> function_cache.Make:
    def make(prefix: str) -> list[ca.Function]:
        nonlocal functions
        if callable(functions):  # built only where the library is made
            functions = functions()
        out = []
        for k in library_names(names):
            name, _, size = k.partition("_block")
            f = functions[k] if k in functions else _block(functions[name], name, int(size))
            out.append(renamed(f, prefix + k))
        return out
    return make


def _block(f: ca.Function, name: str, size: int) -> ca.Function:
    """f over `size` columns: the mapped inputs side by side, the others once (`MAPPED`); the substep accumulated
    over `size` steps (`accumulated_block`)."""
    if name == "substep":
        return accumulated_block(f, size)
    return f.map(f"{name}_block{size}", "serial", size, list(range(MAPPED[name], f.n_in())), [])


def accumulated_block(substep: ca.Function, size: int) -> ca.Function:
    """`size` steps of `substep` in turn: (q, qdot_prev, qddot_prev, dt_prev, history, ti (1 x size), dt (1 x size),
    p, task...) -> the state after the last (q_next, qdot, qddot, dt_next, history_next)."""
    acc = substep.mapaccum("steps", size, 5)
    ins = [ca.MX.sym(substep.name_in(i), substep.size1_in(i), size if i in (5, 6) else substep.size2_in(i))
           for i in range(substep.n_in())]
    out = acc(*ins[:7], *[ca.repmat(x, 1, size) for x in ins[7:]])
    return ca.Function(f"substep_block{size}", ins, [o[:, -1] for o in out], substep.name_in(), substep.name_out())


def blocks_of(ext: dict[str, ca.Function], name: str) -> dict[int, ca.Function] | None:
    """The compiled block twins of `name` in a loaded library, by size (None if it has none)."""
    out = {b: ext[f"{name}_block{b}"] for b in BLOCKS if f"{name}_block{b}" in ext}
    return out or None


def _plan(count: int) -> list[tuple[int, int, int]]:
    """(start, size, columns used) of the blocks covering `count` columns: the largest that fit, then one padded
    where more than 7/8 of a block is left (a call costs ~20 µs, a padded column ~0.5 µs), the smallest padded at
    the end."""
    out, at = [], 0
    for i, b in enumerate(BLOCKS):
        while count - at >= b:
            out.append((at, b, b))
            at += b
        left = count - at
        if left and (8 * left > 7 * b or i == len(BLOCKS) - 1):
            out.append((at, b, left))
            at = count
    return out


def _load(key: tuple, kind: str, identity: Callable[[], dict[str, object]],
          functions: dict[str, ca.Function] | Callable[[], dict[str, ca.Function]], names: tuple[str, ...],
          job: tuple[str, tuple], label: str) -> dict[str, ca.Function] | None:
    if not compile_enabled():
        return None
    hit = _ready.get(key)
    if hit is None:
        hit = function_cache.ready(kind, identity(), _make(functions, names), library_names(names), job, label)
        if hit is not None:
            _ready[key] = hit
    return hit


def compiled(structure: Structure, model: Model, functions: dict[str, ca.Function]) -> dict[str, ca.Function] | None:
    """The compiled twins of `functions` (by `NAMES`, and their block twins `library_names`) if the cache has
    them, else None (compiling in the background, `function_cache.ready`)."""
    return _load(("base", structure), KIND, lambda: _identity(structure, model), functions, NAMES,
                 ("dlcc_sym.pipeline.guaranteed:compile_job", (structure,)),
                 f"the guaranteed load's sensitivities ({structure.n} links, {structure.redundancy.name})")


def compile_now(structure: Structure, model: Model, functions: dict[str, ca.Function]) -> dict[str, ca.Function]:
    """`compiled`, compiling in this process if the cache lacks the library (the background job)."""
    return function_cache.compile_library(KIND, _identity(structure, model), _make(functions, NAMES),
                                          library_names(NAMES))


def _worst_identity(structure: Structure, model: Model, variant: tuple) -> dict[str, object]:
    return {**_identity(structure, model), "variant": list(map(str, variant)), "names": ["worst"]}


def compiled_worst(structure: Structure, model: Model, worst: Callable[[], ca.Function], variant: tuple
                   ) -> dict[str, ca.Function] | None:
    """The compiled worst case (`worst()`: `worst_case.worst_function` of `variant`, com and support_moved, built
    only where the library is made) and its block twins if the cache has them, else None (compiling in the
    background)."""
    return _load(("worst", structure, variant), WORST_KIND, lambda: _worst_identity(structure, model, variant),
                 lambda: {"worst": worst()}, ("worst",),
                 ("dlcc_sym.pipeline.worst_case:compile_job", (structure, variant)),
                 f"the guaranteed load's worst case ({structure.n} links, {structure.redundancy.name})")


def compile_worst_now(structure: Structure, model: Model, worst: ca.Function, variant: tuple
                      ) -> dict[str, ca.Function]:
    return function_cache.compile_library(WORST_KIND, _worst_identity(structure, model, variant),
                                          _make({"worst": worst}, ("worst",)), library_names(("worst",)))


@dataclass(frozen=True)
class _Prepared:
    """A Function with its inputs' sizes and outputs' sparsities (asked once: a Map builds them per question)."""

    f: ca.Function
    sizes: tuple[int, ...]
    outputs: tuple[ca.Sparsity, ...]
    out_nnz: tuple[int, ...]
    out_dense: tuple[bool, ...]
    out_shape: tuple[tuple[int, int], ...]

    @classmethod
    def of(cls, f: ca.Function) -> _Prepared:
        for i in range(f.n_in()):
            assert f.sparsity_in(i).is_dense(), f.name_in(i)
        out = tuple(f.sparsity_out(j) for j in range(f.n_out()))
        return cls(f, tuple(f.nnz_in(i) for i in range(f.n_in())), out, tuple(sp.nnz() for sp in out),
                   tuple(sp.is_dense() for sp in out), tuple(sp.shape for sp in out))


@lru_cache(maxsize=64)
def _mapped(f: ca.Function, count: int, reduce: tuple[int, ...]) -> _Prepared:
    return _Prepared.of(f.map(f"{f.name()}_{count}", "serial", count, list(reduce), []))


@lru_cache(maxsize=16)
def _accumulated(f: ca.Function, count: int) -> _Prepared:
    return _Prepared.of(f.mapaccum("integrate", count, 5))


_buffers = threading.local()
"""Per thread, each prepared Function's `FunctionBuffer` (made once: ~10 µs each)."""


def _run(g: _Prepared, args: list[np.ndarray | float]) -> list[np.ndarray]:
    """g's outputs (dense, shaped) for dense inputs given whole, through a `FunctionBuffer` (CasADi's own
    conversion of a DM to numpy goes through a Python list: 60 % of the guaranteed load's time on 10⁴ points), made
    once per thread and Function, bound by SWIG's own calls (the Python wrappers cost ~1 µs a binding)."""
    buffers = _buffers.__dict__.setdefault("by", {})
    hit = buffers.get(id(g))
    if hit is None or hit[0] is not g:  # the prepared Function itself kept beside its buffer: its id stays its own
        hit = buffers[id(g)] = (g, *g.f.buffer())
    _, buf, run = hit
    keep = []
    for i, a in enumerate(args):
        v = a if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.f_contiguous else \
            np.asfortranarray(a, dtype=float)
        v = v.ravel(order="F")
        assert v.size == g.sizes[i], (g.f.name_in(i), v.size, g.sizes[i])
        keep.append(v)
        _set_arg(buf, i, memoryview(v))
    outs = []
    for j, nnz in enumerate(g.out_nnz):
        o = np.empty(max(nnz, 1))
        outs.append(o)
        _set_res(buf, j, memoryview(o))
    run()
    if buf.ret() != 0:
        raise RuntimeError(f"{g.f.name()} failed (return code {buf.ret()})")
    return [(o[:nnz] if dense else np.asarray(ca.DM(sp, o[:nnz]))).reshape(shape, order="F")
            for o, sp, nnz, dense, shape in zip(outs, g.outputs, g.out_nnz, g.out_dense, g.out_shape, strict=True)]


_set_arg, _set_res = ca._casadi.FunctionBuffer_set_arg, ca._casadi.FunctionBuffer_set_res


def call(f: ca.Function, count: int, mapped: list[np.ndarray | float], same: list[np.ndarray | float],
         blocks: dict[int, ca.Function] | None = None) -> list[np.ndarray]:
    """f over `count` columns: the `mapped` inputs (f's first ones) side by side, the `same` ones (the rest) once;
    its outputs side by side. With `blocks` (f's compiled block twins by size, `blocks_of`) and at least a block's
    columns, a few calls of them (`_plan`), the last block padded with the last column."""
    if blocks is None or count < BLOCKS[-1]:  # fewer than a block: CasADi's map of f, no padding
        g = _mapped(f, count, tuple(range(len(mapped), len(mapped) + len(same))))
        return _run(g, [*mapped, *same])
    cols = [np.asarray(a, dtype=float).reshape(-1, count, order="F") for a in mapped]
    widths = [f.size2_out(j) for j in range(f.n_out())]
    outs = [np.empty((f.size1_out(j), widths[j] * count)) for j in range(f.n_out())]
    for at, size, used in _plan(count):
        part = [c[:, at:at + used] if used == size else _padded(c[:, at:at + used], size) for c in cols]
        for o, r, w in zip(outs, _run(_prepared(blocks[size]), [*part, *same]), widths, strict=True):
            o[:, at * w:(at + used) * w] = r[:, :used * w]
    return outs


def _padded(c: np.ndarray, size: int) -> np.ndarray:
    """c's columns, then its last one repeated up to `size` columns."""
    out = np.empty((c.shape[0], size))
    out[:, :c.shape[1]] = c
    out[:, c.shape[1]:] = c[:, -1:]
    return out


@lru_cache(maxsize=64)
def _prepared(f: ca.Function) -> _Prepared:
    return _Prepared.of(f)


def end_pose(substep: ca.Function, substeps: int, q0: np.ndarray, t: np.ndarray, total: float, p: np.ndarray,
             ref: list[np.ndarray], blocks: dict[int, ca.Function] | None = None,
             last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """q(T): the evaluator's integration from q0 over the grid t and one interval more, to `total` (`Model.trajectory`'s
    end pose), `substeps` steps per interval: `Model.advance`'s time arithmetic, one accumulated call of `substep`
    (with `blocks`, its compiled block twins, `_plan`'s blocks of steps, led by steps of length 0, which leave q
    as it is and are followed by the first step's RK4 start, which reads no history).

    With one step per interval and `last` = (q at the last point, qdot and qddot at the one before) of the
    evaluator's motion, the state its kernels carry into the rest after the end is known: that q, those rates (the
    C driver carries the point's own rates into its only step), the grid step and a history; q(T) is then one step
    more, as the kernels take it. That is the kernels' integration, not `Model.advance`'s: their q differ in the
    last digits (4.6e-14 rad at Case 1's 600 points), so the two q(T) agree to rounding
    (tests/pipeline/test_guaranteed_library.py)."""
    m, nq = t.size, q0.size
    if substeps == 1 and m > 1 and last is not None:
        q_last, qdot, qddot = last
        dt_prev = t[m - 1] - t[m - 2]
        return call(substep, 1, [], [q_last, qdot, qddot, dt_prev, 1.0, t[m - 1], total - t[m - 1], p, *ref])[0]
    t0, t1 = t, np.append(t[1:], total)
    dt = (t1 - t0) / substeps
    ti = (t0[:, None] + np.arange(substeps)[None, :] * dt[:, None]).ravel()
    steps = np.repeat(dt, substeps)
    n = m * substeps
    zero = np.zeros(nq)
    start = [q0, zero, zero, dt[0] if m > 1 else 0.0, 0.0]
    if blocks is not None:
        lead = -n % BLOCKS[-1]
        ti = np.concatenate([np.full(lead, t[0]), ti])
        steps = np.concatenate([np.zeros(lead), steps])
        carry = start
        for at, size, _ in _plan(n + lead):
            carry = _run(_prepared(blocks[size]), [*carry, ti[at:at + size], steps[at:at + size], p, *ref])
        return carry[0].reshape(nq, 1)
    same = [np.repeat(np.asarray(v, dtype=float).reshape(-1, 1, order="F"), n, axis=1) for v in (p, *ref)]
    g = _accumulated(substep, n)
    return _run(g, [*start, ti, steps, *same])[0][:, -1:]
