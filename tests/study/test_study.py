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
from dlcc_sym.study import cluster as dask_cluster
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
    # the traceback's last line (the interpreter may print resource_tracker warnings after it)
    errors = [line for line in done.stderr.splitlines() if line.startswith("dlcc_sym.errors.")]
    last = errors[-1] if errors else ""
    assert done.returncode != 0 and last.startswith("dlcc_sym.errors.StudyError: jobs=2: a worker process died")
    assert 'if __name__ == "__main__":' in last and "--jobs" not in last


def _listener(reply: bytes | None):  # noqa: ANN202
    """A TCP server on a free port that is not Dask: it accepts, sends `reply` (or nothing) and holds the line."""
    import socket
    import threading

    server = socket.create_server(("127.0.0.1", 0))
    held = []

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            held.append(conn)
            if reply:
                conn.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    return server, f"tcp://127.0.0.1:{server.getsockname()[1]}"


@pytest.mark.parametrize(("reply", "what"), [(None, "it says nothing within 0.5 s"),
                                             (b"HTTP/1.0 400 Bad request\r\n", "it answers b'HTTP/1.0'...")])
def test_a_port_where_something_else_listens_is_one_line_within_the_timeout(reply, what):
    """`python -m http.server 8123` and `--scheduler tcp://127.0.0.1:8123`: Dask's Client waited for a handshake
    past 120 s (by its design the handshake has no timeout), or died allocating 3.07 EiB from "HTTP/1.0" read as a
    length; the address is probed first now."""
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    import time

    server, address = _listener(reply)
    start = time.monotonic()
    try:
        with pytest.raises(StudyError) as err:
            dask_cluster.connect(address, timeout=0.5)
    finally:
        server.close()
    assert time.monotonic() - start < 10
    assert str(err.value) == (f"--scheduler {address}: something listens there but it is not a Dask scheduler "
                              f"({what}); check the address and port (a scheduler's default is 8786)")


def test_a_malformed_address_and_a_negative_timeout_are_one_line_at_once():
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    with pytest.raises(StudyError, match=r"^--scheduler nonsense: not a scheduler address \(missing port number"):
        dask_cluster.connect("nonsense")
    with pytest.raises(StudyError, match=r"^--connect-timeout -1: must be a positive number of seconds$"):
        dask_cluster.connect("tcp://127.0.0.1:9", timeout=-1)


class _Scheduler:
    """A Dask client's scheduler_info() that replays a list of worker sets (the last one from then on)."""

    def __init__(self, *states: set[str]) -> None:
        self.states = list(states)

    def scheduler_info(self) -> dict:
        state = self.states.pop(0) if len(self.states) > 1 else self.states[0]
        return {"workers": {a: {} for a in state}}


def test_the_worker_watch_reports_lost_workers_and_an_empty_cluster():
    """A lost worker was not reported (the output still said "dask x2"), and a scheduler without workers made the
    sweep wait in silence."""
    lines: list[str] = []
    watch = dask_cluster.WorkerWatch(_Scheduler({"tcp://a:1", "tcp://b:2"}, {"tcp://a:1"}, set(), set(), {"tcp://c:3"}),
                            notice=0.0, say=lines.append)
    for _ in range(4):
        watch.check()
    assert watch.lost == ["tcp://a:1", "tcp://b:2"][1:] + ["tcp://a:1"] and watch.workers == 3
    assert lines == ["--scheduler: worker tcp://b:2 was lost; Dask runs its tasks again on the others",
                     "--scheduler: worker tcp://a:1 was lost; Dask runs its tasks again on the others",
                     lines[2], "--scheduler: 1 worker now; going on"]
    assert lines[2].startswith("--scheduler: the scheduler has had no workers for 0 s (2 lost); waiting for them: "
                               "start some with `dask worker <scheduler address>`")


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


def _curve(monkeypatch, m) -> None:  # noqa: ANN001
    """m_load(x) = m(x) in place of the evaluator: the search's logic against a curve known exactly."""
    def design(data, names, d, **kwargs):  # noqa: ANN001, ANN202
        (x,) = d.values
        return run.Row(d.number, d.values, float(m(x)), "ok", "joint1", 1, 0.0)

    monkeypatch.setattr(search, "evaluate_design", design)


def test_a_dip_inside_a_range_whose_ends_carry_is_not_called_monotone(case1_file, monkeypatch):
    """Case 1's m_load(l2) on 0.5:0.6 falls from 62.1 kg, dips to 52.66 near 0.51 and rises to 52.85: for 52.82 kg
    the search said "all of --range carries" and monotone_on_bracket true, from its three evaluations."""
    def m(x: float) -> float:
        return 62.0 - 9.34 * (x - 0.5) / 0.0125 if x < 0.5125 else 52.66 + 0.19 * (x - 0.5125) / 0.0875

    _curve(monkeypatch, m)
    found = search.solve(_data(case1_file), "arm.links[1].length", 52.82, bracket=(0.5, 0.6))
    assert found.direction == -1 and found.value == 0.6 and m(found.value) >= 52.82
    assert not found.monotone and not found.monotone_overall
    assert not any("carries 52.82 kg; the answer is its end" in n for n in found.notes)
    (note,) = [n for n in found.notes if "over the values evaluated" in n]
    x = float(re.search(r"not every smaller value carries it \(arm.links\[1\].length = ([0-9.]+)", note).group(1))
    assert x < found.value and m(x) < 52.82
    doc = found.as_dict()
    assert doc["monotone_on_bracket"] is False and doc["monotone"] is False


def test_a_hump_between_the_probes_is_not_called_increasing_without_a_note(case1_file, monkeypatch):
    """m_load 0 at both probes (x/2, 2x) and 62 kg between: the answer is the rising side's crossing, and the
    search must say that larger values do not all carry the load."""
    def m(x: float) -> float:
        return max(0.0, 62.0 * (1 - ((x - 0.5) / 0.2) ** 2))

    _curve(monkeypatch, m)
    found = search.solve(_data(case1_file), "arm.links[1].length", 55.0)
    assert found.value == pytest.approx(0.5 - 0.2 * math.sqrt(1 - 55 / 62), abs=2 * found.tol)
    assert m(found.value) >= 55.0 and found.monotone and not found.monotone_overall
    (note,) = [n for n in found.notes if "over the values evaluated" in n]
    x = float(re.search(r"not every larger value carries it \(arm.links\[1\].length = ([0-9.]+)", note).group(1))
    assert x > found.value and m(x) < 55.0


def test_a_monotone_curve_gets_no_note(case1_file, monkeypatch):
    _curve(monkeypatch, lambda x: 100.0 * x)
    found = search.solve(_data(case1_file), "arm.links[1].length", 55.0, bracket=(0.3, 0.9))
    assert found.monotone and found.monotone_overall and found.notes == []
    assert found.value == pytest.approx(0.55, abs=2 * found.tol)
    every = search.solve(_data(case1_file), "arm.links[1].length", 20.0, bracket=(0.3, 0.9))
    assert every.value == 0.3 and every.notes == ["every sampled value of the range 0.3:0.9 carries 20 kg; the "
                                                  "answer is its end"]
    with pytest.raises(StudyError, match="^range 0.3:0.9: no sampled arm.links.1..length carries 95 kg; the most "
                                         "is 90 kg at arm.links.1..length = 0.9: widen the range"):
        search.solve(_data(case1_file), "arm.links[1].length", 95.0, bracket=(0.3, 0.9))


def test_solving_case1s_link_length_over_a_range_says_it_is_not_monotone(capsys, tmp_path):
    """`dlcc solve examples/paper_case1.toml --for 'arm.links[1].length' --load 52.82 --range 0.5:0.6`: its own
    0.55 does not carry 52.82 kg (config.run says so here), so the output must not claim the range does."""
    path = EXAMPLES / "paper_case1.toml"
    data = _data(path)
    at = config.run(config.from_dict(keys.replace(data, {"arm.links[1].length": 0.55}), name="x")).m_load
    assert at < 52.82
    assert cli.main(["solve", str(path), "--for", "arm.links[1].length", "--load", "52.82", "--range", "0.5:0.6",
                     "--out", str(tmp_path), "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "all of --range" not in out and "every sampled value" not in out
    assert "note: m_load is not monotone in arm.links[1].length" in out
    assert json.loads((tmp_path / "solve.json").read_text())["monotone_on_bracket"] is False


def test_a_key_the_load_does_not_depend_on_is_one_line(case1_file):
    with pytest.raises(StudyError, match="^base.mass: m_load does not change"):
        search.solve(_data(case1_file), "base.mass", 10.0)  # only the arm is counted


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"load": 0.0}, "load = 0: must be a positive mass in kg"),
    ({"load": 5.0, "tol": -1.0}, "tol = -1: must be positive (in the key's unit)"),
    ({"load": 5.0, "bracket": (0.9, 0.3)}, "bracket = (0.9, 0.3): its low end must be below its high end"),
    ({"load": 5.0, "key": "arm.ee_mass"}, "arm.ee_mass: the search halves and doubles the config value, and "
                                          "arm.ee_mass = 0 is not positive; give the range to search (bracket=(LO, HI) "
                                          "in Python, --range LO:HI on the command line)"),
])
def test_the_search_apis_errors_name_its_arguments(case1_file, kwargs, message):
    """solve(data, key, load=0) said "--load: must be ...", an option the Python caller never gave."""
    key = kwargs.pop("key", "arm.links[1].length")
    with pytest.raises(StudyError) as err:
        search.solve(_data(case1_file), key, **kwargs)
    assert str(err.value) == message


def test_a_key_whose_config_value_is_0_searches_a_range_to_a_tolerance_of_its_own(case1_file, monkeypatch):
    """The default tolerance was 1e-6 of the config value: for a key at 0 (arm.ee_mass) with a range to search
    that was 0, refused as "--tol: must be positive, got 0" though no tolerance had been given."""
    _curve(monkeypatch, lambda x: 40.0 - 10.0 * x)
    found = search.solve(_data(case1_file), "arm.ee_mass", 25.0, bracket=(0.0, 2.0))
    assert found.tol == pytest.approx(2e-6) and found.value == pytest.approx(1.5, abs=2e-6)


def test_the_sweep_apis_coefficients_error_names_its_argument(case1_file):
    with pytest.raises(StudyError, match=r"^coefficients = 0: must be at least 1 \(coefficients per redundancy"):
        run.make_study(case1_file, ["base.mass=1:2:3"], optimize=True, coefficients=0)


# ---------------------------------------------------------------- the CLI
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


def test_sweep_help_gives_every_default(capsys):
    """`dlcc sweep --help` showed no default for --coefficients."""
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--coefficients K, -K K with --optimize: coefficients per redundancy variable (default 4)" in text
