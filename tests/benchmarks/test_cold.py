"""`dlcc bench --cold` (`benchmarks/cold.py`): a command timed on an empty cache and again once the compiles it
left to the background finished, against the background runner itself."""

from __future__ import annotations

import json
import sys
import textwrap

from conftest import dlcc

from benchmarks import cold

# A stand-in for a dlcc command: on a cache without its library it queues a background job (a sleep, no compiler)
# and works 1 s of CPU on the "virtual machine"; with the library it answers at once (the warm run). It ignores --out.
_COMMAND = textwrap.dedent("""
    import os, time
    from pathlib import Path
    from dlcc_sym.compiled import background
    root = Path(os.environ["DLCC_CACHE_DIR"])
    index = root / "library"
    if not index.exists():
        assert background.submit(root, "lib", "os:mkdir", (str(index),), index=index, label="a library")
        t0 = time.process_time()
        while time.process_time() - t0 < 1.0:
            pass
""")


def test_a_cold_run_is_timed_before_its_background_jobs_and_the_warm_runs_after(tmp_path):
    """The cold run returns while its job is queued or running; the warm runs start only once it finished (else
    they would meet an empty cache too), and the job is the cold run's, read from the runner's own log."""
    goal = cold.Goal("stand-in", ("stand-in",), ratio=2.0)
    row = cold.measure(goal, warm_runs=2, cmd=[sys.executable, "-c", _COMMAND])
    assert len(row["warm"]) == 2 and row["warm_jobs"] == []
    assert [(j["label"], j["ok"]) for j in row["jobs"]] == [("a library", True)]
    assert row["cold"]["cpu_s"] - max(w["cpu_s"] for w in row["warm"]) > 0.6
    assert row["ratio_cpu"] == row["cold"]["cpu_s"] / row["warm_cpu_s"] > 1.0
    assert set(row["met"]) == {"ratio", "ratio_cpu"}


def test_settle_waits_for_queued_and_running_jobs(tmp_path):
    """A queued `.job` and one a runner renamed `.job.<pid>` are both unfinished; a failed job's `.err` is done."""
    folder = tmp_path / "jobs"
    folder.mkdir()
    assert not cold.busy(tmp_path)
    for name in ("3-a.job", "3-a.job.123"):
        (folder / name).write_text("")
        assert cold.busy(tmp_path)
        (folder / name).unlink()
    (folder / "3-a.err").write_text("Traceback")
    (folder / "log.jsonl").write_text(json.dumps({"job": "3-a.job", "ok": False, "seconds": 1.0,
                                                  "python_cpu_s": 0.5, "compiles": []}) + "\n")
    assert not cold.busy(tmp_path) and cold.settle(tmp_path, timeout=1.0) < 1.0
    assert cold.jobs(tmp_path)[0]["label"] == "3-a.job" and cold.jobs(tmp_path)[0]["compiler_memory_mb"] == 0.0


def _row(goal: cold.Goal, cold_s: float, cold_cpu: float, warm_s: float, warm_cpu: float, memory: float = 100.0):
    row = {"goal": goal.name, "command": "dlcc " + " ".join(goal.args) + " --no-plots",
           "cold": {"wall_s": cold_s, "cpu_s": cold_cpu, "memory_mb": memory}, "warm": [{"wall_s": warm_s,
                                                                                          "cpu_s": warm_cpu}],
           "warm_s": warm_s, "warm_cpu_s": warm_cpu, "ratio": cold_s / warm_s, "ratio_cpu": cold_cpu / warm_cpu,
           "memory_mb": memory, "background_cpu_s": 10.0, "load_before": 1.0, "jobs": [], "background_after_s": 0}
    row["met"] = cold.verdict(goal, row)
    return row


def test_each_goal_is_judged_and_the_table_names_what_was_missed():
    """paper: wall 4x against ≤ 3x missed while its CPU ratio 2x is met; TIAGo's optimiser: 70 s cold against
    ≤ 60 s and 2.5 GB against ≤ 2 GB, both named."""
    goals = {g.name: g for g in cold.GOALS}
    paper = _row(goals["paper"], 4.0, 2.0, 1.0, 1.0)
    tiago = _row(goals["optimize-tiago"], 70.0, 60.0, 10.0, 9.0, memory=2560.0)
    assert paper["met"] == {"ratio": False, "ratio_cpu": True}
    assert tiago["met"] == {"cold_s": False, "memory_mb": False}
    text = cold.markdown({"cpus": 2, "warm_runs": 1, "rows": [paper, tiago]})
    lines = [ln for ln in text.splitlines() if ln.startswith("| `dlcc")]
    assert lines[0].endswith("| ≤ 3x | NOT met (wall) |") and "| 4.0x | 2.0x |" in lines[0]
    assert lines[1].endswith("| cold ≤ 60 s, memory ≤ 2 GB | NOT met (cold time, memory) |")


def test_dlcc_bench_cold_runs_the_goals_named(tmp_path, capsys, monkeypatch):
    """`dlcc bench --cold --goal paper` measures that goal alone (here not measured: the run is replaced) and
    writes where --out says; an unknown goal is a usage error naming the choices."""
    seen = {}

    def fake(out, *, only, warm_runs):
        seen.update(out=out, only=only, warm_runs=warm_runs)
        return {"cpus": 2, "warm_runs": warm_runs, "rows": []}

    monkeypatch.setattr(cold, "run", fake)
    rc, out, err = dlcc("bench", "--cold", "--goal", "paper", "--warm-runs", "3", "--out", tmp_path, capsys=capsys)
    assert rc == 0, err
    assert seen == {"out": tmp_path, "only": ["paper"], "warm_runs": 3}
    assert out.rstrip().endswith(f"wrote {tmp_path / 'cold.json'}, {tmp_path / 'cold.md'}")
    rc, _, err = dlcc("bench", "--cold", "--goal", "nope", capsys=capsys)
    assert rc == 2 and "optimize-tiago" in err
