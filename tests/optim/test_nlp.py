"""The outer NLP (`optim.nlp`): a 1-D problem solved independently, never worse than its start, its warm start on
its own equations, clear failures."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from dlcc_sym import Options, ParameterError, evaluate
from dlcc_sym.limits import registry
from dlcc_sym.model.correction import PathCorrection
from optim.nlp import OptimError, OptimSettings, optimize

WHEELS = Options(counted="arm+wheels")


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
    """Case 2 four times as fast: no member of the family keeps the motors' limits. On 10 grid points IPOPT finds
    the problem infeasible within a second (on the paper's 40 it ran to its 150 iterations first)."""
    c = cases["case2"]
    with pytest.raises(OptimError, match="no resolution in this family"):
        optimize(c.robot, dataclasses.replace(c.task, durations=(0.25,), grid=10), c.redundancy, WHEELS,
                 OptimSettings(coefficients=2, between=0, max_iter=150))


def test_unreachable_fixed_end_is_a_clear_error(cases):
    """F must end 1.5 m from the tip, the arm reaches 1 m, and the end value may not move."""
    c = cases["case1"]
    task = dataclasses.replace(c.task, waypoints=(c.task.waypoints[0], (1.5, 0.75, 0.0, 0.75)), grid=10)
    with pytest.raises(OptimError, match="no resolution in this family"):
        # 15 iterations are enough to give up: past them IPOPT's iterates diverge (dual infeasibility ~1e13) and
        # each iteration refactorises many times, seconds to minutes depending on rounding
        optimize(c.robot, task, c.redundancy, WHEELS,
                 OptimSettings(coefficients=2, free_end=False, between=0, max_iter=15))


def test_unknown_varied_variable(cases):
    c = cases["case2"]
    with pytest.raises(ParameterError, match="vary"):
        optimize(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=1, vary=("x_f",)))


def test_a_spline_time_law_is_refused_by_name(cases):
    """The resolution optimiser's NLP reads a named law's reference; a spline law's coefficients are no input of
    it: one line naming the key, before anything is built."""
    c = cases["case2"]
    task = dataclasses.replace(c.task, time_law="spline", law=(0.0, 0.0, 0.5, 1.0, 1.0))
    with pytest.raises(ParameterError, match=r"^trajectory.time_law: the resolution optimiser takes a named"):
        optimize(c.robot, task, c.redundancy, WHEELS, OptimSettings(coefficients=2))


def test_warm_start_solves_the_nlp_equations(cases):
    """The warm start (explicit RK4 by `Model.step`, its linear solves by QR) must satisfy the NLP's own equations
    (RK4 inside each interval block with the stage derivatives solved by `nlp_blocks.small_solve`): the state and
    rate variables are those of one discretisation."""
    from optim.nlp import LoadNLP

    c = cases["case2"]
    nlp = LoadNLP(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=3))
    g = nlp.solver.get_function("nlp_g")
    c0 = 0.05 * np.random.default_rng(1).standard_normal((nlp.r, nlp.k))
    values = np.asarray(g(nlp.initial_guess(c0, 1.0), nlp.p)).ravel()
    equal = (nlp.lbg == 0) & (nlp.ubg == 0)
    assert equal.sum() > 1000
    assert np.abs(values[equal]).max() < 1e-12


def test_an_unconverged_run_is_not_reported_as_checked(cases):
    """IPOPT stopped early: its last iterate violates the NLP's constraints, so its load is no result and the
    evaluator was never asked. The progress line used to print "m_load 1.6108 kg (evaluator 0.0000 kg)", as if
    the two disagreed."""
    c = cases["case2"]
    lines: list[str] = []
    res = optimize(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=2, between=0, max_iter=2,
                                                                        max_drop=1.0), progress=lines.append)
    (run,) = [line for line in lines if line.startswith("start 1/1")]
    assert "Maximum_Iterations_Exceeded" in run
    assert "evaluator" not in run and "not converged" in run and "not evaluated" in run
    violation = float(re.search(r"violates the constraints by ([\d.e+-]+)", run).group(1))
    assert violation > 1e-10  # the NLP's own constraint tolerance: this iterate is not feasible
    assert res.m_load == res.fixed.m_load  # and the straight line is kept


def test_an_optimum_on_the_no_load_limit_stays_realizable_without_load(cases):
    """The NLP promises every load in [0, m] (the band with the load and without it). Where the optimum rests on
    the no-load limit, IPOPT's tolerance (~1e-10) used to leave the no-load torque just outside the band: the
    evaluator then wanted a minimum load of 6e-9 kg (Case 2, K = 5 on 6 points), and on
    examples/three_link.toml's free-base bound it rejected the optimum outright (m_load 0)."""
    c = cases["case2"]
    task = dataclasses.replace(c.task, grid=6)
    res = optimize(c.robot, task, c.redundancy, WHEELS, OptimSettings(coefficients=5, between=0, max_drop=1.0))
    tau = res.optimised.torques
    ts = c.robot.motor_vectors()[0]
    gap = np.min(np.minimum(tau.upper - tau.tau_nl, tau.tau_nl - tau.lower) / ts)
    assert res.m_load > 1.2 * res.fixed.m_load  # the optimum does use the freedom
    assert gap >= 0  # the robot alone follows the path: no load is needed
    assert res.optimised.capacity.c_min == 0 and res.optimised.capacity.status == "ok"
    assert res.agreement <= 1e-6 * res.m_load


def test_free_start_moves_the_start_pose_only_through_its_offset(cases):
    """With a free start the NLP's start pose is a variable: the optimum is checked by the ordinary evaluator,
    which solves the start configuration for the shifted start task vector; the end effector's start and the rest
    start are kept, and the kept straight line is a feasible member (so the optimum is never below it)."""
    from dlcc_sym.chain.structure import get_model, structure_of

    c = cases["case2"]
    task = dataclasses.replace(c.task, grid=15)
    best = optimize(c.robot, task, c.redundancy, WHEELS, OptimSettings(coefficients=2, free_start=True))
    res = best.optimised
    assert best.coefficients.shape == (2, 3)  # the start offset in front of K = 2
    assert best.agreement < 1e-6 * best.m_load
    assert best.m_load >= best.fixed.m_load
    model = get_model(structure_of(c.robot, res.task, c.redundancy))
    start = np.asarray(model.kinematics(q=res.motion.q[0], p=c.robot.parameter_vector())["task"]).ravel()
    np.testing.assert_allclose(start[:2], task.waypoints[0][:2], atol=1e-10)
    np.testing.assert_allclose(start[2:], np.asarray(task.waypoints[0][2:]) + best.coefficients[:, 0], atol=1e-10)
    assert np.abs(res.motion.qdot[0]).max() < 1e-12


def test_a_second_whole_path_limit_bounds_the_nlp(cases, second_path_limit, monkeypatch):
    """A whole-path limit besides the continuous torque, which no optim/ module names (`TightContinuous`, 0.8
    times the robot's continuous torques): the load NLP's optimum with both is the one with the robot's
    continuous torques 0.8 times as large and no second limit, and the evaluator finds it decides."""
    c, share = cases["case2"], second_path_limit.share
    robot = dataclasses.replace(c.robot, continuous_torque=(25.0, 6.0, None, None), dwell=(0.5, 0.5))
    both = optimize(robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=2))
    assert both.agrees, (both.m_load_nlp, both.m_load)
    assert both.optimised.capacity.path("tight_continuous").binding == 1
    monkeypatch.setattr(registry, "PATH_LIMIT_TYPES", registry.PATH_LIMIT_TYPES[:-1])  # the registry's own again
    tight = dataclasses.replace(robot, continuous_torque=(share * 25.0, share * 6.0, None, None))
    alone = optimize(tight, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=2))
    assert both.m_load_nlp == pytest.approx(alone.m_load_nlp, rel=1e-9)


def test_the_nlp_counts_the_continuous_torque(cases):
    """Case 2 with a continuous torque of 6 N·m on joint 2 and 0.5 s dwells: the NLP's optimum is the evaluator's
    (which counts the RMS over the cycle) on the same grid, the RMS decides it (no limiting point), and the RMS at
    that load recomputed by numpy from the evaluator's torques (trapezoid on the optimiser's grid, which ends on T)
    is the continuous torque; the optimum beats the straight line."""
    c = cases["case2"]
    robot = dataclasses.replace(c.robot, continuous_torque=(25.0, 6.0, None, None), dwell=(0.5, 0.5))
    res = optimize(robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=2))
    assert res.agrees, (res.m_load_nlp, res.m_load)
    opt = res.optimised
    assert opt.capacity.limiting is None and opt.capacity.path("continuous_torque").binding == 1
    assert res.m_load > 1.2 * res.fixed.m_load
    t, tau = opt.motion.t, opt.torques.tau_nl[:, 1] + opt.m_load * opt.torques.tau_l[:, 1]
    assert t[-1] == c.task.duration
    rms = math.sqrt(np.trapezoid(tau * tau, t) / (c.task.duration + 1.0))  # the planar arm holds nothing at rest
    assert rms == pytest.approx(6.0, rel=1e-9)
