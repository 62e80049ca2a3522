"""`dlcc check`: the start configuration as it prints it, and one clear line for what the checks that need the
model refuse (G prescribed, l0 = 0, an overflowing expression, an unreachable waypoint, a start outside a joint's
range)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import dlcc, replaced, write

from dlcc_sym import Custom, Redundancy, Task, TaskError, evaluate
from dlcc_sym.io import config
from dlcc_sym.io.presets import paper_cases
from dlcc_sym.pipeline.evaluate import get_model, structure_of

ROOT = Path(__file__).resolve().parents[2]

EXAMPLES = ROOT / "examples"

CUSTOM = (EXAMPLES / "custom_constraint.toml").read_text()

CASE1 = (EXAMPLES / "paper_case1.toml").read_text()


def test_check_prints_an_exact_zero_start_as_zero(capsys):
    rc, out, _ = dlcc("check", EXAMPLES / "paper_case1.toml", capsys=capsys)
    assert rc == 0
    start = next(line for line in out.splitlines() if "start configuration:" in line)
    assert "x_f = 0 m, y_f = 0 m" in start
    assert not re.search(r"\de-\d", start)  # no 1e-32-style noise
    assert "theta1 = -60 deg, theta2 = 120 deg" in start  # the real values are kept


def test_prescribing_g_is_singular_everywhere_and_says_why(tmp_path, capsys):
    case1 = paper_cases()[0]
    red = Redundancy(Custom(lambda g: g.centre, ("x_g", "y_g")))
    task = Task(waypoints=((0.5, 0.0, -0.4, 0.0), (1.5, 0.75, 0.1, 0.75)), durations=(2.0,))
    # why: at random configurations J_a loses rank (the no-slip row is a combination of G's rows)
    model = get_model(structure_of(case1.robot, task, red))
    p = case1.robot.parameter_vector()
    rng = np.random.default_rng(3)
    for _ in range(5):
        ja = np.asarray(model.kinematics(rng.uniform(-2, 2, model.nq), p)[5])
        assert np.linalg.matrix_rank(ja, tol=1e-9 * np.abs(ja).max()) == model.nq - 1
    with pytest.raises(TaskError, match="singular to rounding.*axle centre G"):
        evaluate(case1.robot, task, red)
    path = write(tmp_path, replaced(CUSTOM, ('label = "reach"', 'label = "xg"'),
                                    ('expression = "hypot(x_e - x_f, y_e - y_f)"', 'expression = "x_g"'),
                                    ("reach = 0.8, alpha_deg = 0", "xg = -0.4, alpha_deg = 0"),
                                    ("reach = 0.8, alpha_deg = 60", "xg = 0.1, alpha_deg = 60"),
                                    ('family = "tool_angle"', 'label = "yg"\nexpression = "y_g"'),
                                    ("alpha_deg = 0 }", "yg = 0.0 }"), ("alpha_deg = 60 }", "yg = 0.75 }")))
    rc, _, err = dlcc("check", path, capsys=capsys)
    assert rc == 2 and "trajectory.waypoints[0]" in err and "dependent" in err and "Prescribing G" in err


def test_l0_zero_says_why_and_the_reason_holds(tmp_path, capsys):
    rc, _, err = dlcc("check", write(tmp_path, CASE1.replace("l0 = 0.40 ", "l0 = 0.0 ")), capsys=capsys)
    assert rc == 2 and err.startswith("dlcc: error: base.l0:") and "singular everywhere" in err
    # the reason: as l0 -> 0 with base_position, J_a becomes singular at any configuration
    rc, _, err = dlcc("check", write(tmp_path, CASE1.replace("l0 = 0.40 ", "l0 = 1e-9 ")), capsys=capsys)
    assert rc == 2 and "singular" in err


def test_an_overflowing_expression_is_reported_at_its_key(tmp_path, capsys):
    path = write(tmp_path, CUSTOM.replace('"hypot(x_e - x_f, y_e - y_f)"', '"x_e ^ 9 ^ 9 ^ 9 ^ 9"'))
    rc, _, err = dlcc("check", path, capsys=capsys)
    assert rc == 2
    assert err.startswith("dlcc: error: redundancy[0].expression: 'x_e ^ 9 ^ 9 ^ 9 ^ 9' is not finite")
    assert "misses" not in err and "by inf" not in err


TWELVE = """
[arm]
uniform = true
links = [{links}]
[base]
l0 = 0.4
mass = 50.0
inertia = 2.0
wheel_radius = 0.1
half_track = 0.25
[motors]
default = {{ stall_torque = 60.0, no_load_speed = 3.5 }}
[[redundancy]]
family = "base_position"
[[redundancy]]
family = "joint_angles"
joints = [3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
[trajectory]
duration = 2.0
waypoints = [{{ {w} }}, {{ {w} }}]
"""


def test_the_first_unreachable_waypoint_is_named_with_misses_in_task_order(tmp_path, capsys):
    # links 3..12 held straight make a rigid 1 m body: the tip cannot come within 0.5 m of F
    w = "x_e = 0.5, y_e = 0.0, x_f = 0.0, y_f = 0.0, " + ", ".join(f"theta{i} = 0.0" for i in range(3, 13))
    text = TWELVE.format(links=", ".join(["{ length = 0.1, mass = 1.0 }"] * 12), w=w)
    rc, _, err = dlcc("check", write(tmp_path, text), capsys=capsys)
    assert rc == 2 and err.startswith("dlcc: error: trajectory.waypoints[0]: unreachable")
    named = re.findall(r"(\w+) by ", err)
    order = ["x_e", "y_e", "x_f", "y_f", *(f"theta{i}" for i in range(3, 13))]
    assert len(named) >= 2 and named == [v for v in order if v in named]


def test_a_start_outside_a_joints_range_is_one_line_naming_the_joint_the_range_and_the_key(tmp_path, capsys):
    # Case 1's start by hand: the tool 0.5 m ahead of F, two 0.5 m links, the elbow branch theta2 > 0:
    # cos theta2 = (0.5² - 0.5² - 0.5²) / (2·0.5·0.5) = -1/2, theta2 = 120 deg, outside [-90, 30] deg
    theta2 = math.degrees(math.acos((0.5**2 - 0.5**2 - 0.5**2) / (2 * 0.5 * 0.5)))
    assert theta2 == pytest.approx(120.0)
    link2 = "{ length = 0.5, mass = 5.0 },     # m, kg\n    { length = 0.5, mass = 5.0 }"
    ranged = replaced(CASE1, (link2, link2[:-2] + ", range_deg = [-90, 30] }"))
    rc, out, err = dlcc("check", write(tmp_path, ranged), capsys=capsys)
    assert rc == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("dlcc: error: trajectory.waypoints[0]: ")
    assert f"joint 2 (theta2) at {theta2:.4g} deg" in err and "[-90, 30] deg" in err
    assert "arm.links[1].range_deg" in err and "trajectory.elbow" in err
    # dlcc run evaluates that start and finds the first point outside the range: the two agree
    result = config.run(config.load(write(tmp_path, ranged)))
    assert result.motion.q[0, 4] == pytest.approx(math.radians(theta2))
    assert any(k == 1 and col == "range_joint2" for k, col, _ in result.capacity.unrealizable)
    # a range that holds the start (its bound at 120 deg included) passes
    for hi in ("130", "120"):
        wide = replaced(CASE1, (link2, link2[:-2] + f", range_deg = [-90, {hi}] }}"))
        assert dlcc("check", write(tmp_path, wide), capsys=capsys)[0] == 0


def test_a_urdf_start_outside_a_joints_range_names_the_joint_and_its_ranges_key(tmp_path, capsys):
    panda = (EXAMPLES / "panda_on_base.toml").read_text()
    rc, out, _ = dlcc("check", EXAMPLES / "panda_on_base.toml", capsys=capsys)
    assert rc == 0 and "theta4 = -135 deg" in out  # inside the URDF's [-3.0718, -0.0698] rad
    locked = "locked = { panda_finger_joint1 = 0.0, panda_finger_joint2 = 0.0 }"
    tight = replaced(panda, (locked, locked + "\nranges = { panda_joint4 = [-2.0, -0.0698] }"))
    rc, _, err = dlcc("check", write(tmp_path, tight), capsys=capsys)
    assert rc == 2 and err.count("\n") == 1
    assert f"joint 4 (panda_joint4) at {math.radians(-135):.4g} rad" in err and "[-2, -0.0698] rad" in err
    assert "arm.ranges.panda_joint4" in err


def test_a_joint_trajectory_that_starts_outside_a_joints_range_names_the_file(tmp_path, capsys):
    motion = config.run(config.load(EXAMPLES / "paper_case1.toml")).motion  # theta2(0) = 120 deg
    names = ["x_f", "y_f", "theta0", "theta1", "theta2"]
    doc = {key: {n: rows[:, i].tolist() for i, n in enumerate(names)}
           for key, rows in (("positions", motion.q), ("velocities", motion.qdot), ("accelerations", motion.qddot))}
    (tmp_path / "motion.json").write_text(json.dumps({"t": motion.t.tolist(), **doc}))
    link2 = "{ length = 0.5, mass = 5.0 },     # m, kg\n    { length = 0.5, mass = 5.0 }"
    head = CASE1[:CASE1.index("[redundancy]")]
    tail = '[trajectory]\nfile = "motion.json"\n\n[options]\ncounted = "arm"\n'
    assert dlcc("check", write(tmp_path, head + tail), capsys=capsys)[0] == 0
    ranged = replaced(head, (link2, link2[:-2] + ", range_deg = [-90, 30] }")) + tail
    rc, _, err = dlcc("check", write(tmp_path, ranged), capsys=capsys)
    assert rc == 2 and err.count("\n") == 1 and err.startswith("dlcc: error: trajectory.file (")
    assert "joint 2 (theta2) at 120 deg" in err and "arm.links[1].range_deg" in err and "first sample" in err
