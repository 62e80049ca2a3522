"""The outer NLP: a 1-D problem solved independently, never worse than its start, clear failures."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from dlcc_sym import Options, ParameterError, Task, evaluate
from dlcc_sym.correction import PathCorrection, refit
from optim.nlp import OptimError, OptimSettings, optimize

WHEELS = Options(counted="arm+wheels")


def test_correction_keeps_start_and_rests_at_both_ends():
    tau = ca.SX.sym("tau")
    for corr in (PathCorrection(5, True), PathCorrection(5, False), PathCorrection(1, True),
                 PathCorrection(5, True, True), PathCorrection(3, False, True), PathCorrection(2, True, True)):
        shape = corr.functions(tau)
        assert shape.numel() == corr.coefficients
        f = ca.Function("f", [tau], [shape, ca.jacobian(shape, tau)])
        v0, d0 = (np.asarray(x).ravel() for x in f(0.0))
        v1, d1 = (np.asarray(x).ravel() for x in f(1.0))
        assert np.allclose(d0, 0) and np.allclose(d1, 0)  # at rest at both ends
        # a free start moves only through the first coefficient (its shape is 1 at t = 0), a kept one not at all
        np.testing.assert_allclose(v0, np.eye(corr.coefficients)[0] if corr.free_start else 0, atol=1e-15)
        assert np.allclose(v1, 0) != corr.free_end  # a free end moves, a fixed one does not


def test_single_coefficient_equals_moving_the_end_value(cases):
    """With K = 1 and a free end the correction is c·(3τ² − 2τ³): on a one-segment cubic path that is the straight
    line to an end value moved by c. Two code paths (correction input vs. moved waypoint) must agree."""
    c = cases["case2"]
    shifted = [list(w) for w in c.task.waypoints]
    shifted[1][3] += 0.2
    a = evaluate(c.robot, dataclasses.replace(c.task, waypoints=shifted), c.redundancy)
    b = evaluate(c.robot, dataclasses.replace(c.task, correction=PathCorrection(1), coefficients=((0.0,), (0.2,))),
                 c.redundancy)
    assert b.m_load == pytest.approx(a.m_load, rel=1e-12)
    assert np.allclose(a.motion.q, b.motion.q, atol=1e-12)


def test_one_dimensional_optimum_matches_a_direct_search(cases):
    """Only the elbow's end value may move (K = 1, vary beta): the NLP's optimum must be the maximum of m_load over
    that end value, found here by a scan and golden-section search with the ordinary evaluator on straight lines."""
    c = cases["case2"]
    settings = OptimSettings(coefficients=1, vary=("beta",), speed_margin=0.0, det_margin=1e-4, between=0,
                             max_drop=1.0, bound=0.6)
    res = optimize(c.robot, c.task, c.redundancy, WHEELS, settings)
    grid = dataclasses.replace(c.task, grid=c.task.grid, include_end=True)

    def load(shift: float) -> float:
        w = [list(v) for v in grid.waypoints]
        w[1][3] += shift
        r = evaluate(c.robot, dataclasses.replace(grid, waypoints=w), c.redundancy, WHEELS)
        return r.m_load if r.capacity.c_min == 0 else 0.0

    shifts = np.linspace(-0.6, 0.6, 61)
    values = [load(s) for s in shifts]
    i = int(np.argmax(values))
    lo, hi = shifts[max(i - 1, 0)], shifts[min(i + 1, len(shifts) - 1)]
    g = (math.sqrt(5) - 1) / 2
    for _ in range(40):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        if load(a) > load(b):
            hi = b
        else:
            lo = a
    best = load((lo + hi) / 2)
    assert res.m_load == pytest.approx(best, rel=1e-5)
    assert res.coefficients[0, 0] == 0.0  # alpha was not allowed to move
    assert res.coefficients[1, 0] == pytest.approx((lo + hi) / 2, abs=2e-3)


def test_never_below_the_fixed_resolution_and_checked_independently(cases):
    c = cases["case2"]
    res = optimize(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=4))
    assert res.m_load >= res.fixed.m_load
    assert res.m_load > 1.05 * res.fixed.m_load  # the family does improve on the straight line here
    assert res.agreement <= 1e-6 * res.m_load
    assert res.fine_drop <= 0.01
    assert res.optimised.capacity.status == "ok"


def test_too_fast_is_a_clear_error(cases):
    c = cases["case2"]
    with pytest.raises(OptimError, match="no resolution in this family"):
        optimize(c.robot, dataclasses.replace(c.task, durations=(0.25,)), c.redundancy, WHEELS,
                 OptimSettings(coefficients=2, between=0, max_iter=150))


def test_unreachable_fixed_end_is_a_clear_error(cases):
    """F must end 1.5 m from the tip, the arm reaches 1 m, and the end value may not move."""
    c = cases["case1"]
    task = dataclasses.replace(c.task, waypoints=(c.task.waypoints[0], (1.5, 0.75, 0.0, 0.75)))
    with pytest.raises(OptimError, match="no resolution in this family"):
        optimize(c.robot, task, c.redundancy, WHEELS,
                 OptimSettings(coefficients=2, free_end=False, between=0, max_iter=150))


def test_unknown_varied_variable(cases):
    c = cases["case2"]
    with pytest.raises(ParameterError, match="vary"):
        optimize(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=1, vary=("x_f",)))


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


def test_optimize_command_writes_its_report(tmp_path, capsys):
    import json

    from dlcc_sym.cli import main

    rc = main(["optimize", "--case", "case2", "-K", "2", "--no-bound", "--no-plots", "--quiet", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0 and "case2" in out
    doc = json.loads((tmp_path / "optim" / "results.json").read_text())
    (case,) = doc["cases"]
    best = case["optimised"][0]
    assert best["m_load_kg"] >= case["fixed_paper_grid"]["m_load_kg"] * 0.999
    assert len(best["coefficients"]) == 2 and len(best["coefficients"][0]) == 2
    assert len(best["q"]) == len(best["t"]) and "qddot" in best
    assert (tmp_path / "optim.md").read_text().startswith("# Optimising")


@pytest.mark.parametrize(("argv", "message"), [
    (["optimize", "--grid", "0"], "grid must be a whole number"),
    (["optimize", "-K", "0"], "coefficients must be a whole number"),
    (["codegen", "--out", "/proc/dlcc-cannot-write-here"], "No such file or directory"),
])
def test_bad_command_lines_end_with_one_clear_line(argv, message, capsys, tmp_path):
    from dlcc_sym.cli import main

    rc = main([*argv, "--out", str(tmp_path)] if argv[0] == "optimize" else argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("dlcc: error:") and message in err and "Traceback" not in err


def test_start_bound_caps_every_resolution(cases):
    """At t = 0 the robot rests in the kept start pose: a linear programme in the redundancy accelerations bounds
    every resolution's load. Case 1's optimum is limited exactly there (joint 1 and both wheels), Case 2's later."""
    from optim.bound import start_bound

    c1 = cases["case1"]
    bound1, active = start_bound(c1.robot, c1.task, c1.redundancy, WHEELS)
    best1 = optimize(c1.robot, c1.task, c1.redundancy, WHEELS, OptimSettings(coefficients=12))
    assert best1.m_load == pytest.approx(bound1, rel=1e-6)
    assert set(active) == {"joint1", "wheel_right", "wheel_left"}
    c2 = cases["case2"]
    bound2, _ = start_bound(c2.robot, c2.task, c2.redundancy, WHEELS)
    best2 = optimize(c2.robot, c2.task, c2.redundancy, WHEELS, OptimSettings(coefficients=4))
    assert best2.m_load < bound2
    # and the straight line's own first point never beats the bound
    for c, b in ((c1, bound1), (c2, bound2)):
        first = evaluate(c.robot, dataclasses.replace(c.task, grid=1), c.redundancy, WHEELS)
        assert first.m_load <= b * (1 + 1e-9)


def test_warm_start_solves_the_nlp_equations(cases):
    """The warm start (explicit RK4 with its stage derivatives, `Model.step(stages=True)`) must satisfy the lifted
    NLP's own equations: the state, rate and stage variables are those of one discretisation."""
    from optim.nlp import LoadNLP

    c = cases["case2"]
    nlp = LoadNLP(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=3))
    g = nlp.solver.get_function("nlp_g")
    c0 = 0.05 * np.random.default_rng(1).standard_normal((nlp.r, nlp.k))
    values = np.asarray(g(nlp.initial_guess(c0, 1.0), [])).ravel()
    equal = (nlp.lbg == 0) & (nlp.ubg == 0)
    assert equal.sum() > 1000
    assert np.abs(values[equal]).max() < 1e-12


def test_tipover_rows_reach_the_nlp_and_the_start_bound(cases):
    """The NLP and the start bound read the tip-over limit's rows from the same objects as the evaluator: with
    tip-over counted the NLP's optimum is what the ordinary evaluator gives on its grid, never above the start bound
    with tip-over, which itself is at most the bound without it (one more limit can only lower it)."""
    from dlcc_sym.presets import PAPER_SUPPORT
    from optim.bound import start_bound

    c = cases["case1"]
    robot = dataclasses.replace(c.robot, support=PAPER_SUPPORT)
    task = dataclasses.replace(c.task, grid=15)
    tip = Options(counted="arm+wheels+tipover")
    bound_tip, active = start_bound(robot, task, c.redundancy, tip)
    bound, _ = start_bound(robot, task, c.redundancy, WHEELS)
    assert bound_tip < bound * (1 - 1e-3)
    assert any(a.startswith("tipover") for a in active)
    best = optimize(robot, task, c.redundancy, tip, OptimSettings(coefficients=4))
    assert best.optimised.options.counted == "arm+wheels+tipover"
    assert best.agreement < 1e-6 * best.m_load
    assert best.m_load > best.fixed.m_load
    assert best.m_load <= bound_tip * (1 + 1e-6)
    # the evaluator confirms that the tip-over limit is respected along the optimised path
    tipover = best.optimised.capacity.allowable_of("tipover")
    assert np.all(tipover >= best.m_load * (1 - 1e-9))
