"""The optimiser's report (`optim.report`: optim.md and the compare figure), on studies built from
evaluations alone (no IPOPT): each curve labelled with its own result and grid, the wheels said to be counted
whenever they are, and a config's report that does not speak of the paper."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dlcc_sym import Options, evaluate
from dlcc_sym.io.presets import PAPER_SUPPORT
from dlcc_sym.model.correction import PathCorrection
from optim.nlp import OptimResult, OptimSettings, optimiser_task
from optim.report import CaseStudy, compare_figure, markdown

WHEELS = Options(counted="arm+wheels")


def test_compare_figure_labels_each_curve_with_its_own_result(cases, monkeypatch):
    """reports/optim/case2_compare.png called the free-base bound "optimised" (44.61 kg, while the table's optimised
    is the best family member, 44.367 kg) and cut the load curves at 4x m_load without saying so. Built here from
    three evaluated resolutions with different loads (no IPOPT): each curve must carry its own result's data and
    label, and the figure must state the cut."""
    from optim.nlp import OptimResult, optimiser_task
    from optim.report import CaseStudy, compare_figure

    monkeypatch.setenv("DLCC_BACKEND", "vm")
    c = cases["case2"]
    grid = optimiser_task(dataclasses.replace(c.task, grid=8), OptimSettings(coefficients=1))

    def member(k: int, shift: float) -> OptimResult:
        settings = OptimSettings(coefficients=k)
        coef = np.zeros((2, k))
        coef[1, :] = shift

        def on_grid(cf: np.ndarray):
            task = dataclasses.replace(grid, correction=PathCorrection(k), coefficients=tuple(map(tuple, cf)))
            return evaluate(c.robot, task, c.redundancy, WHEELS)

        run, fixed = on_grid(coef), on_grid(np.zeros((2, k)))
        return OptimResult(settings, coef, run.m_load, fixed, run, run, [0.0], ["Solve_Succeeded"], [0])

    family, bound = member(1, 0.1), member(3, 0.2)
    assert len({family.fixed.m_load, family.m_load, bound.m_load}) == 3
    study = CaseStudy(c, WHEELS, family.fixed, families=[family], bound=bound)
    ax = compare_figure(study).axes[1]
    curves = {line.get_label().split(":")[0]: line for line in ax.get_lines() if "m_load" in line.get_label()}
    assert set(curves) == {"straight line", "optimised, K = 1", "free base, K = 3"}
    top = ax.get_ylim()[1]
    for key, res in (("straight line", family.fixed), ("optimised, K = 1", family.optimised),
                     ("free base, K = 3", bound.optimised)):
        assert f"{res.m_load:.3f} kg" in curves[key].get_label()
        shown, true = np.asarray(curves[key].get_ydata()), res.capacity.allowable_min
        below = true < top
        assert np.allclose(shown[below], true[below]) and np.all(shown[~below] >= top)  # cut only above the top
    assert top == pytest.approx(4 * max(family.m_load, bound.m_load, family.fixed.m_load))
    assert any(f"cut at {top:.4g} kg" in text.get_text() for text in ax.texts)


def _study(case, options: Options, grid: int = 8, k: int = 1, shift: float = 0.05) -> CaseStudy:
    """A study whose "optimum" is the straight line moved by `shift` in the last variable, on a short grid."""
    task = dataclasses.replace(case.task, grid=grid)
    case = dataclasses.replace(case, task=task)
    on = optimiser_task(task, OptimSettings(coefficients=k))
    r = len(task.waypoints[0]) - 2

    def run(coef: np.ndarray, name: str):
        t = dataclasses.replace(on, correction=PathCorrection(k), coefficients=tuple(map(tuple, coef)))
        return evaluate(case.robot, t, case.redundancy, options, name=name)

    coef = np.zeros((r, k))
    coef[-1, :] = shift
    fixed, moved = run(np.zeros((r, k)), "fixed"), run(coef, "optimised")
    member = OptimResult(OptimSettings(coefficients=k), coef, moved.m_load, fixed, moved, moved, [0.0],
                         ["Solve_Succeeded"], [0])
    return CaseStudy(case, options, evaluate(case.robot, task, case.redundancy, options, name="fixed_task"),
                     families=[member], fixed_fine_grid=evaluate(case.robot, dataclasses.replace(task, grid=10 * grid),
                                                                 case.redundancy, options))


@pytest.fixture
def vm(monkeypatch):
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # no compile for these short grids


def test_wheels_are_said_to_be_counted_whenever_they_are(cases, vm):
    """optim.md tested counted == ["arm+wheels"], so arm+wheels+tipover was told "the wheel motors are not
    counted"."""
    c = cases["case1"]
    tip = _study(dataclasses.replace(c, robot=dataclasses.replace(c.robot, support=PAPER_SUPPORT)),
                 Options(counted="arm+wheels+tipover"))
    text = markdown([tip], OptimSettings())
    assert "**Counted: arm+wheels+tipover** — the wheel motors are counted" in text and "not counted" not in text
    arm = markdown([_study(c, Options(counted="arm"))], OptimSettings())
    assert "the wheel motors are not counted" in arm


def test_a_study_counting_tipover_names_it_among_the_nlps_limits(cases, vm):
    """With tip-over counted, optim.md said the NLP constrains "every counted joint's torque" and listed the
    support's edges in a table of "smallest allowable load per counted motor"; the NLP has their rows too."""
    c = cases["case1"]
    tip = _study(dataclasses.replace(c, robot=dataclasses.replace(c.robot, support=PAPER_SUPPORT)),
                 Options(counted="arm+wheels+tipover"))
    text = " ".join(markdown([tip], OptimSettings()).split())
    assert "constrains every counted limit" in text and "inside every support edge by the margin (tip-over)" in text
    assert "per counted limit on its 10x grid" in text and "| limit | smallest allowable load [kg] |" in text
    assert "per counted motor" not in text and "| tipover_e1 |" in text
    motors = " ".join(markdown([_study(c, Options(counted="arm+wheels"))], OptimSettings()).split())
    assert "constrains every counted limit" in motors and "tip-over" not in motors


def test_a_configs_report_does_not_speak_of_the_paper(cases, vm):
    """A config's optim.md linked a paper.md that `dlcc optimize CONFIG` does not write, and said "Case 1's arm is
    straight at t = T" of any robot."""
    s = _study(cases["case2"], Options(counted="arm+wheels"))
    own = markdown([s], OptimSettings(), source="`examples/three_link.toml`")
    assert "paper.md" not in own and "Case 1" not in own
    assert "Generated by `dlcc optimize` on `examples/three_link.toml`; every number" in own
    paper = markdown([s], OptimSettings())
    assert "[paper.md](paper.md)" in paper and "Case 1's arm is straight at t = T" in paper


def test_the_compare_legend_says_which_grid_each_load_is_on(cases, vm):
    """Case 1's optimiser grid holds the singular t = T: the straight line carries 0 kg there while the table
    (the task's grid) says more; the legend said "straight line: m_load 0.000 kg" alone."""
    s = _study(cases["case1"], Options(counted="arm+wheels"))
    fixed, task_grid = s.best.fixed, s.fixed_paper_grid
    assert fixed.m_load < task_grid.m_load  # the end point's singularity, on the optimiser's grid only
    ax = compare_figure(s).axes[1]
    labels = {line.get_label().split(":")[0]: line.get_label() for line in ax.get_lines()
              if "m_load" in line.get_label()}
    points = len(fixed.motion.t)
    assert labels["straight line"] == (f"straight line: m_load {fixed.m_load:.3f} kg on {points} points; "
                                       f"{task_grid.m_load:.3f} kg on the task's {len(task_grid.motion.t)}")
    assert labels["optimised, K = 1"].endswith(f"kg on {len(s.best.optimised.motion.t)} points")
    assert "optimiser grid" in ax.get_legend().get_title().get_text()
    assert ax.get_ylabel() == "allowable load, min over the counted limits [kg]"


def test_a_fixed_resolution_that_carries_nothing_gives_a_report(cases, vm):
    """optim.md divided the best member's load by the fixed resolution's on the task's grid: where that is 0 kg (a
    joint leaves its range along the straight line) `dlcc optimize` stopped with a ZeroDivisionError and wrote no
    optim.md."""
    c = cases["case1"]
    robot = dataclasses.replace(c.robot, joint_ranges=((-1.2, 0.0), (-math.pi, math.pi)))
    s = _study(dataclasses.replace(c, robot=robot), WHEELS)
    assert s.fixed_paper_grid.m_load == 0 and s.fixed_fine_grid.m_load == 0
    text = " ".join(markdown([s], OptimSettings()).split())
    assert "against 0.000 kg for the fixed resolution on the task's grid" in text


def test_a_start_that_did_not_converge_is_said_in_the_table(cases, vm):
    """A K whose second IPOPT start stopped short (Maximum_WallTime_Exceeded: Case 1 with Coulomb friction, whose
    sign(q̇) is not smooth at q̇ = 0, ran 510 s from a random start): the table's IPOPT cell added its time and
    iterations into the optimum's, '512.36 s, 234 iterations', and did not say that a start failed; it says so, and
    that its iterate was not evaluated (the row's load is the evaluator's on the converged run's coefficients)."""
    study = _study(cases["case1"], WHEELS)
    member = dataclasses.replace(study.families[0], solve_seconds=[2.04, 510.32], iterations=[37, 197],
                                 statuses=["Solve_Succeeded", "Maximum_WallTime_Exceeded"])
    text = markdown([dataclasses.replace(study, families=[member])], OptimSettings())
    row = next(line for line in text.splitlines() if line.startswith("| optimised, K = 1"))
    assert row.endswith("| 512.36 s, 234 iterations; 1 of 2 starts not converged (Maximum_WallTime_Exceeded), "
                        "not evaluated |")
    assert f"| {member.optimised.m_load:.3f} |" in row
