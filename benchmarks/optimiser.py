"""The optimiser's part of `dlcc bench`: the NLP's build cold and warm, IPOPT per run, and the
wall time of `dlcc optimize`, each in a fresh process (as users meet them).

- cold: a fresh cache directory, both paper cases with K = 4, 8, 12 (the NLP's graph, C generation, compile);
- warm: a second process on that cache; what `optimize` does before IPOPT's first iteration (the straight line
  on the optimiser's grid by the evaluator, `LoadNLP`, the warm start), then IPOPT from the straight line for
  K = 4, 8, 12 on both paper cases (wall and CPU seconds, iterations);
- `dlcc optimize examples/paper_case1.toml -K 4` and `dlcc optimize` (both cases, defaults, with plots) in the
  user's cache, run twice: the second run is the warm one.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

_WARM = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from dlcc_sym.io.presets import paper_cases
from dlcc_sym.pipeline.evaluate import Options
from optim.nlp import LoadNLP, OptimSettings, evaluate_with, optimiser_task
imports = time.perf_counter() - t0
cases = {c.name: c for c in paper_cases()}
out = {"imports_s": imports, "runs": []}
for name, k in json.loads(sys.argv[1]):
    c, s = cases[name], OptimSettings(coefficients=k)
    opts = Options(counted="arm+wheels")
    t0 = time.perf_counter()
    grid = optimiser_task(c.task, s)
    zero = np.zeros((c.task.redundancy_size, grid.correction.count))
    fixed = evaluate_with(c.robot, grid, c.redundancy, opts, zero, name="fixed")
    t1 = time.perf_counter()
    nlp = LoadNLP(c.robot, c.task, c.redundancy, opts, s)
    t2 = time.perf_counter()
    nlp.initial_guess(zero, fixed.m_load)
    nlp.solver
    t3 = time.perf_counter()
    runs = []
    for _ in range(int(sys.argv[2])):
        c0 = time.process_time()
        r = nlp.solve(zero, fixed.m_load)
        runs.append({"wall_s": r.seconds, "cpu_s": time.process_time() - c0, "iterations": r.iterations,
                     "status": r.status, "m_load_kg": r.load})
    b = nlp.functions.build
    out["runs"].append({"case": name, "K": k, "variables": int(nlp.lbx.size), "constraints": int(nlp.lbg.size),
                        "fixed_evaluation_s": t1 - t0, "load_nlp_s": t2 - t1, "warm_start_s": t3 - t2,
                        "before_first_iteration_s": t3 - t0, "nlp_cached": b.cached, "nlp_compiled": b.compiled,
                        "build_s": b.build_s, "generate_s": b.generate_s, "compile_s": b.compile_s,
                        "load_s": b.load_s, "ipopt": runs})
print(json.dumps(out))
"""


def _python(code: str, args: list[str], env: dict[str, str]) -> dict[str, Any]:
    proc = subprocess.run([sys.executable, "-c", code, *args], env=env, cwd=ROOT, check=True, capture_output=True,
                          text=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _wall(cmd: list[str], env: dict[str, str], cpus: set[int] | None = None) -> dict[str, float]:
    """Wall and CPU seconds of `dlcc optimize ...` (its worker processes' CPU included), and `answer_s`: when its
    result table came out (the figures are still being drawn then)."""
    t0, c0 = time.perf_counter(), os.times()
    answer = None
    with subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                          text=True) as proc:
        assert proc.stdout is not None
        if cpus is not None:  # at once, before it imports anything or forks a figure worker
            os.sched_setaffinity(proc.pid, cpus)
        for line in proc.stdout:
            if answer is None and line.startswith("case "):
                answer = time.perf_counter() - t0
    if proc.returncode != 0:
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    c1 = os.times()
    return {"wall_s": time.perf_counter() - t0, "answer_s": answer if answer is not None else float("nan"),
            "cpu_s": (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)}


def run(*, repeat: int = 3, commands: bool = True, cpus: set[int] | None = None) -> dict[str, Any]:
    """The optimiser's timings (bench.json's "optimiser" entry). The NLP's builds and IPOPT's runs are timed in this
    process's affinity (`dlcc bench` pins one CPU); the `dlcc optimize` commands on `cpus` (all it had before:
    they draw their figures in worker processes beside the solves, as users run them)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    env.pop("DLCC_NLP_COMPILE", None)
    env["DLCC_COMPILE"] = "wait"  # the NLP's build phases and the compiled IPOPT runs (`dlcc bench --cold`: no wait)
    rep: dict[str, Any] = {"load_before": os.getloadavg()}
    problems = [[name, k] for name in ("case1", "case2") for k in (4, 8, 12)]
    with tempfile.TemporaryDirectory() as tmp:
        fresh = {**env, "DLCC_CACHE_DIR": tmp}
        rep["cold"] = _python(_WARM, [json.dumps(problems), "1"], fresh)
        warm = _python(_WARM, [json.dumps(problems), str(repeat)], fresh)
    rep["warm"] = warm
    per_run = [r["ipopt"] for r in warm["runs"]]
    rep["ipopt_median_wall_s"] = {f"{r['case']} K={r['K']}": statistics.median(x["wall_s"] for x in runs)
                                  for r, runs in zip(warm["runs"], per_run, strict=True)}
    rep["ipopt_median_cpu_s"] = {f"{r['case']} K={r['K']}": statistics.median(x["cpu_s"] for x in runs)
                                 for r, runs in zip(warm["runs"], per_run, strict=True)}
    rep["ipopt_median_ms_per_iteration"] = per_iteration_ms(warm["runs"])
    rep["ipopt_median_cpu_ms_per_iteration"] = per_iteration_ms(warm["runs"], "cpu_s")
    rep["before_first_iteration_s"] = {f"{r['case']} K={r['K']}": r["before_first_iteration_s"]
                                       for r in warm["runs"]}
    if commands:
        rep["command_cpus"] = None if cpus is None else len(cpus)
        cli = [sys.executable, "-m", "dlcc_sym.cli", "optimize"]
        with tempfile.TemporaryDirectory() as out:
            one = [*cli, "examples/paper_case1.toml", "-K", "4", "--out", out]
            rep["optimize_case1_k4"] = {"first": _wall(one, env, cpus), "warm": _wall(one, env, cpus)}
            both = [*cli, "--out", out]
            rep["optimize_paper"] = {"first": _wall(both, env, cpus), "warm": _wall(both, env, cpus)}
    rep["load_after"] = os.getloadavg()
    return rep


def per_iteration_ms(runs: list[dict[str, Any]], time: str = "wall_s") -> dict[str, float]:
    """Per problem ("case1 K=8"), the median over its IPOPT runs of the run's `time` (wall_s, or cpu_s: steadier on
    a shared machine) / its iterations, in ms."""
    return {f"{r['case']} K={r['K']}": statistics.median(1e3 * x[time] / max(x["iterations"], 1)
                                                         for x in r["ipopt"]) for r in runs}


def summary(rep: dict[str, Any]) -> list[str]:
    """Lines for `dlcc bench`'s printout and reports/bench.md."""
    cold = rep["cold"]["runs"][0]
    cpu = per_iteration_ms(rep["warm"]["runs"], "cpu_s")
    lines = [f"NLP cold (case1, K = 4): graph {cold['build_s']:.2f} s, C {cold['generate_s']:.2f} s, compile "
             f"{cold['compile_s']:.2f} s; warm: {max(rep['before_first_iteration_s'].values()):.2f} s at most "
             "before IPOPT's first iteration",
             "IPOPT per run (median wall / CPU s): " + ", ".join(
                 f"{k} {rep['ipopt_median_wall_s'][k]:.2f}/{rep['ipopt_median_cpu_s'][k]:.2f}"
                 for k in rep["ipopt_median_wall_s"]),
             "IPOPT per iteration (median wall / CPU ms): " + ", ".join(
                 f"{k} {v:.1f}/{cpu[k]:.1f}" for k, v in per_iteration_ms(rep["warm"]["runs"]).items())]
    for key, label in (("optimize_case1_k4", "dlcc optimize examples/paper_case1.toml -K 4"),
                       ("optimize_paper", "dlcc optimize")):
        if key in rep:
            warm = rep[key]["warm"]
            lines.append(f"{label}: {warm['wall_s']:.1f} s warm, the table after {warm.get('answer_s', math.nan):.1f}"
                         f" s ({warm['cpu_s']:.1f} s CPU), {rep[key]['first']['wall_s']:.1f} s first")
    return lines
