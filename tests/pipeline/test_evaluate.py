"""`evaluate` and its `Result` (`pipeline.evaluate`): the compiled result equals the Python assembly, and
`Result.positions` (the mechanism's positions for the figures) the model's kinematics mapped over the grid."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import fields_equal

from dlcc_sym import evaluate


def test_positions_agree_with_the_evaluated_motion_and_are_computed_once(cases):
    """The kinematics mapped over q gives the tip the compiled trajectory reported and F = (x_f, y_f) = q[:, :2];
    the links keep their lengths, G sits l0 behind F along the heading, and the commanded tip is the task's path
    (the motion follows it to the integrator's accuracy). The second read returns the same object."""
    c = cases["case2"]
    r = evaluate(c.robot, c.task, c.redundancy, c.options)
    pos = r.positions
    m, n = r.motion.q.shape[0], c.robot.n
    assert pos.joints.shape == (m, n + 1, 2)
    np.testing.assert_allclose(pos.joints[:, -1], r.motion.tip, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(pos.mount, r.motion.q[:, :2])
    np.testing.assert_array_equal(pos.joints[:, 0], pos.mount)
    for i, link in enumerate(c.robot.links):
        lengths = np.linalg.norm(pos.joints[:, i + 1] - pos.joints[:, i], axis=1)
        np.testing.assert_allclose(lengths, link.length, rtol=1e-12)
    heading = np.stack([np.cos(pos.theta0), np.sin(pos.theta0)], axis=1)
    np.testing.assert_allclose(pos.mount - pos.centre, c.robot.base.l0 * heading, atol=1e-12)
    np.testing.assert_allclose(pos.commanded_tip, r.motion.tip, atol=1e-8)
    start, end = c.task.waypoints[0], c.task.waypoints[-1]
    assert pos.commanded_tip[0].tolist() == [start[0], start[1]]
    assert math.dist(pos.commanded_tip[-1], end[:2]) < math.dist(pos.commanded_tip[0], end[:2])
    assert r.positions is pos
    assert dataclasses.replace(r).positions is not pos  # a new Result computes its own


@pytest.mark.parametrize("which", ["case1", "footprint", "multi_waypoint"])
def test_compiled_result_equals_the_python_assembly(cases, which, monkeypatch, compiled_path):
    """The compiled path (C reduction, lazy tables) gives the Result the VM path assembles in Python, field by
    field and bit for bit: with a support (columns beyond the motors) and with acceleration jumps on the grid."""
    from pathlib import Path

    from dlcc_sym.io import config

    if which in cases:
        c = cases[which]
    else:
        c = config.load(Path(__file__).resolve().parents[2] / "examples" / f"{which}.toml")
    if which == "multi_waypoint":  # t_k = k * 0.05 s: grid points on the interior waypoints 1.5 s and 3 s
        c = dataclasses.replace(c, task=dataclasses.replace(c.task, grid=80))
    fast = evaluate(c.robot, c.task, c.redundancy, c.options, name=c.name)
    monkeypatch.setenv("DLCC_BACKEND", "vm")
    slow = evaluate(c.robot, c.task, c.redundancy, c.options, name=c.name)
    fields_equal(fast, slow)
    if which == "multi_waypoint":
        assert slow.capacity.jump.any()
