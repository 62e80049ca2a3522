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
from .kernels import Kernels

log = logging.getLogger("dlcc")

LANE_KERNELS = ("step", "substep", "post")
"""The kernels written in lanes (`dlcc_lane_kernel`'s numbering): step and substep, the integration of
`dlcc_many`'s designs in lockstep, and post, the point outputs (`Kernels._split`: step and post are fused cut in
two), of DLCC_L designs at one grid point there and of DLCC_L grid points of one trajectory in `dlcc_trajectory`.
The rare ones (setup once per trajectory, an RK4 restart, the last point, the side before a jump) run as the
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
                cut: int | None = None) -> tuple[str, set[str]]:
    """`f` as a C function over lane vectors: ``static void name(const dlcc_v* const* arg, dlcc_v* const* res,
    double* const* sres, long long kk)``. Input i is arg[i][0..nnz-1]; output i is res[i][..] as lane vectors, or
    — if i is in `scatter` — written lane by lane to sres[j*DLCC_L + l][kk*nnz + ..] (j its rank among the
    scattered outputs: lane l's own output array, column kk), and also to res[i] if i is in `keep`. With `cut`,
    output `cut` is not written but read: the instructions that produce its values take them from
    arg[f.n_in()][nz] instead, and only what the other outputs still need is emitted (`_cut_plan`). Returns the
    code and the per-lane helpers it calls.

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
                body.append(f"  dlcc_scatter(sres + {rank[i]} * DLCC_L, o{rank[i]} + {nz}, {w});")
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


def kernel_modes(k: Kernels) -> dict[str, tuple[frozenset[int], frozenset[int]]]:
    """Per lane kernel, its outputs written lane by lane into the designs' output arrays, and those of them also
    kept as lane vectors: step writes qdot and qddot straight into the designs' arrays (no copy) and keeps them
    (the next step's history), post writes the point's other outputs (its cut values are read, not written);
    substep's outputs stay lane vectors."""
    rates = frozenset({0, 1})  # step's qdot, qddot
    return {"step": (rates, rates), "substep": (frozenset(), frozenset()),
            "post": (frozenset(range(k.post.n_out() - 1)), frozenset())}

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
        text, u = emit_kernel(f, f"dlcc_v_{name}", *modes.get(name, (frozenset(), frozenset())), cut=cuts.get(name))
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
#if defined(DLCC_CUT_STRIDE) && DLCC_CUT_STRIDE != DLCC_L
#error "the step kernel's cut stride is not the lane width"
#endif
/* The point outputs from det on of the DLCC_L grid points k0.. of one trajectory in lanes (the post kernel: fused's
 * instructions for them, the values it shares with the step taken from the step kernel's cut output, lane l of
 * cv for point k0 + l): from their q (out[0]) and t. inv: the invariant inputs (p, task, trial load, limits, c) as
 * lane vectors. Each lane gets the bits of the scalar fused kernel at its point. */
static void dlcc_point_lanes(long long k0, const double* t, const dlcc_v* cv, const dlcc_v* const* inv,
                             double* const* out) {{
  dlcc_v q[DLCC_NQ], tk;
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
    dlcc_v_post(varg, 0, dst, k0);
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

    return f"""
static void dlcc_gather(dlcc_v* to, const double* from, long long stride, int n, const long long* idx) {{
  int e;
  for (e = 0; e < n; ++e) {{
#define DLCC_E(l) from[idx[l] * stride + e]
    to[e] = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
  }}
}}

/* dlcc_trajectory for the DLCC_L designs idx[0..DLCC_L-1] (as dlcc_many lays them out) in lockstep: the step,
 * post and substep kernels in lanes, each lane the bits of the scalar kernel; the rare steps (the setup, an RK4
 * restart, the last point, the side before a jump) by the scalar kernels themselves, for the lanes whose own
 * flags ask for them. A design may fill two lanes (padding): it writes the same bits twice. */
static void dlcc_lane_group(long long m, const long long* idx, const double* q0, const double* t, const double* p,
                            const double* waypoints, const double* durations, const double* trial_load,
                            const double* stall, const double* no_load, const double* const* extra,
                            double* const* out) {{
{decl}
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  double cs[DLCC_L][{n_inv}], qs[DLCC_NQ], rk[DLCC_NQ], side[4][DLCC_NC], dts, tis;
  dlcc_v c[{n_inv}], q[DLCC_NQ], qa[DLCC_NQ], qb[DLCC_NQ], fp[DLCC_NQ], gp[DLCC_NQ], fa[DLCC_NQ], ga[DLCC_NQ];
  dlcc_v cv[DLCC_NCUT];  /* the step's cut values, read by post */
  dlcc_v tk = DLCC_ZERO, tn = DLCC_ZERO, dt, dtp = DLCC_ZERO, history = DLCC_ZERO, restart, ti, sv;
  double* dst[{nout - 1} * DLCC_L];  /* lane l's output r+1: dst[r*DLCC_L + l] */
  double* const* o[DLCC_L];
  const double* tl[DLCC_L];  /* lane l's grid */
  double* o0[DLCC_L];  /* lane l's q */
  long long kk, i, s = dlcc_substeps(m);
  int r, l, e, jumps;
  (void)extra;
  for (l = 0; l < DLCC_L; ++l) {{ o[l] = out + idx[l] * DLCC_N_OUT; tl[l] = t + idx[l] * m; o0[l] = o[l][0]; }}
  for (r = 0; r < {nout - 1}; ++r)
    for (l = 0; l < DLCC_L; ++l) dst[r * DLCC_L + l] = o[l][r + 1];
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
  sv = DLCC_SPLAT((double)s);
  for (kk = 0; kk < m; ++kk) {{
#define DLCC_E(l) tl[l][kk]
    tk = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
    for (r = 0; r < DLCC_NQ; ++r) dlcc_scatter(o0, kk * DLCC_NQ + r, q[r]);
    if (kk + 1 < m) {{
#define DLCC_E(l) tl[l][kk + 1]
      tn = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
      dt = (tn - tk) / sv;
      if (kk == 0) dtp = dt;
      {{
        const dlcc_v* varg[] = {_list(fused_args)};
        dlcc_v* vres[] = {{fa, ga, qa, &restart, cv}};
        dlcc_v_step(varg, vres, dst, kk);  /* qdot, qddot into dst[0..2*DLCC_L-1]: the designs' outputs 1, 2 */
      }}
      {{
        const dlcc_v* varg[] = {_list(post_args)};
        dlcc_v_post(varg, 0, dst + 2 * DLCC_L, kk);  /* the point's other outputs, from det on */
      }}
      for (l = 0; l < DLCC_L; ++l)
        if (restart[l] != 0.0) {{  /* this lane's step is an RK4 step: the scalar kernel, as dlcc_trajectory */
          dts = dt[l];
          {assign(["o0[l] + kk * DLCC_NQ", "tl[l] + kk", "&dts", own["p"], *[own[n] for n in task], "cs[l]"])}
          res[0] = rk;
          dlcc_rk4(arg, res, iw, w, 0);
          for (r = 0; r < DLCC_NQ; ++r) qa[r][l] = rk[r];
        }}
      for (r = 0; r < DLCC_NQ; ++r) {{ fp[r] = fa[r]; gp[r] = ga[r]; }}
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
        if (l > 0 && idx[l] == idx[l - 1]) continue;
        {assign(["o0[l] + kk * DLCC_NQ", "tl[l] + kk", *inv_own, "cs[l]"])}
        for (r = 1; r < DLCC_N_OUT; ++r) res[r - 1] = o[l][r] + kk * dlcc_out_rows[r];
        dlcc_point(arg, res, iw, w, 0);
      }}
    }}
    for (l = 0, jumps = 0; l < DLCC_L; ++l) jumps |= o[l][DLCC_OUT_JUMP][kk] != 0.0;
    if (jumps)
      for (l = 0; l < DLCC_L; ++l) {{  /* on an acceleration jump: that lane's side before it, as dlcc_trajectory */
        casadi_real* lim[4];
        if (o[l][DLCC_OUT_JUMP][kk] == 0.0 || (l > 0 && idx[l] == idx[l - 1])) continue;
        lim[0] = o[l][DLCC_OUT_C_LO] + kk * DLCC_NC; lim[1] = o[l][DLCC_OUT_C_HI] + kk * DLCC_NC;
        lim[2] = o[l][DLCC_OUT_CODE] + kk * DLCC_NC; lim[3] = o[l][DLCC_OUT_BEFORE] + kk * DLCC_NC;
        {assign(["o0[l] + kk * DLCC_NQ", "tl[l] + kk", *inv_own, "lim[0]", "lim[1]", "lim[2]", "cs[l]"])}
        for (r = 0; r < 4; ++r) res[r] = side[r];
        dlcc_before(arg, res, iw, w, 0);
        for (r = 0; r < 4 * DLCC_NC; ++r) lim[r / DLCC_NC][r % DLCC_NC] = side[r / DLCC_NC][r % DLCC_NC];
      }}
    if (kk + 1 < m)
      for (r = 0; r < DLCC_NQ; ++r) q[r] = qa[r];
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
