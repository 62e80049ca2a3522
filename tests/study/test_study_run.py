"""The sweep (`study.run`): its rows equal single runs on every backend, failing designs recorded, resume, the
progress bar, and one evaluate_many call per structure of a batch."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import subprocess
import sys
from contextlib import redirect_stdout
from pathlib import Path

import pytest

from dlcc_sym import cli, evaluate
from dlcc_sym.errors import StudyError
from dlcc_sym.io import config
from dlcc_sym.model.robot import Link
from dlcc_sym.study import cluster as dask_cluster
from dlcc_sym.study import run

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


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
    # the traceback's last line (the interpreter may print resource_tracker warnings after it)
    errors = [line for line in done.stderr.splitlines() if line.startswith("dlcc_sym.errors.")]
    last = errors[-1] if errors else ""
    assert done.returncode != 0 and last.startswith("dlcc_sym.errors.StudyError: jobs=2: a worker process died")
    assert 'if __name__ == "__main__":' in last and "--jobs" not in last


def test_the_sweep_line_names_the_lost_workers(case1_file, tmp_path, capsys, monkeypatch):
    outcome = run.Outcome([run.Row(1, (2.0,), 10.0, "ok", "joint1", 3, 0.1)], 1, 0, "dask", 2, 1.0,
                          lost=["tcp://10.0.0.7:40000"])
    monkeypatch.setattr(run, "sweep", lambda *args, **kwargs: outcome)
    assert cli.main(["sweep", str(case1_file), "--vary", "trajectory.duration=2.0", "--no-plots", "--out",
                     str(tmp_path)]) == 0
    assert ("on dask x2, 1 of them lost during the run (tcp://10.0.0.7:40000; their tasks ran again on the others)"
            in capsys.readouterr().out)
    assert json.loads((tmp_path / "summary.json").read_text())["run"]["lost_workers"] == ["tcp://10.0.0.7:40000"]


def test_a_scheduler_without_workers_is_said_and_the_sweep_goes_on_when_one_comes(case1_file, tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask.distributed not installed")
    import threading
    import time

    lines: list[str] = []
    study = _study(case1_file, "trajectory.duration=1.5,2.5")
    with distributed.LocalCluster(n_workers=0, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        def add_a_worker_when_told() -> None:
            deadline = time.monotonic() + 60
            while not any("no workers" in line for line in lines) and time.monotonic() < deadline:
                time.sleep(0.05)
            cluster.scale(1)

        threading.Thread(target=add_a_worker_when_told, daemon=True).start()
        outcome = run.sweep(study, tmp_path, scheduler=cluster.scheduler_address, progress=False,
                            watch=lambda c: dask_cluster.WorkerWatch(c, notice=0.3, poll=0.1, say=lines.append))
    assert lines[0].startswith("--scheduler: the scheduler has had no workers for 0.3 s; waiting for them")
    assert lines[1] == "--scheduler: 1 worker now; going on"
    assert [r.status for r in outcome.rows] == ["ok", "ok"] and outcome.workers == 1 and outcome.lost == []


def test_optimize_per_design_on_one_tiny_design(case1_file, tmp_path):
    pytest.importorskip("optim.nlp")
    study = run.make_study(case1_file, ["trajectory.duration=2.0"], optimize=True, coefficients=2)
    row = run.sweep(study, tmp_path, jobs=1, progress=False).rows[0]
    fixed = config.run(config.load(case1_file)).m_load
    assert row.status == "ok" and row.m_load >= fixed * (1 - 1e-9)


def test_the_progress_bar_counts_designs_when_enabled(capsys):
    bar = run.Progress(10, 4, enabled=True)
    bar.update(3)
    bar.close()
    assert "7/10 designs" in capsys.readouterr().err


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
