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

import casadi as ca

from ..errors import CodegenError
from ..limits.limits import OK
from .kernels import Kernels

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


PRELUDE = r"""
/* ---------------------------------------------------------------- lanes: DLCC_L designs in lockstep (generated) */
#if (defined(__GNUC__) || defined(__clang__)) && !defined(DLCC_NO_LANES)
#define DLCC_LANES 1
/* 4 lanes in one 256-bit register with AVX, else 2 in one SSE2 register (the bits are the same either way;
 * 8 lanes with AVX-512 measured no faster on a Skylake-SP) */
#if defined(__AVX__)
#define DLCC_L 4
#define DLCC_SPLAT(x) ((dlcc_v){x, x, x, x})
/* a vector of e(0), e(1), ... for a function-like macro e of the lane (built in registers) */
#define DLCC_LANES_OF(e) ((dlcc_v){e(0), e(1), e(2), e(3)})
#else
#define DLCC_L 2
#define DLCC_SPLAT(x) ((dlcc_v){x, x})
#define DLCC_LANES_OF(e) ((dlcc_v){e(0), e(1)})
#endif
typedef double dlcc_v __attribute__((vector_size(8 * DLCC_L)));
typedef long long dlcc_m __attribute__((vector_size(8 * DLCC_L)));
#define DLCC_ZERO ((dlcc_v){0})

static inline dlcc_v dlcc_b2d(dlcc_m k) { return (dlcc_v)(k & (dlcc_m)DLCC_SPLAT(1.0)); }
static inline dlcc_v dlcc_keep(dlcc_v x, dlcc_m k) { return (dlcc_v)((dlcc_m)x & k); }
static inline dlcc_v dlcc_vfabs(dlcc_v x) { return (dlcc_v)((dlcc_m)x & ~(dlcc_m)DLCC_SPLAT(-0.0)); }
/* floor is exact: one rounding instruction on the vector where the CPU has one (9: toward -inf, no inexact
 * exception; the builtins of gcc's and clang's _mm256_floor_pd/_mm_floor_pd, without their ~1 s headers), else
 * floor per lane */
#if defined(__AVX__)
static inline dlcc_v dlcc_vfloor(dlcc_v x) { return __builtin_ia32_roundpd256(x, 9); }
#elif defined(__SSE4_1__)
static inline dlcc_v dlcc_vfloor(dlcc_v x) { return __builtin_ia32_roundpd(x, 9); }
#else
static inline dlcc_v dlcc_vfloor(dlcc_v x) {
#define DLCC_E(l) floor(x[l])
  return DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
}
#endif
static inline int dlcc_all(dlcc_m k) {
  int l;
  for (l = 0; l < DLCC_L; ++l) if (!k[l]) return 0;
  return 1;
}
static inline int dlcc_any(dlcc_v x) {
  int l;
  for (l = 0; l < DLCC_L; ++l) if (x[l] != 0.0) return 1;
  return 0;
}
static inline void dlcc_scatter(double* const* to, long long at, dlcc_v x) {
  int l;
  for (l = 0; l < DLCC_L; ++l) to[l][at] = x[l];
}
"""


GUARDED = frozenset({"step", "post"})
"""The lane kernels whose scattered writes are skipped when sres is NULL (`emit_kernel`'s guard):
`evaluate_many(outputs="loads")` passes NULL and writes no per-point output; the lane vectors are always written."""


def kernel_modes(k: Kernels) -> dict[str, tuple[frozenset[int], frozenset[int]]]:
    """Per lane kernel, its outputs written lane by lane into the designs' output arrays, and those of them also
    kept as lane vectors: step writes qdot and qddot straight into the designs' arrays (no copy) and keeps them
    (the next step's history); post writes the point's other outputs (its cut values are read, not written) and
    keeps them too, in a tile of lane vectors that the capacity reduction reads in lanes (`_lane_reduce`); both
    scatter only where sres is not NULL (`GUARDED`). Writing while computing, not copying the tile afterwards:
    the copy's burst of ~200 stores per point stalled on the store buffer (315 -> 437 ns per point per design at
    m = 1e3, outputs reused). substep's outputs stay lane vectors."""
    rates = frozenset({0, 1})  # step's qdot, qddot
    point = frozenset(range(k.post.n_out() - 1))
    return {"step": (rates, rates), "substep": (frozenset(), frozenset()), "post": (point, point)}

def kernel_code(functions: list[ca.Function], names: list[str],
                modes: dict[str, tuple[frozenset[int], frozenset[int]]] | None = None,
                cuts: dict[str, int] | None = None) -> str:
    """The prelude, the helpers and `functions` as lane kernels `dlcc_v_<name>`, plus the test entry
    `dlcc_lane_kernel(which, arg, res, sres)` that calls kernel number `which` (arrays aligned to 8·DLCC_L bytes)
    and `dlcc_lane_width()`. `cuts`: per name, the output read instead of written (`emit_kernel`'s cut). Ends
    inside the `#if` of the prelude (the caller closes it)."""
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
    return "".join([PRELUDE, _helpers(used), "\n", *code, entry])


def lanes_source(k: Kernels) -> str:
    """The lane kernels of `k`, the point lanes `dlcc_point_lanes` and the lane driver `dlcc_lane_group` (inside
    `#if DLCC_LANES`; `#else` the lane width 0): to be placed before `dlcc_trajectory` and `dlcc_many`. A kernel
    with an operation that has no lane form (a user's constraint may use any) gets no lanes: `dlcc_trajectory` is
    then the fused kernel at each point, `dlcc_many` the loop of scalar calls."""
    try:
        code = (kernel_code([k.step, k.substep, k.post], list(LANE_KERNELS), kernel_modes(k),
                            {"post": k.post.n_out() - 1}) + _point_driver(k) + _driver(k))
    except CodegenError as exc:
        log.info("dlcc: %s; evaluate_many runs the designs one after another", exc)
        return f"\n/* no lanes: {exc} */\nint dlcc_lane_width(void) {{ return 0; }}\n"
    return code + """
#else
int dlcc_lane_width(void) { return 0; }
#endif
"""


POINT_INPUTS = ("q", "t", "p")
"""The post kernel's inputs that vary along the trajectory, q and t, and the first of the invariant ones: it must
not read the integrator's (dt, dt_prev, history, qdot_prev, qddot_prev), which the point lanes do not pass."""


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


def _tile_results(k: Kernels, tile: str) -> str:
    """post's res array: each of its outputs (from det on) at its place in the tile."""
    return "{" + ", ".join(f"{tile} + DLCC_T_{name.upper()}" for name in k.outputs[3:]) + "}"


def _point_driver(k: Kernels) -> str:
    """`dlcc_point_lanes`: the post kernel on DLCC_L consecutive grid points of one trajectory, for
    `dlcc_trajectory` (csource)."""
    f = k.post
    names = [f.name_in(i) for i in range(f.n_in())]
    first = names.index("p")
    ops = [f.instruction_id(i) for i in range(f.n_instructions())]
    _, needed = _cut_plan(f, ops, f.n_out() - 1)
    read = {names[f.instruction_input(i)[0]] for i in needed if ops[i] == ca.OP_INPUT}
    if read & set(names[2:first]):
        raise CodegenError(f"lanes: the post kernel reads {sorted(read & set(names[2:first]))}")
    n_post = f.n_out() - 1
    if list(k.outputs[3:]) != [f.name_out(i) for i in range(n_post)]:
        raise CodegenError("lanes: the post kernel's outputs are not the trajectory's from det on")
    args = ["q", "&tk", *["0"] * (first - 2), *[f"inv[{i}]" for i in range(f.n_in() - first)], "cv"]
    ncut = f.nnz_out(n_post)
    return f"""
#define DLCC_POINT_LANES 1
#define DLCC_NCUT {max(1, ncut)}
{_tile_defines(k)}#if defined(DLCC_CUT_STRIDE) && DLCC_CUT_STRIDE != DLCC_L
#error "the step kernel's cut stride is not the lane width"
#endif
/* The point outputs from det on of the DLCC_L grid points k0.. of one trajectory in lanes (the post kernel: fused's
 * instructions for them, the values it shares with the step taken from the step kernel's cut output, lane l of
 * cv for point k0 + l): from their q (out[0]) and t, written lane by lane into the outputs (and into a tile of lane
 * vectors, unused here). inv: the invariant inputs (p, task, trial load, limits, c) as lane vectors. Each lane
 * gets the bits of the scalar fused kernel at its point. */
static void dlcc_point_lanes(long long k0, const double* t, const dlcc_v* cv, const dlcc_v* const* inv,
                             double* const* out) {{
  dlcc_v q[DLCC_NQ], tk, tile[DLCC_NTILE];
  double* dst[{n_post} * DLCC_L];
  int r, l;
  for (r = 0; r < DLCC_NQ; ++r) {{
#define DLCC_E(l) out[0][(k0 + l) * DLCC_NQ + r]
    q[r] = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
  }}
#define DLCC_E(l) t[k0 + l]
  tk = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
  for (r = 0; r < {n_post}; ++r)
    for (l = 0; l < DLCC_L; ++l) dst[r * DLCC_L + l] = out[3 + r] + l * dlcc_out_rows[3 + r];
  {{
    const dlcc_v* varg[] = {_list(args)};
    dlcc_v* vres[] = {_tile_results(k, "tile")};
    dlcc_v_post(varg, vres, dst, k0);
  }}
}}
"""


def _list(values: list[str]) -> str:
    return "{" + ", ".join(values) + "}"


def _driver(k: Kernels) -> str:
    sizes = {**k.input_sizes(), "trial_load": 1}
    task = list(k.task_names)
    limits = k.limit_inputs
    extra_names = list(k.inputs[8:])
    nout = len(k.outputs)
    stacked = {"p": "p", "waypoints": "waypoints", "durations": "durations", "trial_load": "trial_load",
               "stall": "stall", "no_load": "no_load", **{n: f"extra[{i}]" for i, n in enumerate(extra_names)}}
    invariant = ["p", *task, "trial_load", *limits]
    # lane l's own (scalar) inputs, where dlcc_many's layout puts them
    own = {n: f"{stacked[n]} + idx[l] * {sizes[n]}" for n in invariant}
    decl = "\n".join(f"  dlcc_v in_{n}[{sizes[n]}];" for n in invariant)
    gather = "\n".join(f"  dlcc_gather(in_{n}, {stacked[n]}, {sizes[n]}, {sizes[n]}, idx);" for n in invariant)
    inv = [f"in_{n}" for n in invariant]
    inv_own = [own[n] for n in invariant]
    tsk = [f"in_{n}" for n in task]
    n_inv = max(1, k.n_invariant)
    fns = k.functions
    sz_arg, sz_res = max(f.sz_arg() for f in fns), max(f.sz_res() for f in fns)
    sz_iw, sz_w = max(f.sz_iw() for f in fns) + 1, max(f.sz_w() for f in fns) + 1

    fused_args = ["q", "&tk", "&dt", "&dtp", "&history", "fp", "gp", *inv, "c"]
    substep_args = ["qa", "&ti", "&dt", "&dtp", "&history", "fp", "gp", "in_p", *tsk, "c"]
    post_args = ["q", "&tk", *["0"] * 5, *inv, "c", "cv"]
    for f, args in ((k.step, fused_args), (k.substep, substep_args), (k.post, post_args[:-1])):
        if len(args) != f.n_in():
            raise CodegenError(f"lanes: the driver passes {len(args)} inputs to {f.name()}, which takes {f.n_in()}")

    def assign(values: list[str]) -> str:
        return " ".join(f"arg[{i}] = {v};" for i, v in enumerate(values))

    # lane l's limits intersected with another side's at pose ql, time tis (the other kernel, as dlcc_other_at)
    other_side = f"""        for (r = 0; r < DLCC_NC; ++r) {{
          lim[0][r] = tile[DLCC_T_C_LO + r][l]; lim[1][r] = tile[DLCC_T_C_HI + r][l];
          lim[2][r] = tile[DLCC_T_CODE + r][l]; lim[3][r] = tile[DLCC_T_SIDE + r][l];
        }}
        {assign(["ql", "&tis", *inv_own, "lim[0]", "lim[1]", "lim[2]", "lim[3]", "cs[l]"])}
        for (r = 0; r < 4; ++r) res[r] = other[r];
        dlcc_other(arg, res, iw, w, 0);
        for (r = 0; r < DLCC_NC; ++r) {{
          tile[DLCC_T_C_LO + r][l] = other[0][r]; tile[DLCC_T_C_HI + r][l] = other[1][r];
          tile[DLCC_T_CODE + r][l] = other[2][r]; tile[DLCC_T_SIDE + r][l] = other[3][r];
          if (out) {{
            o[l][DLCC_OUT_C_LO][kk * DLCC_NC + r] = other[0][r]; o[l][DLCC_OUT_C_HI][kk * DLCC_NC + r] = other[1][r];
            o[l][DLCC_OUT_CODE][kk * DLCC_NC + r] = other[2][r]; o[l][DLCC_OUT_SIDE][kk * DLCC_NC + r] = other[3][r];
          }}
        }}"""

    return f"""
static void dlcc_gather(dlcc_v* to, const double* from, long long stride, int n, const long long* idx) {{
  int e;
  for (e = 0; e < n; ++e) {{
#define DLCC_E(l) from[idx[l] * stride + e]
    to[e] = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
  }}
}}
{_lane_reduce(k)}
/* dlcc_trajectory then dlcc_reduce for the DLCC_L designs idx[0..DLCC_L-1] (as dlcc_many lays them out) in
 * lockstep: the step, post and substep kernels in lanes, each lane the bits of the scalar kernel; the rare steps
 * (the setup, an RK4 restart, the last point, a point's other side) by the scalar kernels themselves, for the
 * lanes whose own flags ask for them. Each point's outputs go to a tile of lane vectors, which the capacity
 * reduction reads in lanes (dlcc_lane_reduce_point: dlcc_reduce's decisions, lane by lane), and, unless out is
 * NULL, lane by lane into the designs' outputs as the kernels compute them (out NULL: only cap is written;
 * motion_code may be NULL too). A design may fill two lanes (padding): it writes the same bits twice. */
static void dlcc_lane_group(long long m, const long long* idx, const double* q0, const double* t, const double* p,
                            const double* waypoints, const double* durations, const double* trial_load,
                            const double* stall, const double* no_load, const double* const* extra,
                            double* const* out, const int* counted, double singular_tol, double residual_tol,
                            dlcc_capacity_t* cap, long long* motion_code) {{
{decl}
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  double cs[DLCC_L][{n_inv}], qs[DLCC_NQ], ql[DLCC_NQ], rk[DLCC_NQ], other[4][DLCC_NC], lim[4][DLCC_NC], dts, tis;
  double pt[2 * DLCC_NQ + DLCC_NTILE];  /* the scalar point kernel's outputs (qdot, qddot, the tile's) */
  dlcc_v c[{n_inv}], q[DLCC_NQ], qa[DLCC_NQ], qb[DLCC_NQ], fp[DLCC_NQ], gp[DLCC_NQ], fa[DLCC_NQ], ga[DLCC_NQ];
  dlcc_v qd[DLCC_NQ], qdd[DLCC_NQ];  /* the rates at the point */
  dlcc_v cv[DLCC_NCUT];  /* the step's cut values, read by post */
  dlcc_v tile[DLCC_NTILE];  /* the point's outputs from det on */
  dlcc_v tk = DLCC_ZERO, tn = DLCC_ZERO, dt, dtp = DLCC_ZERO, history = DLCC_ZERO, restart, ti, sv, tend;
  int tail[DLCC_L];  /* the lanes whose grid stops short of T */
  dlcc_lane_cap state;
  dlcc_m motion;
  double* dst[{nout - 1} * DLCC_L];  /* lane l's output r+1: dst[r*DLCC_L + l] */
  double* const* sdst = out ? dst : 0;  /* the lane kernels' scattered writes: none without outputs */
  double* const* o[DLCC_L];
  const double* tl[DLCC_L];  /* lane l's grid */
  double* o0[DLCC_L];  /* lane l's q */
  long long kk, i, s = dlcc_substeps(m);
  int r, l, e, jumps;
  (void)extra;
  for (l = 0; l < DLCC_L; ++l) {{
    tl[l] = t + idx[l] * m;
    o[l] = out ? out + idx[l] * DLCC_N_OUT : 0;
    o0[l] = out ? o[l][0] : 0;
    for (r = 0; r < {nout - 1}; ++r) dst[r * DLCC_L + l] = out ? o[l][r + 1] : 0;
  }}
{gather}
  for (l = 0; l < DLCC_L; ++l) {{  /* the trajectory-invariant values, by the scalar setup kernel */
    {assign(inv_own)}
    res[0] = cs[l];
    dlcc_setup(arg, res, iw, w, 0);
  }}
  for (e = 0; e < {n_inv}; ++e) {{
#define DLCC_E(l) cs[l][e]
    c[e] = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
  }}
  dlcc_gather(q, q0, DLCC_NQ, DLCC_NQ, idx);
  for (r = 0; r < DLCC_NQ; ++r) {{ fp[r] = DLCC_ZERO; gp[r] = DLCC_ZERO; }}
  dlcc_lane_reduce_start(&state);
  sv = DLCC_SPLAT((double)s);
  for (kk = 0; kk < m; ++kk) {{
#define DLCC_E(l) tl[l][kk]
    tk = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
    if (out)
      for (r = 0; r < DLCC_NQ; ++r) dlcc_scatter(o0, kk * DLCC_NQ + r, q[r]);
    if (kk + 1 < m) {{
#define DLCC_E(l) tl[l][kk + 1]
      tn = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
      dt = (tn - tk) / sv;
      if (kk == 0) dtp = dt;
      {{
        const dlcc_v* varg[] = {_list(fused_args)};
        dlcc_v* vres[] = {{qd, qdd, qa, &restart, cv}};
        dlcc_v_step(varg, vres, sdst, kk);  /* qdot, qddot: the designs' outputs 1, 2 (with outputs) */
      }}
      {{
        const dlcc_v* varg[] = {_list(post_args)};
        dlcc_v* vres[] = {_tile_results(k, "tile")};
        dlcc_v_post(varg, vres, sdst ? sdst + 2 * DLCC_L : 0, kk);  /* the point's other outputs, from det on */
      }}
      for (l = 0; l < DLCC_L; ++l)
        if (restart[l] != 0.0) {{  /* this lane's step is an RK4 step: the scalar kernel, as dlcc_trajectory */
          dts = dt[l];
          for (r = 0; r < DLCC_NQ; ++r) ql[r] = q[r][l];
          {assign(["ql", "tl[l] + kk", "&dts", own["p"], *[own[n] for n in task], "cs[l]"])}
          res[0] = rk;
          dlcc_rk4(arg, res, iw, w, 0);
          for (r = 0; r < DLCC_NQ; ++r) qa[r][l] = rk[r];
        }}
      for (r = 0; r < DLCC_NQ; ++r) {{ fp[r] = qd[r]; gp[r] = qdd[r]; }}
      dtp = dt;
      history = DLCC_SPLAT(1.0);
      for (i = 1; i < s; ++i) {{
        ti = tk + (double)i * dt;
        {{
          const dlcc_v* varg[] = {_list(substep_args)};
          dlcc_v* vres[] = {{qb, &restart, fa, ga}};
          dlcc_v_substep(varg, vres, 0, 0);
        }}
        for (l = 0; l < DLCC_L; ++l)
          if (restart[l] != 0.0) {{
            dts = dt[l]; tis = ti[l];
            for (r = 0; r < DLCC_NQ; ++r) qs[r] = qa[r][l];
            {assign(["qs", "&tis", "&dts", own["p"], *[own[n] for n in task], "cs[l]"])}
            res[0] = rk;
            dlcc_rk4(arg, res, iw, w, 0);
            for (r = 0; r < DLCC_NQ; ++r) qb[r][l] = rk[r];
          }}
        for (r = 0; r < DLCC_NQ; ++r) {{ qa[r] = qb[r]; fp[r] = fa[r]; gp[r] = ga[r]; }}
      }}
    }} else {{
      for (l = 0; l < DLCC_L; ++l) {{  /* the last point: the scalar point kernel per design */
        for (r = 0; r < DLCC_NQ; ++r) ql[r] = q[r][l];
        if (l == 0 || idx[l] != idx[l - 1]) {{
          {assign(["ql", "tl[l] + kk", *inv_own, "cs[l]"])}
          for (r = 1, e = 0; r < DLCC_N_OUT; e += dlcc_out_rows[r], ++r) res[r - 1] = pt + e;
          dlcc_point(arg, res, iw, w, 0);
        }}  /* else a padding lane: the same design's bits again */
        for (r = 0; r < DLCC_NQ; ++r) {{ qd[r][l] = pt[r]; qdd[r][l] = pt[DLCC_NQ + r]; }}
        for (e = 0; e < DLCC_NTILE; ++e) tile[e][l] = pt[2 * DLCC_NQ + e];
        if (out)
          for (r = 1, e = 0; r < DLCC_N_OUT; ++r)
            for (i = 0; i < dlcc_out_rows[r]; ++i, ++e) o[l][r][kk * dlcc_out_rows[r] + i] = pt[e];
      }}
    }}
    for (l = 0, jumps = 0; l < DLCC_L; ++l) jumps |= tile[DLCC_T_JUMP][l] != 0.0;
    if (jumps)
      for (l = 0; l < DLCC_L; ++l) {{  /* a second side (a jump, a rest): that lane's, as dlcc_trajectory */
        if (tile[DLCC_T_JUMP][l] == 0.0) continue;
        for (r = 0; r < DLCC_NQ; ++r) ql[r] = q[r][l];
        tis = tk[l];
{other_side}
      }}
    if (kk + 1 == m) {{  /* Model.tail_expr: where the grid stops short of T, the rest after the end in q(T) */
      for (e = 0, tend = DLCC_ZERO; e < DLCC_SEGMENTS; ++e) tend = tend + in_durations[e];
      for (l = 0, jumps = 0; l < DLCC_L; ++l) {{
        tail[l] = tk[l] < tend[l] - DLCC_JUMP_TOL * tend[l];
        jumps |= tail[l];
      }}
      if (jumps) {{  /* one more interval of s steps from the last point, in lanes (dlcc_trajectory's tail) */
        for (r = 0; r < DLCC_NQ; ++r) qa[r] = q[r];
        dt = (tend - tk) / sv;
        for (i = 0; i < s; ++i) {{
          ti = tk + (double)i * dt;
          {{
            const dlcc_v* varg[] = {_list(substep_args)};
            dlcc_v* vres[] = {{qb, &restart, fa, ga}};
            dlcc_v_substep(varg, vres, 0, 0);
          }}
          for (l = 0; l < DLCC_L; ++l)
            if (tail[l] && restart[l] != 0.0) {{
              dts = dt[l]; tis = ti[l];
              for (r = 0; r < DLCC_NQ; ++r) qs[r] = qa[r][l];
              {assign(["qs", "&tis", "&dts", own["p"], *[own[n] for n in task], "cs[l]"])}
              res[0] = rk;
              dlcc_rk4(arg, res, iw, w, 0);
              for (r = 0; r < DLCC_NQ; ++r) qb[r][l] = rk[r];
            }}
          for (r = 0; r < DLCC_NQ; ++r) {{ qa[r] = qb[r]; fp[r] = fa[r]; gp[r] = ga[r]; }}
          dtp = dt;
          history = DLCC_SPLAT(1.0);
        }}
        for (l = 0; l < DLCC_L; ++l) {{
          if (!tail[l]) continue;
          for (r = 0; r < DLCC_NQ; ++r) ql[r] = qa[r][l];
          tis = tend[l];
{other_side}
        }}
      }}
    }}
    motion = dlcc_lane_reduce_point(&state, kk, q, qd, qdd, tile, counted, singular_tol, residual_tol);
    if (motion_code)
      for (l = 0; l < DLCC_L; ++l) motion_code[idx[l] * m + kk] = motion[l];
    if (kk + 1 < m)
      for (r = 0; r < DLCC_NQ; ++r) q[r] = qa[r];
  }}
  dlcc_lane_reduce_end(&state, counted, idx, trial_load, cap);
}}

/* For tests: the reduction in lanes on DLCC_L designs' outputs as dlcc_trajectory writes them (design l's from
 * out + l * DLCC_N_OUT): cap[l] and motion_code[l * m ..] are dlcc_reduce's answer for each. */
int dlcc_reduce_lanes(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                      const double* trial_load, dlcc_capacity_t* cap, long long* motion_code) {{
  dlcc_lane_cap state;
  dlcc_v q[DLCC_NQ], qd[DLCC_NQ], qdd[DLCC_NQ], tile[DLCC_NTILE];
  dlcc_m motion;
  long long k, idx[DLCC_L];
  int l, r, e, i;
  if (m < 1) return 1;
  for (l = 0; l < DLCC_L; ++l) idx[l] = l;
  dlcc_lane_reduce_start(&state);
  for (k = 0; k < m; ++k) {{
    for (l = 0; l < DLCC_L; ++l) {{
      double* const* o = out + l * DLCC_N_OUT;
      for (r = 0; r < DLCC_NQ; ++r) {{
        q[r][l] = o[0][k * DLCC_NQ + r]; qd[r][l] = o[1][k * DLCC_NQ + r]; qdd[r][l] = o[2][k * DLCC_NQ + r];
      }}
      for (r = 3, e = 0; r < DLCC_N_OUT; ++r)
        for (i = 0; i < dlcc_out_rows[r]; ++i, ++e) tile[e][l] = o[r][k * dlcc_out_rows[r] + i];
    }}
    motion = dlcc_lane_reduce_point(&state, k, q, qd, qdd, tile, counted, singular_tol, residual_tol);
    for (l = 0; l < DLCC_L; ++l) motion_code[l * m + k] = motion[l];
  }}
  dlcc_lane_reduce_end(&state, counted, idx, trial_load, cap);
  return 0;
}}
"""


def _lane_reduce(k: Kernels) -> str:
    """`dlcc_reduce` in lanes, one point at a time from the tile: the same decisions in the same order, lane by lane
    (comparisons and selects only, so each lane's capacity is the bits of `dlcc_reduce` on its design's outputs)."""
    if OK != 0:
        raise CodegenError("lanes: the capacity reduction in lanes assumes the OK code is 0")
    finite = "\n".join(f"  for (r = 0; r < {rows}; ++r) bad |= dlcc_vnonfinite(tile[DLCC_T_{n.upper()} + r]);"
                       for n, (_, rows) in tile_layout(k).items() if n in ("tau_nl", "tau_l"))
    return f"""
/* dlcc_reduce's running state, lane by lane (masks: all bits set for true) */
typedef struct {{
  dlcc_v c_max, lo_ok_max;
  dlcc_m k, joint, side, broken, all_bad, n_unrealizable;
}} dlcc_lane_cap;

static inline dlcc_m dlcc_msplat(long long x) {{ dlcc_m v = {{0}}; return v + x; }}
static inline dlcc_m dlcc_msel(dlcc_m k, dlcc_m a, dlcc_m b) {{ return (k & a) | (~k & b); }}
static inline dlcc_v dlcc_vsel(dlcc_m k, dlcc_v a, dlcc_v b) {{ return (dlcc_v)((k & (dlcc_m)a) | (~k & (dlcc_m)b)); }}
/* infinite or NaN: all exponent bits set */
static inline dlcc_m dlcc_vnonfinite(dlcc_v x) {{
  const dlcc_m e = dlcc_msplat(0x7ff0000000000000LL);
  return ((dlcc_m)x & e) == e;
}}

static void dlcc_lane_reduce_start(dlcc_lane_cap* s) {{
  s->c_max = DLCC_SPLAT(HUGE_VAL); s->lo_ok_max = DLCC_SPLAT(-HUGE_VAL);
  s->k = dlcc_msplat(-1); s->joint = dlcc_msplat(-1); s->side = dlcc_msplat(0);
  s->broken = dlcc_msplat(0); s->all_bad = dlcc_msplat(-1); s->n_unrealizable = dlcc_msplat(0);
}}

/* Point k of each lane (its q, rates and tile), as one iteration of dlcc_reduce's loop: returns the motion codes */
static inline dlcc_m dlcc_lane_reduce_point(dlcc_lane_cap* s, long long k, const dlcc_v* q, const dlcc_v* qd,
                                            const dlcc_v* qdd, const dlcc_v* tile, const int* counted,
                                            double singular_tol, double residual_tol) {{
  dlcc_m bad = dlcc_msplat(0), motion, ok, upd, side;
  const dlcc_m okc = dlcc_msplat(DLCC_OK), one = dlcc_msplat(1), kv = dlcc_msplat(k);
  dlcc_v resid = tile[DLCC_T_RESIDUAL], ratio = tile[DLCC_T_DET_RATIO], hi, lo, code;
  int r, j;
  for (r = 0; r < DLCC_NQ; ++r) bad |= dlcc_vnonfinite(q[r]) | dlcc_vnonfinite(qd[r]) | dlcc_vnonfinite(qdd[r]);
{finite}
  /* sticky: never back on the task */
  s->broken |= bad | dlcc_vnonfinite(resid) | (dlcc_m)(resid > DLCC_SPLAT(residual_tol));
  motion = dlcc_msel(s->broken, dlcc_msplat(DLCC_NOT_FOLLOWED), okc);
  motion = dlcc_msel(bad, dlcc_msplat(DLCC_NONFINITE), motion);
  motion = dlcc_msel((motion == okc) & ~(dlcc_m)(ratio >= DLCC_SPLAT(singular_tol)), dlcc_msplat(DLCC_SINGULAR),
                     motion);
  for (j = 0; j < DLCC_NC; ++j) {{
    if (!counted[j]) continue;
    /* (int)code == DLCC_OK (0): -1 < code < 1; NaN is not (x86 converts it to INT_MIN) */
    code = tile[DLCC_T_CODE + j];
    ok = (motion == okc) & (dlcc_m)(code > DLCC_SPLAT(-1.0)) & (dlcc_m)(code < DLCC_SPLAT(1.0));
    hi = (dlcc_v)((dlcc_m)tile[DLCC_T_C_HI + j] & ok);  /* +0.0 where not ok */
    lo = dlcc_vsel(ok, tile[DLCC_T_C_LO + j], DLCC_SPLAT(HUGE_VAL));
    s->n_unrealizable += ~ok & one;
    s->all_bad &= ~ok;
    upd = ok & (dlcc_m)(lo > s->lo_ok_max);
    s->lo_ok_max = dlcc_vsel(upd, lo, s->lo_ok_max);
    upd = (s->k < dlcc_msplat(0)) | (dlcc_m)(hi < s->c_max);
    side = __builtin_convertvector(tile[DLCC_T_SIDE + j], dlcc_m);  /* a small whole number: (int) per lane */
    s->c_max = dlcc_vsel(upd, hi, s->c_max);
    s->k = dlcc_msel(upd, kv, s->k);
    s->joint = dlcc_msel(upd, dlcc_msplat(j), s->joint);
    s->side = dlcc_msel(upd, side, s->side);
  }}
  return motion;
}}

/* Each lane's capacity, as dlcc_reduce ends */
static void dlcc_lane_reduce_end(const dlcc_lane_cap* s, const int* counted, const long long* idx,
                                 const double* trial_load, dlcc_capacity_t* cap) {{
  int j, l, any = 0;
  for (j = 0; j < DLCC_NC; ++j) any |= counted[j] != 0;
  for (l = 0; l < DLCC_L; ++l) {{
    dlcc_capacity_t* c = cap + idx[l];
    double c_min;
    c->m_load = HUGE_VAL; c->c_max = HUGE_VAL; c->c_min = 0.0; c->k = -1; c->joint = -1; c->side = 0;
    c->n_unrealizable = s->n_unrealizable[l];
    if (!any) continue;
    c->c_max = s->c_max[l]; c->k = s->k[l]; c->joint = (int)s->joint[l]; c->side = (int)s->side[l];
    c_min = s->all_bad[l] ? 0.0 : s->lo_ok_max[l];
    c->c_min = c_min;
    c->m_load = c_min <= c->c_max ? c->c_max * trial_load[idx[l]] : 0.0;
  }}
}}
"""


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
