"""The spline time law: its values against scipy's BSpline (a second implementation), the samples' interpolant
against scipy's clamped interpolating spline, the model's reference on it, and a spline that is exactly the cubic
law giving the cubic law's capacity."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from dlcc_sym.chain.model import Model, Structure
from dlcc_sym.errors import ParameterError
from dlcc_sym.model.redundancy import BasePosition, Redundancy
from dlcc_sym.model.task import Task
from dlcc_sym.model.timelaw import SplineLaw, check_spline, samples_to_spline, spline_fit, spline_values
from dlcc_sym.pipeline.evaluate import evaluate


def _scipy_law(a: np.ndarray):
    interpolate = pytest.importorskip("scipy.interpolate")
    inner = a.size - 4
    knots = np.r_[np.zeros(4), (np.arange(inner) + 1) / (inner + 1), np.ones(4)]
    return interpolate.BSpline(knots, a, 3)


def _monotone(rng: np.random.Generator, count: int) -> np.ndarray:
    steps = rng.uniform(0, 1, count - 1)
    return np.concatenate([[0.0], np.cumsum(steps) / steps.sum()])


@pytest.mark.parametrize("count", [4, 5, 9, 16])
def test_values_and_rates_match_scipy(count):
    a = _monotone(np.random.default_rng(count), count)
    ref = _scipy_law(a)
    tau = np.r_[np.linspace(0, 1, 41), np.array(SplineLaw(count).knots())]
    s, ds, dds = spline_values(a, tau)
    assert np.allclose(s, ref(tau), rtol=0, atol=1e-14)
    assert np.allclose(ds, ref(tau, 1), rtol=0, atol=1e-12)
    assert np.allclose(dds, ref(tau, 2), rtol=0, atol=1e-10)


def test_samples_are_interpolated_from_rest_to_rest():
    """scipy's interpolating cubic spline with its knots at the samples and zero end slopes is the same spline."""
    interpolate = pytest.importorskip("scipy.interpolate")
    samples = np.array([0.0, 0.05, 0.3, 0.62, 0.9, 0.97, 1.0])
    a = np.array(samples_to_spline(samples))
    tau = np.linspace(0, 1, samples.size)
    ref = interpolate.make_interp_spline(tau, samples, k=3, bc_type=([(1, 0.0)], [(1, 0.0)]))
    fine = np.linspace(0, 1, 201)
    s, ds, _ = spline_values(a, fine)
    assert np.allclose(s, ref(fine), atol=1e-13)
    assert abs(ds[0]) < 1e-12 and abs(ds[-1]) < 1e-12
    assert np.allclose(spline_values(a, tau)[0], samples, atol=1e-14)


def test_the_cubic_and_linear_laws_are_splines():
    """The cubic B-splines reproduce every cubic polynomial: the fit is exact, whatever the number of knots."""
    tau = np.linspace(0, 1, 33)
    for count in (4, 7, 12):
        s, ds, dds = spline_values(spline_fit("cubic", count), tau)
        assert np.allclose(s, 3 * tau**2 - 2 * tau**3, atol=1e-13)
        assert np.allclose(ds, 6 * tau - 6 * tau**2, atol=1e-12)
        assert np.allclose(dds, 6 - 12 * tau, atol=1e-10)
        assert np.allclose(spline_values(spline_fit("linear", count), tau)[1], 1.0, atol=1e-12)


def test_a_law_that_goes_back_or_misses_its_ends_is_refused():
    with pytest.raises(ParameterError, match="law: .*must not go back.*t/T = "):
        check_spline([0, 0.6, 0.2, 0.3, 1])
    with pytest.raises(ParameterError, match="first coefficient must be 0 and the last 1"):
        check_spline([0, 0.2, 0.5, 0.9])
    with pytest.raises(ParameterError, match="at least 4"):
        check_spline([0, 0.5, 1])
    # a dip in the coefficients that the spline smooths over is a valid law (checked on s itself)
    assert check_spline([0, 0, 0.4, 0.39, 0.8, 1, 1])
    with pytest.raises(ParameterError, match="overshoots"):
        samples_to_spline([0, 0.9, 0.1, 1])


def test_the_model_reference_follows_the_law_on_every_segment():
    law = SplineLaw(6)
    model = Model(Structure(2, Redundancy(BasePosition()), segments=2, time_law=law))
    a = _monotone(np.random.default_rng(3), 6)
    ref = _scipy_law(a)
    w = np.array([[0.5, 0.0, 0.0, 0.0], [1.0, 0.4, 0.2, 0.3], [1.5, 0.75, 0.5, 0.75]]).T
    d = np.array([1.5, 0.8])
    t = np.array([0.0, 0.3, 1.2, 1.5, 1.7, 2.3])
    got = [np.asarray(v) for v in model.reference.map(t.size)(t[None, :], w, d, a)]
    for k, tk in enumerate(t):
        i = 0 if tk < d[0] else 1
        tau = (tk - (0 if i == 0 else d[0])) / d[i]
        delta = w[:, i + 1] - w[:, i]
        assert np.allclose(got[0][:, k], w[:, i] + ref(tau) * delta, atol=1e-14)
        assert np.allclose(got[1][:, k], ref(tau, 1) / d[i] * delta, atol=1e-12)
        assert np.allclose(got[2][:, k], ref(tau, 2) / d[i] ** 2 * delta, atol=1e-10)
    with pytest.raises(ParameterError, match="spline time law"):
        model.reference_expr(ca.SX.sym("t"), ca.SX.sym("w", 4, 3), ca.SX.sym("d", 2))


def test_the_cubic_as_a_spline_carries_what_the_cubic_carries(cases, monkeypatch):
    """The whole pipeline with the law as an input (the integrator restarting at the knots) against the cubic law
    written as an expression: the same motion and load."""
    monkeypatch.setenv("DLCC_BACKEND", "vm")
    case = cases["case1"]
    task = dataclasses.replace(case.task, grid=12)
    cubic = evaluate(case.robot, task, case.redundancy, case.options)
    spline = evaluate(case.robot, dataclasses.replace(task, time_law="spline", law=tuple(spline_fit("cubic", 7))),
                      case.redundancy, case.options)
    assert spline.m_load == pytest.approx(cubic.m_load, rel=1e-8)
    assert np.allclose(spline.motion.q, cubic.motion.q, atol=1e-9)
    assert np.allclose(spline.torques.tau_nl, cubic.torques.tau_nl, rtol=1e-7, atol=1e-7)


def test_task_refuses_a_law_without_spline():
    wp = ((0.5, 0.0, 0.0, 0.0), (1.5, 0.75, 0.5, 0.75))
    with pytest.raises(ParameterError, match="law: a spline time law needs its coefficients"):
        Task(wp, (2.0,), time_law="spline")
    with pytest.raises(ParameterError, match="coefficients given for the cubic time law"):
        Task(wp, (2.0,), law=(0, 0.5, 0.5, 1))
    with pytest.raises(ParameterError, match="SplineLaw"):
        Structure(2, Redundancy(BasePosition()), time_law="spline")
