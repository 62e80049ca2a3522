"""`dlcc bench`: the compiled path, `evaluate()`, `evaluate_many`, CasADi's virtual machine, the numpy pipeline and
(when `pin` is installed) a Pinocchio loop, on the same inputs.

Measures, for the paper's Case 1 (or Case 2) at m = 40, 1e3, 1e4, 1e5 (and 1e6 with --large): the whole-trajectory
evaluation time of each path (median of repeated runs), the first-run cost (build the SX kernels, generate C,
compile) apart from the cached start-up (kernels + hash + load the library from the disk cache) and from the
evaluation, and the cached `dlcc paper` run against the bare Python imports. Runs pinned to one CPU with one BLAS
thread (in a child process, so the BLAS setting takes effect before numpy loads). Writes <out>/bench.json (default
./dlcc_out; `dlcc reports bench` writes the checkout's reports/), its tables as bench.md, and bench.png (time per
grid point against m, log-log) and prints the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarks.timing import alternated, alternated_runs, compiled_only

GRIDS = (40, 1_000, 10_000, 100_000)
LARGE = 1_000_000
TARGET_NS = 200.0
"""The kernel's time per grid point at m = 1e5 (outputs reused) it should stay within."""
TARGET_IPOPT_MS = 14.0
"""IPOPT's time per iteration at paper Case 1, K = 8 (warm, compiled; CPU seconds, the wall time beside) it should
stay below."""
TARGET_RATIO = 50.0
SINGLE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _median_time(fn: Callable[[], Any], repeat: int, budget: float) -> tuple[float, list[float]]:
    """Median wall time of fn over `repeat` runs (fewer if the runs exceed `budget` seconds)."""
    runs: list[float] = []
    start = time.perf_counter()
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
        if time.perf_counter() - start > budget and len(runs) >= 1:
            break
    return statistics.median(runs), runs


def _agreement(a: dict[str, Any], b: dict[str, Any]) -> float:
    """Largest normwise relative difference over the motion and torque outputs (finite entries)."""
    import numpy as np

    worst = 0.0
    for k in ("q", "qdot", "qddot", "tau_nl", "tau_l", "speeds", "tip", "det"):
        x, y = np.asarray(a[k], dtype=float), np.asarray(b[k], dtype=float)
        fin = np.isfinite(x) & np.isfinite(y)
        scale = max(float(np.max(np.abs(y[fin]), initial=0.0)), 1e-300)
        worst = max(worst, float(np.max(np.abs(x - y)[fin], initial=0.0)) / scale)
    return worst


def _cpus() -> set[int] | None:
    """The CPUs this process may run on (before `_pin_one_cpu`), or None where that is not known."""
    try:
        return set(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def _pin_one_cpu() -> int | None:
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
        return cpus[-1]
    except (AttributeError, OSError):
        return None


def run(out: Path, *, large: bool = False, case: str = "case1", repeat: int = 7, optimiser: bool = True
        ) -> dict[str, Any]:
    import casadi as ca
    import numpy as np

    from dlcc_sym.chain.structure import get_model, structure_of
    from dlcc_sym.compiled import build, csource, runtime
    from dlcc_sym.compiled import kernels as kernels_module
    from dlcc_sym.io.presets import paper_cases
    from dlcc_sym.pipeline.start_pose import start_configuration
    from dlcc_sym.reference import numpy_pipeline

    cpus = _cpus()
    cpu = _pin_one_cpu()
    c = {x.name: x for x in paper_cases()}[case]
    structure = structure_of(c.robot, c.task, c.redundancy)
    model = get_model(structure)
    p = c.robot.parameter_vector()
    q0 = start_configuration(model, p, c.task)
    stall, no_load = c.robot.motor_vectors()
    report: dict[str, Any] = {"case": case, "machine": _machine(cpu), "target_ns_per_point": TARGET_NS}

    # first run: fresh kernels, a fresh cache directory
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        kernels = kernels_module.Kernels(structure)
        kernels.functions  # noqa: B018
        build_s = time.perf_counter() - t0
        info = build.build_library(kernels, directory=Path(tmp))
        fn = runtime.CompiledTrajectory(kernels, info)
        report["first_run"] = {"kernels_s": build_s, "generate_s": info.generate_s, "compile_s": info.compile_s,
                               "load_s": info.load_s, "total_s": build_s + info.generate_s + info.compile_s
                               + info.load_s, "source_bytes": len(csource.sources(kernels)[csource.SOURCE]),
                               "op_counts": kernels.op_counts(), "flags": list(build.CACHE_FLAGS)}
        report["cached_startup"] = _cached_startup(tmp, case)

    rows = []
    grids = GRIDS + ((LARGE,) if large else ())
    for m in grids:
        t = np.arange(m) * (c.task.duration / m)
        args = dict(q0=q0, t=t[None, :], p=p, waypoints=c.task.waypoint_matrix(),
                    durations=np.array(c.task.durations), trial_load=c.options.trial_load, stall=stall,
                    no_load=no_load)
        row: dict[str, Any] = {"m": m, "substeps": model.substeps(m),
                               "steps": model.substeps(m) * max(m - 1, 0)}
        out_c = fn(**args)
        med, runs = _median_time(lambda a=args: fn(**a), repeat if m < LARGE else 3, 20.0)
        row["compiled"] = {"median_s": med, "runs_s": runs, "ns_per_point": med / m * 1e9}
        bufs = [np.empty_like(v, order="F") for v in out_c.values()]
        fn.evaluate_into(bufs, **args)  # touch the pages once
        med, runs = _median_time(lambda a=args, o=bufs: fn.evaluate_into(o, **a), repeat if m < LARGE else 3, 20.0)
        row["compiled_reused_outputs"] = {"median_s": med, "runs_s": runs, "ns_per_point": med / m * 1e9}
        # what users call, measured next to the kernel (before the VM's and numpy's rows fill the heap with
        # their large temporaries, which made later fresh allocations slower in the same process)
        row.update(_user_paths(c, m, repeat, out_c, lambda a=args: fn(**a)))
        t0 = time.perf_counter()
        vm = kernels.vm_trajectory(m)
        out_v = vm(**args)
        row["vm"] = {"build_and_first_call_s": time.perf_counter() - t0}
        med, runs = _median_time(lambda a=args, f=vm: f(**a), 3, 20.0)
        row["vm"].update(median_s=med, runs_s=runs, ns_per_point=med / m * 1e9,
                         bitwise_equal_to_compiled=all(np.array_equal(np.asarray(out_v[k]), out_c[k], equal_nan=True)
                                                       for k in out_c))
        if m <= 100_000:
            t0 = time.perf_counter()
            ref = model.trajectory(m)
            ref(**args)
            build = time.perf_counter() - t0
            med, runs = _median_time(lambda a=args, f=ref: f(**a), 3, 20.0)
            row["vm_model"] = {"build_and_first_call_s": build, "median_s": med, "runs_s": runs,
                               "ns_per_point": med / m * 1e9,
                               "agreement_with_compiled": _agreement(out_c, {k: np.asarray(v)
                                                                             for k, v in ref(**args).items()})}
        out_n = numpy_pipeline.trajectory(structure, **args)
        med, runs = _median_time(lambda a=args: numpy_pipeline.trajectory(structure, **a), 3 if m < LARGE else 1,
                                 30.0)
        row["numpy"] = {"median_s": med, "runs_s": runs, "ns_per_point": med / m * 1e9,
                        "agreement_with_compiled": _agreement(out_c, out_n)}
        row["ratio_numpy_over_compiled"] = row["numpy"]["median_s"] / row["compiled"]["median_s"]
        row["ratio_vm_over_compiled"] = row["vm"]["median_s"] / row["compiled"]["median_s"]
        rows.append(row)
        print(f"m={m:>8}: compiled {row['compiled']['ns_per_point']:9.1f} ns/pt, vm {row['vm']['ns_per_point']:9.1f},"
              f" numpy {row['numpy']['ns_per_point']:10.1f}; numpy/compiled {row['ratio_numpy_over_compiled']:7.1f},"
              f" vm/compiled {row['ratio_vm_over_compiled']:5.1f}; evaluate() {row['evaluate']['median_s'] * 1e6:.1f}"
              f" us, evaluate_many {row['evaluate_many']['us_per_design']:.1f} us/design"
              f" ({row['evaluate_many_loads']['us_per_design']:.1f} loads only)"
              + (f", pinocchio loop {row['pinocchio']['median_s'] * 1e6:.1f} us" if "pinocchio" in row else ""),
              flush=True)
    report["grids"] = rows
    report["analysis"] = _analysis(rows)
    report["paper_cli"] = _paper_cli()
    if optimiser:  # the NLP's build cold and warm, IPOPT per run, `dlcc optimize` (benchmarks/optimiser.py)
        from . import optimiser as optim_bench

        report["optimiser"] = optim_bench.run(cpus=cpus)
    report["casadi"] = ca.__version__
    from . import guaranteed as guaranteed_bench

    report["guaranteed"] = guaranteed_bench.run()  # the guaranteed load beside evaluate(), both compiled
    report["targets"] = _targets(report)
    from .spatial import run as spatial_run

    spatial = spatial_run(_median_time)
    if spatial is not None:  # a 7-joint URDF arm on the base (examples/panda_on_base.toml)
        report["spatial"] = spatial
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(report, indent=1) + "\n")
    (out / "bench.md").write_text(markdown(report))
    _plot(rows, out / "bench.png", case)
    return report


MANY_POINTS = 200_000
"""`evaluate_many` is timed on about this many grid points in all (designs x m), at least 2 designs."""


def _user_paths(c: Any, m: int, repeat: int, out_c: dict[str, Any], kernel: Callable[[], Any]) -> dict[str, Any]:
    """What users call, on the same case and grid: `evaluate()` (start configuration cached, as in a loop), also
    alternated with the kernel's own call (`kernel`, fresh outputs) for their ratio, `evaluate_many` over designs of
    varied durations, and — when `pin` is installed — the Pinocchio loop given the motion (`pinocchio_ref`), its
    torques checked against ours first. Each on its compiled library (`compiled_only`), never on the virtual machine
    a cold cache would run it on while the library compiles in the background."""
    with compiled_only():
        return _timed_user_paths(c, m, repeat, out_c, kernel)


def _timed_user_paths(c: Any, m: int, repeat: int, out_c: dict[str, Any], kernel: Callable[[], Any]
                      ) -> dict[str, Any]:
    import dataclasses

    import numpy as np

    from dlcc_sym.pipeline.batch import evaluate_many, stack_designs
    from dlcc_sym.pipeline.evaluate import evaluate
    from dlcc_sym.reference import pinocchio_ref

    task = dataclasses.replace(c.task, grid=m)
    rows: dict[str, Any] = {}
    result = evaluate(c.robot, task, c.redundancy, c.options)
    if not np.array_equal(result.motion.q, np.asarray(out_c["q"]).T):
        raise AssertionError("evaluate() and the compiled call disagree")
    runs_n = repeat * 5 if m <= 1_000 else repeat if m < LARGE else 3
    med, runs = _median_time(lambda: evaluate(c.robot, task, c.redundancy, c.options), runs_n, 20.0)
    rows["evaluate"] = {"median_s": med, "runs_s": runs, "ns_per_point": med / m * 1e9}
    if m >= 100_000:  # the target's grid; on smaller ones alternating two block sizes defeats malloc's reuse
        ev, ke = alternated(lambda: evaluate(c.robot, task, c.redundancy, c.options), kernel, repeat)
        rows["evaluate_vs_kernel"] = {"evaluate_median_s": ev, "kernel_median_s": ke, "ratio": ev / ke}
    designs = max(2, MANY_POINTS // m)
    scale = np.linspace(1.0, 1.5, designs)
    tasks = [dataclasses.replace(task, durations=tuple(d * f for d in task.durations)) for f in scale]
    evaluate_many(c.robot, tasks, c.redundancy, c.options)  # warm the start-pose cache as a study would
    stacked = stack_designs(c.robot, tasks, c.redundancy, c.options)
    for key, outputs in (("evaluate_many", "all"), ("evaluate_many_loads", "loads")):
        med, runs = _median_time(lambda o=outputs: evaluate_many(c.robot, tasks, c.redundancy, c.options, outputs=o),
                                 5, 30.0)
        per_point = med / designs / m * 1e9
        # the batch's compiled call alone (`Stacked.run`, `dlcc_many` on the stacked inputs): what is left of the
        # per-design time is Python (checking and stacking the arguments, the Batch)
        kernel, _ = _median_time(lambda o=outputs: stacked.run(outputs=o == "all"), 5, 30.0)
        rows[key] = {"designs": designs, "outputs": outputs, "median_s": med, "runs_s": runs,
                     "us_per_design": med / designs * 1e6, "ns_per_point_per_design": per_point,
                     "ns_per_point": per_point, "kernel_us_per_design": kernel / designs * 1e6,
                     "kernel_ns_per_point_per_design": kernel / designs / m * 1e9,
                     "python_us_per_design": (med - kernel) / designs * 1e6}
    if pinocchio_ref.available():
        mo, ml = result.motion, c.options.trial_load
        models = (pinocchio_ref.build_model(c.robot, c.robot.ee_mass),
                  pinocchio_ref.build_model(c.robot, c.robot.ee_mass + ml))
        tau_nl, tau_l = pinocchio_ref.joint_torques(c.robot, models, mo.q, mo.qdot, mo.qddot)
        agree = max(float(np.max(np.abs(tau_nl - result.torques.tau_nl))) / float(np.max(np.abs(tau_nl))),
                    float(np.max(np.abs(tau_l / ml - result.torques.tau_l))) / float(np.max(np.abs(tau_l / ml))))
        if not agree < 1e-9:
            raise AssertionError(f"the Pinocchio model's torques differ from ours by {agree:.3g} (relative)")

        def pin_loop() -> float:
            return pinocchio_ref.loop(c.robot, models, mo.q, mo.qdot, mo.qddot, result.torques.speeds,
                                      result.capacity.counted, ml)

        med, runs = _median_time(pin_loop, repeat if m <= 10_000 else 1, 30.0)
        rows["pinocchio"] = {"median_s": med, "runs_s": runs, "ns_per_point": med / m * 1e9,
                             "torque_agreement": agree, "m_load_kg": pin_loop(), "ours_kg": result.m_load}
        rows["ratio_evaluate_over_pinocchio"] = rows["evaluate"]["median_s"] / med
    return rows


def _cached_startup(cache: str, case: str) -> dict[str, float]:
    """In a fresh interpreter with the library in the cache: imports, then kernels + hash + load (no compiler)."""
    code = ("import time; t0 = time.perf_counter(); import dlcc_sym; from dlcc_sym.compiled import build, runtime; "
            "from dlcc_sym.chain.structure import structure_of; from dlcc_sym.io.presets import paper_cases; "
            "t1 = time.perf_counter(); c = {x.name: x for x in paper_cases()}[CASE]; "
            "build._run_compiler = None; "  # any compiler call would fail: the cache must serve
            "f = runtime.compiled(structure_of(c.robot, c.task, c.redundancy)); t2 = time.perf_counter(); "
            "import json; print(json.dumps({'imports_s': t1 - t0, 'startup_s': t2 - t1, 'cached': f.info.cached}))"
            ).replace("CASE", repr(case))
    env = dict(os.environ, DLCC_CACHE_DIR=cache, **SINGLE_THREAD_ENV)
    runs = [json.loads(subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                                      text=True).stdout) for _ in range(3)]
    return {"imports_s": statistics.median(r["imports_s"] for r in runs),
            "startup_s": statistics.median(r["startup_s"] for r in runs), "cached": all(r["cached"] for r in runs)}


def _paper_cli(repeat: int = 5) -> dict[str, float]:
    """Wall time of a cached `dlcc paper --no-plots` against `import dlcc_sym.cli` alone (fresh interpreters), run
    alternately: "added_s" is the median of the paired differences. Timed one after the other (three imports, then
    three commands) the machine's drift between the two showed as a negative time beyond the imports (-0.37 s)."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, **SINGLE_THREAD_ENV)
        paper = [sys.executable, "-m", "dlcc_sym.cli", "paper", "--no-plots", "--out", tmp]
        subprocess.run(paper, env=env, check=True, capture_output=True)  # fills the user's cache if empty
        imports = [sys.executable, "-c", "import dlcc_sym.cli"]
        ti, tp = alternated_runs(lambda: subprocess.run(imports, env=env, check=True, capture_output=True),
                                 lambda: subprocess.run(paper, env=env, check=True, capture_output=True), repeat)
    return {"imports_s": statistics.median(ti), "paper_s": statistics.median(tp),
            "added_s": statistics.median(b - a for a, b in zip(ti, tp, strict=True))}


def _analysis(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Log-log slopes of the compiled time in m, and per-kernel costs from the step/point counts.

    The per-kernel costs and the `_reused` slope use the evaluation into preallocated outputs (no page faults)."""
    import numpy as np

    sel = [r for r in rows if 1_000 <= r["m"] <= 100_000]
    out: dict[str, Any] = {}
    if len(sel) >= 2:
        x = np.log10([r["m"] for r in sel])
        y = np.log10([r["compiled"]["median_s"] for r in sel])
        out["slope_time_vs_m_1e3_1e5"] = float(np.polyfit(x, y, 1)[0])
        yr = np.log10([r["compiled_reused_outputs"]["median_s"] for r in sel])
        out["slope_time_vs_m_1e3_1e5_reused"] = float(np.polyfit(x, yr, 1)[0])
        work = np.log10([r["steps"] + r["m"] for r in sel])
        out["slope_time_vs_steps_plus_points_1e3_1e5"] = float(np.polyfit(work, y, 1)[0])
    by_m = {r["m"]: r for r in rows}
    coarse = [r for r in rows if r["substeps"] > 1 and r["m"] > 1]
    if coarse and 100_000 in by_m:
        # m = 1e5: one fused call (the point + its integrator step) per point; a coarse grid: plus (S − 1) substeps
        fused = by_m[100_000]["compiled_reused_outputs"]["median_s"] / 100_000
        r = max(coarse, key=lambda row: row["substeps"])
        n_sub = (r["substeps"] - 1) * (r["m"] - 1)
        sub = (r["compiled_reused_outputs"]["median_s"] - (r["m"] - 1) * fused) / n_sub
        out["ns_fused_point_and_step"] = fused * 1e9
        out["ns_substep"] = sub * 1e9
    return out


def _targets(rep: dict[str, Any]) -> dict[str, Any]:
    rows = {r["m"]: r for r in rep["grids"]}
    t: dict[str, Any] = {}
    if 100_000 in rows:
        r = rows[100_000]
        # the evaluation itself (outputs preallocated, `evaluate_into`); fresh numpy outputs add the kernel's page
        # faults of ~40 MB of new memory per call, reported next to it
        reused = r["compiled_reused_outputs"]["ns_per_point"]
        t["ns_per_point_at_1e5"] = {"value": reused, "target": TARGET_NS, "met": reused <= TARGET_NS,
                                    "with_fresh_outputs": r["compiled"]["ns_per_point"]}
        t["numpy_over_compiled_at_1e5"] = {"value": r["ratio_numpy_over_compiled"], "target": TARGET_RATIO,
                                           "met": r["ratio_numpy_over_compiled"] >= TARGET_RATIO}
    if 100_000 in rows:
        r = rows[100_000]
        ratio = r["evaluate_vs_kernel"]["ratio"]  # alternated in one loop; the separate medians' ratio beside it
        t["evaluate_over_kernel_at_1e5"] = {"value": ratio, "target": 1.3, "met": ratio <= 1.3,
                                            "separate_medians": r["evaluate"]["median_s"] / r["compiled"]["median_s"]}
    if 40 in rows:
        r = rows[40]
        us = r["evaluate"]["median_s"] * 1e6
        t["evaluate_us_at_40"] = {"value": us, "target": 150.0, "met": us <= 150.0,
                                  "kernel_us": r["compiled"]["median_s"] * 1e6}
        many, loads = r["evaluate_many"], r["evaluate_many_loads"]
        t["evaluate_many_us_per_design_at_40"] = {"value": many["us_per_design"], "target": 50.0,
                                                  "met": many["us_per_design"] <= 50.0,
                                                  "kernel_us_per_design": many.get("kernel_us_per_design"),
                                                  "loads_only": loads["us_per_design"]}
        if "pinocchio" in r:
            t["evaluate_over_pinocchio_at_40"] = {"value": r["ratio_evaluate_over_pinocchio"], "target": 0.5,
                                                  "met": r["ratio_evaluate_over_pinocchio"] <= 0.5}
    if 1_000 in rows:
        # met by outputs="loads" (the batch API's mode for sweeps: loads and summaries, no per-point outputs);
        # the default, every per-point output written (~82 MB per call here), beside it
        many, loads = rows[1_000]["evaluate_many"], rows[1_000]["evaluate_many_loads"]
        ns = loads["ns_per_point_per_design"]
        t["evaluate_many_ns_per_point_at_1e3"] = {"value": ns, "target": 200.0, "met": ns <= 200.0,
                                                  "outputs": "loads",
                                                  "kernel_ns": loads["kernel_ns_per_point_per_design"],
                                                  "all_outputs": many["ns_per_point_per_design"]}
    slope = rep["analysis"].get("slope_time_vs_m_1e3_1e5")
    if slope is not None:
        t["slope_1e3_1e5"] = {"value": slope, "target": [0.9, 1.1], "met": 0.9 <= slope <= 1.1,
                              "with_reused_outputs": rep["analysis"]["slope_time_vs_m_1e3_1e5_reused"]}
    if "guaranteed" in rep:
        g = max(rep["guaranteed"]["rows"], key=lambda r: r["ratio"])
        goal = rep["guaranteed"]["target_ratio"]
        t["guaranteed_over_nominal"] = {"value": g["ratio"], "target": goal, "met": g["ratio"] <= goal,
                                        "at": f"{g['case']}, m = {g['m']}",
                                        "smallest": min(r["ratio"] for r in rep["guaranteed"]["rows"])}
    if "optimiser" in rep:
        from . import optimiser as optim_bench

        runs = rep["optimiser"]["warm"]["runs"]
        ms = optim_bench.per_iteration_ms(runs, "cpu_s").get("case1 K=8")
        if ms is not None:  # the CPU time: a loaded machine's wall time per iteration is the machine's as much
            t["ipopt_ms_per_iteration_case1_k8"] = {"value": ms, "target": TARGET_IPOPT_MS,
                                                     "met": ms < TARGET_IPOPT_MS,
                                                     "wall_ms": optim_bench.per_iteration_ms(runs)["case1 K=8"]}
    fr = rep["first_run"]["total_s"]
    t["first_run_s"] = {"value": fr, "target": 5.0, "met": fr <= 5.0}
    added = rep["paper_cli"]["added_s"]
    t["cached_paper_added_s"] = {"value": added, "target": 1.0, "met": added <= 1.0}
    return t


def _machine(cpu: int | None) -> dict[str, Any]:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy as np

    from dlcc_sym.compiled.build import find_compiler

    cc = find_compiler()
    version = ""
    if cc:
        version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    return {"cpu": model, "cpus": os.cpu_count(), "pinned_cpu": cpu, "python": platform.python_version(),
            "numpy": np.__version__, "compiler": version, "platform": platform.platform(),
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}


def _plot(rows: list[dict[str, Any]], path: Path, case: str) -> None:
    from dlcc_sym.plots.style import save_png

    save_png(plot(rows, case), path)


def plot(rows: list[dict[str, Any]], case: str):  # noqa: ANN201 (a matplotlib Figure, imported lazily)
    """Time per grid point against m, log-log, one line per path timed; the legend beside the axes, not over the
    lines (at m = 1e4 it hid the VM's and Pinocchio's points)."""
    from dlcc_sym.plots.style import new_figure

    fig = new_figure(9.6, 4.4)
    ax = fig.add_subplot()
    ms = [r["m"] for r in rows]
    for key, label, style in (("compiled", "compiled C", "o-"),
                              ("compiled_reused_outputs", "compiled C, outputs preallocated", "o:"),
                              ("vm", "CasADi SX VM (same kernels)", "s-"),
                              ("vm_model", "CasADi VM, Model.trajectory (dense QR)", "^--"),
                              ("numpy", "numpy", "d-"), ("evaluate", "evaluate()", "v-"),
                              ("evaluate_many", "evaluate_many, per design", "v:"),
                              ("evaluate_many_loads", 'evaluate_many(outputs="loads"), per design', "<:"),
                              ("pinocchio", "Pinocchio loop (rnea x2 + capacity)", "x-")):
        pts = [(r["m"], r[key]["ns_per_point"]) for r in rows if key in r]
        if pts:
            ax.loglog(*zip(*pts, strict=True), style, label=label)
    ax.axhline(TARGET_NS, color="grey", lw=0.8, ls=":", label=f"target {TARGET_NS:.0f} ns")
    ax.set_xlabel("grid points m")
    ax.set_ylabel("time per grid point [ns]")
    ax.set_title(f"dlcc whole-trajectory evaluation, paper {case}, one core")
    ax.set_xticks(ms, [f"{m:g}" for m in ms])
    ax.minorticks_off()
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return fig


def summary(rep: dict[str, Any]) -> str:
    lines = [f"{'m':>8} {'compiled ns/pt':>15} {'(prealloc)':>10} {'vm ns/pt':>10} {'numpy ns/pt':>12} "
             f"{'numpy/comp':>11} {'vm/comp':>8}"]
    for r in rep["grids"]:
        lines.append(f"{r['m']:>8} {r['compiled']['ns_per_point']:>15.1f} "
                     f"{r['compiled_reused_outputs']['ns_per_point']:>10.1f} {r['vm']['ns_per_point']:>10.1f} "
                     f"{r['numpy']['ns_per_point']:>12.1f} {r['ratio_numpy_over_compiled']:>11.1f} "
                     f"{r['ratio_vm_over_compiled']:>8.1f}")
    lines.append("")
    lines.extend(user_table(rep))
    lines.append("")
    fr, cs, pc = rep["first_run"], rep["cached_startup"], rep["paper_cli"]
    lines.append(f"first run: kernels {fr['kernels_s']:.3f} s + generate {fr['generate_s']:.3f} s + compile "
                 f"{fr['compile_s']:.3f} s + load {fr['load_s']:.4f} s = {fr['total_s']:.2f} s")
    lines.append(f"cached start-up: {cs['startup_s']:.3f} s after {cs['imports_s']:.3f} s of imports; "
                 f"cached `dlcc paper --no-plots`: {pc['paper_s']:.2f} s vs imports {pc['imports_s']:.2f} s "
                 f"(+{pc['added_s']:.2f} s)")
    for k, v in rep["analysis"].items():
        lines.append(f"{k}: {v:.3f}")
    if "optimiser" in rep:
        from . import optimiser as optim_bench

        lines.extend(optim_bench.summary(rep["optimiser"]))
    for k, v in rep["targets"].items():
        extra = "".join(f"; {key.replace('_', ' ')} {v[key]:.3g}" for key in ("with_fresh_outputs",
                                                                             "with_reused_outputs") if key in v)
        lines.append(f"target {k}: {v['value']:.3g} (target {v['target']}) {'met' if v['met'] else 'NOT met'}"
                     f"{extra}")
    return "\n".join(lines)


_TARGETS = {
    "ns_per_point_at_1e5": "the kernel per grid point at m = 1e5, outputs reused (ns)",
    "numpy_over_compiled_at_1e5": "numpy pipeline / kernel at m = 1e5 (at least)",
    "evaluate_over_kernel_at_1e5": "`evaluate()` / kernel at m = 1e5, timed alternating",
    "evaluate_us_at_40": "`evaluate()` at m = 40 (µs)",
    "evaluate_many_us_per_design_at_40": "`evaluate_many` per design at m = 40 (µs)",
    "evaluate_over_pinocchio_at_40": "`evaluate()` / the Pinocchio loop at m = 40",
    "evaluate_many_ns_per_point_at_1e3": "`evaluate_many(outputs=\"loads\")` per point and design at m = 1e3 (ns)",
    "slope_1e3_1e5": "log-log slope of the kernel's time in m, 1e3 to 1e5",
    "guaranteed_over_nominal": "`guaranteed()` / `evaluate()`, the largest ratio of the section above",
    "ipopt_ms_per_iteration_case1_k8": "IPOPT per iteration at Case 1, K = 8, warm, CPU (ms, below)",
    "first_run_s": "first run: kernels, C, compile, load (s)",
    "cached_paper_added_s": "a cached `dlcc paper --no-plots` beyond the imports (s)",
}


def markdown(rep: dict[str, Any]) -> str:
    """reports/bench.md: bench.json as tables, written beside it by every run (never edited by hand)."""
    mach = rep["machine"]
    load = mach.get("load_average")
    lines = ["# Speed: `dlcc bench`", "",
             f"Generated by `dlcc bench` from `bench.json` beside this file (`bench.png` plots it). Paper "
             f"{rep['case']}, pinned to one core of {mach['cpus']} ({mach['cpu'] or 'CPU unknown'}), one BLAS thread; "
             f"Python {mach['python']}, numpy {mach['numpy']}, CasADi {rep.get('casadi', '?')}, {mach['compiler']}"
             + (f"; load average {load[0]:.1f} at the start" if load else "") + ". Single timings on a shared "
             "machine vary from run to run: compare the ratios within one run.", "",
             "## Time per call", "",
             "Per design for `evaluate_many`, its C call alone in brackets. The kernel is the compiled call with "
             "fresh outputs through its own argument handling; `evaluate()` is what users call (kernel, C "
             "reduction, `Result`).", "", *user_table(rep), "",
             "## Per grid point", "",
             "| m | kernel [ns] | outputs reused [ns] | CasADi VM [ns] | numpy [ns] | numpy / kernel | VM / kernel |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rep["grids"]:
        lines.append(f"| {r['m']:g} | {r['compiled']['ns_per_point']:.0f} | "
                     f"{r['compiled_reused_outputs']['ns_per_point']:.0f} | {r['vm']['ns_per_point']:.0f} | "
                     f"{r['numpy']['ns_per_point']:.0f} | {r['ratio_numpy_over_compiled']:.0f} | "
                     f"{r['ratio_vm_over_compiled']:.1f} |")
    lines += ["", "![time per grid point against m](bench.png)"]
    fr, cs, pc = rep["first_run"], rep["cached_startup"], rep["paper_cli"]
    lines += ["", "## Start-up", "",
              f"- First run of a structure: SX kernels {fr['kernels_s']:.2f} s, C source {fr['generate_s']:.2f} s, "
              f"compile {fr['compile_s']:.2f} s, load {fr['load_s']:.3f} s: {fr['total_s']:.2f} s.",
              f"- From the disk cache: {cs['startup_s']:.3f} s after {cs['imports_s']:.2f} s of imports; a cached "
              f"`dlcc paper --no-plots` takes {pc['paper_s']:.2f} s, {pc['added_s']:.2f} s beyond the imports."]
    if "optimiser" in rep:
        from . import optimiser as optim_bench

        lines += ["", "## The optimiser", "", *(f"- {line}." for line in optim_bench.summary(rep["optimiser"]))]
    if "spatial" in rep:
        sp = rep["spatial"]
        lines += ["", f"## A URDF arm: `{sp['config']}` ({sp['joints']} joints)", "",
                  f"First run in a fresh process with an empty cache {sp['first_run_s']:.1f} s, with the cache warm "
                  f"{sp['warm_cache_run_s']:.2f} s.", "",
                  "| m | `evaluate()` per point | Pinocchio loop per point | torques agree to |",
                  "|---:|---:|---:|---:|"]
        for r in sp["grids"]:
            pin = r.get("pinocchio")
            lines.append(f"| {r['m']:g} | {_time(r['evaluate_ns_per_point'] * 1e-9)} | "
                         + (f"{_time(pin['ns_per_point'] * 1e-9)} | {pin['torque_agreement_relative']:.0e} |"
                            if pin else "– | – |"))
    if "guaranteed" in rep:
        from . import guaranteed as guaranteed_bench

        lines += ["", "## The guaranteed load", "",
                  "`guaranteed(result, PAPER_TOLERANCES)` (±10 % on the link masses and inertias, ±5 % on the motor "
                  "constants) against `evaluate()` of the same case and grid, timed alternately, both compiled "
                  "(pipeline/guaranteed_library.py). Medians.", "",
                  *guaranteed_bench.markdown(rep["guaranteed"], _time)]
    lines += ["", "## Targets", "", "| what | measured | target | met |", "|---|---:|---:|---|"]
    for key, t in rep["targets"].items():
        target = t["target"]
        goal = f"{target[0]:g}–{target[1]:g}" if isinstance(target, list) else f"{target:g}"
        lines.append(f"| {_TARGETS.get(key, key)} | {t['value']:.3g} | {goal} | {'yes' if t['met'] else '**no**'} |")
    return "\n".join(lines) + "\n"


def _time(seconds: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds * 1e9:.3g} ns"


def user_table(rep: dict[str, Any]) -> list[str]:
    """bench.md's first table: per grid size, one call of each path (per design for evaluate_many)."""
    head = ("| m | kernel | `evaluate()` | `evaluate_many`, per design (its C call) | the same, `outputs=\"loads\"` "
            "| CasADi VM | numpy | Pinocchio loop |")
    lines = [head, "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rep["grids"]:
        pin = _time(r["pinocchio"]["median_s"]) if "pinocchio" in r else "–"
        lines.append(f"| {r['m']:g} | {_time(r['compiled']['median_s'])} | {_time(r['evaluate']['median_s'])} | "
                     f"{_many_cell(r['evaluate_many'])} | {_many_cell(r['evaluate_many_loads'])} | "
                     f"{_time(r['vm']['median_s'])} | {_time(r['numpy']['median_s'])} | {pin} |")
    return lines


def _many_cell(many: dict[str, Any]) -> str:
    cell = _time(many["median_s"] / many["designs"])
    kernel = many.get("kernel_us_per_design")
    return cell if kernel is None else f"{cell} ({_time(kernel * 1e-6)})"


def single_threaded() -> bool:
    """Whether this process started with one BLAS thread (SINGLE_THREAD_ENV set before numpy loaded)."""
    return all(os.environ.get(k) == v for k, v in SINGLE_THREAD_ENV.items())


def run_in_child(args: argparse.Namespace) -> int:
    """`dlcc bench` again in a fresh interpreter with one BLAS thread (set before numpy loads)."""
    cmd = [sys.executable, "-m", "dlcc_sym.cli", "bench", "--out", args.out, "--case", args.case, "--repeat",
           str(args.repeat)] + (["--large"] if args.large else []) + (["--no-optimiser"] if args.no_optimiser else [])
    return subprocess.run(cmd, env=dict(os.environ, **SINGLE_THREAD_ENV)).returncode
