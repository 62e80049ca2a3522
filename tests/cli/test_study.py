"""`dlcc sweep`, `dlcc fastest`, `dlcc solve` (`cli.study`): their files, one clear line for a bad command line,
and a killed sweep that resumes where it stopped."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym import cli
from dlcc_sym.study import run


@pytest.mark.parametrize(("argv", "message"), [
    (["sweep", "{cfg}", "--vary", "base.mas=1:2:3"], "base.mas: base has no key 'mas' in this config; did you mean"),
    (["sweep", "{cfg}", "--vary", "base.mass=1:2"], "--vary base.mass=1:2: a grid is KEY=START:STOP:N"),
    (["solve", "{cfg}", "--for", "trajectory.time_law", "--load", "5"], "trajectory.time_law: holds str"),
    (["sweep", "{cfg}", "--vary", "base.mass=1:2:3", "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout",
      "1", "--out", "{out}"], "--scheduler tcp://127.0.0.1:9: cannot reach a Dask scheduler there within 1 s"),
    (["sweep", "{cfg}", "--vary", "base.mass=1:2:3", "--optimize", "-K", "0"], "-K (--coefficients) 0: must be at "
                                                                                "least 1"),
    (["solve", "{cfg}", "--for", "base.mass", "--load", "-1"], "--load -1: must be a positive mass in kg"),
    (["fastest", "{cfg}", "--load", "5", "--tol", "0"], "--tol 0: must be positive"),
    (["fastest", "{cfg}", "--load", "5", "--range", "3:1"], "--range 3:1: LO must be below HI"),
])
def test_cli_errors_are_one_line_and_exit_2(case1_file, tmp_path, capsys, argv, message):
    if "--scheduler" in argv:
        pytest.importorskip("distributed", reason="dask.distributed not installed")
    argv = [a.format(cfg=case1_file, out=tmp_path / "o") for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dlcc: error: ") and message in err and "\n" not in err


def test_cli_sweep_fastest_solve_write_their_files(case1_file, tmp_path, capsys):
    out = tmp_path / "sw"
    assert cli.main(["sweep", str(case1_file), "--vary", "trajectory.duration=1:3:4", "--vary",
                     "base.mass=40,60", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} >= {"results.csv", "summary.json", "m_load.png", "study.json"}
    assert capsys.readouterr().err == ""  # no progress bar when stderr is not a terminal
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["done"] == 8 and summary["best"]["values"]["trajectory.duration"] == 3
    assert cli.main(["fastest", str(case1_file), "--load", "30", "--out", str(tmp_path / "f")]) == 0
    text = capsys.readouterr().out
    assert "shortest duration:" in text and "binding: joint" in text and (tmp_path / "f" / "fastest.png").exists()
    assert cli.main(["solve", str(case1_file), "--for", "motors.arm.stall_torque", "--load", "80", "--json", "-"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["m_load_kg"] >= 80 and answer["direction"] == "increasing"
    assert np.isfinite(answer["value"])


def test_a_killed_sweep_resumes_where_it_stopped(case1_file, tmp_path, monkeypatch):
    """A real kill (SIGKILL of `dlcc sweep` once its first rows are in the CSV), then the same sweep again."""
    import time

    out, n = tmp_path / "killed", 160
    argv = ["sweep", str(case1_file), "--vary", f"trajectory.duration=1:3:{n}", "--jobs", "1", "--out", str(out),
            "--no-plots", "--quiet"]
    proc = subprocess.Popen([sys.executable, "-m", "dlcc_sym.cli", *argv], cwd=Path(__file__).resolve().parents[2],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    csv_path = out / run.RESULTS
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if csv_path.exists() and len(csv_path.read_text().splitlines()) > 1:
            break
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    before = {r.number for r in run.read_rows(csv_path, ("trajectory.duration",))}  # drops a cut-off line
    if len(before) >= n:
        pytest.skip("the sweep finished before it could be killed")
    seen: list[int] = []
    original = run.check_design

    def counting(data, names, design):
        seen.append(design.number)
        return original(data, names, design)

    monkeypatch.setattr(run, "check_design", counting)
    rows = run.sweep(run.make_study(case1_file, [f"trajectory.duration=1:3:{n}"]), out, jobs=1, progress=False).rows
    assert [r.number for r in rows] == list(range(1, n + 1))
    assert len(seen) == len(set(seen)) and set(seen).isdisjoint(before)  # no design evaluated twice
    assert set(seen) | before == set(range(1, n + 1))


def test_sweep_help_gives_every_default(capsys):
    """`dlcc sweep --help` showed no default for --coefficients."""
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--coefficients K, -K K with --optimize: coefficients per redundancy variable (default 4)" in text


TOLERANCES = """
[uncertainty]
mass_rel = 0.10
inertia_rel = 0.10
stall_torque_rel = 0.05
no_load_speed_rel = 0.05
"""


def test_sweep_fastest_solve_with_guaranteed_carry_the_load_every_robot_of_the_box_carries(case1_file, tmp_path,
                                                                                           capsys):
    import csv
    import dataclasses

    from dlcc_sym import evaluate
    from dlcc_sym.io import config
    from dlcc_sym.pipeline.guaranteed import guaranteed

    path = tmp_path / "robust.toml"
    path.write_text(case1_file.read_text() + TOLERANCES)
    case = config.load(path)

    def robust(duration: float) -> tuple[float, float]:
        task = dataclasses.replace(case.task, durations=(duration,))
        res = evaluate(case.robot, task, case.redundancy, case.options)
        return guaranteed(res, case.uncertainty).m_load, res.m_load

    out = tmp_path / "sw"
    assert cli.main(["sweep", str(path), "--vary", "trajectory.duration=1.5,2.5", "--guaranteed", "--out",
                     str(out)]) == 0
    assert "guaranteed load:" in capsys.readouterr().out
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        g, nominal = robust(float(row["trajectory.duration"]))
        assert float(row["m_load_kg"]) == g and g < nominal and f"nominal {nominal:.6g} kg" in row["detail"]
    # the shortest duration every robot of the box carries 20 kg in: longer than the nominal robot's
    assert cli.main(["fastest", str(path), "--guaranteed", "--load", "20", "--json", "-"]) == 0
    slow = json.loads(capsys.readouterr().out)
    nominal_path = tmp_path / "nominal.toml"
    nominal_path.write_text(case1_file.read_text())
    assert cli.main(["fastest", str(nominal_path), "--load", "20", "--json", "-"]) == 0
    fast = json.loads(capsys.readouterr().out)
    assert slow["value"] > fast["value"]
    assert robust(slow["value"])[0] >= 20 > robust(slow["value"] - slow["tol"])[0]
    assert cli.main(["solve", str(path), "--guaranteed", "--for", "trajectory.duration", "--load", "20", "--json",
                     "-"]) == 0
    assert json.loads(capsys.readouterr().out)["m_load_kg"] >= 20


@pytest.mark.parametrize(("argv", "table", "message"), [
    (["sweep", "{cfg}", "--vary", "base.mass=40,60"], True, "uncertainty: dlcc sweep/solve/fastest computes the "
                                                            "nominal load unless given --guaranteed"),
    (["fastest", "{cfg}", "--load", "5", "--guaranteed"], False, "--guaranteed: the config has no [uncertainty]"),
    (["sweep", "{cfg}", "--vary", "base.mass=40,60", "--guaranteed", "--optimize"], True,
     "--guaranteed with --optimize: the optimiser does not maximise the guaranteed load yet"),
    (["fastest", "{cfg}", "--load", "5", "--guaranteed", "--time-law", "free"], True,
     "--guaranteed with --time-law free"),
])
def test_the_tolerances_and_guaranteed_come_together_or_are_refused(case1_file, tmp_path, capsys, argv, table,
                                                                    message):
    path = tmp_path / "c.toml"
    path.write_text(case1_file.read_text() + (TOLERANCES if table else ""))
    assert cli.main([a.format(cfg=path) for a in argv] + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dlcc: error: ") and message in err and "\n" not in err


def test_sweep_and_solve_name_the_continuous_torque_where_its_rms_binds(case1_file, tmp_path, capsys):
    """Where the continuous torque decides m_load (a whole-path limit: a motor, no point), results.csv's limit
    names it ("joint1 RMS", the motor whose RMS admits the least, read from the evaluation's own continuous
    capacity), k and t stay empty, and the summaries say "binding joint1 RMS" without a point."""
    import csv

    from dlcc_sym.io import config

    path = tmp_path / "cont.toml"
    path.write_text(case1_file.read_text().replace(
        "arm = { stall_torque = 63.22, no_load_speed = 3.5 }",
        "arm = { stall_torque = 63.22, no_load_speed = 3.5, continuous_torque = 10.0 }\ndwell = [1.0, 1.0]"))
    case = config.load(path)
    res = config.run(case)
    cont = res.capacity.path("continuous_torque")
    assert res.capacity.limiting is None and cont is not None and res.m_load == cont.m_hi  # the RMS decides
    name = f"{res.capacity.columns[int(np.argmin(np.where(cont.counted, cont.hi, np.inf)))]} RMS"
    out = tmp_path / "sw"
    assert cli.main(["sweep", str(path), "--vary", "base.mass=50,60", "-j", "1", "--no-plots", "--out",
                     str(out)]) == 0
    text = capsys.readouterr().out
    assert f"(binding {name})" in text and "k = None" not in text
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2
    for row in rows:
        assert (row["status"], row["limit"], row["k"], row["t_s"]) == ("ok", name, "", "")
    assert cli.main(["solve", str(path), "--for", "motors.arm.continuous_torque", "--load", "5", "--out",
                     str(tmp_path / "so"), "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert f"binding: {name}\n" in text and "k = None" not in text
