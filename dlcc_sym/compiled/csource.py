"""The C source of the compiled path: CasADi's generated kernels, post-processed (unused-argument casts, pointer
tests removed), this model's sizes and inputs as #defines, then the hand-written drivers (`dlcc_trajectory`,
`dlcc_reduce`, `dlcc_capacity`, `dlcc_many`: c/dlcc_driver.h, c/dlcc_driver.c, package data) after the lanes
(`lanes`); the header is this model's #defines, outputs and codes, then c/dlcc_api.h.

What a person writes is C in c/ (read, linted and diffed as C); what is generated here is only what differs
between models: sizes, the lists of inputs as X-macros (`DLCC_INVARIANT(F)`: ``F(p, 14) F(waypoints, 8) ...``),
the output enum and rows, the reason codes. Both files are one text each (dlcc_model.c is one translation unit):
the hand-written files are copied into them, so an exported library needs nothing but them.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import casadi as ca

from ..chain.steps import JUMP_TOL, min_total_steps
from ..errors import CodegenError
from ..limits.limits import CODE_NAMES, LOAD_TORQUE_EPS
from . import lanes
from .kernels import INPUTS, Kernels

SOURCE = "dlcc_model.c"
HEADER = "dlcc_model.h"

C_DIR = Path(__file__).resolve().parent / "c"
"""The hand-written C (package data): dlcc_api.h (the header's functions and types), dlcc_driver.h and
dlcc_driver.c (the scalar driver), dlcc_lanes.h and dlcc_lanes.c (the lanes' types and drivers, `lanes`)."""


def hand_written(name: str) -> str:
    """The text of the hand-written C file `name` (in `C_DIR`)."""
    return (C_DIR / name).read_text()


def sources(k: Kernels, *, continuous: bool = False) -> dict[str, str]:
    """The C source (CasADi's kernels + the driver) and the header, by file name; `continuous`: with the
    continuous torque's reduction after the driver (c/dlcc_continuous.c and .h, `dlcc codegen` on a config with
    continuous torques; without, the text is what the compiled path builds)."""
    cg = ca.CodeGenerator("dlcc_model", {"with_header": False, "verbose": False, "casadi_real": "double",
                                         "casadi_int": "long long int"})
    for f in k.functions:
        cg.add(f)
    code, driver = _postprocess(cg.dump()), _driver(k)
    if "#define DLCC_POINT_LANES 1" in driver:
        code = _interleaved_cut(_fused_without_lanes(code))
    header = _header(k)
    if continuous:
        driver += (f"\n#define DLCC_LOAD_TORQUE_EPS {LOAD_TORQUE_EPS!r}  /* limits.LOAD_TORQUE_EPS */\n"
                   + hand_written("dlcc_continuous.c"))
        tail = "\n#ifdef __cplusplus\n}\n#endif\n#endif\n"
        assert header.endswith(tail)
        header = header.removesuffix(tail) + hand_written("dlcc_continuous.h") + tail
    return {SOURCE: code + driver, HEADER: header}


_LANES_IF = "#if (defined(__GNUC__) || defined(__clang__)) && !defined(DLCC_NO_LANES)"
"""The compilers that build the lanes (c/dlcc_lanes.h's test)."""
_CUT_STRIDE = "#if defined(__AVX__)\n#define DLCC_CUT_STRIDE 4\n#else\n#define DLCC_CUT_STRIDE 2\n#endif\n"
"""DLCC_L, known before the kernels (c/dlcc_lanes.h defines it after them; c/dlcc_lanes.c checks they agree)."""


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


def _postprocess(code: str) -> str:
    """CasADi's generated kernels, adapted to the driver that calls them.

    * Unused calling-convention arguments are marked, so -Wall -Wextra is silent: the kernels take
      (arg, res, iw, w, mem) whether or not they use the work arrays; a `(void)x;` per unused argument is the fix
      at the source, not a pragma that would also hide warnings in the driver.
    * CasADi's convention lets a caller pass NULL for an input (read as zeros) or an output (skipped), so every
      read and write is guarded by a test. The driver always passes every pointer, and the ~330 tests per grid
      point cost about 8 ns of its ~120, so they are removed: the kernels need non-NULL arg[i] and res[i].

    The kernels call no sin/cos (`trig.rewrite`), so there is no libm trig to pair or vectorise.
    """
    for pattern, repl in _UNUSED + _NULL_CHECKS:
        code = pattern.sub(repl, code)
    if re.search(r"arg\[\d+\]\?|res\[\d+\]!=0", code):
        raise CodegenError("unexpected pointer test left in CasADi's generated code (a changed code generator?)")
    return f"/* generated by dlcc from CasADi {ca.__version__} kernels */\n" + code


def _c_array(values: list[int]) -> str:
    return "{" + ", ".join(str(v) for v in values) + "}"


def x_macro(name: str, entries: list[tuple[str, int]]) -> str:
    """``#define name(F) F(a, 3) F(b, 1)``: a list of (input, size) for the hand-written C to expand."""
    return f"#define {name}(F)" + "".join(f" F({n}, {size})" for n, size in entries) + "\n"


def extra_inputs(k: Kernels) -> list[str]:
    """The inputs after no_load (`Model.trajectory_inputs`): a path correction's coefficients, a spline time law's,
    the support's."""
    return list(k.inputs[len(INPUTS):])


_EXTRA_DOCS = {"coefficients": "the path correction's coefficients (DLCC_NX-2 x K column-major)",
               "law": "the spline time law's coefficients (timelaw.SplineLaw)",
               "support": "the support (DLCC_NSUPPORT values, the order of support.Support.vector())"}


def _limit_sizes(k: Kernels) -> str:
    """``#define DLCC_N<NAME> size`` for each limit input after no_load besides the support (always defined)."""
    sizes = k.input_sizes()
    return "".join(f"\n#define DLCC_N{name.upper()} {sizes[name]}" for name in extra_inputs(k)
                   if name in k.limit_inputs and name != "support")


def _codes() -> str:
    """The reason codes' enumerators (`limits.CODE_NAMES`), four to a line."""
    items = [f"DLCC_{name} = {code}" for code, name in sorted(CODE_NAMES.items())]
    return ",\n                 ".join(", ".join(items[i:i + 4]) for i in range(0, len(items), 4))


def _header(k: Kernels) -> str:
    """dlcc_model.h: this model's sizes, outputs, reason codes and inputs after no_load, then c/dlcc_api.h."""
    sizes = k.input_sizes()
    extra = extra_inputs(k)
    doc = "".join(f"\n *   {n}: {_EXTRA_DOCS.get(n, f'{sizes[n]} values')}" for n in extra) or " none"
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
#define DLCC_NSUPPORT {sizes.get("support", 0)}{_limit_sizes(k)}
#define DLCC_NX {k.model.nx}         /* task vector (x_e, y_e, X_z) */
#define DLCC_NP {sizes["p"]}        /* robot parameters, order of Robot.parameter_vector() */
#define DLCC_SEGMENTS {k.structure.segments}
#define DLCC_MIN_TOTAL_STEPS {min_total_steps(k.structure.segments)}
#define DLCC_JUMP_TOL {JUMP_TOL!r}  /* chain.model.JUMP_TOL: a time within this fraction of T of an instant is on it */
#define DLCC_N_OUT {len(k.outputs)}

/* Output index: out[DLCC_OUT_X] points to dlcc_out_rows[DLCC_OUT_X] x m doubles. */
enum dlcc_output {{
{enum}
}};
static const int dlcc_out_rows[DLCC_N_OUT] = {_c_array(k.rows())};

/* Reason codes (limits.py) */
enum dlcc_code {{ {_codes()} }};

/* dlcc_trajectory's inputs after no_load, F(name, size) each, in this order:{doc} */
{x_macro("DLCC_EXTRA", [(n, sizes[n]) for n in extra])}
""" + hand_written("dlcc_api.h") + """
#ifdef __cplusplus
}
#endif
#endif
"""


KERNEL_INPUTS = {
    "setup": ("INV",),
    "point": ("q", "t", "INV", "c"),
    "fused": ("q", "t", "dt", "dt_prev", "history", "qdot_prev", "qddot_prev", "INV", "c"),
    "step": ("q", "t", "dt", "dt_prev", "history", "qdot_prev", "qddot_prev", "INV", "c"),
    "post": ("q", "t", "dt", "dt_prev", "history", "qdot_prev", "qddot_prev", "INV", "c"),
    "substep": ("q", "t", "dt", "dt_prev", "history", "qdot_prev", "qddot_prev", "REF", "c"),
    "rk4": ("q", "t", "dt", "REF", "c"),
    "other": ("q", "t", "INV", "c_lo_point", "c_hi_point", "code_point", "side_point", "c"),
}
"""Each kernel's inputs as the hand-written drivers (c/dlcc_driver.c, c/dlcc_lanes.c) pass them: INV the
trajectory-invariant inputs (`DLCC_INVARIANT`: p, the task's, trial_load, the limits'), REF the reference's
(`DLCC_REFERENCE`: p, the task's)."""

DRIVER_OUTPUTS = ("q", "qdot", "qddot", "det_ratio", "residual", "tau_nl", "tau_l", "c_lo", "c_hi", "code", "jump",
                  "side")
"""The outputs the hand-written drivers read by name (DLCC_OUT_<NAME>)."""


def check_inputs(k: Kernels) -> None:
    """A CodegenError unless every kernel takes its inputs in the order the drivers pass them (`KERNEL_INPUTS`),
    the inputs after no_load are invariant ones, and the outputs the drivers read are there, with their rows."""
    inv = list(k.invariant_inputs)
    groups = {"INV": inv, "REF": ["p", *k.task_names]}
    fns = {f.name().removeprefix("dlcc_"): f for f in (*k.functions, k.post)}
    for name, layout in KERNEL_INPUTS.items():
        want = [x for part in layout for x in groups.get(part, [part])]
        got = list(fns[name].name_in())
        if got != want:
            raise CodegenError(f"the {name} kernel takes {got}; the C driver passes {want}")
    if inv[-len(k.limit_inputs):] != list(k.limit_inputs) or not set(extra_inputs(k)) <= set(inv):
        raise CodegenError(f"the invariant inputs {inv} do not end with the limits' {k.limit_inputs} or miss some "
                           f"of {extra_inputs(k)}")
    rows = dict(zip(k.outputs, k.rows(), strict=True))
    want_rows = {"q": k.nq, "qdot": k.nq, "qddot": k.nq, "tau_nl": k.nj, "tau_l": k.nj}
    missing = [n for n in DRIVER_OUTPUTS if n not in rows]
    if missing or list(k.outputs[:3]) != ["q", "qdot", "qddot"] or any(rows[n] != r for n, r in want_rows.items()):
        raise CodegenError(f"the trajectory's outputs {list(k.outputs)} are not those the C driver reads "
                           f"({', '.join(DRIVER_OUTPUTS)}; q, qdot, qddot first)")


def _driver(k: Kernels) -> str:
    """The tail of dlcc_model.c: this model's sizes and inputs for the hand-written drivers, the lanes
    (`lanes.lanes_source`), then the scalar driver (c/dlcc_driver.c)."""
    check_inputs(k)
    fns = k.functions
    sizes = {**k.input_sizes(), "trial_load": 1}
    inv = list(k.invariant_inputs)
    ref = ["p", *k.task_names]
    defines = {
        "DLCC_SZ_ARG": max(f.sz_arg() for f in fns), "DLCC_SZ_RES": max(f.sz_res() for f in fns),
        "DLCC_SZ_IW": max(f.sz_iw() for f in fns) + 1, "DLCC_SZ_W": max(f.sz_w() for f in fns) + 1,
        "DLCC_NHOIST": f"{max(1, k.n_invariant)}  /* the array of the hoisted invariant values c (at least 1) */",
        "DLCC_NHOISTED": k.n_invariant,
    }
    config = "".join(f"#define {name} {value}\n" for name, value in defines.items())
    return (f"""
/* ---------------------------------------------------------------- dlcc driver: this model's sizes (generated) */
#include "{HEADER}"
{config}/* the trajectory-invariant inputs (p, the task's, trial_load, the limits'), the reference's (p, the task's) */
{x_macro("DLCC_INVARIANT", [(n, sizes[n]) for n in inv])}{x_macro("DLCC_REFERENCE", [(n, sizes[n]) for n in ref])}
""" + hand_written("dlcc_driver.h") + lanes.lanes_source(k) + "\n" + hand_written("dlcc_driver.c"))
