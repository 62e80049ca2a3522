"""An SX Function evaluated over many points at once with numpy: each of its instructions one array operation on
a row of N values (the points), instead of CasADi's virtual machine walking the instructions N times.

For the wide, short evaluations of a payload map (10⁴–10⁵ poses of one Function, no integration): ~100x faster
than `Function.map` on the VM here. The values are the same IEEE operations as CasADi's (numpy's sin, cos and the
other elementary functions may differ from the libm's by an ulp). A Function with an operation this module does not
know is refused (`supports`) and the caller uses CasADi's own map.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

_BINARY = {
    ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
    ca.OP_FMIN: np.fmin, ca.OP_FMAX: np.fmax, ca.OP_ATAN2: np.arctan2, ca.OP_POW: np.power,
    ca.OP_CONSTPOW: np.power, ca.OP_FMOD: np.fmod, ca.OP_HYPOT: np.hypot, ca.OP_COPYSIGN: np.copysign,
    ca.OP_LT: lambda a, b: np.less(a, b).astype(float), ca.OP_LE: lambda a, b: np.less_equal(a, b).astype(float),
    ca.OP_EQ: lambda a, b: np.equal(a, b).astype(float), ca.OP_NE: lambda a, b: np.not_equal(a, b).astype(float),
    ca.OP_AND: lambda a, b: np.logical_and(np.not_equal(a, 0), np.not_equal(b, 0)).astype(float),
    ca.OP_OR: lambda a, b: np.logical_or(np.not_equal(a, 0), np.not_equal(b, 0)).astype(float),
    ca.OP_IF_ELSE_ZERO: lambda a, b: np.where(np.not_equal(a, 0), b, 0.0),
}
_UNARY = {
    ca.OP_NEG: np.negative, ca.OP_SQ: np.square, ca.OP_TWICE: lambda a: 2.0 * a, ca.OP_INV: lambda a: 1.0 / a,
    ca.OP_FABS: np.fabs, ca.OP_FLOOR: np.floor, ca.OP_CEIL: np.ceil, ca.OP_SQRT: np.sqrt, ca.OP_SIN: np.sin,
    ca.OP_COS: np.cos, ca.OP_TAN: np.tan, ca.OP_EXP: np.exp, ca.OP_LOG: np.log, ca.OP_ATAN: np.arctan,
    ca.OP_ASIN: np.arcsin, ca.OP_ACOS: np.arccos, ca.OP_SINH: np.sinh, ca.OP_COSH: np.cosh, ca.OP_TANH: np.tanh,
    ca.OP_ASINH: np.arcsinh, ca.OP_ACOSH: np.arccosh, ca.OP_ATANH: np.arctanh, ca.OP_LOG1P: np.log1p,
    ca.OP_EXPM1: np.expm1, ca.OP_SIGN: np.sign, ca.OP_ASSIGN: lambda a: a,
    ca.OP_NOT: lambda a: np.equal(a, 0).astype(float),
}
_KNOWN = frozenset(_BINARY) | frozenset(_UNARY) | {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}


def supports(f: ca.Function) -> bool:
    """Every instruction of the SX Function `f` is one this module evaluates, and its inputs are dense."""
    if not f.is_a("SXFunction"):
        return False
    if not all(f.sparsity_in(i).is_dense() for i in range(f.n_in())):
        return False
    return all(f.instruction_id(k) in _KNOWN for k in range(f.n_instructions()))


class Vectorized:
    """`f` over N points: `__call__(*inputs)` with each input (numel, N) or (numel,) (the same for every point),
    column-major as CasADi stores it; returns each output as (size1, size2, N)."""

    def __init__(self, f: ca.Function) -> None:
        if not supports(f):
            raise ValueError(f"{f.name()}: an operation or a sparse input the numpy evaluation does not take")
        self.f = f
        self.program = [(f.instruction_id(k), f.instruction_output(k), f.instruction_input(k),
                         f.instruction_constant(k) if f.instruction_id(k) == ca.OP_CONST else 0.0)
                        for k in range(f.n_instructions())]
        self.outputs = []
        for i in range(f.n_out()):
            sp = f.sparsity_out(i)
            rows, cols = sp.get_triplet()
            self.outputs.append((sp.size1(), sp.size2(), np.asarray(rows), np.asarray(cols)))

    def __call__(self, *inputs: np.ndarray, points: int | None = None) -> list[np.ndarray]:
        args = [np.asarray(a, dtype=float) for a in inputs]
        if len(args) != self.f.n_in():
            raise ValueError(f"{self.f.name()}: {self.f.n_in()} inputs, got {len(args)}")
        n = points if points is not None else max((a.shape[-1] for a in args if a.ndim == 2), default=1)
        outs = [np.zeros((r, c, n)) for r, c, _, _ in self.outputs]
        work: dict[int, object] = {}
        with np.errstate(all="ignore"):
            for op, out, ins, const in self.program:
                if op == ca.OP_INPUT:
                    a = args[ins[0]]
                    work[out[0]] = a[ins[1]] if a.ndim == 2 else float(a.ravel()[ins[1]])
                elif op == ca.OP_CONST:
                    work[out[0]] = const
                elif op == ca.OP_OUTPUT:
                    i, nz = out
                    _, _, rows, cols = self.outputs[i]
                    outs[i][rows[nz], cols[nz]] = work[ins[0]]
                elif op in _UNARY:
                    work[out[0]] = _UNARY[op](work[ins[0]])
                else:
                    work[out[0]] = _BINARY[op](work[ins[0]], work[ins[1]])
        return outs


def evaluate_columns(f: ca.Function, inputs: Sequence[np.ndarray], points: int, cache: dict | None = None
                     ) -> list[np.ndarray]:
    """`f` at `points` points: the numpy evaluation where `supports` holds (kept in `cache` under f's name), else
    CasADi's map on its virtual machine; outputs (size1, size2, points)."""
    key = ("vectorized", f.name(), id(f))
    if cache is not None and key in cache:
        fn = cache[key]
    else:
        fn = Vectorized(f) if supports(f) else None
        if cache is not None:
            cache[key] = fn
    if fn is not None:
        return fn(*inputs, points=points)
    cols = [np.asarray(a, dtype=float) if np.ndim(a) == 2 else np.repeat(np.asarray(a, float).reshape(-1, 1),
                                                                          points, axis=1) for a in inputs]
    out = f.map(points)(*cols)
    out = out if isinstance(out, tuple | list) else [out]
    res = []
    for i, o in enumerate(out):
        r, c = f.size1_out(i), f.size2_out(i)
        res.append(np.asarray(o).reshape(r, points, c).transpose(0, 2, 1))
    return res
