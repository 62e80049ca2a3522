"""What the guaranteed load costs beside the nominal evaluation (`dlcc bench`, reports/bench.md): per paper case and
grid, `evaluate()` and `guaranteed(result, PAPER_TOLERANCES)` timed alternately in one loop, both on compiled code
(the evaluator's library and the guaranteed load's, compiled before the timing), and their ratio."""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from typing import Any

from benchmarks.timing import alternated

GRIDS = (40, 1_000, 10_000)
TARGET_RATIO = 2.0
"""The guaranteed load's time over the nominal evaluation's it should stay within."""


def run(cases: tuple[str, ...] = ("case1", "case2"), grids: tuple[int, ...] = GRIDS, repeat: int = 15
        ) -> dict[str, Any]:
    """{"rows": per case and grid the medians (s) and guaranteed / nominal, "tolerances": PAPER_TOLERANCES',
    "load": the 1-minute load average at the start, "measured": when (UTC)}: the section says when and at what load
    it was measured, which may be a run of its own beside the rest of bench.md."""
    load, measured = os.getloadavg()[0], time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    from dlcc_sym.chain.structure import structure_of
    from dlcc_sym.io.presets import PAPER_TOLERANCES, paper_cases
    from dlcc_sym.pipeline import guaranteed_library
    from dlcc_sym.pipeline.evaluate import evaluate
    from dlcc_sym.pipeline.guaranteed import guaranteed

    old = os.environ.get("DLCC_COMPILE")
    os.environ["DLCC_COMPILE"] = "wait"  # both libraries compiled before any timing
    try:
        rows = []
        for c in (x for x in paper_cases() if x.name in cases):
            for m in grids:
                task = dataclasses.replace(c.task, grid=m)
                result = evaluate(c.robot, task, c.redundancy, c.options)
                g = guaranteed(result, PAPER_TOLERANCES)
                structure = structure_of(c.robot, task, c.redundancy)
                if {key[0] for key in guaranteed_library._ready if key[1] == structure} != {"base", "worst"}:
                    raise AssertionError("the guaranteed load's libraries did not load: not timing the VM")
                n = repeat if m <= 1_000 else max(3, repeat // 3)
                nominal, guar = alternated(lambda t=task, c=c: evaluate(c.robot, t, c.redundancy, c.options),
                                            lambda r=result: guaranteed(r, PAPER_TOLERANCES), n)
                rows.append({"case": c.name, "m": m, "nominal_s": nominal, "guaranteed_s": guar,
                             "ratio": guar / nominal, "m_load": result.m_load, "guaranteed_load": g.m_load})
                print(f"guaranteed {c.name} m={m}: nominal {nominal * 1e3:.3f} ms, guaranteed {guar * 1e3:.3f} ms, "
                      f"{guar / nominal:.1f}x", flush=True)
    finally:
        if old is None:
            os.environ.pop("DLCC_COMPILE", None)
        else:
            os.environ["DLCC_COMPILE"] = old
    return {"rows": rows, "tolerances": PAPER_TOLERANCES.describe(), "target_ratio": TARGET_RATIO, "load": load,
            "measured": measured}


def markdown(rep: dict[str, Any], fmt: Callable[[float], str]) -> list[str]:
    """bench.md's section: when and at what load it was measured, then one row per case and grid."""
    when = (f"Measured {rep['measured']} at load {rep['load']:.1f} (the 1-minute load average at its start); compare "
            "its ratios, not its times, with the sections above where the loads differ." if "load" in rep else
            "The load of this section's run was not recorded.")
    lines = [when, "", "| case | m | `evaluate()` | `guaranteed()` | guaranteed / nominal |",
             "|---|---:|---:|---:|---:|"]
    for r in rep["rows"]:
        lines.append(f"| {r['case']} | {r['m']:g} | {fmt(r['nominal_s'])} | {fmt(r['guaranteed_s'])} | "
                     f"{r['ratio']:.1f} |")
    return lines
