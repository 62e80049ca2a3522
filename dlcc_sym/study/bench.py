"""`dlcc sweep --bench`: designs per second of a sweep at m = 40 (the paper's Case 1, a duration grid) in one
process, with 2 worker processes and on a 2-worker Dask LocalCluster; writes reports/study_bench.json.

Each rate is end to end — the pool's or the cluster's start-up included, as a user sees it — over DESIGNS designs,
and again after the first batch came back (start-up excluded); the serial rate is the per-design cost of the
evaluation loop (config.from_dict + config.run per design).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

from ..io.config import DATA_DIR
from .run import BATCH_NOTE, cores, make_study, sweep

DESIGNS = 400


def _timed(label: str, fn) -> dict[str, Any]:
    t0 = time.perf_counter()
    outcome = fn()
    seconds = time.perf_counter() - t0
    return {"backend": label, "designs": outcome.evaluated, "seconds": seconds,
            "designs_per_second": outcome.evaluated / seconds, "first_batch_s": outcome.first[0],
            "designs_per_second_after_first_batch": outcome.steady_rate}


def run(designs: int = DESIGNS) -> dict[str, Any]:
    study = make_study(DATA_DIR / "paper_case1.toml", [f"trajectory.duration=1.5:3:{designs}"])
    rows = []
    load = _load()
    with tempfile.TemporaryDirectory() as tmp:
        sweep(study, Path(tmp) / "warm", jobs=1, progress=False, limit=5)  # the kernels in the disk cache
        rows.append(_timed("1 process", lambda: sweep(study, Path(tmp) / "serial", jobs=1, progress=False)))
        rows.append(_timed("2 processes", lambda: sweep(study, Path(tmp) / "jobs2", jobs=2, progress=False)))
        try:
            from distributed import LocalCluster
        except ImportError:
            rows.append({"backend": "LocalCluster, 2 workers", "skipped": "dask.distributed is not installed"})
        else:
            def on_cluster():
                with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
                    return sweep(study, Path(tmp) / "dask", scheduler=c.scheduler_address, progress=False)
            rows.append(_timed("LocalCluster, 2 workers", on_cluster))
    return {"case": "paper case1", "grid": 40, "designs": designs, "rows": rows, "cores": cores(),
            "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
            "load_average_before": load, "load_average_after": _load(),
            "note": "designs/s end to end (worker start-up included) and after the first batch; " + BATCH_NOTE
                    + ". Measured on a 2-core machine shared with other jobs (see the load averages): expect a "
                      "large run-to-run spread."}


def _load() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def table(rep: dict[str, Any]) -> str:
    lines = ["| backend | designs/s (end to end) | designs/s after the first batch | first batch back [s] | wall [s] |",
             "|---|---:|---:|---:|---:|"]
    for r in rep["rows"]:
        if "skipped" in r:
            lines.append(f"| {r['backend']} | skipped: {r['skipped']} | | | |")
        else:
            lines.append(f"| {r['backend']} | {r['designs_per_second']:.0f} | "
                         f"{r['designs_per_second_after_first_batch']:.0f} | {r['first_batch_s']:.2f} | "
                         f"{r['seconds']:.2f} |")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    out = Path(args.out or "reports")
    rep = run()
    out.mkdir(parents=True, exist_ok=True)
    path = out / "study_bench.json"
    path.write_text(json.dumps(rep, indent=1) + "\n")
    print(table(rep))
    print(f"wrote {path}")
    return 0
