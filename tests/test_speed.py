"""The fast paths: the start-configuration cache, the compiled capacity reduction, the batch API."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlcc_sym import Link, Redundancy, evaluate, get_model
from dlcc_sym import trajectory as trajectory_module
from dlcc_sym.constraints import BasePosition, JointAngles
from dlcc_sym.evaluate import structure_of
from dlcc_sym.trajectory import clear_start_cache, start_configuration, start_pose


@pytest.fixture
def solves(monkeypatch):
    """Counts the real start-configuration solves behind `start_pose`."""
    calls = []
    real = trajectory_module.start_configuration

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    clear_start_cache()
    monkeypatch.setattr(trajectory_module, "start_configuration", counted)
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


def test_start_pose_recomputes_for_another_redundancy_structure(solves):
    from conftest import three_link_case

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
