"""The `dlcc` command line through its real entry point (`dlcc_sym.cli.main`), and what a new user reads: the
messages for bad input, results.json as a record that recomputes its result (the docs' examples:
tests/test_docs.py)."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from conftest import dlcc, elbow_tool_case_n3, write

from dlcc_sym import Custom, Redundancy, Task, TaskError, ToolAngle, cli, evaluate
from dlcc_sym.chain.structure import get_model, structure_of
from dlcc_sym.cli.options import check_out_dir
from dlcc_sym.errors import DlccError, ParameterError
from dlcc_sym.io import config, report
from dlcc_sym.io.presets import paper_cases

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
CUSTOM = (EXAMPLES / "custom_constraint.toml").read_text()
CASE1 = (EXAMPLES / "paper_case1.toml").read_text()


def replaced(text: str, *pairs: tuple[str, str]) -> str:
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new)
    return text


# ---------------------------------------------------------------- --debug
@pytest.mark.parametrize("argv", [("--debug", "run", "{}"), ("run", "--debug", "{}"), ("--debug", "check", "{}"),
                                  ("check", "{}", "--debug")], ids=" ".join)
def test_debug_before_or_after_the_command_shows_the_traceback_and_exits_2(argv, tmp_path, capsys):
    path = write(tmp_path, CASE1.replace("grid = 40", "grid = 0"))
    rc, out, err = dlcc(*(a.format(path) for a in argv), capsys=capsys)
    assert rc == 2
    assert "Traceback" in err and "ConfigError" in err
    assert err.strip().splitlines()[-1].startswith("dlcc: error: trajectory.grid:")


def test_without_debug_a_bad_file_is_one_line(tmp_path, capsys):
    path = write(tmp_path, CASE1.replace("grid = 40", "grid = 0"))
    rc, out, err = dlcc("run", path, capsys=capsys)
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------- codegen --case with a config
def test_codegen_case_with_a_config_is_an_error(tmp_path, capsys):
    out = tmp_path / "c"
    rc, _, err = dlcc("codegen", "--out", out, "--case", "case2", EXAMPLES / "three_link.toml", capsys=capsys)
    assert rc == 2
    assert err.startswith("dlcc: error: --case:") and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_optimize_case_with_a_config_is_an_error(tmp_path, capsys):
    rc, _, err = dlcc("optimize", EXAMPLES / "three_link.toml", "--case", "case1", "--out", tmp_path, capsys=capsys)
    assert rc == 2 and err.startswith("dlcc: error: --case:")


# ---------------------------------------------------------------- output paths checked first
def _bad_outputs(tmp_path: Path) -> dict[str, Path]:
    a_file = tmp_path / "README.md"
    a_file.write_text("not a directory\n")
    return {"file": a_file, "under_a_file": a_file / "sub", "proc": Path("/proc/forbidden")}


@pytest.mark.parametrize("where", ["file", "under_a_file", "proc"])
@pytest.mark.parametrize("command", [("run", EXAMPLES / "paper_case1.toml", "--no-plots"), ("codegen",),
                                     ("paper", "--no-plots"), ("optimize", "-K", "2", "--no-plots"),
                                     ("bench",)], ids=lambda c: c[0])
def test_bad_output_paths_are_refused_before_the_work_naming_out(command, where, tmp_path, capsys, monkeypatch):
    out = _bad_outputs(tmp_path)[where]
    if where == "proc" and not Path("/proc").is_dir():
        pytest.skip("no /proc")
    import optim.report

    def no_work(*args, **kwargs):
        raise AssertionError("the work started before the output path was checked")

    monkeypatch.setattr(config, "run", no_work)
    monkeypatch.setattr(optim.report, "study", no_work)
    monkeypatch.setattr("benchmarks.evaluator.run_in_child", no_work)
    monkeypatch.setattr("benchmarks.evaluator.run", no_work)
    rc, stdout, err = dlcc(*command, "--out", out, capsys=capsys)
    assert rc == 2, err
    assert err.startswith("dlcc: error: --out:") and len(err.strip().splitlines()) == 1
    assert str(out) in err
    assert stdout == ""  # no table printed: nothing was computed


def test_the_output_check_leaves_no_trace(tmp_path):
    out = tmp_path / "a" / "b" / "c"
    assert check_out_dir(out) == out
    assert not (tmp_path / "a").exists()
    existing = tmp_path / "here"
    existing.mkdir()
    check_out_dir(existing)
    assert existing.is_dir() and not any(existing.iterdir())
    with pytest.raises(ParameterError, match="--out"):
        check_out_dir("  ")


# ---------------------------------------------------------------- rounding noise in `dlcc check`
def test_check_prints_an_exact_zero_start_as_zero(capsys):
    rc, out, _ = dlcc("check", EXAMPLES / "paper_case1.toml", capsys=capsys)
    assert rc == 0
    start = next(line for line in out.splitlines() if "start configuration:" in line)
    assert "x_f = 0 m, y_f = 0 m" in start
    assert not re.search(r"\de-\d", start)  # no 1e-32-style noise
    assert "theta1 = -60 deg, theta2 = 120 deg" in start  # the real values are kept


# ---------------------------------------------------------------- help and quiet
@pytest.mark.parametrize("command", ["paper", "run", "check", "codegen", "bench", "optimize"])
def test_every_command_help_has_a_description(command, capsys):
    rc, out, _ = dlcc(command, "--help", capsys=capsys)
    assert rc == 0
    # argparse prints: usage (one or more lines), a blank line, the description, a blank line, the arguments
    blocks = out.split("\n\n")
    assert len(blocks) >= 3
    assert not blocks[1].lstrip().startswith(("positional arguments", "options")), blocks[1]
    assert len(blocks[1].split()) >= 5


@pytest.mark.parametrize("quiet", [False, True])
def test_optimize_quiet_silences_the_note(quiet, tmp_path, capsys, monkeypatch):
    import optim.report

    def stop(*args, **kwargs):
        raise DlccError("stopped before solving")

    monkeypatch.setattr(optim.report, "study", stop)
    # three_link.toml counts the arm only; the optimiser counts arm+wheels and says so unless --quiet
    argv = ["optimize", EXAMPLES / "three_link.toml", "--out", tmp_path] + (["--quiet"] if quiet else [])
    rc, _, err = dlcc(*argv, capsys=capsys)
    assert rc == 2 and "stopped before solving" in err
    assert ("note:" in err) is not quiet


# ---------------------------------------------------------------- the shared options, once
def _shape(action: argparse.Action) -> tuple:
    """What an option's definition fixes but its help and default: how it parses."""
    return (type(action), tuple(action.option_strings), action.nargs, action.const, action.choices, action.metavar,
            action.type)


def test_shared_options_parse_as_cli_options_defines_them_on_every_command():
    """--out, --json, --no-plots, --quiet and --debug are, on every command that takes them, the options
    `cli.options` defines (same action, arguments, choices and type; the help and the default are the command's):
    a command that defined one of them itself, differently, fails here."""
    from dlcc_sym.cli import options

    made = {}
    for add in (lambda p: options.add_out(p, "h"), options.add_json, options.add_no_plots, options.add_quiet,
                options.add_debug):
        reference = argparse.ArgumentParser(add_help=False)
        add(reference)
        made.update({a.option_strings[0]: _shape(a) for a in reference._actions})
    parser = cli.build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    seen = set()
    for name, command in commands.items():
        for action in command._actions:
            for option in set(action.option_strings) & set(made):
                seen.add(option)
                assert _shape(action) == made[option], f"dlcc {name} {option}"
    assert seen == set(made)  # every shared option is used somewhere (the check looks at something)


def test_shared_options_behave_alike_on_every_command():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    for name in ("paper", "run"):
        json_action = next(a for a in sub[name]._actions if a.dest == "json")
        assert json_action.choices == ["-"]
    for name in ("paper", "run", "optimize"):
        plots = next(a for a in sub[name]._actions if a.dest == "no_plots")
        assert plots.default is False and plots.nargs == 0


# ---------------------------------------------------------------- custom constraints
def test_docs_custom_constraint_equals_the_toml_expression():
    """The Python lambda (CasADi) and the config's parsed expression text are two implementations of the same
    constraint: the same m_load, limit and motion."""
    case1 = paper_cases()[0]
    reach = Custom(lambda g: ca.norm_2(g.tip - g.mount), ("reach",))
    task = Task(waypoints=((0.5, 0.0, 0.8, 0.0), (1.5, 0.75, 0.8, math.radians(60))), durations=(2.0,))
    python = evaluate(case1.robot, task, Redundancy(reach, ToolAngle()))
    toml = config.run(config.load(EXAMPLES / "custom_constraint.toml"))
    assert math.isfinite(python.m_load) and python.m_load > 0
    assert python.m_load == pytest.approx(toml.m_load, rel=1e-12)
    np.testing.assert_allclose(python.motion.q, toml.motion.q, atol=1e-12)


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


# ---------------------------------------------------------------- results.json is self-contained
JOINTS = replaced(CUSTOM, ('label = "reach"                                  # a new task variable, in m\n'
                           'expression = "hypot(x_e - x_f, y_e - y_f)"', 'family = "joint_angles"\njoints = [2]'),
                  ("reach = 0.8, alpha_deg = 0", "theta2 = 1.9, alpha_deg = 0"),
                  ("reach = 0.8, alpha_deg = 60", "theta2 = 1.5, alpha_deg = 60"))


@pytest.mark.parametrize("text", [CUSTOM, JOINTS], ids=["custom+tool_angle", "joint_angles+tool_angle"])
def test_results_json_rebuilds_the_case(text, tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    write(work, text.replace("grid = 40", "grid = 20"), "mine.toml")
    monkeypatch.chdir(work)
    rc, _, err = dlcc("run", "mine.toml", "--no-plots", "--out", "res", capsys=capsys)  # a relative path
    assert rc == 0, err
    doc = json.loads((work / "res" / "results.json").read_text())
    assert doc["config"] == str(work / "mine.toml") and Path(doc["config"]).is_absolute()
    entry = doc["cases"][0]
    redundancy = entry["assumptions"]["redundancy"]
    assert redundancy[1] == {"family": "tool_angle"}
    if text is CUSTOM:
        assert redundancy[0] == {"family": "custom", "label": "reach", "expression": "hypot(x_e - x_f, y_e - y_f)",
                                 "angle": False}
    else:
        assert redundancy[0] == {"family": "joint_angles", "joints": [2]}
    (work / "mine.toml").unlink()  # the JSON alone
    again = config.run(report.from_result(entry))
    assert again.m_load == pytest.approx(entry["m_load_kg"], rel=1e-12)
    np.testing.assert_allclose(again.motion.q, np.array(entry["q"]), rtol=0, atol=1e-12)
    assert again.capacity.limiting.joint_name == entry["limiting"]["joint_name"]


def test_results_json_of_a_python_function_constraint_says_it_cannot_be_rebuilt():
    from dlcc_sym.io.report import result_dict

    case1 = paper_cases()[0]
    reach = Custom(lambda g: ca.norm_2(g.tip - g.mount), ("reach",))
    task = Task(waypoints=((0.5, 0.0, 0.8, 0.0), (1.5, 0.75, 0.8, math.radians(60))), durations=(2.0,), grid=10)
    entry = json.loads(json.dumps(result_dict(evaluate(case1.robot, task, Redundancy(reach, ToolAngle())))))
    assert entry["assumptions"]["redundancy"][0]["labels"] == ["reach"]
    with pytest.raises(config.ConfigError, match=r"assumptions.redundancy\[0\].*Python function"):
        report.from_result(entry)


# ---------------------------------------------------------------- docs and messages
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


def test_load_torque_threshold_is_documented_with_its_value():
    from dlcc_sym.limits.limits import LOAD_TORQUE_EPS

    for doc in ("docs/method.md", "docs/design.md"):
        text = (ROOT / doc).read_text()
        assert f"LOAD_TORQUE_EPS` = {LOAD_TORQUE_EPS:g}" in text or f"LOAD_TORQUE_EPS`·T_s = {LOAD_TORQUE_EPS:g}" \
            in text, doc


def test_an_unbounded_result_prints_dashes_not_nan(tmp_path, capsys):
    # a single linear segment: the tip does not accelerate, the load needs no torque anywhere
    path = write(tmp_path, CASE1.replace('time_law = "cubic"', 'time_law = "linear"').replace("grid = 40",
                                                                                             "grid = 10"))
    rc, out, err = dlcc("run", path, "--no-plots", "--out", tmp_path / "o", capsys=capsys)
    assert rc == 0, err
    row = next(line for line in out.splitlines() if line.startswith("case1"))
    assert "nan" not in out
    assert row.split() == ["case1", "inf", "-", "-", "-", "-"]
    doc = json.loads((tmp_path / "o" / "results.json").read_text())["cases"][0]
    assert doc["m_load_kg"] == "inf" and doc["limiting"] is None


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


# ---------------------------------------------------------------- options checked before any work
def test_a_bad_figure_workers_value_is_refused_before_the_evaluation(tmp_path, capsys, monkeypatch):
    """DLCC_FIGURE_WORKERS=abc was refused only after the evaluation and results.json."""
    import dlcc_sym.io.config as cfg

    monkeypatch.setenv("DLCC_FIGURE_WORKERS", "abc")
    monkeypatch.setattr(cfg, "run", lambda case: pytest.fail("evaluated before the environment was checked"))
    for argv in (["run", EXAMPLES / "three_link.toml"], ["paper"]):
        rc, _, err = dlcc(*argv, "--out", tmp_path / "o", capsys=capsys)
        assert rc == 2 and err.startswith("dlcc: error: DLCC_FIGURE_WORKERS='abc': not a whole number"), err
        assert not (tmp_path / "o").exists()

    def stop(case):  # noqa: ANN001, ANN202
        raise DlccError("evaluated")

    monkeypatch.setattr(cfg, "run", stop)
    rc, _, err = dlcc("run", EXAMPLES / "three_link.toml", "--no-plots", "--out", tmp_path / "o", capsys=capsys)
    assert err == "dlcc: error: evaluated\n"  # no figures: the variable does not matter


def test_optimize_box_is_its_own_option_and_the_old_spelling_still_works(capsys):
    """--bound (the coefficients' box) read as the pair of --no-bound (skip the two upper bounds): it is --box now;
    --bound still sets the box, with a note."""
    from dlcc_sym.cli.optimize import _box

    parser = cli.build_parser()
    assert _box(parser.parse_args(["optimize", "--box", "0.7"])) == 0.7
    assert capsys.readouterr().err == ""
    assert _box(parser.parse_args(["optimize", "--bound", "0.6"])) == 0.6
    assert "--bound (the coefficients' box) is now --box" in capsys.readouterr().err
    assert _box(parser.parse_args(["optimize"])) == 1.0
    helptext = parser._subparsers._group_actions[0].choices["optimize"].format_help()
    assert "--box M" in helptext and "--bound" not in helptext.replace("--no-bound", "")


def test_a_singular_fixed_end_is_reported_once_and_before_any_nlp_is_compiled(monkeypatch, capsys, tmp_path):
    """The --fixed-end error came twice (first as "going on with the other K" with no other K) and, with an empty
    cache, after the NLPs' compile (42 s): the end pose is checked first now."""
    import optim.report

    def no_compile(*args, **kwargs):
        raise AssertionError("the NLPs were compiled before the end pose was checked")

    monkeypatch.setattr(optim.report, "compile_ahead", no_compile)
    rc, out, err = dlcc("optimize", EXAMPLES / "paper_case1.toml", "-K", "4", "--fixed-end", "--no-plots", "--out",
                        tmp_path, capsys=capsys)
    assert rc == 2 and err.count("makes J_a singular at t = T") == 1, err
    assert err.strip().splitlines()[-1].startswith("dlcc: error: --fixed-end:")
