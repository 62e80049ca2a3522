"""The study figures: units on the key axes, a failed design not joined to the line, legends beside the data."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym.study import keys, run
from dlcc_sym.study.plots import search_plot, sweep_plot
from dlcc_sym.study.search import Search

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize(("key", "unit"), [
    ("trajectory.duration", "s"), ("arm.links[1].length", "m"), ("arm.links[0].mass", "kg"),
    ("motors.arm.stall_torque", "N·m"), ("motors.joint2.no_load_speed", "rad/s"), ("base.inertia", "kg·m²"),
    ("trajectory.waypoints[1].x_e", "m"), ("trajectory.waypoints[0].alpha_deg", "deg"),
    ("trajectory.waypoints[1].theta3", "rad"), ("trajectory.grid", "points"), ("base.support.mu", ""),
])
def test_key_units(key, unit):
    assert keys.unit(key) == unit
    assert keys.label(key) == (f"{key} [{unit}]" if unit else key)


def _study(*vary: str, samples: int | None = None) -> run.Study:
    return run.make_study(EXAMPLES / "paper_case1.toml", list(vary), samples=samples)


def _rows(study: run.Study, m) -> list[run.Row]:  # noqa: ANN001
    """Rows with m_load = m(values), or failed where m gives None."""
    out = []
    for d in study.designs:
        value = m(*d.values)
        out.append(run.Row(d.number, d.values, math.nan, "failed", detail="x") if value is None else
                   run.Row(d.number, d.values, value, "ok", "joint1", 1, 0.0))
    return out


def test_a_one_key_sweep_breaks_its_line_at_a_failed_design_and_labels_the_unit():
    """The one-key line joined a failed design, plotted at 0, to its neighbours: a dive to 0 that no design has."""
    study = _study("trajectory.duration=1:3:5")
    rows = _rows(study, lambda d: None if d == 2.0 else 10 * d)
    ax = sweep_plot(study, rows).axes[0]
    (line,) = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    y = np.asarray(line.get_ydata(), dtype=float)
    assert np.isnan(y[2]) and np.all(y[[0, 1, 3, 4]] == [10, 15, 25, 30])  # no segment through (2, 0)
    assert ax.get_xlabel() == "trajectory.duration [s]"


def _covered(fig, ax) -> int:
    """How many of the axes' scatter points lie under its legend, in display coordinates."""
    fig.canvas.draw()
    box = ax.get_legend().get_window_extent()
    points = np.vstack([c.get_offsets() for c in ax.collections])
    shown = ax.transData.transform(points)
    return int(np.sum((shown[:, 0] >= box.x0) & (shown[:, 0] <= box.x1) & (shown[:, 1] >= box.y0)
                      & (shown[:, 1] <= box.y1)))


def test_a_latin_hypercube_panel_keeps_its_legend_off_the_designs():
    """With 200 designs over two ranges the legend sat over some of them."""
    study = _study("motors.arm.stall_torque=40:120", "base.mass=30:80", samples=200)
    rows = _rows(study, lambda torque, mass: torque - 0.1 * mass if torque > 45 else None)
    fig = sweep_plot(study, rows)
    last = fig.axes[-1]
    assert _covered(fig, last) == 0
    assert [ax.get_xlabel() for ax in fig.axes] == ["motors.arm.stall_torque [N·m]", "base.mass [kg]"]


def test_the_search_curve_labels_the_unit_and_keeps_its_legend_off_the_curve():
    curve = [(x, 40 * x) for x in np.linspace(0.5, 3.0, 40)]
    row = run.Row(1, (1.25,), 50.0, "ok", "joint2", 40, 1.9)
    found = Search(keys.DURATION, 50.0, 2.0, 1.25, row, 1, True, (1.249, 1.25), 1e-3, curve=curve, evaluations=40)
    fig = search_plot(found)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "trajectory.duration [s]"
    fig.canvas.draw()
    box = ax.get_legend().get_window_extent()
    shown = ax.transData.transform(np.asarray(curve))
    assert not np.any((shown[:, 0] >= box.x0) & (shown[:, 0] <= box.x1) & (shown[:, 1] >= box.y0)
                      & (shown[:, 1] <= box.y1))
