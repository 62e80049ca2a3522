"""`dlcc bench --cold`: the first run on a fresh machine against the tenth, for the commands a new user meets.

Each command runs in a fresh process on an empty cache (`DLCC_CACHE_DIR`, a new folder: cold), then, once every
compile it left to the background has finished, again on that cache (warm, `WARM_RUNS` times, the median), with
`--no-plots`. Reported per command: wall and CPU seconds of the command itself (its waited-for children included;
the detached background compiles not: they are reported per job from the cache's jobs/log.jsonl with their source
size, Python CPU (building the expressions and writing the C), compiler CPU and peak compiler memory), the cold/warm
ratio of the wall times, and whether each goal is met. On a shared machine the times are noisy: a goal is a ratio
of one run (cold and warm measured minutes apart on the same machine), and the CPU seconds say how much work each
run did. Writes <out>/cold.json and cold.md (`dlcc reports cold` writes the checkout's reports/).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Goal:
    """One command a new user meets and what its first run is held to: the cold/warm wall ratio at most `ratio`,
    the cold run at most `cold_s` seconds, and every compiler (the background's included) and the command itself
    at most `memory_mb` of peak memory (MB); None: no such goal."""

    name: str
    args: tuple[str, ...]
    ratio: float | None = None
    cold_s: float | None = None
    memory_mb: float | None = None

    def text(self) -> str:
        parts = [f"≤ {self.ratio:g}x"] if self.ratio is not None else []
        parts += [f"cold ≤ {self.cold_s:g} s"] if self.cold_s is not None else []
        parts += [f"memory ≤ {self.memory_mb / 1024:g} GB"] if self.memory_mb is not None else []
        return ", ".join(parts)


GOALS = (
    Goal("paper", ("paper",), ratio=3.0),
    Goal("run-tiago", ("run", "examples/tiago.toml"), ratio=8.0),
    Goal("optimize-case1", ("optimize", "examples/paper_case1.toml", "-K", "4"), ratio=4.0),
    Goal("optimize", ("optimize",), ratio=4.0),
    Goal("optimize-tiago", ("optimize", "examples/tiago.toml", "-K", "2"), cold_s=60.0, memory_mb=2048.0),
)
WARM_RUNS = 3
SETTLE_TIMEOUT_S = 3600.0
"""How long to wait for a cold run's background compiles before the warm runs (then: an error)."""


def command(goal: Goal) -> list[str]:
    """The process a goal runs (its --out added by `_run`)."""
    return [sys.executable, "-m", "dlcc_sym.cli", *goal.args, "--no-plots"]


def _run(cmd: list[str], env: dict[str, str], out: Path) -> dict[str, Any]:
    """One command in a fresh process: wall, CPU (its waited-for children included) and peak memory (MB: the
    largest of the process and the children it waited for: a foreground compiler's too)."""
    with tempfile.TemporaryFile(mode="w+") as err:  # a file, not a pipe: nothing waits on a full pipe
        t0 = time.perf_counter()
        proc = subprocess.Popen([*cmd, "--out", str(out)], env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                                stderr=err, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = code = os.waitstatus_to_exitcode(status)
        if code != 0:
            err.seek(0)
            raise RuntimeError(f"{' '.join(cmd[2:])} failed ({code}): {err.read().strip()[-2000:]}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "memory_mb": usage.ru_maxrss / 1024}


def busy(cache: Path) -> bool:
    """Whether background jobs of `cache` are queued or running (a `.job` file, or one a runner renamed
    `.job.<pid>` while it runs it; a failed job leaves `.err`, which is done)."""
    folder = cache / "jobs"
    return folder.is_dir() and any(p.suffix == ".job" or ".job." in p.name for p in folder.iterdir())


def settle(cache: Path, timeout: float = SETTLE_TIMEOUT_S) -> float:
    """Wait until the background jobs of `cache` have all run; the seconds waited."""
    t0 = time.perf_counter()
    while busy(cache):
        if time.perf_counter() - t0 > timeout:
            raise TimeoutError(f"background compiles in {cache} still running after {timeout:.0f} s")
        time.sleep(0.5)
    return time.perf_counter() - t0


def jobs(cache: Path) -> list[dict[str, Any]]:
    """What each background job of `cache` cost (its log, `compiled.background._run_one`)."""
    log = cache / "jobs" / "log.jsonl"
    rows = [json.loads(line) for line in log.read_text().splitlines() if line] if log.exists() else []
    return [{"label": r.get("label", r["job"]), "ok": r["ok"], "seconds": r["seconds"],
             "python_cpu_s": r["python_cpu_s"], "compiler_cpu_s": sum(c["cpu_s"] for c in r["compiles"]),
             "source_bytes": sum(c["source_bytes"] or 0 for c in r["compiles"]),
             "compiler_memory_mb": max([c["memory_mb"] for c in r["compiles"]], default=0.0)} for r in rows]


def verdict(goal: Goal, row: dict[str, Any]) -> dict[str, bool]:
    """Each goal of `goal` met or not by the measured `row`: the ratio of the wall times, and (`ratio_cpu`) of the
    command's CPU seconds, which other jobs on a shared machine change less (on a quiet machine with a core for
    the background, the command's wall time is its CPU time)."""
    met = {}
    if goal.ratio is not None:
        met["ratio"] = row["ratio"] <= goal.ratio
        met["ratio_cpu"] = row["ratio_cpu"] <= goal.ratio
    if goal.cold_s is not None:
        met["cold_s"] = row["cold"]["wall_s"] <= goal.cold_s
    if goal.memory_mb is not None:
        met["memory_mb"] = row["memory_mb"] <= goal.memory_mb
    return met


def measure(goal: Goal, warm_runs: int = WARM_RUNS, cmd: list[str] | None = None) -> dict[str, Any]:
    """Cold, then warm once the background settled, for one goal's command (`cmd`: another process to time the
    same way)."""
    cmd = cmd or command(goal)
    with tempfile.TemporaryDirectory(prefix="dlcc-cold-") as tmp:
        cache = Path(tmp) / "cache"
        env = {**os.environ, "DLCC_CACHE_DIR": str(cache), "DLCC_PROGRESS": "0",
               "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
        for k in ("DLCC_COMPILE", "DLCC_NLP_COMPILE", "DLCC_BACKEND"):
            env.pop(k, None)  # as a user runs it: the defaults
        load = os.getloadavg()[0]
        cold = _run(cmd, env, Path(tmp) / "out")
        print(f"{goal.name}: cold {cold['wall_s']:.1f} s ({cold['cpu_s']:.1f} s CPU), peak {cold['memory_mb']:.0f} MB;"
              " waiting for its background compiles", file=sys.stderr, flush=True)
        settled = settle(cache)
        cold_jobs = len(jobs(cache))
        warm, late = [], 0.0
        for _ in range(warm_runs):
            warm.append(_run(cmd, env, Path(tmp) / "out"))
            late += settle(cache)  # a warm run that still queued a compile: not warm (`warm_jobs`)
        done = jobs(cache)
    warm_s = statistics.median(w["wall_s"] for w in warm)
    warm_cpu = statistics.median(w["cpu_s"] for w in warm)
    row = {"goal": goal.name, "command": "dlcc " + " ".join(goal.args) + " --no-plots", "cold": cold, "warm": warm,
           "warm_s": warm_s, "ratio": cold["wall_s"] / warm_s,
           "warm_cpu_s": warm_cpu, "ratio_cpu": cold["cpu_s"] / warm_cpu, "background_after_s": settled,
           "jobs": done[:cold_jobs], "warm_jobs": done[cold_jobs:], "warm_background_s": late,
           "load_before": load, "load_after": os.getloadavg()[0],
           "memory_mb": max([cold["memory_mb"], *(j["compiler_memory_mb"] for j in done)]),
           "background_cpu_s": sum(j["python_cpu_s"] + j["compiler_cpu_s"] for j in done[:cold_jobs])}
    row["met"] = verdict(goal, row)
    return row


def run(out: Path, *, only: list[str] | None = None, warm_runs: int = WARM_RUNS) -> dict[str, Any]:
    """Every goal (or those named in `only`), written to <out>/cold.json and cold.md."""
    goals = [g for g in GOALS if not only or g.name in only]
    # the bytecode first, as an installed package has it: else the first command measured compiles it
    subprocess.run([sys.executable, "-m", "compileall", "-q", *(str(ROOT / d) for d in ("dlcc_sym", "optim"))],
                   check=True, stdout=subprocess.DEVNULL)
    rep = {"cpus": len(os.sched_getaffinity(0)), "warm_runs": warm_runs, "rows": []}
    out.mkdir(parents=True, exist_ok=True)
    for g in goals:
        rep["rows"].append(measure(g, warm_runs))
        (out / "cold.json").write_text(json.dumps(rep, indent=1) + "\n")  # each row as soon as it is measured
        (out / "cold.md").write_text(markdown(rep))
    return rep


_MISSED = {"ratio": "wall", "ratio_cpu": "CPU", "cold_s": "cold time", "memory_mb": "memory"}


def markdown(rep: dict[str, Any]) -> str:
    """cold.md: cold.json's tables, written beside it by every run (never edited by hand)."""
    goals = {g.name: g for g in GOALS}
    lines = ["# The first run against the tenth (`dlcc bench --cold`)", "",
             "Generated by `dlcc bench --cold` from `cold.json` beside this file. Each command on an empty cache "
             "(cold), then on that cache once the compiles it left to the background finished (warm, median of "
             f"{rep['warm_runs']} runs); `--no-plots`, {rep['cpus']} CPUs, wall seconds (the command's own CPU "
             "seconds in brackets; the background's compiles are the jobs below). The ratio goals are checked on "
             "the wall times and on the CPU seconds: on a shared machine (load: the 1-minute load average before "
             "the cold run) the wall time is the machine's as much as the command's, and on a quiet one with a "
             "core for the background the command's wall time is its CPU time. Peak memory: the command and every "
             "compiler, the background's included.", "",
             "| command | cold s | warm s | cold / warm | CPU cold / warm | peak memory MB | background CPU s | load "
             "| goal | met |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |"]
    for r in rep["rows"]:
        missed = [k for k, ok in r["met"].items() if not ok]
        met = f"NOT met ({', '.join(_MISSED[k] for k in missed)})" if missed else "yes"
        lines.append(f"| `{r['command']}` | {r['cold']['wall_s']:.1f} ({r['cold']['cpu_s']:.1f}) | "
                     f"{r['warm_s']:.1f} ({r['warm_cpu_s']:.1f}) | {r['ratio']:.1f}x | {r['ratio_cpu']:.1f}x | "
                     f"{r['memory_mb']:.0f} | {r['background_cpu_s']:.0f} | {r['load_before']:.1f} | "
                     f"{goals[r['goal']].text()} | {met} |")
    missing = [f"`dlcc {' '.join(g.args)} --no-plots`" for g in GOALS if g.name not in {r["goal"] for r in rep["rows"]}]
    if missing:
        lines += ["", "Not measured in this run (`--goal`): " + ", ".join(missing) + "."]
    for r in rep["rows"]:
        if not r["jobs"]:
            continue
        lines += ["", f"Background compiles of `{r['command']}` (the last done {r['background_after_s']:.0f} s after "
                  "the command ended):", "",
                  "| library | C kB | expressions + C, CPU s | compiler CPU s | compiler MB | wall s |",
                  "| --- | ---: | ---: | ---: | ---: | ---: |"]
        for j in r["jobs"]:
            lines.append(f"| {j['label']}{'' if j['ok'] else ' (failed)'} | {j['source_bytes'] / 1e3:.0f} | "
                         f"{j['python_cpu_s']:.1f} | {j['compiler_cpu_s']:.1f} | {j['compiler_memory_mb']:.0f} | "
                         f"{j['seconds']:.1f} |")
    return "\n".join(lines) + "\n"
