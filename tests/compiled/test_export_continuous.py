"""c/dlcc_continuous.c, the exported library's continuous torque, against limits/continuous.py and
pipeline.capacity.with_path on random motions: every motor's admissible loads and the combined capacity the same
bits, with dwells, holding torques at rest, motors without a continuous torque or not counted, a grid that stops
short of T and one that reaches it, motors the robot alone overheats and motors that admit no load."""

from __future__ import annotations

import ctypes
import dataclasses
import subprocess

import numpy as np
import pytest
from compiled_io import needs_cc

from dlcc_sym.compiled import build
from dlcc_sym.compiled.csource import C_DIR
from dlcc_sym.limits.continuous import continuous_capacity
from dlcc_sym.limits.limits import LOAD_TORQUE_EPS
from dlcc_sym.pipeline.capacity import with_path

NJ = 4

SHIM = f"""#include <math.h>
#define DLCC_NJ {NJ}
#define DLCC_OUT_TAU_NL 0
#define DLCC_OUT_TAU_L 1
#define DLCC_EXTRA(F)
#define DLCC_LOAD_TORQUE_EPS {LOAD_TORQUE_EPS!r}
#include "dlcc_api.h"
#include "dlcc_continuous.h"
#include "dlcc_continuous.c"
"""


class CapacityT(ctypes.Structure):
    _fields_ = [("m_load", ctypes.c_double), ("c_max", ctypes.c_double), ("c_min", ctypes.c_double),
                ("k", ctypes.c_longlong), ("joint", ctypes.c_int), ("side", ctypes.c_int),
                ("n_unrealizable", ctypes.c_longlong)]


@dataclasses.dataclass(frozen=True)
class PointCapacity:
    """The fields of pipeline.capacity.Capacity that with_path reads and writes."""

    m_load: float
    c_max: float
    c_min: float
    trial_load: float
    limiting: object
    paths: tuple = ()


@pytest.fixture(scope="module")
def dlcc_continuous(tmp_path_factory):
    d = tmp_path_factory.mktemp("continuous")
    (d / "shim.c").write_text(SHIM)
    made = subprocess.run([build.find_compiler(), "-O1", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared",
                           f"-I{C_DIR}", "-o", str(d / "libshim.so"), str(d / "shim.c"), "-lm"],
                          capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    fn = ctypes.CDLL(str(d / "libshim.so")).dlcc_continuous
    fn.restype = ctypes.c_int
    return fn


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.c_void_p)


@needs_cc
@pytest.mark.parametrize("seed", range(40))
def test_c_continuous_torque_is_the_evaluators(dlcc_continuous, seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 30))
    duration = float(rng.uniform(0.5, 3.0))
    t = np.arange(m) * (duration / m) if seed % 2 else np.linspace(0.0, duration, m)
    trial = float(rng.choice([1.0, 0.1, 3.7]))
    scale = rng.uniform(0.5, 20.0, NJ)
    tau_nl = rng.normal(size=(m, NJ)) * scale + rng.normal(size=NJ) * scale
    tau_trial = rng.normal(size=(m, NJ)) * trial * rng.uniform(0.0, 1.0, NJ)  # the trial load's torques
    tau_trial[:, 3] *= 1e-14 if seed % 5 == 0 else 1.0  # a load torque that is rounding noise
    hold_nl = rng.normal(size=(2, NJ)) * scale
    hold_l = rng.normal(size=(2, NJ))
    dwell = (float(rng.choice([0.0, 0.7])), float(rng.choice([0.0, 1.3])))
    if dwell == (0.0, 0.0):
        hold_nl, hold_l = np.zeros((2, NJ)), np.zeros((2, NJ))
    rms = np.sqrt(np.mean(tau_nl ** 2, axis=0))
    continuous = rms * rng.uniform(0.6, 3.0, NJ)  # below the RMS without load: an empty or a lower-bounded set
    continuous[int(rng.integers(NJ))] = np.nan
    counted = (rng.uniform(size=NJ) < 0.8).astype(np.int32)
    c_max = float(rng.uniform(0.0, 100.0)) / trial
    point = PointCapacity(c_max * trial, c_max, float(rng.choice([0.0, 2.0])) / trial, trial, "point")

    py = continuous_capacity(tau_nl, tau_trial / trial, hold_nl, hold_l, t, duration, continuous, dwell,
                             counted.astype(bool))
    want = with_path(point, py)

    # the exported trajectory's layout: one point's torques after another's
    out = (ctypes.c_void_p * 2)(_ptr(nl := np.ascontiguousarray(tau_nl)), _ptr(ld := np.ascontiguousarray(tau_trial)))
    cap = CapacityT(point.m_load, point.c_max, point.c_min, 7, 2, 1, 0)
    lo, hi = np.empty(NJ), np.empty(NJ)
    hn, hl = np.ascontiguousarray(hold_nl), np.ascontiguousarray(hold_l)
    rc = dlcc_continuous(ctypes.c_longlong(m), _ptr(t), ctypes.c_double(duration), out, _ptr(continuous),
                         _ptr(np.array(dwell)), _ptr(hn), _ptr(hl), _ptr(counted), ctypes.c_double(trial),
                         ctypes.byref(cap), _ptr(lo), _ptr(hi))
    assert rc == 0 and nl is not None and ld is not None
    assert np.array_equal(lo, py.lo) and np.array_equal(hi, py.hi)
    assert (cap.m_load, cap.c_max, cap.c_min) == (want.m_load, want.c_max, want.c_min)
    if want.limiting is None:
        assert (cap.k, cap.joint, cap.side) == (-1, -1 if py.binding is None else py.binding, 0)
    else:
        assert (cap.k, cap.joint, cap.side) == (7, 2, 1)
