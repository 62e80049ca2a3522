"""The C source of the compiled path: CasADi's generated kernels, post-processed (unused-argument casts, pointer
tests removed, sin/cos of one angle paired), then the header and the hand-written driver loop (`dlcc_trajectory`,
`dlcc_reduce`, `dlcc_capacity`, `dlcc_many`) from templates.
"""

from __future__ import annotations

import json
import re

import casadi as ca

from ..chain.model import min_total_steps
from ..errors import CodegenError
from ..limits.limits import NO_FIT, NONFINITE, NOT_FOLLOWED, OK, OVERSPEED, SINGULAR, TIPOVER, TRACTION
from . import lanes
from .kernels import INPUTS, Kernels

SOURCE = "dlcc_model.c"
HEADER = "dlcc_model.h"


def sources(k: Kernels) -> dict[str, str]:
    """The C source (CasADi's kernels + the driver) and the header, by file name."""
    cg = ca.CodeGenerator("dlcc_model", {"with_header": False, "verbose": False, "casadi_real": "double",
                                         "casadi_int": "long long int"})
    for f in k.functions:
        cg.add(f)
    code, driver = _postprocess(cg.dump()), _driver(k)
    if "#define DLCC_POINT_LANES 1" in driver:
        code = _interleaved_cut(_fused_without_lanes(code))
    return {SOURCE: code + driver, HEADER: _header(k)}


_LANES_IF = "#if (defined(__GNUC__) || defined(__clang__)) && !defined(DLCC_NO_LANES)"
"""The compilers that build the lanes (`lanes.PRELUDE`'s test)."""
_CUT_STRIDE = "#if defined(__AVX__)\n#define DLCC_CUT_STRIDE 4\n#else\n#define DLCC_CUT_STRIDE 2\n#endif\n"
"""DLCC_L, known before the kernels (`lanes.PRELUDE` defines it after them; the point lanes check they agree)."""


def _interleaved_cut(code: str) -> str:
    """The scalar step kernel writes its cut value j at res[4][j·DLCC_CUT_STRIDE]: `dlcc_trajectory` points res[4]
    at lane l of a vector array, so the point lanes read the cut of DLCC_L points as vectors, with no transposition
    (it was ~12 ns per point)."""
    head = code.index("/* dlcc_step:(")
    end = code.index("\n}\n", head)
    body, n = re.subn(r"^  res\[4\]\[(\d+)\]=", r"  res[4][\1*DLCC_CUT_STRIDE]=", code[head:end], flags=re.M)
    if n == 0 or re.search(r"res\[4\]\[\d+\]", body):
        raise CodegenError("unexpected form of the step kernel's cut output in CasADi's generated code")
    return code[:head] + body + code[end:]


def _fused_without_lanes(code: str) -> str:
    """The scalar fused kernel only where the lanes are not built: with them, `dlcc_trajectory` runs step and the
    point lanes and `dlcc_many` the lane kernels, so nothing calls it, and it is ~0.3 s of the library's compile."""
    head = code.index("/* dlcc_fused:(")
    body = code.index("\n}\n", head) + 3
    export = code.index("CASADI_SYMBOL_EXPORT int dlcc_fused(const casadi_real** arg")
    end = code.index("\n}\n", export) + 3
    guard = f"{_LANES_IF}\n#define DLCC_HAVE_LANES 1\n{_CUT_STRIDE}#else\n#define DLCC_CUT_STRIDE 1\n#endif\n"
    first = re.search(r"^static int casadi_f\d+\(", code, re.M)
    assert first is not None and first.start() < head < body < export
    return (code[:first.start()] + guard + code[first.start():head] + "#ifndef DLCC_HAVE_LANES\n" + code[head:body]
            + "#endif\n" + code[body:export] + "#ifndef DLCC_HAVE_LANES\n" + code[export:end] + "#endif\n"
            + code[end:])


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
#define DLCC_MIN_TOTAL_STEPS {min_total_steps(k.structure.segments)}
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
    rows_of = dict(zip(k.outputs, k.rows(), strict=True))
    finite_checks = "\n".join(f"  bad |= dlcc_nonfinite(out[DLCC_OUT_{n.upper()}] + k * {rows_of[n]}, {rows_of[n]});"
                              for n in ("q", "qdot", "qddot", "tau_nl", "tau_l"))
    many_extra = "".join(f", extra[{i}] + d * {sizes[name]}" for i, name in enumerate(k.inputs[len(INPUTS):]))
    extra_names = list(k.inputs[len(INPUTS):])
    extra_params = "".join(f", const double* {name}" for name in extra_names)
    extra_args = "".join(f", {name}" for name in extra_names)
    n_inv = max(1, k.n_invariant)
    # the point lanes' invariant inputs as lane vectors (post's inputs from p on: p, task, trial load, limits, c)
    lane_inputs = [*k.invariant_inputs, "c"]
    lane_sizes = {**sizes, "trial_load": 1, "c": n_inv}
    lane_from = {n: n for n in lane_inputs} | {"trial_load": "&trial_load"}
    lane_decl = "\n".join(f"  dlcc_v lv_{n}[{lane_sizes[n]}];" for n in lane_inputs)
    lane_list = ", ".join(f"lv_{n}" for n in lane_inputs)
    lane_splat = "\n".join(f"  for (r = 0; r < {lane_sizes[n] if n != 'c' else max(0, k.n_invariant)}; ++r) "
                            f"lv_{n}[r] = DLCC_SPLAT(({lane_from[n]})[r]);" for n in lane_inputs)
    return f"""
/* ---------------------------------------------------------------- dlcc driver (generated) */
#include <math.h>
#include <string.h>
#include "{HEADER}"

#ifndef DLCC_LANE_MIN
#define DLCC_LANE_MIN 2  /* the fewest designs run in lanes: a single one takes the scalar kernels */
#endif
#ifndef DLCC_PAD_MAX_M
/* a group that is not full is padded to DLCC_L lanes only on grids of at most this many points: there the
 * integration steps dominate and a lane costs ~0.45 of a scalar design (two designs padded to four: ~0.9 of two
 * scalar runs); on longer grids the lanes save less (~0.65 at m = 1e3, ~0.9 at 1e5, where the outputs' memory
 * traffic dominates) and two padded designs took 1.7x the scalar time at m = 1e5 (dlcc bench) */
#define DLCC_PAD_MAX_M 100
#endif

static long long dlcc_substeps(long long m) {{
  long long points = m > 1 ? m : 1;
  long long s = (DLCC_MIN_TOTAL_STEPS + points - 1) / points;
  return s > 1 ? s : 1;
}}
""" + lanes.lanes_source(k) + f"""
/* Point k's outputs from det on by the scalar kernels: with `whole`, the point kernel (all of them, from q and t);
 * then, on an acceleration jump, the limits intersected with the side before it (the before kernel). */
static void dlcc_point_at(long long k, int whole, const double* t, const double* p, const double* waypoints,
                          const double* durations, const double* trial_load, const double* stall,
                          const double* no_load{extra_params}, const double* c, double* const* out) {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  casadi_real side[4][DLCC_NC];  /* the before kernel's outputs, copied into out afterwards */
  const double* qk = out[0] + k * DLCC_NQ;
  int r;
  if (whole) {{
    {_assign(["qk", "t + k", "p", *task, "trial_load", *limits, "c"])}
    for (r = 1; r < {nout}; ++r) res[r - 1] = out[r] + k * dlcc_out_rows[r];
    dlcc_point(arg, res, iw, w, 0);
  }}
  if (out[DLCC_OUT_JUMP][k] != 0.0) {{  /* on an acceleration jump: intersect with the side before it */
    casadi_real* lim[4];
    lim[0] = out[DLCC_OUT_C_LO] + k * DLCC_NC; lim[1] = out[DLCC_OUT_C_HI] + k * DLCC_NC;
    lim[2] = out[DLCC_OUT_CODE] + k * DLCC_NC; lim[3] = out[DLCC_OUT_BEFORE] + k * DLCC_NC;
    {_assign(["qk", "t + k", "p", *task, "trial_load", *limits, "lim[0]", "lim[1]", "lim[2]", "c"])}
    for (r = 0; r < 4; ++r) res[r] = side[r];
    dlcc_before(arg, res, iw, w, 0);
    for (r = 0; r < 4 * DLCC_NC; ++r) lim[r / DLCC_NC][r % DLCC_NC] = side[r / DLCC_NC][r % DLCC_NC];
  }}
}}

/* The trajectory: the integration point by point (the step kernel, RK4 restarts, substeps); with lanes
 * (DLCC_POINT_LANES) the point outputs of each DLCC_L points by the post kernel in lanes once their q is known,
 * the fewer than DLCC_L left and the last point by the scalar point kernel; without, the fused kernel does both at
 * each point. The same bits either way. */
{_signature(k)} {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  casadi_real qa[DLCC_NQ], qb[DLCC_NQ], fp[DLCC_NQ], gp[DLCC_NQ], fa[DLCC_NQ], ga[DLCC_NQ];
  casadi_real dt, dtp = 0.0, ti, history = 0.0, restart, c[{n_inv}];
  long long k, i, s;
  int r;
#ifdef DLCC_POINT_LANES
  dlcc_v cuts[DLCC_NCUT];  /* the step kernel's cut values of the points done.., point done + l in lane l */
{lane_decl}
  const dlcc_v* inv[] = {{{lane_list}}};
  long long done = 0;  /* the points before `done` have their outputs */
#endif
  if (m < 1) return 1;
  s = dlcc_substeps(m);
  {_assign(["p", *task, "&trial_load", *limits])}
  res[0] = c;
  dlcc_setup(arg, res, iw, w, 0);  /* the trajectory-invariant values, once */
#ifdef DLCC_POINT_LANES
{lane_splat}
#endif
  for (r = 0; r < DLCC_NQ; ++r) {{ out[0][r] = q0[r]; fp[r] = 0.0; gp[r] = 0.0; }}
  for (k = 0; k < m; ++k) {{
    double* qk = out[0] + k * DLCC_NQ;
    if (k + 1 < m) {{
      dt = (t[k + 1] - t[k]) / (casadi_real)s;
      if (k == 0) dtp = dt;  /* any finite value: history 0 makes the first step an RK4 step */
      {_assign(["qk", "t + k", "&dt", "&dtp", "&history", "fp", "gp", "p", *task, "&trial_load", *limits,
                "c"])}
#ifdef DLCC_POINT_LANES
      res[0] = out[DLCC_OUT_QDOT] + k * DLCC_NQ; res[1] = out[DLCC_OUT_QDDOT] + k * DLCC_NQ;
      res[2] = qa; res[3] = &restart; res[4] = (double*)cuts + (k - done);
      dlcc_step(arg, res, iw, w, 0);
#else
      for (r = 1; r < {nout}; ++r) res[r - 1] = out[r] + k * dlcc_out_rows[r];
      res[{nout - 1}] = qa;
      res[{nout}] = &restart;
      dlcc_fused(arg, res, iw, w, 0);
#endif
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
#ifdef DLCC_POINT_LANES
      if (k + 1 - done == DLCC_L) {{  /* DLCC_L points with their q and cut values: their outputs in lanes */
        dlcc_point_lanes(done, t, cuts, inv, out);
        for (; done <= k; ++done)
          if (out[DLCC_OUT_JUMP][done] != 0.0)
            dlcc_point_at(done, 0, t, p, waypoints, durations, &trial_load, stall, no_load{extra_args}, c, out);
      }}
#else
      dlcc_point_at(k, 0, t, p, waypoints, durations, &trial_load, stall, no_load{extra_args}, c, out);
#endif
    }} else {{
#ifdef DLCC_POINT_LANES
      for (; done < k; ++done)  /* fewer than DLCC_L points left: the scalar point kernel */
        dlcc_point_at(done, 1, t, p, waypoints, durations, &trial_load, stall, no_load{extra_args}, c, out);
#endif
      dlcc_point_at(k, 1, t, p, waypoints, durations, &trial_load, stall, no_load{extra_args}, c, out);
    }}
  }}
  return 0;
}}

/* 1 if one of v[0..n-1] is infinite or NaN (all exponent bits set): a branch-free test the compiler vectorises */
static unsigned long long dlcc_nonfinite(const double* v, int n) {{
  unsigned long long bad = 0, b;
  int r;
  for (r = 0; r < n; ++r) {{
    memcpy(&b, v + r, sizeof b);
    bad |= (b & 0x7ff0000000000000ULL) == 0x7ff0000000000000ULL;
  }}
  return bad;
}}

static int dlcc_all_finite(double* const* out, long long k) {{
  unsigned long long bad = 0;
{finite_checks}
  return !bad;
}}

int dlcc_reduce(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                double trial_load, dlcc_capacity_t* cap, long long* motion_code) {{
  /* the running minimum in locals (cap and motion_code could alias them for the compiler), written at the end */
  const double *c_lo = out[DLCC_OUT_C_LO], *c_hi = out[DLCC_OUT_C_HI], *codes = out[DLCC_OUT_CODE];
  const double *jump = out[DLCC_OUT_JUMP], *before = out[DLCC_OUT_BEFORE];
  const double *residual = out[DLCC_OUT_RESIDUAL], *det_ratio = out[DLCC_OUT_DET_RATIO];
  long long k, best_k = -1, n_unrealizable = 0;
  int j, any = 0, broken = 0, all_bad = 1, joint = -1, side = 0;
  double lo_ok_max = -HUGE_VAL, c_max = HUGE_VAL, c_min;
  cap->m_load = HUGE_VAL; cap->c_max = HUGE_VAL; cap->c_min = 0.0; cap->k = -1; cap->joint = -1;
  cap->side = 0; cap->n_unrealizable = 0;
  for (j = 0; j < DLCC_NC; ++j) any |= counted[j] != 0;
  if (m < 1) return 1;
  for (k = 0; k < m; ++k) {{
    int finite = dlcc_all_finite(out, k), motion = DLCC_OK;
    double resid = residual[k], ratio = det_ratio[k];
    if (!finite || !isfinite(resid) || resid > residual_tol) broken = 1;  /* sticky: never back on the task */
    if (broken) motion = DLCC_NOT_FOLLOWED;
    if (!finite) motion = DLCC_NONFINITE;
    if (motion == DLCC_OK && !(ratio >= singular_tol)) motion = DLCC_SINGULAR;
    if (motion_code) motion_code[k] = motion;
    for (j = 0; j < DLCC_NC; ++j) {{
      long long at = k * DLCC_NC + j;
      int code;
      double hi, lo;
      if (!counted[j]) continue;
      code = motion != DLCC_OK ? motion : (int)codes[at];
      hi = code != DLCC_OK ? 0.0 : c_hi[at];
      lo = code != DLCC_OK ? HUGE_VAL : c_lo[at];
      if (code != DLCC_OK) n_unrealizable++;
      else {{ all_bad = 0; if (lo > lo_ok_max) lo_ok_max = lo; }}
      if (best_k < 0 || hi < c_max) {{
        c_max = hi; best_k = k; joint = j;
        side = jump[k] == 0.0 ? 0 : before[at] != 0.0 ? -1 : 1;
      }}
    }}
  }}
  cap->n_unrealizable = n_unrealizable;
  if (!any) return 0;  /* k, joint, side, c_max as set above: no counted column */
  cap->c_max = c_max; cap->k = best_k; cap->joint = joint; cap->side = side;
  c_min = all_bad ? 0.0 : lo_ok_max;  /* no admissible point: no lower bound, as capacity.capacity() */
  cap->c_min = c_min;
  cap->m_load = c_min <= c_max ? c_max * trial_load : 0.0;
  return 0;
}}

int dlcc_capacity(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                  double trial_load, dlcc_capacity_t* cap) {{
  return dlcc_reduce(m, out, counted, singular_tol, residual_tol, trial_load, cap, 0);
}}

static int dlcc_many_scalar(long long from, long long to, long long m, const double* q0, const double* t,
                            const double* p, const double* waypoints, const double* durations,
                            const double* trial_load, const double* stall, const double* no_load,
                            const double* const* extra, double* const* out) {{
  long long d;
  int rc;
  (void)extra;
  for (d = from; d < to; ++d) {{
    rc = dlcc_trajectory(m, q0 + d * DLCC_NQ, t + d * m, p + d * DLCC_NP,
                         waypoints + d * DLCC_NX * (DLCC_SEGMENTS + 1), durations + d * DLCC_SEGMENTS, trial_load[d],
                         stall + d * DLCC_NJ, no_load + d * DLCC_NJ{many_extra}, out + d * DLCC_N_OUT);
    if (rc) return rc;
  }}
  return 0;
}}

int dlcc_many(long long designs, long long m, const double* q0, const double* t, const double* p,
              const double* waypoints, const double* durations, const double* trial_load, const double* stall,
              const double* no_load, const double* const* extra, double* const* out, const int* counted,
              double singular_tol, double residual_tol, dlcc_capacity_t* cap, long long* motion_code) {{
  long long d = 0, e, end;
  int rc;
  if (m < 1) return 1;
  while (d < designs) {{  /* DLCC_L designs at a time in lanes; a remainder on the scalar kernels (padded on short
                            grids, DLCC_PAD_MAX_M) */
#ifdef DLCC_LANES
    end = d + DLCC_L < designs ? d + DLCC_L : designs;
    if (end - d == DLCC_L || (end - d >= DLCC_LANE_MIN && m <= DLCC_PAD_MAX_M)) {{
      long long idx[DLCC_L];
      int l;
      for (l = 0; l < DLCC_L; ++l) idx[l] = d + l < end ? d + l : end - 1;  /* padding repeats the last design */
      dlcc_lane_group(m, idx, q0, t, p, waypoints, durations, trial_load, stall, no_load, extra, out);
    }} else
#else
    end = designs;
#endif
    {{
      rc = dlcc_many_scalar(d, end, m, q0, t, p, waypoints, durations, trial_load, stall, no_load, extra, out);
      if (rc) return rc;
    }}
    for (e = d; e < end; ++e) {{  /* the capacities while the group's outputs are in cache */
      rc = dlcc_reduce(m, out + e * DLCC_N_OUT, counted, singular_tol, residual_tol, trial_load[e], cap + e,
                       motion_code + e * m);
      if (rc) return rc;
    }}
    d = end;
  }}
  return 0;
}}
"""
