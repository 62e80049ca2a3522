"""The free time law (`optim.law_nlp`, `optim.free_law`): the minimum time against toppra's time-optimal
parameterisation of the same joint path (a second implementation, with its own dynamics written by hand here),
optima re-checked by the ordinary evaluator with the optimised law as a spline time law, never below the
configured law, and the refusals."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dlcc_sym import Base, BasePosition, Link, Motor, Redundancy, Robot, Task
from dlcc_sym.limits import registry
from dlcc_sym.model.timelaw import spline_fit
from dlcc_sym.pipeline.evaluate import Options, evaluate
from optim.free_law import max_load, min_time, shortest
from optim.law_nlp import LawSettings, law_task
from optim.nlp import OptimError, fine_task

L1, L2, M1, M2 = 0.5, 0.5, 5.0, 4.0
EFFORT, VELOCITY = np.array([40.0, 20.0]), np.array([6.0, 8.0])
X0, X1 = np.array([0.35, -0.35]), np.array([0.25, 0.6])


@pytest.fixture(autouse=True)
def _vm(monkeypatch):
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # every structure here is new: the VM, not a compile per test


def _arm_on_still_base() -> tuple[Robot, Task, Redundancy]:
    """The paper's planar arm with box motors, its base held still (F prescribed constant: the no-slip row keeps
    the heading), the tool on a straight line: a fixed joint path."""
    robot = Robot(links=(Link.uniform(L1, M1), Link.uniform(L2, M2)), base=Base(0.4, 50.0, 2.0, 0.1, 0.25),
                  arm_motors=tuple(Motor(e, v) for e, v in zip(EFFORT, VELOCITY, strict=True)),
                  wheel_motors=(Motor(30, 25),) * 2, motor_model="box")
    task = Task(((*X0, 0.0, 0.0), (*X1, 0.0, 0.0)), (2.0,), grid=20)
    return robot, task, Redundancy(BasePosition())


def _inverse_dynamics(tip_mass: float):
    """The two-link planar arm on a fixed base (Lagrange, uniform links), a point mass at the tip."""
    r1, r2, i1, i2 = L1 / 2, L2 / 2, M1 * L1**2 / 12, M2 * L2**2 / 12

    def tau(q, qd, qdd):  # noqa: ANN001, ANN202
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        m11 = i1 + M1 * r1**2 + i2 + M2 * (L1**2 + r2**2 + 2 * L1 * r2 * c2) + tip_mass * (L1**2 + L2**2 +
                                                                                         2 * L1 * L2 * c2)
        m12 = i2 + M2 * (r2**2 + L1 * r2 * c2) + tip_mass * (L2**2 + L1 * L2 * c2)
        m22 = i2 + M2 * r2**2 + tip_mass * L2**2
        h = (M2 * L1 * r2 + tip_mass * L1 * L2) * s2
        return np.array([m11 * qdd[0] + m12 * qdd[1] - h * (2 * qd[0] * qd[1] + qd[1] ** 2),
                         m12 * qdd[0] + m22 * qdd[1] + h * qd[0] ** 2])

    return tau


def _ik(x: np.ndarray) -> np.ndarray:
    q2 = np.arccos(np.clip((x @ x - L1**2 - L2**2) / (2 * L1 * L2), -1, 1))  # the elbow branch theta2 > 0
    return np.array([np.arctan2(x[1], x[0]) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2)), q2])


def _toppra_duration(load: float) -> float:
    """TOPP-RA's time-optimal rest-to-rest duration of the same joint path under |q̇| <= velocity and
    |τ| <= effort with the load on board and without it (dlcc's capacity holds for every load in [0, m])."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ss = np.linspace(0, 1, 401)
    path = ta.SplineInterpolator(ss, np.array([_ik(X0 + s * (X1 - X0)) for s in ss]))
    limits = [constraint.JointVelocityConstraint(np.column_stack([-VELOCITY, VELOCITY]))]
    for mass in (0.0, load):
        limits.append(constraint.JointTorqueConstraint(
            _inverse_dynamics(mass), np.column_stack([-EFFORT, EFFORT]), np.zeros(2),
            discretization_scheme=constraint.DiscretizationType.Interpolation))
    instance = algo.TOPPRA(limits, path, gridpoints=np.linspace(0, 1, 1001), solver_wrapper="seidel")
    trajectory = instance.compute_trajectory(0, 0)
    assert trajectory is not None
    return float(trajectory.path_interval[1])


def test_the_minimum_time_is_toppras_within_two_percent_and_never_below():
    robot, task, red = _arm_on_still_base()
    options, load = Options(counted="arm"), 3.0
    # the same robot: dlcc's joint torques along its motion are the hand-written dynamics'
    motion = evaluate(robot, task, red, options)
    for k in (3, 11):
        q, qd, qdd = (v[k, 3:] for v in (motion.motion.q, motion.motion.qdot, motion.motion.qddot))
        assert np.allclose(motion.torques.tau_nl[k, :2], _inverse_dynamics(0.0)(q, qd, qdd), rtol=1e-10)
        assert np.allclose(motion.motion.q[k, :3], 0.0, atol=1e-12)  # the base does not move
    reference = _toppra_duration(load)
    result = min_time(robot, task, red, options, LawSettings(law_coefficients=16), load)
    assert reference <= result.quoted <= 1.02 * reference, (result.quoted, reference)
    assert result.duration <= result.quoted <= result.duration * (1 + 1e-3)  # the 10x grid's check costs < 0.1 %
    fine = evaluate(robot, fine_task(law_task(task, result.settings, result.law, result.quoted)), red, options)
    assert fine.m_load >= load


def test_an_optimum_is_what_the_evaluator_gives_for_its_law(cases):
    """The largest load at T: the NLP's optimum equals the evaluator's on its grid with the law as a spline time
    law, its 10x grid loses < 0.1 %, and it carries at least the cubic (a member of the family)."""
    case = cases["case2"]
    task = dataclasses.replace(case.task, grid=8)
    settings = LawSettings(law_coefficients=8)
    r = max_load(case.robot, task, case.redundancy, case.options, settings)
    assert r.optimised.m_load == pytest.approx(r.load_nlp, rel=1e-6)
    assert r.fine_drop < 1e-3
    again = evaluate(case.robot, fine_task(law_task(task, r.settings, r.law, r.duration)), case.redundancy,
                     case.options)
    assert again.m_load == r.fine.m_load
    cubic = evaluate(case.robot, law_task(task, r.settings, spline_fit("cubic", 8), r.duration), case.redundancy,
                     case.options)
    assert r.m_load > cubic.m_load * 1.2
    assert np.all(np.diff(r.law) >= 0) and r.law[0] == r.law[1] == 0 and r.law[-1] == r.law[-2] == 1


def test_the_shortest_time_carries_the_load_on_the_fine_grid(cases):
    case = cases["case2"]
    task = dataclasses.replace(case.task, grid=8)
    settings = LawSettings(law_coefficients=8)
    r = min_time(case.robot, task, case.redundancy, case.options, settings, 30.0)
    quoted = r.quoted
    fine = evaluate(case.robot, fine_task(law_task(task, r.settings, r.law, quoted)), case.redundancy, case.options)
    assert fine.m_load >= 30.0 and quoted >= r.duration

    def cubic(t: float) -> float:
        return evaluate(case.robot, law_task(task, r.settings, spline_fit("cubic", 8), t), case.redundancy,
                        case.options).m_load

    assert quoted < 0.9 * shortest(cubic, 30.0, task.duration)


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_the_free_law_carries_at_least_the_cubic_it_starts_from(cases, name):
    """The cubic s = 3τ² − 2τ³ is a member of the free law's family and its first iterate, so IPOPT's optimum
    carries at least the cubic: on the check's own grids (the 10x grid of the optimiser's points) and on the task's
    grid (`dlcc run`). Case 1 ends with the arm stretched (J_a singular at t = T, a grid short of T): the free law
    takes that end as the evaluator does, the points before T and the robot at rest in q(T), and its NLP's optimum
    is the evaluator's on its points (the rates at T⁻ extrapolated) and on their 10x grid."""
    case = cases[name]
    task = dataclasses.replace(case.task, grid=8)
    settings = LawSettings(law_coefficients=8)
    r = max_load(case.robot, task, case.redundancy, case.options, settings)
    assert r.runs[-1].converged and r.open_end == (name == "case1")
    # the NLP's RK4 (2 substeps per interval) and the evaluator's integration differ most next to the singular end
    assert r.optimised.m_load == pytest.approx(r.load_nlp, rel=1e-5)
    assert r.fine_drop < 1e-3
    cubic = law_task(task, r.settings, spline_fit("cubic", 8), task.duration, open_end=r.open_end)
    on_grid, on_fine = (evaluate(case.robot, t, case.redundancy, case.options).m_load
                        for t in (cubic, fine_task(cubic)))
    assert 0 < on_fine <= on_grid and r.load_nlp > on_grid
    assert r.m_load >= on_fine and r.m_load >= evaluate(case.robot, task, case.redundancy, case.options).m_load


def test_a_singular_end_on_a_grid_that_holds_it_is_refused_at_once(cases):
    case = cases["case1"]  # the straight line ends with the arm stretched, and the grid holds t = T
    task = dataclasses.replace(case.task, grid=6, include_end=True)
    with pytest.raises(OptimError, match="straight-line resolution ends at a singular pose"):
        max_load(case.robot, task, case.redundancy, case.options, LawSettings(law_coefficients=6))


def test_the_rests_at_both_ends_bound_the_free_law():
    """The start pose is fixed whatever the law, so the robot standing in it before t = 0 bounds every law: the
    lever rule at rest about the front edge (`tests/pipeline/test_capacity_rests.py`, written from the geometry). The
    free law would accelerate the base forward at 0⁺, leaning it back, to carry more there."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("rests", Path(__file__).parents[1] / "pipeline" /
                                                  "test_capacity_rests.py")
    rests = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rests)
    robot, red, options = rests._robot(), Redundancy(BasePosition()), Options(counted="tipover")
    task = rests._task(rests.OUT, rests.IN, grid=8)
    at_rest = rests._lever_rule(robot, rests._ik(robot, rests.OUT[2:], rests.OUT[:2], 1))
    r = max_load(robot, task, red, options, LawSettings(law_coefficients=8, max_drop=1.0))
    assert r.load_nlp <= at_rest * (1 + 1e-7)
    assert r.load_nlp == pytest.approx(r.optimised.m_load, rel=1e-6)


def test_a_second_whole_path_limit_bounds_the_free_law(cases, second_path_limit, monkeypatch):
    """A whole-path limit besides the continuous torque, which no optim/ module names (`TightContinuous`, 0.8
    times the robot's continuous torques): the free law's largest load with both is the one with the robot's
    continuous torques 0.8 times as large and no second limit, and the evaluator finds it decides."""
    share = second_path_limit.share
    case = cases["case2"]
    task = dataclasses.replace(case.task, grid=8)
    settings = LawSettings(law_coefficients=8)
    robot = dataclasses.replace(case.robot, continuous_torque=(12.0, 12.0, None, None), dwell=(0.5, 0.5))
    both = max_load(robot, task, case.redundancy, case.options, settings)
    assert [p.key for p in both.optimised.capacity.paths] == ["continuous_torque", "tight_continuous"]
    assert both.optimised.capacity.path("tight_continuous").binding == 0
    assert both.optimised.m_load == pytest.approx(both.load_nlp, rel=1e-6)
    monkeypatch.setattr(registry, "PATH_LIMIT_TYPES", registry.PATH_LIMIT_TYPES[:-1])  # the registry's own again
    tight = dataclasses.replace(robot, continuous_torque=(share * 12.0, share * 12.0, None, None))
    alone = max_load(tight, task, case.redundancy, case.options, settings)
    assert both.load_nlp == pytest.approx(alone.load_nlp, rel=1e-9)


def test_the_free_law_counts_the_continuous_torque(cases):
    """Case 2 with 12 N·m continuous on both arm joints and 0.5 s dwells: the free law's largest load is the
    evaluator's on its grid (which counts the RMS over the cycle), decided by joint 1's RMS (no point), whose RMS
    at that load recomputed by numpy from the evaluator's torques is 12 N·m; the shortest duration for 20 kg carries
    20 kg within it."""
    case = cases["case2"]
    task = dataclasses.replace(case.task, grid=8)
    settings = LawSettings(law_coefficients=8)
    robot = dataclasses.replace(case.robot, continuous_torque=(12.0, 12.0, None, None), dwell=(0.5, 0.5))
    r = max_load(robot, task, case.redundancy, case.options, settings)
    assert r.optimised.m_load == pytest.approx(r.load_nlp, rel=1e-6)
    opt = r.optimised
    assert opt.capacity.limiting is None and opt.capacity.path("continuous_torque").binding == 0
    t = opt.motion.t
    ts = t if t[-1] == r.duration else np.append(t, r.duration)
    tau = opt.torques.tau_nl[:, 0] + opt.m_load * opt.torques.tau_l[:, 0]
    tau = tau if ts.size == t.size else np.append(tau, tau[-1])
    assert math.sqrt(np.trapezoid(tau * tau, ts) / (r.duration + 1.0)) == pytest.approx(12.0, rel=1e-9)
    fast = min_time(robot, task, case.redundancy, case.options, settings, 20.0)
    assert fast.optimised.m_load >= 20.0 * (1 - 1e-9) and fast.duration > task.duration
