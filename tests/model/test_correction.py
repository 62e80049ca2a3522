"""Path corrections (`model.correction`): B-spline shapes that keep the start and rest at both ends, the free
start's offset, refitting onto another coefficient count, and the task's check of its coefficients."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from dlcc_sym import ParameterError, Task, evaluate
from dlcc_sym.model.correction import PathCorrection, refit


def test_correction_keeps_start_and_rests_at_both_ends():
    tau = ca.SX.sym("tau")
    for corr in (PathCorrection(5, True), PathCorrection(5, False), PathCorrection(1, True),
                 PathCorrection(5, True, True), PathCorrection(3, False, True), PathCorrection(1, True, True)):
        shape = corr.functions(tau)
        assert shape.numel() == corr.count
        f = ca.Function("f", [tau], [shape, ca.jacobian(shape, tau)])
        v0, d0 = (np.asarray(x).ravel() for x in f(0.0))
        v1, d1 = (np.asarray(x).ravel() for x in f(1.0))
        assert np.allclose(d0, 0) and np.allclose(d1, 0)  # at rest at both ends
        # a free start moves only through the first coefficient (its shape is 1 at t = 0), a kept one not at all
        np.testing.assert_allclose(v0, np.eye(corr.count)[0] if corr.free_start else 0, atol=1e-15)
        assert np.allclose(v1, 0) != corr.free_end  # a free end moves, a fixed one does not


def test_a_kept_start_is_a_member_of_the_free_start_family(cases):
    """A free start adds one shape (the start offset) in front of the kept start's: with offset 0 both corrections
    are the same path, so the kept family is a member of the free one (what the optimiser's comparison relies on)."""
    c = cases["case2"]
    coef = 0.05 * np.random.default_rng(3).standard_normal((2, 4))
    kept = dataclasses.replace(c.task, correction=PathCorrection(4), coefficients=tuple(map(tuple, coef)))
    free = dataclasses.replace(c.task, correction=PathCorrection(4, True, True),
                               coefficients=tuple(map(tuple, np.hstack([np.zeros((2, 1)), coef]))))
    a, b = evaluate(c.robot, kept, c.redundancy), evaluate(c.robot, free, c.redundancy)
    assert b.m_load == pytest.approx(a.m_load, rel=1e-12)
    np.testing.assert_allclose(b.motion.q, a.motion.q, atol=1e-12)


def test_refit_reproduces_a_coarse_correction():
    coarse, fine = PathCorrection(3), PathCorrection(20)
    c = np.array([[0.1, -0.2, 0.3], [0.0, 0.05, -0.1]])
    c_fine = refit(coarse, c, fine)
    tau = ca.SX.sym("tau")
    f_c = ca.Function("c", [tau], [ca.mtimes(ca.DM(c), coarse.functions(tau))])
    f_f = ca.Function("f", [tau], [ca.mtimes(ca.DM(c_fine), fine.functions(tau))])
    for t in np.linspace(0, 1, 23):
        assert np.allclose(np.asarray(f_c(t)), np.asarray(f_f(t)), atol=1e-3)


def test_task_rejects_bad_coefficients(cases):
    with pytest.raises(ParameterError, match="coefficients"):
        Task(waypoints=cases["case2"].task.waypoints, durations=(2.0,), correction=PathCorrection(2),
             coefficients=((0.0,), (0.0,)))
