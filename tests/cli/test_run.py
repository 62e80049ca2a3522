"""`dlcc run`: its table for an unbounded result, its results.json as a record that rebuilds its case, and with
an [uncertainty] table the guaranteed load beside the nominal, in the table and results.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import dlcc, replaced, write

from dlcc_sym import Options, evaluate, guaranteed
from dlcc_sym.io import config, report
from dlcc_sym.io.report import from_result

ROOT = Path(__file__).resolve().parents[2]

EXAMPLES = ROOT / "examples"

CUSTOM = (EXAMPLES / "custom_constraint.toml").read_text()

CASE1 = (EXAMPLES / "paper_case1.toml").read_text()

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


TABLE = """
[uncertainty]
mass_rel = 0.10
inertia_rel = 0.10
com_abs = 0.01
stall_torque_rel = 0.05
no_load_speed_rel = 0.05

[uncertainty.link2]
mass_rel = 0.2
"""


def test_run_shows_and_writes_the_guaranteed_load(tmp_path, capsys):
    path = write(tmp_path, (ROOT / "examples" / "paper_case1.toml").read_text() + TABLE)
    rc, out, err = dlcc("run", path, "--no-plots", "--out", tmp_path / "out", capsys=capsys)
    assert rc == 0, err
    case = config.load(path)
    res = evaluate(case.robot, case.task, case.redundancy, Options(counted="arm"))
    g = guaranteed(res, case.uncertainty)
    head, rule, row, line = out.splitlines()[:4]
    assert head.split()[-2:] == ["guaranteed", "[kg]"] and row.split()[-1] == f"{g.m_load:.3f}"
    assert row.split()[1] == f"{res.m_load:.3f}" and g.m_load < res.m_load
    assert f"joint2 at k = {g.limiting.k}" in line and "link2.mass 6 (5)" in line
    entry = json.loads((tmp_path / "out" / "results.json").read_text())["cases"][0]["guaranteed"]
    assert entry["m_load_kg"] == pytest.approx(g.m_load, rel=1e-15) and entry["nominal_kg"] == res.m_load
    assert entry["vertex"]["sense"] in ("upper", "lower")
    moved = {p["name"]: p["value"] for p in entry["vertex"]["parameters"]}
    assert moved == {name: value for name, _, value in g.vertex.moved}
    assert entry["tolerances"]["per_link"] == [{"link": 2, "mass": {"rel": 0.2, "abs": 0.0}}]
    assert len(entry["allowable_load_kg"]) == case.task.grid
    rc, out, _ = dlcc("run", path, "--json", "-", capsys=capsys)
    assert rc == 0 and json.loads(out)["cases"][0]["guaranteed"]["m_load_kg"] == entry["m_load_kg"]
    full = json.loads((tmp_path / "out" / "results.json").read_text())["cases"][0]
    assert from_result(full).uncertainty == case.uncertainty  # results.json rebuilds the case with its tolerances


def test_run_without_the_table_has_no_guaranteed_column(tmp_path, capsys):
    path = write(tmp_path, (ROOT / "examples" / "paper_case1.toml").read_text())
    rc, out, _ = dlcc("run", path, "--no-plots", "--out", tmp_path / "out", capsys=capsys)
    assert rc == 0 and "guaranteed" not in out
    assert "guaranteed" not in json.loads((tmp_path / "out" / "results.json").read_text())["cases"][0]


@pytest.mark.parametrize("command", [("optimize",), ("map",), ("codegen",)])
def test_commands_that_compute_no_guaranteed_load_refuse_the_table(command, tmp_path, capsys):
    """The [uncertainty] table is never ignored: the commands that do not read it say so and stop."""
    path = write(tmp_path, (ROOT / "examples" / "paper_case1.toml").read_text() + TABLE)
    out = [] if command[0] == "robots" else ["--out", tmp_path / "out"]
    rc, _, err = dlcc(command[0], path, *command[1:], *out, capsys=capsys)
    assert rc == 2 and f"uncertainty: dlcc {command[0]}" in err and "does not compute the guaranteed load" in err


def test_dlcc_robots_refuses_the_table_it_would_not_read(tmp_path, capsys):
    path = write(tmp_path, (ROOT / "examples" / "tiago.toml").read_text() + TABLE)
    rc, _, err = dlcc("robots", path, capsys=capsys)
    assert rc == 2 and "uncertainty: dlcc robots gives every robot's guaranteed load under its own stated" in err


FRICTION = "friction = { damping = [0.5, 1.5], coulomb = [3, 6] }"


def test_run_says_friction_is_counted_and_results_json_rebuilds_it(tmp_path, capsys):
    """With motors.friction the table says that friction is counted in the arm motors' bands and with which values,
    results.json records them (with the rule) and rebuilds the same robot and load from the file alone; with an
    [uncertainty] table beside friction the guaranteed load counts it too (below the nominal, frictional load)."""
    text = replaced(CASE1, ("\n[motors]\n", f"\n[motors]\n{FRICTION}\n"), ("grid = 40", "grid = 12"))
    path = write(tmp_path, text)
    rc, out, err = dlcc("run", path, "--no-plots", "--out", tmp_path / "o", capsys=capsys)
    assert rc == 0, err
    assert ("joint friction counted in the arm motors' bands: damping [0.5, 1.5] N·m·s/rad, coulomb [3, 6] N·m"
            in out)
    entry = json.loads((tmp_path / "o" / "results.json").read_text())["cases"][0]
    got = entry["assumptions"]["robot"]["joint_friction"]
    assert got["damping"] == [0.5, 1.5] and got["coulomb"] == [3.0, 6.0] and "worse sign" in got["rule"]
    path.unlink()
    again = from_result(entry)
    assert again.robot.joint_friction == ((0.5, 3.0), (1.5, 6.0))
    assert config.run(again).m_load == pytest.approx(entry["m_load_kg"], rel=1e-12)
    plain = write(tmp_path, CASE1.replace("grid = 40", "grid = 12"), "plain.toml")
    assert config.run(config.load(plain)).m_load > entry["m_load_kg"]
    write(tmp_path, text + TABLE)
    rc, _, err = dlcc("run", tmp_path / "case.toml", "--no-plots", "--out", tmp_path / "u", capsys=capsys)
    assert rc == 0, err
    robust = json.loads((tmp_path / "u" / "results.json").read_text())["cases"][0]
    assert robust["m_load_kg"] == pytest.approx(entry["m_load_kg"], rel=1e-12)
    assert 0 < robust["guaranteed"]["m_load_kg"] < entry["m_load_kg"]


def test_run_says_where_a_finer_grid_carries_less(case1_file, tmp_path, capsys):
    """Case 1 on its short grid: the table has the grid check's line and results.json its entry, with the 10x
    grid's load below the quoted one."""
    rc, out, err = dlcc("run", case1_file, "--out", tmp_path / "o", "--no-plots", capsys=capsys)
    assert rc == 0, err
    assert "grid check: on 10x the grid" in out
    entry = json.loads((tmp_path / "o" / "results.json").read_text())["cases"][0]
    check = entry["grid_check"]
    assert check["misses"] and check["m_load_kg"] < entry["m_load_kg"] and check["points"] == 10 * 20
