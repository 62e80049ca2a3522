"""What the tests of the compiled path share: whether a C compiler is at hand, a structure's kernel inputs, the
outputs as arrays, their comparison bit for bit or normwise between two implementations, m_load from the
outputs, and a clean process memo for every test (`fresh_memo`, autouse where imported)."""

from __future__ import annotations

import numpy as np
import pytest

from dlcc_sym.compiled import build, runtime
from dlcc_sym.pipeline.evaluate import assemble, get_model, structure_of
from dlcc_sym.pipeline.start_pose import start_configuration

HAVE_CC = build.find_compiler() is not None

needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler")

MOTION = ("q", "qdot", "qddot", "det", "det_ratio", "tau_nl", "tau_l", "lateral_nl", "lateral_l", "speeds", "tip")


@pytest.fixture(autouse=True)
def fresh_memo(monkeypatch):
    """A clean process memo for every test: its libraries come from the run's disk cache (conftest), compiled by
    the first test of the run that needs them."""
    monkeypatch.delenv("DLCC_BACKEND", raising=False)
    runtime.clear_memo()
    yield
    runtime.clear_memo()


def inputs(robot, task, redundancy, options=None, m=None):
    structure = structure_of(robot, task, redundancy)
    p = robot.parameter_vector()
    stall, no_load = robot.motor_vectors()
    t = task.times() if m is None else np.arange(m) * (task.duration / m)
    args = dict(q0=start_configuration(get_model(structure), p, task), t=t[None, :], p=p,
                waypoints=task.waypoint_matrix(), durations=np.array(task.durations),
                trial_load=1.0 if options is None else options.trial_load, stall=stall, no_load=no_load)
    return structure, args


def as_arrays(out):
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def assert_bitwise(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def assert_agree(a, b, rtol=1e-12, well_conditioned=1e-2):
    """a ≈ b for two independent implementations (b the reference), normwise per output.

    To rtol at the points where J_a is well conditioned (det_ratio ≥ well_conditioned), to rtol / det_ratio at the
    others (the solve's rounding grows with the condition number); the residual (rounding noise) to rtol absolute;
    the load intervals where the load torque is not itself rounding noise.
    """
    ratio = b["det_ratio"].ravel()
    good = ratio >= well_conditioned
    for k in MOTION:
        x, y = a[k], b[k]
        scale = np.max(np.abs(y))
        err = np.max(np.abs(x - y), axis=0)
        assert np.all(err[good] <= rtol * scale), (k, err[good].max() / scale)
        assert np.all(err <= rtol * scale / np.minimum(ratio, 1.0)), k
    assert np.max(np.abs(a["residual"] - b["residual"])) <= rtol
    tau_l = b["tau_l"]
    significant = (np.abs(tau_l) >= 1e-3 * np.max(np.abs(tau_l), axis=1, keepdims=True)) & good[None, :]
    assert np.array_equal(a["code"][significant], b["code"][significant])
    hi_a, hi_b = a["c_hi"][significant], b["c_hi"][significant]
    assert np.allclose(hi_a, hi_b, rtol=1e-9, atol=0)


def m_load(robot, task, redundancy, options, out):
    return assemble("x", robot, task, redundancy, options, {k: np.asarray(v, dtype=float).T for k, v in out.items()}
                    ).m_load
