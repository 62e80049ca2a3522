"""SIMD across designs ("lanes"): the SX kernels written again as C over a vector of DLCC_L doubles, lane l one
design, and the driver that runs DLCC_L trajectories of one structure in lockstep for `dlcc_many`.

Every operation gives, lane by lane, the bits of CasADi's scalar C for it: +, −, ×, ÷, negation, squares, floor,
comparisons and selects are IEEE operations or bit masks on the vector; sqrt, fmin/fmax and every other function
are the same scalar libm call per lane. The kernels have no sin/cos (`trig.rewrite` made them arithmetic), and the
lanes refuse them: an operation not in `_VECTOR`, `_MASK` or `_PER_LANE` is refused at generation
(`CodegenError`), never guessed. The code is GCC
vector extensions (gcc, clang); other compilers get the scalar loop of `dlcc_many` (the `#if` below).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import casadi as ca

from ..errors import CodegenError
from .kernels import Kernels

C_DIR = Path(__file__).resolve().parent / "c"
"""The hand-written C (package data, `csource.C_DIR`)."""

log = logging.getLogger("dlcc")

LANE_KERNELS = ("step", "substep", "post")
"""The kernels written in lanes (`dlcc_lane_kernel`'s numbering): step and substep, the integration of
`dlcc_many`'s designs in lockstep, and post, the point outputs (`Kernels._split`: step and post are fused cut in
two), of DLCC_L designs at one grid point there and of DLCC_L grid points of one trajectory in `dlcc_trajectory`.
The rare ones (setup once per trajectory, an RK4 restart, the last point, a point's other side) run as the
scalar kernels, lane by lane where that lane's own flag asks: exact by construction, and less vector code to
compile."""

_OP_NAMES = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}

# vector expressions, the same IEEE operation in each lane as CasADi's C: ({a}+{b}) etc.
_VECTOR = {
    ca.OP_ADD: "({a}+{b})", ca.OP_SUB: "({a}-{b})", ca.OP_MUL: "({a}*{b})", ca.OP_DIV: "({a}/{b})",
    ca.OP_NEG: "(-{a})", ca.OP_SQ: "({a}*{a})", ca.OP_TWICE: "(2.*{a})", ca.OP_INV: "(1./{a})",
    ca.OP_FABS: "dlcc_vfabs({a})", ca.OP_FLOOR: "dlcc_vfloor({a})",
    # where every lane's operands are ordered and unequal, fmin/fmax have one answer in every libm (C99 F.9.9.2);
    # else (a tie, e.g. ±0, or a NaN) the lanes take CasADi's own casadi_fmin/fmax call
    ca.OP_FMIN: "dlcc_vfmin({a},{b})", ca.OP_FMAX: "dlcc_vfmax({a},{b})",
}
# comparisons and logic: CasADi's C gives the int 0 or 1 as a double, C's truth is "!= 0" (so NaN is true)
_MASK = {
    ca.OP_LT: "dlcc_b2d((dlcc_m)({a}<{b}))", ca.OP_LE: "dlcc_b2d((dlcc_m)({a}<={b}))",
    ca.OP_EQ: "dlcc_b2d((dlcc_m)({a}=={b}))", ca.OP_NE: "dlcc_b2d((dlcc_m)({a}!={b}))",
    ca.OP_NOT: "dlcc_b2d((dlcc_m)({a}==DLCC_ZERO))",
    ca.OP_AND: "dlcc_b2d((dlcc_m)({a}!=DLCC_ZERO)&(dlcc_m)({b}!=DLCC_ZERO))",
    ca.OP_OR: "dlcc_b2d((dlcc_m)({a}!=DLCC_ZERO)|(dlcc_m)({b}!=DLCC_ZERO))",
    ca.OP_IF_ELSE_ZERO: "dlcc_keep({b},(dlcc_m)({a}!=DLCC_ZERO))",  # (a?b:0)
}
# per lane, the scalar call CasADi's C makes (its casadi_fmin/fmax helpers are fmin/fmax)
_PER_LANE = {
    ca.OP_SQRT: ("sqrt", 1), ca.OP_TAN: ("tan", 1),
    ca.OP_EXP: ("exp", 1), ca.OP_LOG: ("log", 1), ca.OP_ATAN: ("atan", 1), ca.OP_ASIN: ("asin", 1),
    ca.OP_ACOS: ("acos", 1), ca.OP_SINH: ("sinh", 1), ca.OP_COSH: ("cosh", 1), ca.OP_TANH: ("tanh", 1),
    ca.OP_CEIL: ("ceil", 1),
    ca.OP_ATAN2: ("atan2", 2),
    ca.OP_POW: ("pow", 2), ca.OP_CONSTPOW: ("pow", 2), ca.OP_FMOD: ("fmod", 2),
    ca.OP_HYPOT: ("casadi_hypot", 2), ca.OP_SIGN: ("casadi_sign", 1), ca.OP_LOG1P: ("casadi_log1p", 1),
    ca.OP_EXPM1: ("casadi_expm1", 1), ca.OP_COPYSIGN: ("copysign", 2), ca.OP_ERF: ("erf", 1),
    ca.OP_ASINH: ("asinh", 1), ca.OP_ACOSH: ("acosh", 1), ca.OP_ATANH: ("atanh", 1),
    ca.OP_REMAINDER: ("remainder", 2),
}
SUPPORTED = frozenset(_VECTOR) | frozenset(_MASK) | frozenset(_PER_LANE) | {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}


def _constant(v: float) -> str:
    if math.isnan(v):
        return "DLCC_SPLAT(NAN)"
    if math.isinf(v):
        return "DLCC_SPLAT(HUGE_VAL)" if v > 0 else "DLCC_SPLAT(-HUGE_VAL)"
    return f"DLCC_SPLAT({v.hex()})"  # a hexadecimal literal: exactly the double


def _cut_plan(f: ca.Function, ops: list[int], cut: int) -> tuple[dict[int, int], set[int]]:
    """For `f` with output `cut` holding values of its own graph: the instructions that produce those values
    (instruction -> their nonzero in `cut`), and the instructions the other outputs still need when those values
    are read instead of computed (a backward liveness pass over the work slots)."""
    loads: dict[int, int] = {}
    last: dict[int, int] = {}  # work slot -> the instruction that last wrote it
    for k, op in enumerate(ops):
        if op == ca.OP_OUTPUT:
            i, nz = f.instruction_output(k)
            if i == cut:
                loads[last[f.instruction_input(k)[0]]] = nz
        else:
            last[f.instruction_output(k)[0]] = k
    live: set[int] = set()
    needed: set[int] = set()
    for k in reversed(range(len(ops))):
        op = ops[k]
        if op == ca.OP_OUTPUT:
            if f.instruction_output(k)[0] != cut:
                needed.add(k)
                live.add(f.instruction_input(k)[0])
            continue
        r = f.instruction_output(k)[0]
        if r not in live:
            continue
        needed.add(k)
        live.discard(r)
        if k not in loads and op not in (ca.OP_INPUT, ca.OP_CONST):
            live.update(f.instruction_input(k))
    return loads, needed


def emit_kernel(f: ca.Function, name: str, scatter: frozenset[int] = frozenset(), keep: frozenset[int] = frozenset(),
                cut: int | None = None, guard: bool = False) -> tuple[str, set[str]]:
    """`f` as a C function over lane vectors: ``static void name(const dlcc_v* const* arg, dlcc_v* const* res,
    double* const* sres, long long kk)``. Input i is arg[i][0..nnz-1]; output i is res[i][..] as lane vectors, or
    — if i is in `scatter` — written lane by lane to sres[j*DLCC_L + l][kk*nnz + ..] (j its rank among the
    scattered outputs: lane l's own output array, column kk), and also to res[i] if i is in `keep`. With `cut`,
    output `cut` is not written but read: the instructions that produce its values take them from
    arg[f.n_in()][nz] instead, and only what the other outputs still need is emitted (`_cut_plan`). With `guard`,
    the scattered writes are made only if sres is not NULL (the kept lane vectors always). Returns the code and the
    per-lane helpers it calls.

    Raises CodegenError on an operation it has no exact lane form for."""
    n = f.n_instructions()
    ops = [f.instruction_id(k) for k in range(n)]
    loads, needed = _cut_plan(f, ops, cut) if cut is not None else ({}, set(range(n)))
    ops = [op if k in needed and k not in loads else -1 for k, op in enumerate(ops)]  # -1: not computed here
    unknown = sorted({_OP_NAMES.get(op, str(op)) for op in ops if op not in SUPPORTED and op != -1})
    if unknown:
        raise CodegenError(f"lanes: {f.name()} uses {', '.join(unknown)}, which have no exact lane form; add them to "
                           "dlcc_sym/compiled/lanes.py")
    rank = {i: j for j, i in enumerate(sorted(scatter))}
    used: set[str] = set()
    body: list[str] = []
    slots: set[int] = set()  # the work slots written (and so declared)
    for k, op in enumerate(ops):
        if k not in needed:
            continue
        ins, outs = f.instruction_input(k), f.instruction_output(k)
        if k in loads:
            slots.add(outs[0])
            body.append(f"  w{outs[0]} = arg[{f.n_in()}][{loads[k]}];")
            continue
        if op == ca.OP_OUTPUT:
            i, nz = outs
            w = f"w{ins[0]}"
            if i in scatter:
                body.append(f"  {'if (sres) ' if guard else ''}dlcc_scatter(sres + {rank[i]} * DLCC_L, "
                            f"o{rank[i]} + {nz}, {w});")
            if i not in scatter or i in keep:
                body.append(f"  res[{i}][{nz}] = {w};")
            continue
        r = f"w{outs[0]}"
        slots.add(outs[0])
        if op == ca.OP_INPUT:
            body.append(f"  {r} = arg[{ins[0]}][{ins[1]}];")
        elif op == ca.OP_CONST:
            body.append(f"  {r} = {_constant(f.instruction_constant(k))};")
        elif op in _VECTOR or op in _MASK:
            if op in (ca.OP_FMIN, ca.OP_FMAX):
                used.add("fmin" if op == ca.OP_FMIN else "fmax")
            a = f"w{ins[0]}"
            b = f"w{ins[1]}" if len(ins) > 1 else a
            body.append(f"  {r} = {(_VECTOR.get(op) or _MASK[op]).format(a=a, b=b)};")
        else:
            fn, arity = _PER_LANE[op]
            used.add(fn)
            args = ", ".join(f"&w{i}" for i in ins[:arity])  # by address: no vector ABI between functions
            body.append(f"  {r} = dlcc_l_{fn}({args});")
    decl = [f"  dlcc_v {', '.join(f'w{i}' for i in sorted(slots))};"] if slots else []
    decl += [f"  const long long o{rank[i]} = kk * {f.nnz_out(i)};" for i in sorted(scatter)]
    head = (f"static void {name}(const dlcc_v* const* arg, dlcc_v* const* res, double* const* sres, long long kk) "
            "{")
    return "\n".join([head, *decl, "  (void)arg; (void)res; (void)sres; (void)kk;", *body, "}"]) + "\n", used


def _helpers(used: set[str]) -> str:
    out = []
    for fn, arity in sorted({v for v in _PER_LANE.values() if v[0] in used}):
        params = "const dlcc_v* x" if arity == 1 else "const dlcc_v* x, const dlcc_v* y"
        call = f"{fn}((*x)[l])" if arity == 1 else f"{fn}((*x)[l], (*y)[l])"
        out.append(f"static inline dlcc_v dlcc_l_{fn}({params}) {{\n#define DLCC_E(l) {call}\n"
                   f"  return DLCC_LANES_OF(DLCC_E);\n#undef DLCC_E\n}}")
    for fn, cmp in (("fmin", "<"), ("fmax", ">")):
        if fn in used:
            out.append(_MINMAX.format(fn=fn, cmp=cmp))
    return "\n".join(out) + "\n"


_MINMAX = """__attribute__((noinline, cold)) static void dlcc_{fn}_lanes(const dlcc_v* x, const dlcc_v* y, dlcc_v* r) {{
  int l;
  for (l = 0; l < DLCC_L; ++l) (*r)[l] = casadi_{fn}((*x)[l], (*y)[l]);
}}
static inline dlcc_v dlcc_v{fn}(dlcc_v x, dlcc_v y) {{
  dlcc_m k = (dlcc_m)(x {cmp} y);
  dlcc_v r;
  if (__builtin_expect(dlcc_all(k | (dlcc_m)(y {cmp} x)), 1))  /* ordered and unequal in every lane */
    return (dlcc_v)(((dlcc_m)x & k) | ((dlcc_m)y & ~k));
  dlcc_{fn}_lanes(&x, &y, &r);
  return r;
}}"""


def prelude() -> str:
    """The lanes' vector types and exact operations (c/dlcc_lanes.h, hand-written): defines DLCC_LANES where the
    compiler has vector extensions."""
    return (C_DIR / "dlcc_lanes.h").read_text()


GUARDED = frozenset({"step", "post"})
"""The lane kernels whose scattered writes are skipped when sres is NULL (`emit_kernel`'s guard):
`evaluate_many(outputs="loads")` passes NULL and writes no per-point output; the lane vectors are always written."""


def kernel_modes(k: Kernels) -> dict[str, tuple[frozenset[int], frozenset[int]]]:
    """Per lane kernel, its outputs written lane by lane into the designs' output arrays, and those of them also
    kept as lane vectors: step writes qdot and qddot straight into the designs' arrays (no copy) and keeps them
    (the next step's history); post writes the point's other outputs (its cut values are read, not written) and
    keeps them too, in a tile of lane vectors that the capacity reduction reads in lanes
    (`dlcc_lane_reduce_point`); both scatter only where sres is not NULL (`GUARDED`). Writing while computing,
    not copying the tile afterwards: the copy's burst of ~200 stores per point stalled on the store buffer
    (315 -> 437 ns per point per design at m = 1e3, outputs reused). substep's outputs stay lane vectors."""
    rates = frozenset({0, 1})  # step's qdot, qddot
    point = frozenset(range(k.post.n_out() - 1))
    return {"step": (rates, rates), "substep": (frozenset(), frozenset()), "post": (point, point)}

def kernel_code(functions: list[ca.Function], names: list[str],
                modes: dict[str, tuple[frozenset[int], frozenset[int]]] | None = None,
                cuts: dict[str, int] | None = None) -> str:
    """The prelude, the helpers and `functions` as lane kernels `dlcc_v_<name>`, plus the test entry
    `dlcc_lane_kernel(which, arg, res, sres)` that calls kernel number `which` (arrays aligned to 8·DLCC_L bytes)
    and `dlcc_lane_width()`. `cuts`: per name, the output read instead of written (`emit_kernel`'s cut). Ends
    inside an `#ifdef DLCC_LANES` (the caller closes it)."""
    modes, cuts = modes or {}, cuts or {}
    code, used = [], set()
    for f, name in zip(functions, names, strict=True):
        text, u = emit_kernel(f, f"dlcc_v_{name}", *modes.get(name, (frozenset(), frozenset())), cut=cuts.get(name),
                              guard=name in GUARDED)
        code.append(text)
        used |= u
    cases = "\n".join(f"    case {i}: dlcc_v_{name}((const dlcc_v* const*)arg, (dlcc_v* const*)res, sres, 0); return 0;"
                      for i, name in enumerate(names))
    entry = f"""
/* For tests: lane kernel number `which` on lane-interleaved inputs (arg[i]: nnz x DLCC_L doubles, aligned to
 * 8*DLCC_L bytes), lane outputs res[i] likewise, scattered outputs sres[j*DLCC_L + l] one array per lane. */
int dlcc_lane_kernel(int which, const double* const* arg, double* const* res, double* const* sres) {{
  switch (which) {{
{cases}
    default: return 1;
  }}
}}

int dlcc_lane_width(void) {{ return DLCC_L; }}
"""
    return "".join([prelude(), "#ifdef DLCC_LANES\n", _helpers(used), "\n", *code, entry])


def lanes_source(k: Kernels) -> str:
    """The lane kernels of `k` and this model's sizes for the hand-written lane drivers (c/dlcc_lanes.c: the point
    lanes `dlcc_point_lanes`, the lane driver `dlcc_lane_group`), to be placed before `dlcc_trajectory` and
    `dlcc_many`; inside `#ifdef DLCC_LANES` (`#else` the lane width 0). A kernel with an operation that has no lane
    form (a user's constraint may use any) gets no lanes: `dlcc_trajectory` is then the fused kernel at each point,
    `dlcc_many` the loop of scalar calls."""
    try:
        _check_post(k)
        code = kernel_code([k.step, k.substep, k.post], list(LANE_KERNELS), kernel_modes(k),
                           {"post": k.post.n_out() - 1})
    except CodegenError as exc:
        log.info("dlcc: %s; evaluate_many runs the designs one after another", exc)
        return f"\n/* no lanes: {exc} */\nint dlcc_lane_width(void) {{ return 0; }}\n"
    return code + _point_defines(k) + "#endif\n" + (C_DIR / "dlcc_lanes.c").read_text()


def tile_layout(k: Kernels) -> dict[str, tuple[int, int]]:
    """The point outputs from det on (post's outputs, `Kernels.outputs[3:]`) in a tile of lane vectors: name ->
    (first vector, rows)."""
    rows = dict(zip(k.outputs, k.rows(), strict=True))
    at, layout = 0, {}
    for name in k.outputs[3:]:
        layout[name] = (at, rows[name])
        at += rows[name]
    return layout


def _tile_defines(k: Kernels) -> str:
    layout = tile_layout(k)
    size = sum(r for _, r in layout.values())
    return "".join(f"#define DLCC_T_{name.upper()} {at}\n" for name, (at, _) in layout.items()) + \
        f"#define DLCC_NTILE {size}\n"


def _check_post(k: Kernels) -> None:
    """A CodegenError unless the post kernel reads none of the integrator's inputs (dt, dt_prev, history,
    qdot_prev, qddot_prev: the point lanes pass zeros there) and its outputs are the trajectory's from det on."""
    f = k.post
    names = [f.name_in(i) for i in range(f.n_in())]
    first = names.index("p")
    ops = [f.instruction_id(i) for i in range(f.n_instructions())]
    _, needed = _cut_plan(f, ops, f.n_out() - 1)
    read = {names[f.instruction_input(i)[0]] for i in needed if ops[i] == ca.OP_INPUT}
    if read & set(names[2:first]):
        raise CodegenError(f"lanes: the post kernel reads {sorted(read & set(names[2:first]))}")
    if list(k.outputs[3:]) != [f.name_out(i) for i in range(f.n_out() - 1)]:
        raise CodegenError("lanes: the post kernel's outputs are not the trajectory's from det on")


def _point_defines(k: Kernels) -> str:
    """This model's sizes for c/dlcc_lanes.c: the point lanes are built (DLCC_POINT_LANES), the step's cut values
    (DLCC_NCUT), the tile of the point outputs from det on (DLCC_T_<NAME>, DLCC_NTILE) and its outputs in post's
    order (DLCC_TILE(F): F(NAME) each)."""
    tile = "".join(f" F({name.upper()})" for name in k.outputs[3:])
    return (f"\n#define DLCC_POINT_LANES 1\n#define DLCC_NCUT {max(1, k.post.nnz_out(k.post.n_out() - 1))}\n"
            f"{_tile_defines(k)}#define DLCC_TILE(F){tile}\n")


def standalone(functions: list[ca.Function]) -> str:
    """A C file of `functions` alone, as lane kernels `dlcc_v_f<i>` behind `dlcc_lane_kernel(i, ...)` beside
    CasADi's own scalar C of them (whose helpers, e.g. casadi_fmin, the lanes call): the emitter's test bench."""
    cg = ca.CodeGenerator("dlcc_lanes_test", {"with_header": False, "verbose": False, "casadi_real": "double",
                                              "casadi_int": "long long int"})
    for f in functions:
        cg.add(f)
    names = [f"f{i}" for i in range(len(functions))]
    tail = "#else\n#error lanes need gcc or clang\n#endif\n"
    return cg.dump() + "\n#include <math.h>\n" + kernel_code(functions, names) + tail
