"""The bounds on what any resolution can carry (`optim.bound`): the start bound's linear programme at t = 0 and
the tip-over rows it shares with the NLP."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlcc_sym import Options, evaluate
from optim.nlp import OptimSettings, optimize

WHEELS = Options(counted="arm+wheels")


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


def test_tipover_rows_reach_the_nlp_and_the_start_bound(cases):
    """The NLP and the start bound read the tip-over limit's rows from the same objects as the evaluator: with
    tip-over counted the NLP's optimum is what the ordinary evaluator gives on its grid, never above the start bound
    with tip-over, which itself is at most the bound without it (one more limit can only lower it)."""
    from dlcc_sym.io.presets import PAPER_SUPPORT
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


def test_traction_rows_reach_the_nlp_and_the_start_bound(cases, monkeypatch):
    """The NLP and the start bound read the traction limit's rows (the compliant support's certain loads, not affine
    in the load) from the same objects as the evaluator: with traction counted the NLP's optimum is what the
    evaluator gives on its grid, the traction columns at their limit there, never above the start bound with
    traction, which is below the bound without it. With the casters lumped the NLP quoted 39.857 kg here, where the
    compliant support allows 36.05 kg."""
    from dlcc_sym.io.presets import PAPER_SUPPORT
    from dlcc_sym.reference.support_statics import grips, point_lines
    from optim.bound import start_bound

    monkeypatch.setenv("DLCC_BACKEND", "vm")  # no compile for this support
    c = cases["case1"]
    robot = dataclasses.replace(c.robot, support=dataclasses.replace(PAPER_SUPPORT, mu=1.0))
    task = dataclasses.replace(c.task, grid=15)
    traction = Options(counted="arm+wheels+traction")
    bound_traction, active = start_bound(robot, task, c.redundancy, traction)
    bound, _ = start_bound(robot, task, c.redundancy, WHEELS)
    assert bound_traction < bound * (1 - 1e-3)
    assert any(a.startswith("traction") for a in active)
    best = optimize(robot, task, c.redundancy, traction, OptimSettings(coefficients=4))
    assert best.agreement < 1e-6 * best.m_load
    assert best.m_load > best.fixed.m_load
    assert best.m_load <= bound_traction * (1 + 1e-6)
    assert best.optimised.capacity.limiting.limit == "traction"
    allowed = best.optimised.capacity.allowable_of("traction")
    assert np.all(allowed >= best.m_load * (1 - 1e-9))
    # the optimised path's load grips at every point by the reference's compliant support (scipy, load by load)
    res, sup = best.optimised, robot.support
    pts = np.asarray(sup.points)[sup.contact_order(robot.base.half_track)]
    for line in point_lines(res):
        assert all(grips(pts, np.ones(len(pts)), 1.0, 0, 1, line, best.m_load * (1 - 1e-9)).values())


def test_friction_reaches_the_nlp_and_the_start_bound(cases):
    """The NLP and the start bound read the arm motors' friction from the same limit objects as the evaluator. At
    t = 0 every joint stands still, so with Coulomb friction f on joint 1 (and any damping) its band is ±(T_s − f)
    on both sides (the worse sign): the start bound is the frictionless robot's with joint 1's stall torque T_s − f,
    computed here, below the frictionless bound. The NLP's optimum with friction is what the evaluator gives on its
    grid, within the bound."""
    from dlcc_sym.model.robot import Motor
    from optim.bound import start_bound

    c = cases["case1"]
    task = dataclasses.replace(c.task, grid=15)
    f = 5.0
    robot = dataclasses.replace(c.robot, joint_friction=((1.0, f), (0.0, 0.0)))
    m1 = c.robot.arm_motors[0]
    weaker = dataclasses.replace(c.robot, arm_motors=(Motor(m1.stall_torque - f, m1.no_load_speed),
                                                      c.robot.arm_motors[1]))
    bound, active = start_bound(robot, task, c.redundancy, WHEELS)
    by_hand, _ = start_bound(weaker, task, c.redundancy, WHEELS)
    plain, _ = start_bound(c.robot, task, c.redundancy, WHEELS)
    assert bound == pytest.approx(by_hand, rel=1e-7) and bound < plain * (1 - 1e-3)
    assert "joint1" in active
    best = optimize(robot, task, c.redundancy, WHEELS, OptimSettings(coefficients=4))
    assert best.agreement < 1e-6 * best.m_load
    assert best.m_load <= bound * (1 + 1e-6)
