"""`dlcc bench`'s spatial part: a 7-joint URDF arm on the base (examples/panda_on_base.toml, its path on finer grids).

Measures the first run in a fresh process with an empty disk cache (the SX model, the C source, the compiler), the
same run with the cache warm, `evaluate()` per grid point at m = 40, 1e3, 1e4, and the Pinocchio loop a robotics
engineer would write on the same motion (`reference.pinocchio_spatial`: rnea without and with the load at every
point, the wheel torques from the ground wrench, the load interval per motor), after checking that its torques
agree with ours.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

GRIDS = (40, 1_000, 10_000)
CONFIG = "panda_on_base.toml"


def _config_path() -> Path | None:
    here = Path(__file__).resolve().parents[1] / "examples" / CONFIG
    return here if here.is_file() else None


def _first_run(path: Path, cache: str) -> float:
    """s, a fresh process evaluating the config once with the disk cache at `cache`."""
    code = ("import time; t = time.perf_counter(); from dlcc_sym.io import config; "
            f"config.run(config.load({str(path)!r})); print(time.perf_counter() - t)")
    env = {**os.environ, "DLCC_CACHE_DIR": cache}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def run(median_time: Callable[[Callable[[], Any], int, float], tuple[float, list[float]]], repeat: int = 5
        ) -> dict[str, Any] | None:
    """The spatial rows of bench.json, or None where the example config is not at hand (an installed package).
    `median_time(fn, repeat, budget)` is the benchmark's own timer (`evaluator._median_time`)."""
    import numpy as np

    from dlcc_sym.io import config
    from dlcc_sym.pipeline.evaluate import evaluate
    from dlcc_sym.reference import pinocchio_ref, pinocchio_spatial

    path = _config_path()
    if path is None:
        return None
    case = config.load(path)
    with tempfile.TemporaryDirectory() as tmp:
        cold = _first_run(path, tmp)
        warm = _first_run(path, tmp)
    report: dict[str, Any] = {"config": f"examples/{CONFIG}", "joints": case.robot.n,
                              "first_run_s": cold, "warm_cache_run_s": warm, "grids": []}
    for m in GRIDS:
        task = dataclasses.replace(case.task, grid=m)
        result = evaluate(case.robot, task, case.redundancy, case.options)
        med = median_time(lambda t=task: evaluate(case.robot, t, case.redundancy, case.options), repeat, 20.0)[0]
        row: dict[str, Any] = {"m": m, "evaluate_s": med, "evaluate_ns_per_point": med / m * 1e9,
                               "m_load_kg": result.capacity.m_load}
        if pinocchio_ref.available() and m <= 1_000:
            robot, ml = case.robot, case.options.trial_load
            models = (pinocchio_spatial.build_model(robot, robot.ee_mass),
                      pinocchio_spatial.build_model(robot, robot.ee_mass + ml))
            mo = result.motion
            tau_nl, tau_l = pinocchio_spatial.joint_torques(robot, models, mo.q, mo.qdot, mo.qddot)
            scale = float(np.max(np.abs(result.torques.tau_nl)))
            agree = float(max(np.max(np.abs(tau_nl - result.torques.tau_nl)),
                              np.max(np.abs(tau_l / ml - result.torques.tau_l)))) / scale
            counted = result.capacity.counted

            def pin_loop(mo=mo, models=models, speeds=result.torques.speeds, counted=counted, robot=robot,
                         ml=ml) -> float:
                return pinocchio_spatial.loop(robot, models, mo.q, mo.qdot, mo.qddot, speeds, counted, ml)

            med_p = median_time(pin_loop, 3, 20.0)[0]
            row["pinocchio"] = {"median_s": med_p, "ns_per_point": med_p / m * 1e9,
                                "torque_agreement_relative": agree}
            row["ratio_evaluate_over_pinocchio"] = med / med_p
        report["grids"].append(row)
        print(f"spatial ({case.robot.n} joints) m={m:>6}: evaluate() {row['evaluate_ns_per_point']:9.1f} ns/pt"
              + (f", pinocchio loop {row['pinocchio']['ns_per_point']:9.1f} ns/pt (torques agree to "
                 f"{row['pinocchio']['torque_agreement_relative']:.1e})" if "pinocchio" in row else ""), flush=True)
    print(f"spatial first run (fresh cache, own process) {cold:.2f} s, warm cache {warm:.2f} s", flush=True)
    return report
