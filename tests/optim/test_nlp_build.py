"""The NLP built once per structure (optim/nlp_build.py): every number an input, compiled into the disk cache."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import optim.nlp_build as nb
from dlcc_sym import Options
from dlcc_sym.model.robot import Motor
from optim.nlp import LoadNLP, OptimSettings, optimize

WHEELS = Options(counted="arm+wheels")


@pytest.fixture
def fresh_memo():
    nb.clear_memo()
    yield
    nb.clear_memo()


def test_regression_pin_of_the_optimum(cases, fresh_memo):
    """A regression pin, not a correctness check: the optimum of one small free-start problem as the NLP gave it
    before it was rebuilt from mapped blocks with every number an input (main at ffab7f5, values printed there).
    The rebuilt NLP has the same constraint values bit for bit, so the optimum may differ only by rounding. Only the
    NLP's own results are pinned: the evaluator's check of them moved with its integration steps since (its own
    pins are in tests/test_regression.py)."""
    c = cases["case2"]
    task = dataclasses.replace(c.task, grid=6)
    res = optimize(c.robot, task, c.redundancy, WHEELS,
                   OptimSettings(coefficients=2, free_start=True, between=0, max_drop=1.0))
    assert res.m_load_nlp == pytest.approx(230.44598443650307, rel=1e-9)
    np.testing.assert_allclose(res.coefficients, [[0.9397907679911456, -0.4529093839417951, -0.1125883896086191],
                                                  [0.7652518878489444, 1.0000000000948757, -0.329576464614688]],
                               rtol=0, atol=1e-7)


def test_one_nlp_serves_every_robot_and_task_of_a_structure(cases, fresh_memo):
    """Another robot (motors, masses, lengths) and another task (durations, waypoints) of the same structure reuse
    the NLP's functions, and their numbers reach it: its optimum is the ordinary evaluator's for that robot."""
    c = cases["case1"]
    task = dataclasses.replace(c.task, grid=6)
    settings = OptimSettings(coefficients=2, between=0, max_drop=1.0)
    first = LoadNLP(c.robot, task, c.redundancy, WHEELS, settings)
    links = tuple(dataclasses.replace(lk, mass=1.3 * lk.mass, length=0.95 * lk.length) for lk in c.robot.links)
    robot = dataclasses.replace(c.robot, links=links, arm_motors=tuple(Motor(0.8 * m.stall_torque, m.no_load_speed)
                                                                        for m in c.robot.arm_motors))
    end = list(task.waypoints[-1])
    end[0] -= 0.05
    other = dataclasses.replace(task, durations=(1.2 * task.durations[0],), waypoints=(task.waypoints[0], tuple(end)))
    second = LoadNLP(robot, other, c.redundancy, WHEELS, settings)
    assert second.functions is first.functions
    assert not np.array_equal(second.p, first.p)
    res = optimize(robot, other, c.redundancy, WHEELS, settings)
    assert res.agreement < 1e-6 * res.m_load
    assert res.m_load != pytest.approx(optimize(c.robot, task, c.redundancy, WHEELS, settings).m_load, rel=1e-3)


def test_compiled_nlp_equals_uncompiled_and_is_found_in_the_cache(cases, fresh_memo, monkeypatch, tmp_path):
    """The compiled library computes the same constraints, Jacobian and Hessian as the uncompiled functions, and a
    fresh process (memo cleared) loads it from the disk cache without building a graph or compiling. (Slow: one
    compile of the NLP's C, ~5 s of CPU.)"""
    c = cases["case2"]
    task = dataclasses.replace(c.task, grid=4)
    settings = OptimSettings(coefficients=1, between=0)
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path))
    plain = LoadNLP(c.robot, task, c.redundancy, WHEELS, settings)
    assert not plain.functions.build.compiled
    nb.clear_memo()
    monkeypatch.setenv(nb.COMPILE_ENV, "1")
    built = LoadNLP(c.robot, task, c.redundancy, WHEELS, settings)
    assert built.functions.build.compiled and not built.functions.build.cached
    rng = np.random.default_rng(3)
    x = built.initial_guess(0.1 * rng.standard_normal((built.r, built.k)), 2.0)
    lam = rng.standard_normal(built.lbg.size)
    for name, args in (("nlp_g", (x, built.p)), ("nlp_jac_g", (x, built.p)), ("nlp_hess_l", (x, built.p, 1.0, lam))):
        want = plain.solver.get_function(name)(*args)
        got = built.solver.get_function(name)(*args)
        want, got = (w[-1] if isinstance(w, tuple) else w for w in (want, got))
        assert want.sparsity() == got.sparsity(), name
        np.testing.assert_allclose(np.asarray(got.nonzeros()), np.asarray(want.nonzeros()), rtol=1e-13, atol=1e-13)
    nb.clear_memo()

    def no_build(*args, **kwargs):
        raise AssertionError("the NLP was built again: the disk cache was not used")

    monkeypatch.setattr(nb, "build_functions", no_build)
    monkeypatch.setattr("dlcc_sym.compiled.build._run_compiler", no_build)
    again = LoadNLP(c.robot, task, c.redundancy, WHEELS, settings)
    assert again.functions.build.cached
    assert again.solve(np.zeros((again.r, again.k)), 1.0).load == pytest.approx(
        plain.solve(np.zeros((plain.r, plain.k)), 1.0).load, rel=1e-9)


def test_a_failing_compiler_falls_back_to_the_uncompiled_nlp(cases, fresh_memo, monkeypatch, tmp_path, caplog):
    """A compiler that fails gives one warning and the uncompiled NLP, which still solves."""
    c = cases["case2"]
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv(nb.COMPILE_ENV, "1")
    monkeypatch.setenv("CC", "false")
    monkeypatch.setattr(nb, "_warned", [])
    nlp = LoadNLP(c.robot, dataclasses.replace(c.task, grid=4), c.redundancy, WHEELS,
                  OptimSettings(coefficients=1, between=0))
    assert not nlp.functions.build.compiled
    assert [r.getMessage() for r in caplog.records if "uncompiled" in r.getMessage()][0].startswith(
        "compiling the optimiser's NLP failed")
    assert nlp.solve(np.zeros((nlp.r, nlp.k)), 1.0).converged
