"""The optimiser on a spatial arm (three tool coordinates, gravity): a yaw–pitch–pitch arm on the paper's base
with F prescribed, its correction found by IPOPT and checked by the ordinary evaluator (a different integrator on
the same grid) and on the 10x grid; never below the straight line."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import pytest
from conftest import YPP

from dlcc_sym.chain.structure import get_model, structure_of
from dlcc_sym.io.presets import PAPER_SUPPORT, paper_robot
from dlcc_sym.model.redundancy import BasePosition, Redundancy
from dlcc_sym.model.robot import Motor
from dlcc_sym.model.task import Task
from dlcc_sym.pipeline.evaluate import Options, evaluate
from dlcc_sym.spatial.urdf import load_arm
from optim import nlp
from optim.nlp import OptimSettings, optimize


def _case(path: Path, offset: tuple[float, float] = (0.0, 0.0)):
    """The arm on the paper's base, its base_link 0.3 m up at F moved by `offset` (m, base frame), F and the tool
    moving so that the heading turns."""
    arm = load_arm(path, "mount", "tool")
    base = paper_robot()
    mount = np.eye(4)
    mount[:3, 3] = [base.base.l0 + offset[0], offset[1], 0.3]
    support = dataclasses.replace(PAPER_SUPPORT, h_arm=0.0)  # the URDF gives the bodies' heights
    robot = dataclasses.replace(base, links=(), urdf=arm, mount=tuple(map(tuple, mount)),
                                arm_motors=tuple(Motor(lim.effort, lim.velocity) for lim in arm.limits),
                                support=support)
    red = Redundancy(BasePosition())
    q0 = np.array([0.0, 0.0, 0.0, 0.3, -0.6, 1.2])
    probe = Task(((0.0,) * 5,) * 2, (1.0,), tool_coordinates=3)
    model = get_model(structure_of(robot, probe, red))
    x0 = np.asarray(model.kinematics(q0, robot.parameter_vector())[0]).ravel()
    x1 = x0 + np.array([0.5, 0.25, 0.1, 0.5, 0.25])
    task = Task((tuple(x0), tuple(x1)), (2.0,), grid=16, q0=tuple(q0), tool_coordinates=3)
    return robot, task, red


@pytest.fixture(scope="module")
def urdf_path(tmp_path_factory):
    path = Path(tmp_path_factory.mktemp("urdf")) / "ypp.urdf"
    path.write_text(YPP)
    return path


@pytest.fixture(scope="module")
def case(urdf_path):
    return _case(urdf_path)


def test_the_optimiser_works_on_a_spatial_arm(case):
    robot, task, red = case
    options = Options(counted="arm+wheels")
    fixed = evaluate(robot, task, red, options)
    assert fixed.capacity.status == "ok" and 0 < fixed.capacity.m_load < 1e3
    res = optimize(robot, task, red, options, OptimSettings(coefficients=2, starts=1))
    assert res.coefficients.shape == (2, 2)  # x_f, y_f: two redundancy variables after three tool coordinates
    assert res.m_load >= fixed.capacity.m_load * (1 - 1e-9)  # never below the straight line it starts from
    assert res.agreement < 1e-4 * max(res.m_load, 1.0)  # the NLP's RK4 and the evaluator's scheme agree
    assert res.fine_drop < 0.05
    assert np.max(np.abs(res.coefficients)) > 1e-3  # it did move the base off the straight line


def test_a_disagreement_beyond_the_tolerance_is_a_warning_and_flagged_in_the_report(case, monkeypatch, caplog):
    """An evaluator that quotes 2 % more than the NLP's model (injected): `optimize` warns in one line naming both
    loads, and optim.md's table and targets say the tolerance is missed (before: a number in a table column)."""
    from dlcc_sym.pipeline.evaluate import Case
    from optim.report import CaseStudy, markdown

    robot, task, red = case
    real = nlp.evaluate_with

    def skewed(*args, name="optimised", **kwargs):
        res = real(*args, name=name, **kwargs)
        if not name.startswith("optimised"):  # the optimum on its grid and on the 10x grid alike
            return res
        return dataclasses.replace(res, capacity=dataclasses.replace(res.capacity, m_load=1.02 * res.m_load))

    monkeypatch.setattr(nlp, "evaluate_with", skewed)
    options = Options(counted="arm+wheels")
    with caplog.at_level(logging.WARNING, logger="dlcc"):
        res = optimize(robot, task, red, options, OptimSettings(coefficients=2, starts=1))
    assert not res.agrees and res.disagreement == pytest.approx(0.02 / 1.02, rel=1e-3)
    warned = [r.getMessage() for r in caplog.records if "differ by" in r.getMessage()]
    assert len(warned) == 1 and "\n" not in warned[0], warned
    assert f"{res.m_load_nlp:.6g} kg" in warned[0] and f"{res.m_load:.6g} kg" in warned[0]
    study = CaseStudy(Case("ypp", "", robot, task, red, options), options, res.fixed, [res], fixed_fine_grid=res.fixed)
    text = markdown([study], res.settings)
    assert "above the tolerance" in text and "**NOT met** at ypp K = 2" in text
