"""A fixed end pose (`optim.end_pose`): its singularity judged over what it leaves free, the heading."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import three_link_case

from dlcc_sym import Task, evaluate


def test_fixed_end_singularity_is_judged_over_the_free_heading(cases):
    """What a fixed end leaves free is the heading. Where the family's task vector does not see the base turn
    about F (base_position, elbow_and_tool_angle), J_a's ratio is the same at every heading of the end pose (the
    proof in optim.end_pose): Case 1's straight arm is singular whatever the heading, and is reported. Where the
    task vector does see it (θ1 measured from the base), the ratio moves with the heading: a straight line that
    ends singular is then not reported as hopeless."""
    from dlcc_sym import BasePosition, JointAngles, Redundancy
    from dlcc_sym.chain.structure import get_model, structure_of
    from optim.end_pose import singular_end, turn_direction, turn_invariant

    for name in ("case1", "case2"):
        c = cases[name]
        task = dataclasses.replace(c.task, include_end=True)
        model = get_model(structure_of(c.robot, task, c.redundancy))
        p = c.robot.parameter_vector()
        end = evaluate(c.robot, task, c.redundancy).motion.q[-1]
        x_end = np.asarray(task.waypoints[-1])
        assert turn_invariant(model, p)
        base = model.kinematics(end, p)
        for s in np.linspace(-math.pi, math.pi, 13):  # the base turned about F, the arm held in place
            turned = model.kinematics(end + s * turn_direction(model.nq), p)
            assert np.allclose(np.asarray(turned[0]), np.asarray(base[0]), atol=1e-12)  # the same end task vector
            assert float(turned[7]) == pytest.approx(float(base[7]), rel=1e-9, abs=1e-15)  # the same J_a ratio
        why = singular_end(model, p, x_end, end, 0.02)
        assert (why is not None) == (name == "case1")

    # 3 links, F and θ1 prescribed; at the end link 1 points away from the tip and links 2–3 come back straight
    # (θ2 = π, θ3 = 0): at that heading the tip is at the full reach of links 2–3 from joint 2, at others it is not
    robot, _, _ = three_link_case()
    red = Redundancy(BasePosition(), JointAngles((1,)))
    probe = Task(waypoints=((0.0,) * 5, (1.0,) * 5), durations=(2.0,))
    model = get_model(structure_of(robot, probe, red))
    p = robot.parameter_vector()
    end = np.array([0.0, 0.0, 0.0, 0.0, math.pi, 0.0])
    x_end = np.asarray(model.kinematics(end, p)[0]).ravel()
    assert not turn_invariant(model, p)
    assert float(model.kinematics(end, p)[7]) < 1e-6
    notes = []
    assert singular_end(model, p, x_end, end, 0.02, notes.append) is None
    assert len(notes) == 1 and "turn the base" in notes[0]
