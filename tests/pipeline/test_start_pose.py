"""The start configuration (`pipeline.start_pose`): the paper's start poses, the elbow branch, summed angles, and
the cache of solved start poses (solved once, solved again when what it depends on changes)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import elbow_tool_case_n3, three_link_case

from dlcc_sym import Link, Redundancy, Task, evaluate, get_model
from dlcc_sym.model.redundancy import BasePosition, JointAngles
from dlcc_sym.pipeline import start_pose as start_pose_module
from dlcc_sym.pipeline.evaluate import structure_of
from dlcc_sym.pipeline.start_pose import clear_start_cache, start_configuration, start_pose


def _model(case):
    return _model_for(case.robot, case.task, case.redundancy)


def _model_for(robot, task, red):
    return get_model(structure_of(robot, task, red))


def test_case1_start_configuration_is_the_papers(cases):
    case = cases["case1"]
    model = _model(case)
    q0 = start_configuration(model, case.robot.parameter_vector(), case.task)
    assert np.allclose(q0, [0, 0, 0, np.radians(-60), np.radians(120)], atol=1e-12)


def test_case2_start_base_point(cases):
    """NOTES.md: with theta0 = 0 at the start of Case 2, F starts at (−0.25, 0.433) m."""
    case = cases["case2"]
    q0 = start_configuration(_model(case), case.robot.parameter_vector(), case.task)
    assert np.allclose(q0[:2], [-0.25, 0.5 * np.sqrt(3) / 2], atol=1e-12)


def test_start_configuration_keeps_summed_angles():
    """Wrapping the arm angles into (−pi, pi] must not move a task variable that sums them (the tool angle)."""
    import dataclasses

    robot, task, red = elbow_tool_case_n3()
    task = dataclasses.replace(task, waypoints=((0.5, 0.0, 0.0, 2.0, 2.0), task.waypoints[1]))
    model = _model_for(robot, task, red)
    p = robot.parameter_vector()
    q0 = start_configuration(model, p, task)
    assert np.allclose(np.asarray(model.kinematics(q0, p)[0]).ravel(), task.waypoints[0], atol=1e-10)


def test_elbow_branch_is_kept_or_refused(cases):
    """Case 1 turned around (heading 180 deg) is the mirror-free same problem: it must find theta2 = +120 deg again
    and carry the same load; asking Case 2 for the other elbow branch, which its beta rules out, is an error."""
    import dataclasses

    from dlcc_sym import TaskError

    c = cases["case1"]
    turned = dataclasses.replace(c.task, heading0=np.pi)
    res = evaluate(c.robot, turned, c.redundancy)
    assert res.motion.q[0, 4] == pytest.approx(np.radians(120), abs=1e-12)
    assert res.m_load == pytest.approx(evaluate(c.robot, c.task, c.redundancy).m_load, rel=1e-9)
    c2 = cases["case2"]
    with pytest.raises(TaskError, match="elbow = -1 branch"):
        evaluate(c2.robot, dataclasses.replace(c2.task, elbow=-1), c2.redundancy)


@pytest.fixture
def solves(monkeypatch):
    """Counts the real start-configuration solves behind `start_pose`."""
    calls = []
    real = start_pose_module.start_configuration

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    clear_start_cache()
    monkeypatch.setattr(start_pose_module, "start_configuration", counted)
    yield calls
    clear_start_cache()


def _pose(robot, task, red):
    return start_pose(get_model(structure_of(robot, task, red)), robot.parameter_vector(), task)


def test_start_pose_is_solved_once_and_equals_a_fresh_solve(cases, solves):
    c = cases["case2"]
    first = _pose(c.robot, c.task, c.redundancy)
    again = _pose(c.robot, dataclasses.replace(c.task, durations=(4.0,), grid=77), c.redundancy)
    assert len(solves) == 1  # durations and grid do not move the start
    assert again is first
    fresh = start_configuration(get_model(structure_of(c.robot, c.task, c.redundancy)), c.robot.parameter_vector(),
                                c.task)
    assert np.array_equal(first.q0, fresh)
    assert not first.q0.flags.writeable  # a caller cannot corrupt the cached answer


def test_start_pose_recomputes_when_what_it_depends_on_changes(cases, solves):
    c = cases["case1"]
    base = _pose(c.robot, c.task, c.redundancy)
    longer = dataclasses.replace(c.robot, links=(Link(0.55, *dataclasses.astuple(c.robot.links[0])[1:]),
                                                 *c.robot.links[1:]))
    x0 = c.task.waypoints[0]
    variants = [
        (longer, c.task, c.redundancy),
        (c.robot, dataclasses.replace(c.task, waypoints=((x0[0] + 0.05, *x0[1:]), *c.task.waypoints[1:])),
         c.redundancy),
        (c.robot, dataclasses.replace(c.task, heading0=0.3), c.redundancy),
        (c.robot, dataclasses.replace(c.task, elbow=-c.task.elbow), c.redundancy),
        (c.robot, dataclasses.replace(c.task, q0=tuple(base.q0)), c.redundancy),
    ]
    poses = [_pose(*v) for v in variants]
    assert len(solves) == 1 + len(variants)
    for (robot, task, red), pose in zip(variants, poses, strict=True):
        fresh = start_configuration(get_model(structure_of(robot, task, red)), robot.parameter_vector(), task)
        assert np.array_equal(pose.q0, fresh)
    assert not np.array_equal(poses[0].q0, base.q0) and not np.array_equal(poses[2].q0, base.q0)
    assert np.sign(poses[3].q0[4]) == -np.sign(base.q0[4])


def test_start_pose_recomputes_when_a_free_start_correction_moves_the_start(cases, solves):
    from dlcc_sym.model.correction import PathCorrection

    c = cases["case2"]
    shape = PathCorrection(3, True, True)  # the first coefficient shifts the redundancy variables' start
    rows = np.zeros((2, shape.count))
    tasks = [dataclasses.replace(c.task, correction=shape, coefficients=tuple(map(tuple, rows + [[a], [0.0]] * (
             np.arange(shape.count) == 0)))) for a in (0.0, 0.05)]
    poses = [_pose(c.robot, t, c.redundancy) for t in tasks]
    assert len(solves) == 2
    assert not np.array_equal(poses[0].q0, poses[1].q0)
    for task, pose in zip(tasks, poses, strict=True):
        fresh = start_configuration(get_model(structure_of(c.robot, task, c.redundancy)),
                                    c.robot.parameter_vector(), task)
        assert np.array_equal(pose.q0, fresh)


def test_start_pose_recomputes_for_another_redundancy_structure(solves):

    robot, task, red = three_link_case()  # F and theta3 prescribed
    a = _pose(robot, task, red)
    # the same task vector, read as F and theta2 prescribed
    other = Redundancy(BasePosition(), JointAngles((2,)))
    b = _pose(robot, task, other)
    assert len(solves) == 2
    assert not np.array_equal(a.q0, b.q0)


def test_evaluate_uses_the_cached_start_and_gives_the_same_result(cases, solves):
    c = cases["case1"]
    first = evaluate(c.robot, c.task, c.redundancy, c.options)
    second = evaluate(c.robot, c.task, c.redundancy, c.options)
    assert len(solves) == 1
    assert first.m_load == second.m_load
    assert np.array_equal(first.motion.q, second.motion.q)


def test_prepared_arguments_follow_their_objects(cases, solves):
    """`evaluate` remembers its checked inputs per argument objects: a fresh task of each duration (the previous
    one garbage, its id free for reuse) must give its own result, and forgetting the start configurations must
    solve the start again."""
    c = cases["case1"]
    loads = [evaluate(c.robot, dataclasses.replace(c.task, durations=(d,)), c.redundancy, c.options).m_load
             for d in (1.5, 2.0, 3.0, 2.0)]
    assert loads[0] < loads[1] < loads[2] and loads[3] == loads[1]  # slower is lighter on the motors
    assert len(solves) == 1  # durations do not move the start
    evaluate(c.robot, c.task, c.redundancy, c.options)
    clear_start_cache()
    evaluate(c.robot, c.task, c.redundancy, c.options)
    assert len(solves) == 2


ROOT = Path(__file__).resolve().parents[2]


def test_elbow_sets_the_sign_of_theta2_only():
    """docs/config.md: `elbow` fixes θ2's sign; θ3 follows the task (here β3 = 200 deg: θ3 = −20 deg, elbow +1)."""
    from dlcc_sym import ElbowAndToolAngle
    from dlcc_sym.pipeline.start_pose import start_configuration

    robot, _, _ = elbow_tool_case_n3()
    red = Redundancy(ElbowAndToolAngle())
    a, b2, b3 = math.radians(10), math.radians(120), math.radians(200)
    task = Task(waypoints=((0.6, 0.1, a, b2, b3), (0.7, 0.2, a, b2, b3)), durations=(1.0,), grid=5, elbow=1)
    q0 = start_configuration(get_model(structure_of(robot, task, red)), robot.parameter_vector(), task)
    assert q0[4] > 0 and q0[5] == pytest.approx(math.pi - b3) and q0[5] < 0
    assert "θ2..θn" not in (ROOT / "docs" / "config.md").read_text()


def test_the_start_pose_prefers_a_start_inside_the_joints_ranges():
    """The Panda's example without its q0: the first start the seeds find bends joints 2 and 4 outside the URDF's
    ranges (read here by Pinocchio); given the ranges, the solve goes on to one inside that meets the same start task
    vector, the Panda's "ready" pose."""
    pin = pytest.importorskip("pinocchio")
    from conftest import EXAMPLES

    from dlcc_sym.io import config
    from dlcc_sym.pipeline.start_pose import kinematics_at

    case = config.load(EXAMPLES / "panda_on_base.toml")
    task = dataclasses.replace(case.task, q0=None)
    model = get_model(structure_of(case.robot, task, case.redundancy))
    p = case.robot.parameter_vector()
    urdf = pin.buildModelFromUrdf(str(config.urdf_path("dlcc:panda.urdf", None)))
    idx = [urdf.joints[urdf.getJointId(j.name)].idx_q for j in case.robot.urdf.chain.joints]
    lo, hi = urdf.lowerPositionLimit[idx], urdf.upperPositionLimit[idx]

    def inside(q: np.ndarray) -> bool:
        return bool(np.all((q[3:] >= lo) & (q[3:] <= hi)))

    first = start_configuration(model, p, task)
    preferred = start_configuration(model, p, task, ranges=case.robot.ranges())
    assert not inside(first) and inside(preferred)
    miss = kinematics_at(model, preferred, p)["task"].ravel() - task.start_vector()
    assert np.max(np.abs(miss)) < 1e-10
    np.testing.assert_allclose(preferred, case.task.q0, atol=1e-8)
