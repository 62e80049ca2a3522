"""pipeline.grid_check: the case again on the 10x grid, and what it says where that grid finds a lower load."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import GRID

from dlcc_sym import evaluate
from dlcc_sym.model.joint_trajectory import from_arrays
from dlcc_sym.pipeline import grid_check as gc
from dlcc_sym.pipeline.joint_motion import evaluate_motion


def _result(cases, name: str, **task_changes):
    case = cases[name]
    task = dataclasses.replace(case.task, grid=GRID, **task_changes)
    return evaluate(case.robot, task, case.redundancy, case.options, name=name)


@pytest.mark.parametrize("include_end", [False, True])
def test_the_finer_grid_holds_every_point_of_the_grid(cases, include_end):
    """Every time of the grid is a time of the 10x grid (both end conventions), with ten times the points per
    interval: so the finer grid checks everything the grid checks."""
    coarse = _result(cases, "case2", include_end=include_end)
    fine = dataclasses.replace(coarse.task, grid=gc.finer(coarse.task).grid)
    t_fine = evaluate(coarse.robot, fine, coarse.redundancy, coarse.options).motion.t
    t = coarse.motion.t
    assert np.abs(t[:, None] - t_fine[None, :]).min(axis=1).max() < 1e-12
    assert np.isclose(np.diff(t_fine).max(), np.diff(t).max() / gc.FINE_FACTOR)
    assert np.isclose(t_fine[-1], 2.0) == include_end


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_the_finer_grid_never_carries_more(cases, name):
    """Its points include the grid's, so its load is at most the quoted one (to the integration's rounding)."""
    check = gc.grid_check(_result(cases, name))
    assert check.points == GRID * gc.FINE_FACTOR
    assert check.m_load <= check.quoted * (1 + 1e-9)
    assert check.drop >= -1e-9


def test_a_cubic_that_decelerates_hardest_at_the_end_is_flagged(cases):
    """Case 1's cubic law decelerates hardest at t = T, which the paper's grid (t_k = (k−1)·T/m) never reaches:
    the 10x grid finds its lowest load inside the grid's last interval, below the quoted load, and says so."""
    result = _result(cases, "case1")
    check = gc.grid_check(result)
    last = result.motion.t[-1]
    assert check.misses and check.m_load < result.m_load
    assert check.t > last and check.k == check.points
    assert f"{check.m_load:.3f} kg" in check.line() and "misses the worst point" in check.line()
    d = check.as_dict()
    assert d["misses"] and d["points"] == check.points and d["skipped"] is None


def test_nothing_to_say_where_the_finer_grid_agrees(cases):
    """Case 2 on the paper's 40 points decides at t = 0.3 s, far from the end: the 10x grid agrees within DROP_TOL
    and the table gets no line."""
    case = cases["case2"]
    check = gc.grid_check(evaluate(case.robot, case.task, case.redundancy, case.options))
    assert not check.misses and check.line() == ""


def test_a_finer_grid_too_large_is_not_evaluated(cases, monkeypatch):
    """Above MAX_FINE_POINTS the check is skipped and says so, instead of a long evaluation."""
    monkeypatch.setattr(gc, "MAX_FINE_POINTS", GRID * gc.FINE_FACTOR - 1)
    check = gc.grid_check(_result(cases, "case2"))
    assert check.skipped and not check.misses and "not done" in check.line()
    assert check.as_dict()["skipped"] == check.skipped


def test_a_joint_trajectory_has_no_finer_grid(robot):
    """A motion given by samples has nothing between them to evaluate: no check."""
    t = np.linspace(0.0, 1.0, 12)
    q = np.zeros((12, 3 + robot.n))
    q[:, 0] = 0.1 * t
    q[:, 3] = 0.3 + 0.2 * t
    q[:, 4] = 1.2
    assert gc.grid_check(evaluate_motion(robot, from_arrays(robot, t, q))) is None
