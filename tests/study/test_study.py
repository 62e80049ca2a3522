"""Design studies (dlcc_sym/study): keys, designs, the sweep and its backends, resume, fastest/solve, the CLI."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import re
import subprocess
import sys
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym import cli, evaluate
from dlcc_sym.errors import ConfigError, StudyError
from dlcc_sym.io import config
from dlcc_sym.model.robot import Link, Motor
from dlcc_sym.study import designs, keys, run, search

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
GRID = 20


@pytest.fixture()
def case1_file(tmp_path: Path) -> Path:
    """The paper's Case 1 on a 20-point grid, as a config file."""
    text = (EXAMPLES / "paper_case1.toml").read_text()
    text, n = re.subn(r"(?m)^grid = 40", f"grid = {GRID}", text)
    assert n == 1
    path = tmp_path / "case1.toml"
    path.write_text(text)
    return path


def _data(path: Path) -> dict:
    return run.read_config(path)


# ---------------------------------------------------------------- keys
def test_keys_read_and_replace_by_path_with_zero_based_indices(case1_file):
    data = _data(case1_file)
    new = keys.replace(data, {"arm.links[1].length": 0.7, "motors.arm.stall_torque": 80.0, "trajectory.grid": 25.0})
    case = config.from_dict(new)
    assert [link.length for link in case.robot.links] == [0.5, 0.7]  # [1] is the second link, as in error messages
    assert case.robot.arm_motors[0].stall_torque == 80.0 and case.task.grid == 25
    assert data["arm"]["links"][1]["length"] == 0.5  # the base config is not modified
    assert isinstance(new["trajectory"]["grid"], int)


def test_duration_key_scales_every_segment_of_a_timed_path():
    data = _data(EXAMPLES / "multi_waypoint.toml")
    assert keys.get(data, "trajectory.duration") == 4.0
    case = config.from_dict(keys.replace(data, {"trajectory.duration": 2.0}))
    assert case.task.durations == pytest.approx((0.75, 0.75, 0.5))


@pytest.mark.parametrize(("key", "message"), [
    ("arm.links[0].lenght", "did you mean 'length'"),
    ("arm.links[2].length", "arm.links has 2 entries"),
    ("trajectory.time_law", "not a number"),
    ("base.mass[0]", "not an array"),
    ("arm..links", "not a config key"),
])
def test_bad_keys_name_the_key(case1_file, key, message):
    with pytest.raises(ConfigError, match=re.escape(message)) as err:
        keys.get(_data(case1_file), key)
    assert str(err.value).startswith(key) and "\n" not in str(err.value)


# ---------------------------------------------------------------- designs
@pytest.mark.parametrize("spec", ["base.mass=1:2", "base.mass=1:2:x", "base.mass=2:1:1", "base.mass=1,a",
                                  "base.mass", "base.mass=1,1", "trajectory.grid=10:20:4"])
def test_malformed_ranges_are_errors(case1_file, spec):
    with pytest.raises(StudyError, match=re.escape(f"--vary {spec}")):
        designs.parse_vary(spec, _data(case1_file))


def test_latin_hypercube_puts_one_design_in_every_stratum_and_is_seeded(case1_file):
    data = _data(case1_file)
    varies = [designs.parse_vary(s, data, sample=True) for s in ("base.mass=10:20", "trajectory.duration=1:3")]
    a = designs.latin_hypercube(varies, 16, seed=3)
    assert a == designs.latin_hypercube(varies, 16, seed=3) != designs.latin_hypercube(varies, 16, seed=4)
    for i, (lo, hi) in enumerate([(10, 20), (1, 3)]):
        strata = sorted(int((d.values[i] - lo) / (hi - lo) * 16) for d in a)
        assert strata == list(range(16))


# ---------------------------------------------------------------- the sweep
def _study(path: Path, *vary: str) -> run.Study:
    return run.make_study(path, list(vary))


def _cli_m_load(path: Path) -> float:
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert cli.main(["run", str(path), "--json", "-"]) == 0
    return json.loads(buf.getvalue())["cases"][0]["m_load_kg"]


def test_sweep_rows_equal_single_runs(case1_file, tmp_path):
    study = _study(case1_file, "trajectory.duration=1.6,2.4", "arm.links[1].length=0.55,0.65")
    outcome = run.sweep(study, tmp_path / "out", jobs=1, progress=False)
    assert [r.number for r in outcome.rows] == [1, 2, 3, 4] and all(r.status == "ok" for r in outcome.rows)
    base = config.load(case1_file)
    for r in outcome.rows:
        duration, length = r.values
        # the same design by hand: a dlcc run of an edited file, and the Python API on a replaced robot
        edited = tmp_path / f"d{r.number}.toml"
        text = case1_file.read_text().replace("duration = 2.0 ", f"duration = {duration!r} ")
        edited.write_text(text.replace("    { length = 0.5, mass = 5.0 },\n]", f"    {{ length = {length!r}, "
                                                                                "mass = 5.0 },\n]"))
        assert _cli_m_load(edited) == pytest.approx(r.m_load, rel=1e-12)
        robot = dataclasses.replace(base.robot, links=(base.robot.links[0], Link.uniform(length, 5.0)))
        task = dataclasses.replace(base.task, durations=(duration,))
        direct = evaluate(robot, task, base.redundancy, base.options)
        assert direct.m_load == pytest.approx(r.m_load, rel=1e-12)
        assert r.limit == direct.capacity.limiting.joint_name and r.t == direct.motion.t[r.k - 1]  # k from 1
    csv_rows = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert csv_rows[0] == ("design,trajectory.duration,arm.links[1].length,m_load_kg,status,limit,k,t_s,detail")
    assert len(csv_rows) == 5


def test_a_failing_design_is_recorded_and_the_sweep_goes_on(case1_file, tmp_path):
    study = _study(case1_file, "arm.links[0].length=0.3,0.5")  # 0.3 + 0.5 m cannot reach 1 m from F
    rows = run.sweep(study, tmp_path, jobs=1, progress=False).rows
    assert rows[0].status == "failed" and "unreachable" in rows[0].detail and math.isnan(rows[0].m_load)
    assert rows[1].status == "ok" and rows[1].m_load > 0


def test_resume_skips_done_designs_and_ends_with_the_full_runs_file(case1_file, tmp_path, monkeypatch):
    study = _study(case1_file, "trajectory.duration=1:3:6")
    full = tmp_path / "full"
    run.sweep(study, full, jobs=1, progress=False)
    seen: list[tuple[float, ...]] = []
    original = run.check_design

    def counting(data, names, design):
        seen.append(design.values)
        return original(data, names, design)

    monkeypatch.setattr(run, "check_design", counting)
    part = tmp_path / "part"
    run.sweep(study, part, jobs=1, progress=False, limit=4)  # an interrupted run: 4 of 6 designs
    with open(part / "results.csv", "a") as f:
        f.write("5,2.6,17.0,o")  # and a line cut off by the kill
    first = list(seen)
    outcome = run.sweep(study, part, jobs=1, progress=False)
    assert len(first) == 4 and len(seen) == 6 and len(set(seen)) == 6  # no design evaluated twice
    assert outcome.resumed == 4 and outcome.evaluated == 2
    assert (part / "results.csv").read_text() == (full / "results.csv").read_text()


def test_resume_refuses_another_sweep_definition(case1_file, tmp_path):
    run.sweep(_study(case1_file, "trajectory.duration=1:3:3"), tmp_path, jobs=1, progress=False)
    with pytest.raises(StudyError, match="holds a different sweep .*vary"):
        run.sweep(_study(case1_file, "trajectory.duration=1:3:4"), tmp_path, jobs=1, progress=False)


def test_process_pool_and_dask_give_the_serial_rows(case1_file, tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask.distributed not installed (the [test] extra has "
                                                            "it); the Dask backend is not tested")
    study = _study(case1_file, "trajectory.duration=0.8:2.8:5", "base.mass=40,60")
    serial = run.sweep(study, tmp_path / "serial", jobs=1, progress=False).rows
    pool = run.sweep(study, tmp_path / "pool", jobs=2, progress=False)
    assert pool.backend == "processes" and pool.rows == serial
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        on_dask = run.sweep(study, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert on_dask.backend == "dask" and on_dask.workers == 2 and on_dask.rows == serial
    assert (tmp_path / "dask" / "results.csv").read_text() == (tmp_path / "serial" / "results.csv").read_text()


def test_a_script_without_a_main_guard_is_told_to_add_one(case1_file, tmp_path):
    """run.sweep(..., jobs=2) from a script with no `if __name__ == "__main__":`: every spawned worker imports the
    script and starts a sweep of its own, and the pool breaks. The error speaks of the Python API (jobs=, the guard),
    not of the command's flags."""
    script = tmp_path / "no_guard.py"
    script.write_text("from pathlib import Path\nfrom dlcc_sym.study import run\n"
                      f"study = run.make_study(Path({str(case1_file)!r}), ['trajectory.duration=1.5:3:2'])\n"
                      "run.sweep(study, Path('out'), jobs=2, progress=False)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES.parent), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, script.name], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    last = done.stderr.strip().splitlines()[-1]
    assert done.returncode != 0 and last.startswith("dlcc_sym.errors.StudyError: jobs=2: a worker process died")
    assert 'if __name__ == "__main__":' in last and "--jobs" not in last


def test_optimize_per_design_on_one_tiny_design(case1_file, tmp_path):
    pytest.importorskip("optim.nlp")
    study = run.make_study(case1_file, ["trajectory.duration=2.0"], optimize=True, coefficients=2)
    row = run.sweep(study, tmp_path, jobs=1, progress=False).rows[0]
    fixed = config.run(config.load(case1_file)).m_load
    assert row.status == "ok" and row.m_load >= fixed * (1 - 1e-9)


# ---------------------------------------------------------------- fastest and solve
def _bisect(f, lo: float, hi: float, load: float, tol: float) -> float:
    """The smallest x in [lo, hi] with f(x) >= load, for f increasing (a plain bisection)."""
    assert f(lo) < load <= f(hi)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if f(mid) >= load else (mid, hi)
    return hi


def test_fastest_matches_a_bisection_on_the_evaluator(case1_file):
    case = config.load(case1_file)

    def m(duration: float) -> float:
        return evaluate(case.robot, dataclasses.replace(case.task, durations=(duration,)), case.redundancy,
                        case.options).m_load

    ref = _bisect(m, 0.5, 4.0, 30.0, 1e-5)
    found = search.solve(_data(case1_file), keys.DURATION, 30.0)
    assert abs(found.value - ref) <= 1e-3 and found.row.m_load >= 30.0 and found.monotone
    assert found.row.m_load == pytest.approx(m(found.value), rel=1e-12)


def test_solve_finds_the_stall_torque_for_a_load_and_a_falling_key(case1_file):
    case = config.load(case1_file)

    def m(stall: float) -> float:
        motors = (Motor(stall, 3.5),) * 2
        return evaluate(dataclasses.replace(case.robot, arm_motors=motors), case.task, case.redundancy,
                        case.options).m_load

    ref = _bisect(m, 20.0, 400.0, 100.0, 1e-7)
    found = search.solve(_data(case1_file), "motors.arm.stall_torque", 100.0)
    assert found.direction == 1 and abs(found.value - ref) <= 2 * found.tol + 1e-7 and found.row.m_load >= 100
    # a key the load falls with: the first link's mass; the answer is the largest mass that carries the load
    heavy = search.solve(_data(case1_file), "arm.links[0].mass", 40.0)
    assert heavy.direction == -1 and heavy.row.m_load >= 40.0

    def m_mass(mass: float) -> float:
        links = (Link.uniform(0.5, mass), case.robot.links[1])
        return evaluate(dataclasses.replace(case.robot, links=links), case.task, case.redundancy, case.options).m_load

    assert m_mass(heavy.value) >= 40.0 > m_mass(heavy.value + 2 * heavy.tol)


def test_a_key_the_load_does_not_depend_on_is_one_line(case1_file):
    with pytest.raises(StudyError, match="base.mass: m_load does not change"):
        search.solve(_data(case1_file), "base.mass", 10.0)  # only the arm is counted


# ---------------------------------------------------------------- the CLI
@pytest.mark.parametrize(("argv", "message"), [
    (["sweep", "{cfg}", "--vary", "base.mas=1:2:3"], "base.mas: base has no key 'mas' in this config; did you mean"),
    (["sweep", "{cfg}", "--vary", "base.mass=1:2"], "--vary base.mass=1:2: a grid is KEY=START:STOP:N"),
    (["solve", "{cfg}", "--for", "trajectory.time_law", "--load", "5"], "trajectory.time_law: holds str"),
    (["sweep", "{cfg}", "--vary", "base.mass=1:2:3", "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout",
      "1", "--out", "{out}"], "--scheduler tcp://127.0.0.1:9: cannot reach a Dask scheduler there within 1 s"),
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


def test_the_progress_bar_counts_designs_when_enabled(capsys):
    bar = run.Progress(10, 4, enabled=True)
    bar.update(3)
    bar.close()
    assert "7/10 designs" in capsys.readouterr().err


def test_a_killed_sweep_resumes_where_it_stopped(case1_file, tmp_path, monkeypatch):
    """A real kill (SIGKILL of `dlcc sweep` once its first rows are in the CSV), then the same sweep again."""
    import subprocess
    import sys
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


def test_fastest_scales_every_segment_of_a_multi_segment_path(tmp_path):
    text = re.sub(r"(?m)^grid = 90", "grid = 30", (EXAMPLES / "multi_waypoint.toml").read_text())
    path = tmp_path / "multi.toml"
    path.write_text(text)
    case = config.load(path)
    base = np.array(case.task.durations)  # 1.5, 1.5, 1.0 s

    def m(total: float) -> float:
        task = dataclasses.replace(case.task, durations=tuple(base * (total / base.sum())))
        return evaluate(case.robot, task, case.redundancy, case.options).m_load

    ref = _bisect(m, 1.0, 8.0, 10.0, 1e-5)
    found = search.solve(_data(path), keys.DURATION, 10.0)
    assert abs(found.value - ref) <= 1e-3 and found.row.m_load >= 10.0
    assert found.row.m_load == pytest.approx(m(found.value), rel=1e-12)


def test_a_batch_is_one_evaluate_many_call_per_structure(case1_file, tmp_path, monkeypatch):
    """The checked designs of one structure go through evaluate_many together (one call for a batch of 6 designs
    of one structure; a design that fails its checks is a failed row and not part of the call), and the rows equal
    single evaluations (test_sweep_rows_equal_single_runs checks the values)."""
    calls: list[int] = []
    original = run.evaluate_many

    def counting(robots, tasks, redundancy, options, **kw):
        calls.append(len(robots))
        return original(robots, tasks, redundancy, options, **kw)

    monkeypatch.setattr(run, "evaluate_many", counting)
    study = _study(case1_file, "trajectory.duration=0.5,1,1.5,2,2.5,3,-1")
    rows = run.run_batch(study.data, study.keys, list(study.designs))
    assert calls == [6]
    assert [r.status for r in rows][-1] == "failed"
    single = [run.evaluate_design(study.data, study.keys, d) for d in study.designs]
    assert [(r.m_load, r.limit, r.k) for r in rows[:-1]] == [(r.m_load, r.limit, r.k) for r in single[:-1]]
