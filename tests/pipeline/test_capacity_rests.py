"""The robot at rest before t = 0 and after T: two states of their own, checked like the sides of a jump.

The references are written here from the robot's geometry, not from the model: the lever rule at rest about a
support edge (Σ m_i d_i / d_load, the poses by two-link inverse kinematics), and for a URDF arm under gravity the
holding torques from Pinocchio's rnea at zero speed and acceleration on the whole robot.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym import BasePosition, Options, Redundancy, Task, evaluate
from dlcc_sym.io.presets import paper_robot
from dlcc_sym.io.report import result_dict, table
from dlcc_sym.limits.limits import REASONS, LimitSet, reason_code
from dlcc_sym.limits.motors import MotorBand, NoLoadSpeed
from dlcc_sym.model.support import Support

FOOTPRINT = ((0.0, -0.25), (0.0, 0.25), (0.5, 0.2), (0.5, -0.2))
FRONT = 0.5  # m, the front edge x = 0.5 (base frame: origin G, x forward): "tipover_e2"
G = 9.81
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _robot():
    return dataclasses.replace(paper_robot(), support=Support(FOOTPRINT, h_base=0.25, h_arm=0.6))


# F (x_f, y_f) moves 1 m along the heading 0; the tip is 0.9 m ahead of F (0.8 m beyond the front edge) at one
# end of the path and drawn back to (0.3, 0.2) from F at the other
OUT = (0.9, 0.0, 0.0, 0.0)
IN = (1.3, 0.2, 1.0, 0.0)


def _task(first, last, *, grid=20, include_end=False):
    return Task(waypoints=(first, last), durations=(2.0,), time_law="cubic", grid=grid, include_end=include_end)


def _ik(robot, f, tip, elbow):
    """(x_f, y_f, θ0 = 0, θ1, θ2) with the tip at `tip` from F at `f`: two-link inverse kinematics."""
    l1, l2 = (link.length for link in robot.links)
    dx, dy = tip[0] - f[0], tip[1] - f[1]
    c2 = (dx * dx + dy * dy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    th2 = elbow * math.acos(c2)
    th1 = math.atan2(dy, dx) - math.atan2(l2 * math.sin(th2), l1 + l2 * math.cos(th2))
    return np.array([f[0], f[1], 0.0, th1, th2])


def _lever_rule(robot, q):
    """kg, the load at the tip that tips the robot at rest over the front edge: Σ m_i (FRONT − x_i) / (x_tip − FRONT)
    over the base (at G), the links' mass centres and the end effector, positions in the base frame (heading 0)."""
    holding = robot.base.mass * FRONT
    x, phi = robot.base.l0, 0.0
    for i, link in enumerate(robot.links):
        phi += q[3 + i]
        holding += link.mass * (FRONT - (x + link.com * math.cos(phi)))
        x += link.length * math.cos(phi)
    holding += robot.ee_mass * (FRONT - x)
    assert x - FRONT > 0.7  # the tip far beyond the edge
    return holding / (x - FRONT)


def _moving_allowable(res, k, column):
    """kg, the tip-over allowable load of the point k's own (moving) state, from the ZMP the Result reports there
    (W0·d0 + m·w1·d1 = 0: d0, d1 how far the ZMP without load and the load's own ZMP lie inside the edge)."""
    bal = res.balance
    e = res.robot.support.edges[int(column.removeprefix("tipover_e")) - 1]
    q = res.motion.q[k]
    g = q[:2] - res.robot.base.l0 * np.array([math.cos(q[2]), math.sin(q[2])])
    c, s = math.cos(q[2]), math.sin(q[2])

    def inside(p):
        rel = p - g
        return e.offset - (e.normal[0] * (c * rel[0] + s * rel[1]) + e.normal[1] * (-s * rel[0] + c * rel[1]))

    d0, d1 = inside(bal.zmp_nl[k]), inside(bal.zmp_load[k])
    return -bal.weight_nl[k] * d0 / (bal.weight_l[k] * d1)


def test_rest_before_the_start_is_the_lever_rule():
    """The base accelerates forward at t = 0 with the tip 0.8 m beyond the front edge. Standing still before it
    starts, the robot holds only the lever rule's load; at 0⁺ the acceleration leans it back and the edge holds
    ~16 % more. The capacity is the rest's, and the result says so (it was the 0⁺ value)."""
    robot = _robot()
    res = evaluate(robot, _task(OUT, IN), Redundancy(BasePosition()), Options(counted="tipover"))
    q0 = _ik(robot, OUT[2:], OUT[:2], 1)
    np.testing.assert_allclose(res.motion.q[0], q0, atol=1e-12)
    at_rest = _lever_rule(robot, q0)
    moving = _moving_allowable(res, 0, "tipover_e2")
    assert moving > 1.1 * at_rest  # the rest really is the other state
    assert res.m_load == pytest.approx(at_rest, rel=1e-12)
    lim = res.capacity.limiting
    assert (lim.joint_name, lim.k, lim.t, lim.side) == ("tipover_e2", 1, 0.0, "rest_before")
    assert res.capacity.status == "ok"
    assert res.capacity.allowable[1, lim.column] > moving * 0.99  # the next point moves again


@pytest.mark.parametrize("include_end", [False, True])
def test_rest_after_the_end_is_the_lever_rule(include_end):
    """The same path backwards: the base brakes its backward run at T⁻ (leaning it back) with the tip 0.8 m
    beyond the front edge, and stands there after T. On the paper's grid (t_k = (k−1)·T/m) T is no grid point: the
    end pose q(T) is integrated from the last point, and the result names T, the last point and the end."""
    robot = _robot()
    task = _task(IN, OUT, grid=20 + include_end, include_end=include_end)
    res = evaluate(robot, task, Redundancy(BasePosition()), Options(counted="tipover"))
    q_end = _ik(robot, OUT[2:], OUT[:2], np.sign(res.motion.q[-1, 4]))
    at_rest = _lever_rule(robot, q_end)
    assert res.m_load == pytest.approx(at_rest, rel=1e-8)  # q(T) by the integrator: ~1e-9 from the hand pose
    lim = res.capacity.limiting
    assert (lim.joint_name, lim.k, lim.t, lim.side) == ("tipover_e2", task.grid, 2.0, "rest_after")
    assert lim.ee == pytest.approx(OUT[:2], abs=1e-15)
    if include_end:
        assert _moving_allowable(res, task.grid - 1, "tipover_e2") > 1.1 * at_rest


def test_the_result_reports_the_rest_side():
    """results.json's limiting side and decided_at_rest, the status of an unrealizable rest, the table's line."""
    robot = _robot()
    res = evaluate(robot, _task(OUT, IN), Redundancy(BasePosition()), Options(counted="tipover"))
    doc = result_dict(res)
    assert doc["limiting"]["side"] == "rest_before" and doc["limiting"]["k"] == 1
    assert {"k": 1, "column": "tipover_e2", "side": "rest_before"} in doc["decided_at_rest"]
    assert doc["jump_points"] == []  # the rests are no acceleration jumps
    assert "decided at rest before the start" in table([res])
    # a gripper so heavy that the robot tips over standing still before the start, though not at 0⁺: unrealizable
    # there, and said so
    gripper = (res.m_load + _moving_allowable(res, 0, "tipover_e2")) / 2
    heavy = dataclasses.replace(robot, ee_mass=gripper)
    bad = evaluate(heavy, _task(OUT, IN), Redundancy(BasePosition()), Options(counted="tipover"))
    assert bad.m_load == 0 and "first at k=1, tipover_e2, at rest before the start" in bad.capacity.status
    assert bad.capacity.unrealizable == [(1, "tipover_e2", REASONS[reason_code("TIPOVER")])]


def test_a_horizontal_planar_arm_holds_the_rests_with_zero_torque(cases):
    """The paper's motors-only cases: at rest every torque of a horizontal planar arm and its wheels is zero, so
    the rests admit any load and the paper's numbers stay as they are (the rest sides never decide)."""
    from dlcc_sym.chain.structure import get_model
    from dlcc_sym.pipeline.evaluate import prepare

    for name in ("case1", "case2"):
        c = cases[name]
        res = evaluate(c.robot, c.task, c.redundancy, c.options)
        prep = prepare(c.robot, c.task, c.redundancy, c.options)
        model = get_model(prep.model.structure)
        ins = {k: v for k, v in prep.inputs.items() if k not in ("q0", "t")}
        for t, q in ((0.0, res.motion.q[0]), (c.task.duration, res.motion.q[-1])):
            rest = model.point_other(q=q, t=t, **ins)
            assert np.all(np.asarray(rest["tau_nl"]) == 0) and np.all(np.asarray(rest["tau_l"]) == 0)
            assert np.all(np.isinf(np.asarray(rest["c_hi"]))) and np.all(np.asarray(rest["code"]) == 0)
        assert not np.isin(res.capacity.sides, (-2, 2)).any()
        assert res.capacity.limiting.side is None
    assert evaluate(cases["case1"].robot, cases["case1"].task, cases["case1"].redundancy,
                    cases["case1"].options).m_load == pytest.approx(62.0965366, rel=1e-8)  # regression pin
    assert evaluate(cases["case2"].robot, cases["case2"].task, cases["case2"].redundancy,
                    cases["case2"].options).m_load == pytest.approx(36.7923743, rel=1e-8)  # regression pin


def _panda_rising():
    """examples/panda_on_base.toml with the tool rising 0.2 m instead of dropping: the wrist (joint 6) holds more
    standing still in the end pose than braking into it."""
    from dlcc_sym.io import config

    case = config.load(EXAMPLES / "panda_on_base.toml")
    w0, w1 = (np.array(w) for w in case.task.waypoints)
    w1[0], w1[2], w1[3] = w0[0] + 0.5, w0[2] + 0.2, 0.5
    return case, dataclasses.replace(case.task, waypoints=(tuple(w0), tuple(w1)))


@pytest.mark.parametrize("include_end", [True, False])
def test_rest_after_the_end_holds_gravity_as_pinocchio_says(include_end):
    """A Panda on the base, gravity on the arm: after T it stands in the end pose, every joint holding its weight
    and the load's. Pinocchio's rnea on the whole robot at that pose with zero speed and acceleration, without and
    with a load, gives the holding torques; the motor bands give the rest's capacity, which decides (on the paper's
    grid from q(T), integrated past the last point)."""
    pytest.importorskip("pinocchio")
    from dlcc_sym.reference import pinocchio_spatial

    case, task = _panda_rising()
    options = Options(counted="arm")
    fine = evaluate(case.robot, dataclasses.replace(task, grid=41, include_end=True), case.redundancy, options)
    q_end = fine.motion.q[-1]  # on this grid t = T is the last point
    robot = case.robot
    models = (pinocchio_spatial.build_model(robot), pinocchio_spatial.build_model(robot, 1.0))
    zero = np.zeros((1, q_end.size))
    counted = options.counted_mask(LimitSet((MotorBand(), NoLoadSpeed()), robot.n))
    at_rest = pinocchio_spatial.loop(robot, models, q_end[None, :], zero, zero, np.zeros((1, robot.n + 2)),
                                     counted, 1.0)
    res = fine if include_end else evaluate(robot, task, case.redundancy, options)
    assert res.m_load == pytest.approx(at_rest, rel=1e-9 if include_end else 1e-6)
    lim = res.capacity.limiting
    assert (lim.side, lim.k, lim.t, lim.joint_name) == ("rest_after", res.motion.t.size, 2.0, "joint6")
    # the moving robot at the last point alone would carry more: the rest is what decides
    own = pinocchio_spatial.loop(robot, models, res.motion.q[-1:], res.motion.qdot[-1:], res.motion.qddot[-1:],
                                 res.torques.speeds[-1:], counted, 1.0)
    assert own > 1.02 * at_rest


def test_the_optimiser_and_the_start_bound_count_the_rests():
    """The start pose is kept, so the rest before the start (the lever rule above) bounds every resolution: the
    start bound is that rest's load (the 0⁺ programme alone allows more), and the NLP's optimum and its evaluation
    never exceed it, though the NLP is free to move F's path (and the end pose) to relieve every other point."""
    from optim.bound import start_bound
    from optim.nlp import OptimSettings, optimize

    robot, red, options = _robot(), Redundancy(BasePosition()), Options(counted="tipover")
    task = _task(OUT, IN, grid=8)
    at_rest = _lever_rule(robot, _ik(robot, OUT[2:], OUT[:2], 1))
    bound, active = start_bound(robot, task, red, options)
    assert bound == pytest.approx(at_rest, rel=1e-7) and active == ["tipover_e2"]
    res = optimize(robot, task, red, options, OptimSettings(coefficients=2, max_drop=1.0))
    assert res.m_load_nlp <= at_rest * (1 + 1e-7)
    assert res.optimised.m_load <= at_rest * (1 + 1e-12)
    assert res.m_load_nlp == pytest.approx(res.optimised.m_load, rel=1e-6)


def test_a_joint_trajectory_rests_before_its_first_and_after_its_last_sample():
    """The lever case's motion given joint by joint (the evaluator's q, q̇, q̈ on its grid, t = T included): the
    robot stands still in the first and the last pose too, so the capacity along it is the lever rule at the start,
    as the task path's, and the result says so."""
    from dlcc_sym.model.joint_trajectory import from_arrays
    from dlcc_sym.pipeline.joint_motion import evaluate_motion

    robot = _robot()
    path = evaluate(robot, _task(OUT, IN, grid=21, include_end=True), Redundancy(BasePosition()),
                    Options(counted="tipover"))
    mot = path.motion
    res = evaluate_motion(robot, from_arrays(robot, mot.t, mot.q, mot.qdot, mot.qddot), Options(counted="tipover"))
    at_rest = _lever_rule(robot, _ik(robot, OUT[2:], OUT[:2], 1))
    assert res.m_load == pytest.approx(at_rest, rel=1e-12) == path.m_load
    assert (res.capacity.limiting.side, res.capacity.limiting.k) == ("rest_before", 1)
    assert res.capacity.allowable[0, res.capacity.limiting.column] < _moving_allowable(res, 0, "tipover_e2")


@pytest.mark.parametrize("include_end", [False, True])
def test_compiled_lanes_vm_and_model_agree_on_the_rests(monkeypatch, compiled_path, include_end):
    """Four designs whose capacity a rest decides or not (the start's, the end's, neither), in one evaluate_many
    call (the lanes, and the loads-only reduction) and one by one (the scalar C): the same bits, sides and limiting
    points; the VM the same bits again; the reference model (libm's sin/cos, a dense solve) to rounding."""
    from dlcc_sym import evaluate_many

    robot, red, options = _robot(), Redundancy(BasePosition()), Options(counted="tipover")
    grid = 20 + include_end
    ends = ((OUT, IN), (IN, OUT), (OUT, (1.2, 0.3, 1.0, 0.0)), ((1.1, 0.1, 1.0, 0.0), (1.3, 0.2, 0.0, 0.0)))
    tasks = [_task(a, b, grid=grid, include_end=include_end) for a, b in ends]
    batch = evaluate_many(robot, tasks, red, options)
    loads = evaluate_many(robot, tasks, red, options, outputs="loads")
    sides = set()
    for i, task in enumerate(tasks):
        one = evaluate(robot, task, red, options)
        assert batch[i].m_load == one.m_load and batch[i].capacity.limiting == one.capacity.limiting
        np.testing.assert_array_equal(batch[i].capacity.sides, one.capacity.sides)
        np.testing.assert_array_equal(batch[i].capacity.allowable, one.capacity.allowable)
        s, lim = loads.summary(i), one.capacity.limiting
        assert (s.m_load, s.limit, s.k, s.t, s.side) == (one.m_load, lim.joint_name, lim.k, lim.t, lim.side)
        sides.add(lim.side)
        monkeypatch.setenv("DLCC_BACKEND", "vm")
        vm = evaluate(robot, task, red, options)
        assert vm.m_load == one.m_load and vm.capacity.limiting == lim
        np.testing.assert_array_equal(vm.capacity.sides, one.capacity.sides)
        monkeypatch.setenv("DLCC_BACKEND", "model")
        ref = evaluate(robot, task, red, options)
        assert ref.m_load == pytest.approx(one.m_load, rel=1e-10) and ref.capacity.limiting.side == lim.side
        monkeypatch.delenv("DLCC_BACKEND")
    assert sides == {"rest_before", "rest_after", None}
