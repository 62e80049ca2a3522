"""The free time law (`optim.law_nlp`, `optim.free_law`): optima re-checked by the ordinary evaluator with the
optimised law as a spline time law, never below the configured law, and the refusals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlcc_sym.model.timelaw import spline_fit
from dlcc_sym.pipeline.evaluate import evaluate
from optim.free_law import max_load, min_time, shortest
from optim.law_nlp import LawSettings, law_task
from optim.nlp import OptimError, fine_task


@pytest.fixture(autouse=True)
def _vm(monkeypatch):
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # every structure here is new: the VM, not a compile per test


def test_an_optimum_is_what_the_evaluator_gives_for_its_law(cases):
    """The largest load at T: the NLP's optimum equals the evaluator's on its grid with the law as a spline time
    law, its 10x grid loses < 0.1 %, and it carries at least the cubic (a member of the family)."""
    case = cases["case2"]
    task = dataclasses.replace(case.task, grid=8)
    settings = LawSettings(law_coefficients=8)
    r = max_load(case.robot, task, case.redundancy, case.options, settings)
    assert r.optimised.m_load == pytest.approx(r.load_nlp, rel=1e-6)
    assert r.fine_drop < 1e-3
    again = evaluate(case.robot, fine_task(law_task(task, r.settings, r.law, r.duration)), case.redundancy,
                     case.options)
    assert again.m_load == r.fine.m_load
    cubic = evaluate(case.robot, law_task(task, r.settings, spline_fit("cubic", 8), r.duration), case.redundancy,
                     case.options)
    assert r.m_load > cubic.m_load * 1.2
    assert np.all(np.diff(r.law) >= 0) and r.law[0] == r.law[1] == 0 and r.law[-1] == r.law[-2] == 1


def test_the_shortest_time_carries_the_load_on_the_fine_grid(cases):
    case = cases["case2"]
    task = dataclasses.replace(case.task, grid=8)
    settings = LawSettings(law_coefficients=8)
    r = min_time(case.robot, task, case.redundancy, case.options, settings, 30.0)
    quoted = r.quoted
    fine = evaluate(case.robot, fine_task(law_task(task, r.settings, r.law, quoted)), case.redundancy, case.options)
    assert fine.m_load >= 30.0 and quoted >= r.duration

    def cubic(t: float) -> float:
        return evaluate(case.robot, law_task(task, r.settings, spline_fit("cubic", 8), t), case.redundancy,
                        case.options).m_load

    assert quoted < 0.9 * shortest(cubic, 30.0, task.duration)


def test_a_singular_end_the_law_cannot_move_is_refused_at_once(cases):
    case = cases["case1"]  # the straight line ends with the arm stretched
    with pytest.raises(OptimError, match="straight-line resolution ends at a singular pose"):
        max_load(case.robot, dataclasses.replace(case.task, grid=6), case.redundancy, case.options,
                 LawSettings(law_coefficients=6))


def test_the_rests_at_both_ends_bound_the_free_law():
    """The start pose is fixed whatever the law, so the robot standing in it before t = 0 bounds every law: the
    lever rule at rest about the front edge (`tests/pipeline/test_rests.py`, written from the geometry). The free
    law would accelerate the base forward at 0⁺, leaning it back, to carry more there."""
    import importlib.util
    from pathlib import Path

    from dlcc_sym import BasePosition, Options, Redundancy

    spec = importlib.util.spec_from_file_location("rests", Path(__file__).parents[1] / "pipeline" / "test_rests.py")
    rests = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rests)
    robot, red, options = rests._robot(), Redundancy(BasePosition()), Options(counted="tipover")
    task = rests._task(rests.OUT, rests.IN, grid=8)
    at_rest = rests._lever_rule(robot, rests._ik(robot, rests.OUT[2:], rests.OUT[:2], 1))
    r = max_load(robot, task, red, options, LawSettings(law_coefficients=8, max_drop=1.0))
    assert r.load_nlp <= at_rest * (1 + 1e-7)
    assert r.load_nlp == pytest.approx(r.optimised.m_load, rel=1e-6)
