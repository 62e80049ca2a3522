"""The guaranteed load's Functions of one structure, compiled: the per-point sensitivities of every row to the
inertial parameters, the integrator's substep (for the end pose q(T)), the points' sides and the rates before a
jump (`guaranteed.Functions`), generated to C once per structure and kept in the disk cache like the evaluator's
kernels (`compiled.function_cache`), compiled in the background meanwhile, the same Functions on CasADi's virtual
machine until the library is there (the same numbers: -ffp-contract=off). `COMPILE_ENV` = 0 keeps them on the
virtual machine (the test suite, where each structure is new to a fresh cache)."""

from __future__ import annotations

import os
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
NAMES = ("sensitivity", "substep", "sides", "rates_before")
KIND = "guaranteed load's sensitivities"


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
_ready: dict[Structure, dict[str, ca.Function]] = {}


def _identity(structure: Structure, model: Model) -> dict[str, object]:
    """What the library depends on (`build.structure_identity`: the task expression as text, built once)."""
    if structure not in _identities:
        _identities[structure] = {"structure": structure_identity(model), "names": list(NAMES)}
    return _identities[structure]


def compiled(structure: Structure, model: Model, functions: dict[str, ca.Function]) -> dict[str, ca.Function] | None:
    """The compiled twins of `functions` (by `NAMES`) if the cache has them, else None (compiling in the
    background, `function_cache.ready`)."""
    if not compile_enabled():
        return None
    hit = _ready.get(structure)
    if hit is None:
        hit = function_cache.ready(
            KIND, _identity(structure, model),
            lambda prefix: [renamed(functions[k], prefix + k) for k in NAMES], NAMES,
            ("dlcc_sym.pipeline.guaranteed:compile_job", (structure,)),
            f"the guaranteed load's sensitivities ({structure.n} links, {structure.redundancy.name})")
        if hit is not None:
            _ready[structure] = hit
    return hit


def compile_now(structure: Structure, model: Model, functions: dict[str, ca.Function]) -> dict[str, ca.Function]:
    """`compiled`, compiling in this process if the cache lacks the library (the background job)."""
    return function_cache.compile_library(
        KIND, _identity(structure, model),
        lambda prefix: [renamed(functions[k], prefix + k) for k in NAMES], NAMES)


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


def _run(g: _Prepared, args: list[np.ndarray | float]) -> list[np.ndarray]:
    """g's outputs (dense, shaped) for dense inputs given whole, through a `FunctionBuffer` (CasADi's own
    conversion of a DM to numpy goes through a Python list: 60 % of the guaranteed load's time on 10⁴ points)."""
    buf, run = g.f.buffer()
    keep = []
    for i, a in enumerate(args):
        v = np.ascontiguousarray(np.asarray(a, dtype=float).ravel(order="F"))
        assert v.size == g.sizes[i], (g.f.name_in(i), v.size, g.sizes[i])
        keep.append(v)
        buf.set_arg(i, memoryview(v))
    outs = []
    for j, nnz in enumerate(g.out_nnz):
        o = np.zeros(max(nnz, 1))
        outs.append(o)
        buf.set_res(j, memoryview(o))
    run()
    if buf.ret() != 0:
        raise RuntimeError(f"{g.f.name()} failed (return code {buf.ret()})")
    return [(o[:nnz] if dense else np.asarray(ca.DM(sp, o[:nnz]))).reshape(shape, order="F")
            for o, sp, nnz, dense, shape in zip(outs, g.outputs, g.out_nnz, g.out_dense, g.out_shape, strict=True)]


def call(f: ca.Function, count: int, mapped: list[np.ndarray | float], same: list[np.ndarray | float]
         ) -> list[np.ndarray]:
    """f over `count` columns: the `mapped` inputs (f's first ones) side by side, the `same` ones (the rest) once;
    its outputs side by side."""
    g = _mapped(f, count, tuple(range(len(mapped), len(mapped) + len(same))))
    return _run(g, [*mapped, *same])


def end_pose(substep: ca.Function, substeps: int, q0: np.ndarray, t: np.ndarray, total: float, p: np.ndarray,
             ref: list[np.ndarray]) -> np.ndarray:
    """q(T): the evaluator's integration from q0 over the grid t and one interval more, to `total` (`Model.trajectory`'s
    end pose), `substeps` steps per interval: `Model.advance`'s time arithmetic, one accumulated call of `substep`."""
    m, nq = t.size, q0.size
    t0, t1 = t, np.append(t[1:], total)
    dt = (t1 - t0) / substeps
    ti = (t0[:, None] + np.arange(substeps)[None, :] * dt[:, None]).ravel()
    n = m * substeps
    zero = np.zeros(nq)
    same = [np.repeat(np.asarray(v, dtype=float).reshape(-1, 1, order="F"), n, axis=1) for v in (p, *ref)]
    g = _accumulated(substep, n)
    return _run(g, [q0, zero, zero, dt[0] if m > 1 else 0.0, 0.0, ti, np.repeat(dt, substeps), *same])[0][:, -1:]
