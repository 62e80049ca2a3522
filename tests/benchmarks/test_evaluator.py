"""`dlcc bench`'s figure (benchmarks/evaluator.py), drawn from the committed reports/bench.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.evaluator import plot

REPORTS = Path(__file__).resolve().parents[2] / "reports"


def test_the_bench_figure_keeps_its_legend_off_the_lines():
    """bench.png's legend sat over the VM's and Pinocchio's points at m = 1e4. No line's data point lies under it."""
    report = json.loads((REPORTS / "bench.json").read_text())
    fig = plot(report["grids"], report["case"])
    fig.draw_without_rendering()
    (ax,) = fig.axes
    box = ax.get_legend().get_window_extent()
    lines = [ln for ln in ax.get_lines() if ln.get_label() and not ln.get_label().startswith("_")]
    assert len(lines) >= 8
    for ln in lines:
        shown = ln.get_transform().transform(np.column_stack(ln.get_data()))
        under = (shown[:, 0] >= box.x0) & (shown[:, 0] <= box.x1) & (shown[:, 1] >= box.y0) & (shown[:, 1] <= box.y1)
        assert not under.any(), ln.get_label()


def test_the_timed_user_calls_run_compiled_on_a_cold_cache(cases, monkeypatch):
    """On an empty cache a call runs on CasADi's virtual machine while its library compiles in the background:
    bench.md's `evaluate()` at m = 40 timed that (7.12 ms against the kernel's 136 µs). The bench's timings of
    what users call compile first and never reach the virtual machine. (The cache looks empty to the lookup that
    decides; the library itself comes from the run's cache, compiled once.)"""
    import dataclasses

    from benchmarks import evaluator
    from dlcc_sym.compiled import runtime
    from dlcc_sym.compiled.kernels import Kernels
    from dlcc_sym.pipeline.evaluate import evaluate

    c = cases["case1"]
    monkeypatch.setenv("DLCC_BACKEND", "vm")
    out_c = {"q": np.asarray(evaluate(c.robot, dataclasses.replace(c.task, grid=40), c.redundancy,
                                      c.options).motion.q).T}
    monkeypatch.delenv("DLCC_BACKEND")
    monkeypatch.delenv("DLCC_COMPILE", raising=False)  # the default, as `dlcc bench` runs
    monkeypatch.setattr("dlcc_sym.compiled.background.submit", lambda *a, **k: True)  # no detached runner
    monkeypatch.setattr(runtime, "cached_library", lambda k: None)  # a cold cache, as `ready` sees it
    monkeypatch.setattr(runtime, "_compiled", {})
    monkeypatch.setattr(runtime, "_submitted", set())
    monkeypatch.setattr(evaluator, "MANY_POINTS", 80)
    on_vm = []
    real = Kernels.vm_trajectory
    monkeypatch.setattr(Kernels, "vm_trajectory", lambda self, m: on_vm.append(m) or real(self, m))
    rows = evaluator._user_paths(c, 40, 1, out_c, lambda: None)
    assert rows["evaluate"]["median_s"] > 0 and rows["evaluate_many"]["designs"] == 2
    assert on_vm == []


def test_the_cached_paper_run_is_timed_against_the_imports_alternately(monkeypatch):
    """A cached `dlcc paper` beyond the imports read -0.37 s: three imports timed, then three commands, on a machine
    whose load fell in between. On a clock where every run takes 0.1 s less than the one before, a command that
    takes 0.5 s beyond its imports is reported 0.4 s beyond them (a pair's runs are one step apart), not 0.2 s."""
    from benchmarks import evaluator, timing

    clock = [0.0]
    runs = []

    def run(cmd, **kwargs):
        paper = "paper" in cmd
        clock[0] += (2.5 if paper else 2.0) - 0.1 * len(runs)
        runs.append(paper)

    monkeypatch.setattr(evaluator.subprocess, "run", run)
    monkeypatch.setattr(timing.time, "perf_counter", lambda: clock[0])
    monkeypatch.setattr(evaluator.time, "perf_counter", lambda: clock[0])
    got = evaluator._paper_cli()
    assert runs[0] and runs[1:] == [False, True] * 5  # the cache filled, then imports and commands in turn
    assert got["added_s"] == pytest.approx(0.4)


def test_the_targets_read_the_goals_and_ipopt_per_iteration():
    """The kernel's goal is 200 ns per point at m = 1e5 (bench.md's table said 100), and IPOPT's time per iteration
    at Case 1, K = 8 is a target of its own (below 14 ms): the median over the warm runs of CPU time / iterations,
    the wall time's beside it."""
    from benchmarks.evaluator import _targets

    row = {"m": 100_000, "compiled_reused_outputs": {"ns_per_point": 150.0}, "compiled": {"ns_per_point": 170.0,
                                                                                          "median_s": 0.017},
           "ratio_numpy_over_compiled": 1000.0, "evaluate_vs_kernel": {"ratio": 1.0}, "evaluate": {"median_s": 0.02}}
    runs = [{"case": "case1", "K": 8, "ipopt": [{"wall_s": 0.52, "cpu_s": 0.5, "iterations": 40},
                                                 {"wall_s": 0.5, "cpu_s": 0.52, "iterations": 40},
                                                 {"wall_s": 0.9, "cpu_s": 0.6, "iterations": 40}]},
            {"case": "case2", "K": 8, "ipopt": [{"wall_s": 0.9, "cpu_s": 0.9, "iterations": 40}]}]
    rep = {"grids": [row], "analysis": {}, "first_run": {"total_s": 3.0}, "paper_cli": {"added_s": 0.5},
           "optimiser": {"warm": {"runs": runs}}}
    t = _targets(rep)
    assert t["ns_per_point_at_1e5"]["target"] == 200.0 and t["ns_per_point_at_1e5"]["met"]
    ipopt = t["ipopt_ms_per_iteration_case1_k8"]
    assert ipopt["value"] == pytest.approx(13.0) and ipopt["wall_ms"] == pytest.approx(13.0) and ipopt["met"]
