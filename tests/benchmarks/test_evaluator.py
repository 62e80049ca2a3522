"""`dlcc bench`'s figure (benchmarks/evaluator.py), drawn from the committed reports/bench.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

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
