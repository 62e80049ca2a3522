"""Config files: the schema, `dlcc run` / `dlcc check`, the examples, and bad input that never crashes."""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from conftest import dlcc, write

from dlcc_sym import BasePosition, ElbowAndToolAngle, ParameterError, Redundancy, Task
from dlcc_sym.chain.structure import get_model, structure_of
from dlcc_sym.io import config, constraints
from dlcc_sym.io.expression import parse
from dlcc_sym.io.presets import paper_cases, paper_robot
from dlcc_sym.pipeline.evaluate import evaluate

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
CASE1 = (EXAMPLES / "paper_case1.toml").read_text()
CASE2 = (EXAMPLES / "paper_case2.toml").read_text()
FOOTPRINT = (EXAMPLES / "footprint.toml").read_text()

def readme_rows() -> dict[str, list[str]]:
    """Per example, its examples/README.md row after the description: m_load, limiting, k, t, end effector."""
    import re

    rows = re.findall(r"^\| `(\w+)\.toml` \|[^|]*\|(.*)\|$", (EXAMPLES / "README.md").read_text(), re.M)
    return {stem: [cell.strip() for cell in rest.split("|")] for stem, rest in rows}


def readme_values() -> dict[str, float]:
    """m_load per example as examples/README.md states it (the docs must say what the code computes)."""
    return {stem: float(row[0]) for stem, row in readme_rows().items()}


# ---------------------------------------------------------------- the examples and the paper files
@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.stem)
def test_example_runs(path, tmp_path, capsys):
    rc, out, err = dlcc("run", str(path), "--out", str(tmp_path), "--no-plots", capsys=capsys)
    assert rc == 0, err
    assert "m_load [kg]" in out and err == ""
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["config"] == str(path)
    (case,) = doc["cases"]
    assert case["status"] == "ok"
    assert 0 < case["m_load_kg"] < 1e6
    assert case["m_load_kg"] == pytest.approx(readme_values()[path.stem], abs=5e-4)  # README states this run
    lim = case["limiting"]  # and where it is decided, as its other columns say
    shown = [lim["joint_name"], str(lim["k"]), f"{lim['t']:.3f}",
             "(" + ", ".join(f"{v + 0.0:.3f}".replace("-0.000", "0.000") for v in lim["ee"]) + ")"]
    assert shown == readme_rows()[path.stem][1:]


def test_every_example_listed_in_readme():
    assert set(readme_values()) == {p.stem for p in EXAMPLES.glob("*.toml")}


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_paper_configs_are_the_presets(name):
    """The shipped file (package data, what `dlcc paper` reads) and its copy among the examples (for users to
    start from) are the same bytes, and hold what the paper prints (NOTES.md): the task vectors and the grid."""
    shipped = config.load(config.DATA_DIR / f"paper_{name}.toml")
    assert (config.DATA_DIR / f"paper_{name}.toml").read_bytes() == (EXAMPLES / f"paper_{name}.toml").read_bytes()
    expected_task = {
        "case1": Task(((0.5, 0.0, 0.0, 0.0), (1.5, 0.75, 0.5, 0.75)), (2.0,), "cubic", 40, 0.0, 1),
        "case2": Task(((0.5, 0.0, 0.0, math.radians(120)), (1.5, 0.75, math.radians(60), math.radians(180))),
                      (2.0,), "cubic", 40, 0.0, 1),
    }[name]
    assert shipped.task == expected_task
    assert shipped.redundancy == {"case1": Redundancy(BasePosition()),
                                  "case2": Redundancy(ElbowAndToolAngle())}[name]


def test_dlcc_paper_is_the_evaluator_on_the_shipped_cases(capsys):
    """`dlcc paper --json -` reports what `evaluate` gives for the shipped cases, and its tip-over rows are the same
    cases with the assumed footprint: their m_load never exceeds the motors-only value (one more limit)."""
    rc, out, _ = dlcc("paper", "--json", "-", capsys=capsys)
    assert rc == 0
    paper = {c["name"]: c for c in json.loads(out)["cases"]}
    for c in paper_cases():
        direct = evaluate(c.robot, c.task, c.redundancy, c.options, name=c.name)
        assert paper[c.name]["m_load_kg"] == direct.m_load
        assert paper[c.name]["limiting"]["k"] == direct.capacity.limiting.k
        tip = paper[f"{c.name}_tipover"]
        assert tip["limiting"]["limit"] == "tipover" and 0 < tip["m_load_kg"] < direct.m_load


def test_run_default_out_dir_and_figures(tmp_path, capsys):
    path = write(tmp_path, CASE1, "mine.toml")
    rc, out, err = dlcc("run", str(path), capsys=capsys)
    assert rc == 0, err
    out_dir = tmp_path / "mine_out"
    assert (out_dir / "results.json").exists()
    if config_figures_available():
        assert list(out_dir.glob("*.png"))
    assert str(out_dir / "results.json") in out


def config_figures_available() -> bool:
    from dlcc_sym.cli.run import case_figures_or_none

    return case_figures_or_none() is not None


def test_check_reports_the_start(capsys):
    rc, out, err = dlcc("check", str(EXAMPLES / "paper_case2.toml"), capsys=capsys)
    assert rc == 0, err
    assert "ok" in out.splitlines()[0]
    assert "x_f = -0.25 m, y_f = 0.433 m" in out  # NOTES.md: F starts at (-0.25, 0.433) m in Case 2


def test_too_fast_is_a_result_not_an_error(tmp_path, capsys):
    path = write(tmp_path, CASE1.replace("duration = 2.0 ", "duration = 0.4 "))
    rc, out, err = dlcc("run", str(path), "--json", "-", capsys=capsys)
    assert rc == 0 and err == ""
    (case,) = json.loads(out)["cases"]
    assert case["m_load_kg"] == 0.0
    assert case["status"].startswith("unrealizable")
    assert case["unrealizable"] and case["limiting"]["k"] >= 1  # the reason and the place


# ---------------------------------------------------------------- equivalent spellings
def _case(text: str) -> config.Case:
    import tomllib

    return config.from_dict(tomllib.loads(text))


def test_spellings_that_mean_the_same():
    base = _case(CASE2)
    explicit = CASE2.replace(
        "uniform = true                        # com = length/2, inertia = mass * length^2 / 12\n", "").replace(
        "{ length = 0.5, mass = 5.0 },     # m, kg\n    { length = 0.5, mass = 5.0 },",
        f"{{ length = 0.5, mass = 5.0, com = 0.25, inertia = {5.0 * 0.25 / 12!r} }},\n"
        f"    {{ length = 0.5, mass = 5.0, uniform = true }},")
    assert _case(explicit).robot == base.robot
    radians = CASE2.replace("alpha_deg = 0.0, beta_deg = 120.0", f"alpha = 0.0, beta = {math.radians(120)!r}")
    assert _case(radians).task == base.task
    per_joint = CASE2.replace('arm = { stall_torque = 63.22, no_load_speed = 3.5 }',
                              'default = { stall_torque = 63.22, no_load_speed = 3.5 }\n'
                              'joint2 = { stall_torque = 63.22, no_load_speed = 3.5 }')
    assert _case(per_joint).robot == base.robot
    stamps = CASE2.replace("duration = 2.0 ", "").replace("{ x_e = 0.5,", "{ t = 0, x_e = 0.5,").replace(
        "{ x_e = 1.5,", "{ t = 2.0, x_e = 1.5,")
    assert _case(stamps).task == base.task
    string_family = CASE2.replace('[redundancy]\nfamily = "elbow_and_tool_angle"', "").replace(
        'title = "Case 2', 'redundancy = "elbow_and_tool_angle"\ntitle = "Case 2')
    assert _case(string_family).redundancy == base.redundancy


def test_equal_custom_configs_share_one_model():
    a, b = (config.load(EXAMPLES / "custom_constraint.toml") for _ in range(2))
    assert a == b
    assert get_model(structure_of(a.robot, a.task, a.redundancy)) is get_model(structure_of(b.robot, b.task,
                                                                                           b.redundancy))


def test_motor_precedence():
    text = CASE1.replace("wheels = {", 'joint2 = { stall_torque = 10.0, no_load_speed = 2.0 }\nwheels = {')
    robot = _case(text).robot
    assert [m.stall_torque for m in robot.arm_motors] == [63.22, 10.0]
    text = CASE1.replace('arm = { stall_torque = 63.22, no_load_speed = 3.5 }',
                         'arm = [{ stall_torque = 1.0, no_load_speed = 2.0 }, { stall_torque = 3.0, '
                         'no_load_speed = 4.0 }]')
    assert [m.stall_torque for m in _case(text).robot.arm_motors] == [1.0, 3.0]


def test_durations_split_equally_and_per_segment():
    three = CASE2.replace(
        "    { x_e = 1.5, y_e = 0.75, alpha_deg = 60.0, beta_deg = 180.0 },",
        "    { x_e = 1.0, y_e = 0.5, alpha_deg = 30.0, beta_deg = 150.0 },\n"
        "    { x_e = 1.5, y_e = 0.75, alpha_deg = 60.0, beta_deg = 170.0 },")
    assert _case(three).task.durations == (1.0, 1.0)
    assert _case(three.replace("duration = 2.0 ", "durations = [0.5, 1.5] ")).task.durations == (0.5, 1.5)


# ---------------------------------------------------------------- bad configs
CUSTOM_G = ('[[redundancy]]\nlabel = "x_g"\nexpression = "{x}"\n[[redundancy]]\nlabel = "y_g"\n'
            'expression = "y_f - l0*sin(theta0)"')
R1 = '[redundancy]\nfamily = "base_position"'

BAD = [
    # (id, base text, old, new, command, message fragment: the line is "dlcc: error: <fragment>...")
    ("missing key", CASE1, "l0 = 0.40", "", "check", "base.l0: missing"),
    ("unknown key", CASE1, "l0 = 0.40", "lo = 0.40", "check", "base.lo: unknown key; known keys:"),
    ("did you mean", CASE1, "{ length = 0.5, mass = 5.0 },", "{ length = 0.5, mas = 5.0 },", "check",
     "arm.links[0].mas: unknown key; did you mean 'mass'?"),
    ("top-level key in a table", CASE1, '[options]\ncounted = "arm"', '[options]\ncounted = "arm"\nname = "x"',
     "check", "options.name: unknown key"),
    ("wrong type", CASE1, "mass = 50.0", 'mass = "heavy"', "check", "base.mass: must be a number (kg), got a string"),
    ("negative", CASE1, "wheel_radius = 0.10", "wheel_radius = -0.1", "check",
     "base.wheel_radius: must be positive (m), got -0.1"),
    ("negative mass", CASE1, "{ length = 0.5, mass = 5.0 },", "{ length = 0.5, mass = -5.0 },", "check",
     "arm.links[0].mass: must be zero or positive (kg), got -5"),
    ("nan", CASE1, "inertia = 2.0", "inertia = nan", "check", "base.inertia: must be finite, got nan"),
    ("inf", CASE1, "x_e = 1.5", "x_e = inf", "check", "trajectory.waypoints[1].x_e: must be finite, got inf"),
    ("zero duration", CASE1, "duration = 2.0", "duration = 0", "check",
     "trajectory.duration: must be positive (s), got 0"),
    ("no timing", CASE1, "duration = 2.0", "", "check", "trajectory.duration: missing; give duration"),
    ("timing twice", CASE1, "duration = 2.0", "duration = 2.0\ndurations = [2.0]", "check",
     "trajectory.durations: the timing is given twice"),
    ("durations count", CASE1, "duration = 2.0", "durations = [1.0, 1.0]", "check",
     "trajectory.durations: 2 values for 1 segment"),
    ("non-monotone times", CASE1.replace("duration = 2.0 ", ""), "{ x_e = 0.5,", "{ t = 0.0, x_e = 0.5,",
     "check", "trajectory.waypoints[1].t: missing"),
    ("grid of 0 points", CASE1, "grid = 40", "grid = 0", "check", "trajectory.grid: must be at least 2 points, got 0"),
    ("grid of 1 point", CASE1, "grid = 40", "grid = 1", "run",
     "trajectory.grid: must be at least 2 points, got 1: one point checks t = 0 only"),
    ("grid not an integer", CASE1, "grid = 40", "grid = 40.5", "check", "trajectory.grid: must be an integer"),
    ("bad time law", CASE1, 'time_law = "cubic"', 'time_law = "cubc"', "check",
     "trajectory.time_law: 'cubc' is not one of linear, cubic, quintic, trapezoid, spline, samples; did you mean "
     "'cubic'?"),
    ("law without a spline", CASE1, 'time_law = "cubic"', 'time_law = "cubic"\nlaw = [0, 0.5, 1]', "check",
     'trajectory.law: only with time_law = "spline" (B-spline coefficients) or "samples"'),
    ("spline without its law", CASE1, 'time_law = "cubic"', 'time_law = "spline"', "check",
     "trajectory.law: missing; give the B-spline coefficients of s(t/T)"),
    ("spline going back", CASE1, 'time_law = "cubic"', 'time_law = "spline"\nlaw = [0, 0, 0.7, 0.1, 1, 1]', "check",
     "trajectory.law: the time law must not go back along the path (ds/dt >= 0), but it falls at t/T = "),
    ("spline ends", CASE1, 'time_law = "cubic"', 'time_law = "spline"\nlaw = [0, 0.2, 0.7, 0.9]', "check",
     "trajectory.law: a time law goes from s = 0 to s = 1"),
    ("law of words", CASE1, 'time_law = "cubic"', 'time_law = "samples"\nlaw = [0, "half", 1]', "check",
     "trajectory.law[1]: must be a number"),
    ("bad family", CASE1, 'family = "base_position"', 'family = "base_postion"', "check",
     "redundancy.family: 'base_postion' is not one of"),
    ("too few redundancy variables", CASE1, 'family = "base_position"', 'family = "tool_angle"', "check",
     "redundancy: redundancy 'tool_angle' gives 1 task variables but a 2-link arm"),
    ("same variable twice", CASE2, '[redundancy]\nfamily = "elbow_and_tool_angle"',
     '[[redundancy]]\nfamily = "tool_angle"\n[[redundancy]]\nfamily = "tool_angle"',
     "check", "redundancy[1]: the task variable 'alpha' is already"),
    ("deg on a length", CASE1, "x_f = 0.0, y_f = 0.0", "x_f_deg = 0.0, y_f = 0.0", "check",
     "trajectory.waypoints[0].x_f_deg: x_f is a length, not an angle"),
    ("missing waypoint value", CASE2, "alpha_deg = 0.0, ", "", "check",
     "trajectory.waypoints[0].alpha: missing; give alpha in rad or alpha_deg in degrees"),
    ("angle twice", CASE2, "alpha_deg = 0.0, ", "alpha_deg = 0.0, alpha = 0.0, ", "check",
     "trajectory.waypoints[0].alpha_deg: trajectory.waypoints[0].alpha is given too"),
    ("com beyond the link", CASE1, "{ length = 0.5, mass = 5.0 },",
     "{ length = 0.5, mass = 5.0, uniform = false, com = 0.6, inertia = 0.1 },", "check",
     "arm.links[0].com: 0.6 m lies beyond the link (length 0.5 m)"),
    ("com of a uniform link", CASE1, "{ length = 0.5, mass = 5.0 },", "{ length = 0.5, mass = 5.0, com = 0.2 },",
     "check", "arm.links[0].com: given for a uniform link"),
    ("no links", CASE1,
     "links = [\n    { length = 0.5, mass = 5.0 },     # m, kg\n    { length = 0.5, mass = 5.0 },\n]", "links = []",
     "check", "arm.links: the arm needs at least one link"),
    ("motor missing", CASE1, "wheels = { stall_torque = 30.0, no_load_speed = 25.0 }", "", "check",
     "motors.wheel_right: missing; give motors.wheel_right, motors.wheels or motors.default"),
    ("motor of a joint that does not exist", CASE1, "wheels = {",
     "joint3 = { stall_torque = 1, no_load_speed = 1 }\nwheels = {", "check",
     "motors.joint3: unknown key; did you mean 'joint2'?"),
    ("motor zero speed", CASE1, "no_load_speed = 25.0", "no_load_speed = 0", "check",
     "motors.wheels.no_load_speed: must be positive (rad/s), got 0"),
    ("unreachable end", CASE1, "x_e = 1.5, y_e = 0.75", "x_e = 2.5, y_e = 0.75", "check",
     "trajectory.waypoints[1]: unreachable: the end effector is 2 m from F but the arm reaches 1 m (1 m too far)"),
    ("unreachable start", CASE1, "x_e = 0.5, y_e = 0.0,", "x_e = 1.7, y_e = 0.0,", "check",
     "trajectory.waypoints[0]: unreachable: the end effector is 1.7 m from F but the arm reaches 1 m (0.7 m too"),
    ("unreachable custom waypoint", (EXAMPLES / "custom_constraint.toml").read_text(),
     "y_e = 0.75, reach = 0.8", "y_e = 0.75, reach = 1.2", "run",
     "trajectory.waypoints[1]: unreachable: the closest configuration found misses reach by 0.2"),
    ("singular start", CASE1, "x_e = 0.5, y_e = 0.0,", "x_e = 1.0, y_e = 0.0,", "run",
     "trajectory.waypoints[0]: the start configuration is singular"),
    ("inconsistent q0", CASE1, "heading0_deg = 0.0",
     "q0 = { x_f = 0.0, y_f = 0.0, theta0 = 0.0, theta1 = 0.0, theta2_deg = 120.0 }", "check",
     "trajectory.q0: q0 is inconsistent with the start task vector: y_e is off by 0.433"),
    ("elbow", CASE1, "elbow = 1", "elbow = 2", "check", "trajectory.elbow: must be +1 or -1, got 2"),
    ("one waypoint", CASE1, "    { x_e = 1.5, y_e = 0.75, x_f = 0.5, y_f = 0.75 },\n", "", "check",
     "trajectory.waypoints: give at least two waypoints"),
    ("counted", CASE1, 'counted = "arm"', 'counted = "arm+legs"', "check",
     "options.counted: counted must join some of arm, wheels, tipover, traction with '+'"),
    ("counted tipover", CASE1, 'counted = "arm"', 'counted = "arm+tipover"', "check",
     "options.counted: counted: 'tipover' needs the base's support polygon"),
    ("support points", CASE1, "half_track = 0.25", "half_track = 0.25\n[base.support]\npoints = [[0, -0.25], [0, 0.25]]"
     "\nh_base = 0.2\nh_arm = 0.5", "check", "base.support.points: the support polygon needs at least 3"),
    ("support key", CASE1, "half_track = 0.25", "half_track = 0.25\n[base.support]\npoints = [[0, -0.25], [0, 0.25], "
     "[0.5, 0]]\nh_base = 0.2\nharm = 0.5", "check", "base.support.harm: unknown key; did you mean 'h_arm'?"),
    ("support point", CASE1, "half_track = 0.25", "half_track = 0.25\n[base.support]\npoints = [[0, -0.25], [0, 0.25], "
     "[0.5]]\nh_base = 0.2\nh_arm = 0.5", "check", "base.support.points[2]: give [x, y] in m"),
    ("support traction", CASE1, "half_track = 0.25", "half_track = 0.25\n[base.support]\npoints = [[0, -0.3], "
     "[0, 0.3], [0.5, 0]]\nh_base = 0.2\nh_arm = 0.5\nmu = 0.6", "check",
     "base.support.points: traction (mu) needs the drive wheels among the contact points, at (0, -0.25) m"),
    ("support point twice", FOOTPRINT, "[0.0, 0.22], [0.45", "[0.0, 0.22], [0.0, 0.22], [0.45", "run",
     "base.support.points[2]: (0, 0.22) m repeats points[1]; list each contact point once"),
    ("support point twice, apart by rounding", FOOTPRINT, "[0.45, -0.18]]", "[0.45, -0.18], [0.4500000000001, -0.18]]",
     "run", "base.support.points[4]: (0.45, -0.18) m repeats points[3]"),
    ("stiffness per point", FOOTPRINT, "mu = 0.8 ", "mu = 0.8\nstiffness = [1.0, 2.0, 1.0] ", "run",
     "base.support.stiffness: 3 values for 4 contact points; give one per point, in the order of support.points"),
    ("stiffness positive", FOOTPRINT, "mu = 0.8 ", "mu = 0.8\nstiffness = [1.0, 2.0, 0.0, 1.0] ", "run",
     "base.support.stiffness[2]: must be positive (N/m), got 0"),
    ("stiffness without mu", FOOTPRINT, "mu = 0.8 ", "stiffness = [1.0, 2.0, 1.0, 1.0] ", "run",
     "base.support.stiffness: only the traction limit's normal loads use it; give base.support.mu too"),
    ("margin beyond the polygon", FOOTPRINT, "margin = 0.02 ", "margin = 0.3 ", "run",
     "base.support.margin: 0.3 m leaves no point that far inside every edge of the support polygon (the robot would "
     "always tip over); the largest margin that fits is below 0.2013 m"),
    ("trial load", CASE1, 'counted = "arm"', "trial_load = 0", "check",
     "options.trial_load: must be positive (kg), got 0"),
    ("expression typo", CASE1, R1, CUSTOM_G.format(x="x_f - l0*cos(thta0)"), "check",
     "redundancy[0].expression: unknown name 'thta0' (did you mean 'theta0'?)"),
    ("expression is not Python", CASE1, R1, CUSTOM_G.format(x="__import__('os').getcwd()"), "check",
     "redundancy[0].expression: unknown function '__import__('os').getcwd'"),
    ("expression syntax", CASE1, R1, CUSTOM_G.format(x="x_f - * l0"), "check",
     "redundancy[0].expression: cannot parse 'x_f - * l0'"),
    ("expression of lengths only", CASE1, R1, CUSTOM_G.format(x="l0 + l1"), "check",
     "redundancy[0].expression: 'l0 + l1' does not depend on the configuration"),
    ("TOML syntax", CASE1, "grid = 40", "grid = = 40", "check", "case.toml: not valid TOML: Invalid value"),
]


@pytest.mark.parametrize(("base", "old", "new", "command", "message"), [b[1:] for b in BAD],
                         ids=[b[0] for b in BAD])
def test_bad_config(base, old, new, command, message, tmp_path, capsys):
    assert old in base
    path = write(tmp_path, base.replace(old, new, 1))
    rc, out, err = dlcc(command, str(path), capsys=capsys)
    assert rc == 2
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("dlcc: error: "), err
    if message.startswith("case.toml"):
        message = f"{path}{message[len('case.toml'):]}"
    assert lines[0][len("dlcc: error: "):].startswith(message), lines[0]


def test_missing_file(tmp_path, capsys):
    rc, _, err = dlcc("run", str(tmp_path / "nope.toml"), capsys=capsys)
    assert rc == 2
    assert err.strip() == f"dlcc: error: {tmp_path / 'nope.toml'}: no such file"


def test_not_a_table(capsys, tmp_path):
    path = write(tmp_path, CASE1.replace("[base]", "base = 3\n[base_]"))
    rc, _, err = dlcc("check", str(path), capsys=capsys)
    assert rc == 2 and err.startswith("dlcc: error: ")


# ---------------------------------------------------------------- random valid configs
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"


def to_toml(doc: dict) -> str:
    """A tiny TOML writer for the random configs: scalars and inline values first, then one [table] each."""
    top = [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    tables = [f"[{k}]\n" + "\n".join(f"{kk} = {_toml_value(vv)}" for kk, vv in v.items())
              for k, v in doc.items() if isinstance(v, dict)]
    return "\n".join(top) + "\n\n" + "\n\n".join(tables) + "\n"


def _forward(q: np.ndarray, lengths: list[float], l0: float) -> dict[str, float]:
    """Task quantities of configuration q = (x_f, y_f, theta0, theta1..theta_n), by hand."""
    phi = q[2] + np.cumsum(q[3:])
    tip = q[:2] + np.array([sum(ln * np.cos(p) for ln, p in zip(lengths, phi, strict=True)),
                            sum(ln * np.sin(p) for ln, p in zip(lengths, phi, strict=True))])
    out = {"x_e": tip[0], "y_e": tip[1], "x_f": q[0], "y_f": q[1], "alpha": phi[-1],
           "x_g": q[0] - l0 * np.cos(q[2]), "y_g": q[1] - l0 * np.sin(q[2])}
    out.update({f"theta{i}": q[2 + i] for i in range(len(lengths) + 1)})
    out["beta"] = math.pi - q[4] if len(lengths) == 2 else math.nan
    out.update({f"beta{i}": math.pi - q[2 + i] for i in range(2, len(lengths) + 1)})
    return out


def random_config(rng: np.random.Generator) -> dict:
    n = int(rng.integers(1, 5))
    lengths = [float(rng.uniform(0.2, 0.6)) for _ in range(n)]
    links = []
    for length in lengths:
        link = {"length": length, "mass": float(rng.uniform(0.5, 6))}
        if rng.random() < 0.5:
            link["uniform"] = True
        else:
            link.update(com=float(rng.uniform(0, 1) * length), inertia=float(rng.uniform(0, 0.2)))
        links.append(link)
    l0 = float(rng.uniform(0.1, 0.5))
    choices = {1: [["tool_angle"], [{"family": "joint_angles", "joints": [1]}]],
               2: [["base_position"], ["elbow_and_tool_angle"], [{"family": "joint_angles", "joints": [2, 1]}],
                   [{"label": "x_g", "expression": "x_f - l0*cos(theta0)"},
                    {"label": "y_g", "expression": "y_f - l0*sin(theta0)"}]],
               3: [["base_position", "tool_angle"], ["elbow_and_tool_angle"]],
               4: [["base_position", {"family": "joint_angles", "joints": [3, 4]}], ["elbow_and_tool_angle"]]}
    redundancy = choices[n][int(rng.integers(len(choices[n])))]
    labels = ("x_e", "y_e") + constraints.read_redundancy(redundancy, n).labels(n)
    q = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi, 1),
                        rng.uniform(-2.5, 2.5, 1), rng.choice([-1, 1]) * rng.uniform(0.3, 2.5, n - 1)])
    trajectory = {"time_law": str(rng.choice(["cubic", "quintic", "trapezoid", "linear"])),
                  "grid": int(rng.integers(1, 30)), "heading0": float(q[2]),
                  "elbow": int(np.sign(q[4])) if n > 1 else 1}
    waypoints = []
    for k in range(int(rng.integers(2, 5))):
        if k:  # the next waypoint from a nearby configuration: reachable by construction
            q = q + rng.uniform(-0.3, 0.3, n + 3)
        values = _forward(q, lengths, l0)
        waypoints.append({label: float(values[label]) for label in labels})
    if rng.random() < 0.5:
        trajectory["duration"] = float(rng.uniform(1, 6))
    else:
        trajectory["durations"] = [float(rng.uniform(0.5, 3)) for _ in waypoints[1:]]
    trajectory["waypoints"] = waypoints
    motor = {"stall_torque": float(rng.uniform(20, 150)), "no_load_speed": float(rng.uniform(2, 8))}
    return {
        "name": "random",
        "redundancy": redundancy,
        "arm": {"links": links, "ee_mass": float(rng.uniform(0, 2))},
        "base": {"l0": l0, "mass": float(rng.uniform(10, 80)), "inertia": float(rng.uniform(0.2, 4)),
                 "wheel_radius": float(rng.uniform(0.05, 0.2)), "half_track": float(rng.uniform(0.1, 0.4))},
        "motors": {"default": motor, "wheels": {"stall_torque": 30.0, "no_load_speed": 25.0}},
        "trajectory": trajectory,
        "options": {"counted": str(rng.choice(["arm", "arm+wheels"]))},
    }


def test_random_valid_configs_never_nan_or_traceback(tmp_path, capsys, monkeypatch):
    # every random config is a new model structure; on CasADi's VM rather than compiling a C library for each
    monkeypatch.setenv("DLCC_BACKEND", "vm")
    rng = np.random.default_rng(20030901)
    ran = 0
    for i in range(16):
        doc = random_config(rng)
        path = write(tmp_path, to_toml(doc), f"random{i}.toml")
        rc, out, err = dlcc("run", str(path), "--json", "-", capsys=capsys)
        assert "Traceback" not in err
        if rc == 2:  # a clean one-line refusal (e.g. a singular start); the config itself was well-formed
            assert err.startswith("dlcc: error: trajectory.") and len(err.strip().splitlines()) == 1, err
            continue
        assert rc == 0, err
        (case,) = json.loads(out)["cases"]
        assert isinstance(case["m_load_kg"], float | str) and case["m_load_kg"] != "nan"
        assert not (isinstance(case["m_load_kg"], float) and math.isnan(case["m_load_kg"]))
        assert "nan" not in json.dumps(case["allowable_load_kg"]).lower()
        ran += 1
    print(f"{ran} of 16 random configs evaluated")
    assert ran >= 10


# ---------------------------------------------------------------- the expression parser
def test_expression_values():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    env = {"x": x, "y": y}
    f = ca.Function("f", [x, y], [parse("atan2(y, x) + x^2*3 - -y**2/2 + hypot(x, y) - pi + sqrt(abs(x))", "xy")
                                  .build(env)])
    xv, yv = 0.7, -0.4
    expect = math.atan2(yv, xv) + 3 * xv**2 + yv**2 / 2 + math.hypot(xv, yv) - math.pi + math.sqrt(abs(xv))
    assert float(f(xv, yv)) == pytest.approx(expect, rel=1e-14)
    assert float(ca.Function("g", [x], [parse("2^3^2", "x").build(env)])(0)) == 512  # ^ is right-associative


@pytest.mark.parametrize("text", ["__import__('os')", "x.real", "x if x else 1", "[x]", "x == 1", "lambda: 1",
                                  "'a'", "x; y", "open('f')", "sin(x=1)", "(x, y)", "x @ y", "x // y", "1e999",
                                  "True", "sin", "(" * 300 + "x" + ")" * 300, ""])
def test_expression_rejects(text):
    with pytest.raises(ParameterError):
        parse(text, ["x", "y"])


# ---------------------------------------------------------------- several segments
def test_interior_waypoints_rest_except_with_linear():
    """Model.reference_expr applies the time law per segment: zero velocity at interior waypoints (not linear)."""
    red = Redundancy(BasePosition())
    w = np.array([[0.5, 0.0, 0.0, 0.0], [1.0, 0.2, 0.3, 0.1], [1.2, 0.6, 0.5, 0.5]]).T
    d = np.array([1.0, 1.5])
    for law in ("cubic", "quintic", "trapezoid", "linear"):
        task = Task(tuple(map(tuple, w.T)), tuple(d), time_law=law)
        ref = get_model(structure_of(paper_robot(), task, red)).reference
        for t in (1.0 - 1e-9, 1.0, 1.0 + 1e-9):
            xd = np.asarray(ref(t, w, d)[1]).ravel()
            if law == "linear":
                # the rate of the segment the instant belongs to: the first before t = 1, the second from t = 1 on
                seg = 0 if t < 1.0 else 1
                assert np.allclose(xd, (w[:, seg + 1] - w[:, seg]) / d[seg], atol=1e-12)
            else:
                assert np.max(np.abs(xd)) < 1e-6


def test_a_spline_law_runs_and_comes_back_from_results_json(tmp_path, capsys, monkeypatch):
    """samples of the cubic law at 5 instants: the spline through them from rest to rest is the cubic itself (a
    cubic interpolates a cubic exactly), so the capacity is the cubic law's; results.json records the spline,
    and from_result rebuilds it."""
    from dlcc_sym.io.report import from_result

    monkeypatch.setenv("DLCC_BACKEND", "vm")
    tau = np.linspace(0, 1, 5)
    samples = ", ".join(repr(float(v)) for v in 3 * tau**2 - 2 * tau**3)
    text = CASE1.replace('time_law = "cubic"', f'time_law = "samples"\nlaw = [{samples}]').replace("grid = 40",
                                                                                                  "grid = 8")
    rc, _, err = dlcc("run", str(write(tmp_path, text)), "--out", str(tmp_path / "out"), "--no-plots",
                      capsys=capsys)
    assert rc == 0, err
    (entry,) = json.loads((tmp_path / "out" / "results.json").read_text())["cases"]
    task = entry["assumptions"]["task"]
    assert task["time_law"] == "spline" and len(task["law"]) == 7
    cubic = config.run(config.from_dict(tomllib.loads(CASE1.replace("grid = 40", "grid = 8"))))
    assert entry["m_load_kg"] == pytest.approx(cubic.m_load, rel=1e-8)
    again = from_result(entry)
    assert again.task.law == tuple(task["law"])
    assert config.run(again).m_load == pytest.approx(entry["m_load_kg"], rel=1e-12)


def test_continuous_torque_keys(tmp_path):
    """motors.arm / wheels / jointK continuous_torque (the most specific wins) and motors.dwell reach the robot; a
    URDF arm's `arm` table with only continuous_torque keeps the URDF's peaks; bad values name their key."""
    motors = ("[motors]\narm = { stall_torque = 63.22, no_load_speed = 3.5 }",
              "[motors]\narm = { stall_torque = 63.22, no_load_speed = 3.5, continuous_torque = [20.0, 25.0] }\n"
              "joint2 = { stall_torque = 63.22, no_load_speed = 3.5, continuous_torque = 30.0 }\n"
              "dwell = [0.5, 1.5]")
    case = config.load(write(tmp_path, CASE1.replace(*motors)))
    assert case.robot.continuous_torque == (20.0, 30.0, None, None) and case.robot.dwell == (0.5, 1.5)
    assert case.robot.arm_motors == paper_robot().arm_motors
    assert config.load(write(tmp_path, CASE1)).robot.continuous_torque is None
    wheels = ("wheels = { stall_torque = 30.0, no_load_speed = 25.0 }",
              "wheels = { stall_torque = 30.0, no_load_speed = 25.0, continuous_torque = 12.0 }")
    assert config.load(write(tmp_path, CASE1.replace(*wheels))).robot.continuous_torque == (None, None, 12.0, 12.0)
    tiago = (EXAMPLES / "tiago.toml").read_text()
    peaks = config.load(EXAMPLES / "tiago.toml").robot
    text = tiago.replace('arm = "urdf"', "arm = { continuous_torque = 10.0 }")
    robot = config.load(write(tmp_path, text)).robot
    assert robot.arm_motors == peaks.arm_motors and robot.continuous_torque == (10.0,) * 7 + (None, None)
    for bad, key in ((motors[1].replace("[20.0, 25.0]", "[20.0]"), "motors.arm.continuous_torque"),
                     (motors[1].replace("30.0 }", "-1.0 }"), "motors.joint2.continuous_torque"),
                     (motors[1].replace("[0.5, 1.5]", "[0.5]"), "motors.dwell"),
                     (motors[1].replace("[0.5, 1.5]", "[0.5, -1.0]"), "motors.dwell[1]"),
                     ("[motors]\narm = { stall_torque = 63.22, no_load_speed = 3.5 }\ndwell = [1.0, 1.0]",
                      "motors.dwell")):
        with pytest.raises(config.ConfigError, match="^" + re.escape(key)):
            config.load(write(tmp_path, CASE1.replace(motors[0], bad)))
