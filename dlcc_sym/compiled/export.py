"""`dlcc codegen`: the C sources, header, Makefile, CMakeLists.txt and an example main.c of one model."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import CodegenError
from ..model.task import path_duration
from .csource import HEADER, _c_array, extra_inputs, sources
from .kernels import Kernels

EXPORT_CFLAGS = "-O3 -Wall -Wextra"


# ---------------------------------------------------------------------------------------------- export
def export(out: Path, kernels: Kernels, example: dict[str, object], *, case_name: str = "case1") -> list[Path]:
    """Write the C sources, header, Makefile, CMakeLists.txt and an example main.c into `out`.

    `example` holds the inputs of one evaluation (INPUTS, plus counted/singular_tol/residual_tol) that main.c
    bakes in, and prints m_load for; with "continuous" (per motor, N·m, NaN: none), "dwell" (s, before and after)
    and "hold_nl", "hold_l" ((2, n+2): the holding torques at rest in the start and end pose), the library has
    `dlcc_continuous` (c/dlcc_continuous.c) and main.c counts the continuous torque with it.
    """
    out.mkdir(parents=True, exist_ok=True)
    files = dict(sources(kernels, continuous="continuous" in example))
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


def _c_motor_values(values: object) -> str:
    """A C initializer of doubles in row-major order, NaN (no value) as NAN."""
    flat = np.asarray(values, dtype=float).ravel()
    return "{" + ", ".join(repr(float(v)) if np.isfinite(v) else "NAN" for v in flat) + "}"


_RMS_DECIDES = r"""
  if (cap.k < 0 && cap.joint >= 0) {  /* the continuous torque decides: a motor, no point (as dlcc run's table) */
    printf("limiting %s RMS\nlimiting_column %d\n", column[cap.joint], cap.joint + 1);
    for (i = 0; i < DLCC_N_OUT; ++i) free(out[i]);
    return 0;
  }"""


def _continuous_parts(ex: dict[str, object]) -> tuple[str, str, str, str]:
    """main.c's pieces for the continuous torque (all empty without one): the include, its arrays, the call after
    dlcc_capacity, and the lines where the continuous torque decides (a motor, no point: no end effector)."""
    if "continuous" not in ex:
        return "", "", "", ""
    arrays = ("\n  /* per motor its continuous torque (N·m; NAN: none) */"
              f"\n  static const double continuous[DLCC_NJ] = {_c_motor_values(ex['continuous'])};"
              f"\n  static const double dwell[2] = {_c_motor_values(ex['dwell'])};  /* s at rest, before and after */"
              "\n  /* the holding torques at rest in the start pose, then in the end pose (N·m; N·m per kg of load) */"
              f"\n  static const double hold_nl[2 * DLCC_NJ] = {_c_motor_values(ex['hold_nl'])};"
              f"\n  static const double hold_l[2 * DLCC_NJ] = {_c_motor_values(ex['hold_l'])};"
              "\n  double lo[DLCC_NJ], hi[DLCC_NJ];  /* each motor's admissible loads, kg */")
    call = ("\n  if (dlcc_continuous(M, t, total, out, continuous, dwell, hold_nl, hold_l, counted, trial_load, &cap,"
            " lo, hi))\n    return 1;")
    return "\n#include <math.h>", arrays, call, _RMS_DECIDES


def _example_main(k: Kernels, ex: dict[str, object], case_name: str) -> str:
    t = np.asarray(ex["t"], dtype=float).ravel()
    counted = [int(bool(c)) for c in np.asarray(ex["counted"]).ravel()]
    total = path_duration(np.asarray(ex["durations"], dtype=float).ravel())
    if "coefficients" in k.task_names or "law" in k.task_names:
        raise CodegenError("the example main.c covers models without a path correction or a spline time law")
    # the limits' inputs after no_load (the support's...), each an array of its DLCC_N<NAME> values
    extra = [name for name in extra_inputs(k) if name in k.limit_inputs]
    arrays = "".join(f"\n  static const double {name}[DLCC_N{name.upper()}] = {_c_doubles(ex[name])};"
                     for name in extra)
    passed = "".join(", " + name for name in extra)
    names = ", ".join(f'"{c}"' for c in k.model.limits.columns)
    include, cont_arrays, cont_call, rms_decides = _continuous_parts(ex)
    return f"""/* Example: evaluate {case_name} with the generated library and print m_load and where it binds. */
#include <stdio.h>
#include <stdlib.h>{include}
#include "{HEADER}"

#define M {t.size}

int main(void) {{
  static const double q0[DLCC_NQ] = {_c_doubles(ex["q0"])};
  static const double p[DLCC_NP] = {_c_doubles(ex["p"])};
  static const double waypoints[DLCC_NX * (DLCC_SEGMENTS + 1)] = {_c_doubles(ex["waypoints"])};
  static const double durations[DLCC_SEGMENTS] = {_c_doubles(ex["durations"])};
  static const double stall[DLCC_NJ] = {_c_doubles(ex["stall"])};
  static const double no_load[DLCC_NJ] = {_c_doubles(ex["no_load"])};
  static const int counted[DLCC_NC] = {_c_array(counted)};{arrays}{cont_arrays}
  static const char *const column[DLCC_NC] = {{{names}}};  /* the capacity columns' names */
  const double total = {total!r}, trial_load = {float(ex["trial_load"])!r};
  double t[M], *out[DLCC_N_OUT];
  dlcc_capacity_t cap;
  int i, k;
  for (k = 0; k < M; ++k) t[k] = k * (total / M);  /* the paper's grid t_k = (k-1) T / m, as Task.times() */
  for (i = 0; i < DLCC_N_OUT; ++i) {{
    out[i] = malloc(sizeof(double) * dlcc_out_rows[i] * M);
    if (!out[i]) return 1;
  }}
  if (dlcc_trajectory(M, q0, t, p, waypoints, durations, trial_load, stall, no_load{passed},
                      out)) return 1;
  if (dlcc_capacity(M, out, counted, {float(ex["singular_tol"])!r}, {float(ex["residual_tol"])!r}, trial_load, &cap))
    return 1;{cont_call}
  printf("m_load_kg %.17g\\n", cap.m_load);{rms_decides}
  /* the binding column by name (a motor, a tip-over edge, a wheel's traction) and its 1-based number, as the CLI */
  printf("limiting %s\\nlimiting_column %d\\nlimiting_k %lld\\n", cap.joint >= 0 ? column[cap.joint] : "none",
         cap.joint + 1, cap.k + 1);
  printf("end_effector");
  for (i = 0; i < {k.model.task_dim}; ++i) printf(" %.6f", out[DLCC_OUT_TIP][{k.model.task_dim} * cap.k + i]);
  printf("\\n");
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
