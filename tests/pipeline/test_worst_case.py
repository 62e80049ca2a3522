"""The guaranteed load's worst case as one Function per structure (`pipeline.worst_case`, each limit's `worst`)
against the second implementation beside it, the sensitivities reduced in numpy (`guaranteed.bands`, `intervals`,
`_across`, still the path of a URDF arm with moving mass centres): the same intervals and codes at every state, to
rounding (the sums are taken in another order)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from conftest import YPP

from dlcc_sym import Motor, Options, ParameterError, Redundancy, Task, evaluate
from dlcc_sym.chain.structure import get_model, structure_of
from dlcc_sym.io.config import load
from dlcc_sym.io.presets import PAPER_TOLERANCES, paper_cases, paper_robot
from dlcc_sym.model.uncertainty import LinkTolerance, Tolerance, Uncertainty
from dlcc_sym.pipeline import guaranteed as guar
from dlcc_sym.pipeline.parameter_box import box, layout, support_corners
from dlcc_sym.pipeline.worst_case import without_worst_case, worst_function, worst_intervals
from dlcc_sym.spatial.urdf import load_arm

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
WIDE = Uncertainty(links=LinkTolerance(mass=Tolerance(0.1), com=Tolerance(0, 0.01), inertia=Tolerance(0.1)),
                   per_link=((2, LinkTolerance(mass=Tolerance(0.2))),), ee_mass=Tolerance(0.1),
                   base_mass=Tolerance(0.1), base_inertia=Tolerance(0.1), stall_torque=Tolerance(0.05),
                   no_load_speed=Tolerance(0.05))
ON_SUPPORT = dataclasses.replace(WIDE, h_base=Tolerance(0, 0.05), h_arm=Tolerance(0.1), margin=Tolerance(0.5))


def _ypp(tmp_path: Path):
    (tmp_path / "ypp.urdf").write_text(YPP)
    arm = load_arm(tmp_path / "ypp.urdf", "mount", "tool")
    base = paper_robot()
    mount = np.eye(4)
    mount[:3, 3] = [base.base.l0, 0.0, 0.3]
    robot = dataclasses.replace(base, links=(), urdf=arm, mount=tuple(map(tuple, mount)), ee_mass=0.3,
                                arm_motors=tuple(Motor(lim.effort, lim.velocity) for lim in arm.limits),
                                joint_friction=((0.5, 1.0), (0.3, 2.0), (0.2, 1.5)))
    red = guar_red = Redundancy(paper_cases()[0].redundancy.constraints[0])
    q0 = np.array([0.0, 0.0, 0.0, 0.3, -0.6, 1.2])
    probe = Task(((0.0,) * 5,) * 2, (1.0,), tool_coordinates=3)
    x0 = np.asarray(get_model(structure_of(robot, probe, red)).kinematics(q0, robot.parameter_vector())[0]).ravel()
    task = Task((tuple(x0), tuple(x0 + np.array([0.5, 0.25, 0.1, 0.5, 0.25]))), (2.0,), grid=16, q0=tuple(q0),
                tool_coordinates=3)
    return robot, task, guar_red


def _cases(tmp_path: Path):
    c1, c2 = paper_cases()
    foot = load(EXAMPLES / "footprint.toml")
    robot, task, red = _ypp(tmp_path)
    no_com = dataclasses.replace(WIDE, links=dataclasses.replace(WIDE.links, com=None))
    return {
        "case1, mass centres moving": (c1.robot, c1.task, c1.redundancy, Options(counted="arm+wheels"), WIDE),
        "case2, paper tolerances": (c2.robot, c2.task, c2.redundancy, c2.options, PAPER_TOLERANCES),
        "case1 with friction": (dataclasses.replace(c1.robot, joint_friction=((0.5, 3.0), (1.5, 6.0))), c1.task,
                                c1.redundancy, Options(counted="arm+wheels"), WIDE),
        "footprint, support box": (foot.robot, foot.task, foot.redundancy, Options(counted="arm+wheels+tipover"),
                                   ON_SUPPORT),
        "urdf arm, fixed mass centres": (robot, task, red, Options(counted="arm"), no_com),
    }


@pytest.mark.parametrize("name", ["case1, mass centres moving", "case2, paper tolerances", "case1 with friction",
                                  "footprint, support box", "urdf arm, fixed mass centres"])
def test_the_worst_case_function_gives_the_numpy_paths_intervals(name, tmp_path):
    robot, task, red, options, unc = _cases(tmp_path)[name]
    res = evaluate(robot, task, red, options)
    structure = structure_of(robot, task, red)
    model, fns, lay = get_model(structure), guar.functions(structure), layout(structure)
    st = guar.states(model, fns, res)
    bx = box(robot, unc, lay)
    values = model.limits.values(robot)
    com = bool(bx.radius[[k for c in lay.com for k in c]].any())
    counted = res.options.counted_mask(model.limits)
    lo, hi, code = worst_intervals(structure, model, (st.q, st.qd, st.qdd), bx, values, res.options.trial_load,
                                   unc, com, counted)
    per = guar._per_corner(fns, st, bx, lay, res, support_corners(robot, unc), values, model.limits)
    ref_lo, ref_hi, ref_code = guar._across(per, model.limits.empty_codes)
    uncovered = [j for j, kind in enumerate(model.limits.kinds) if kind == "traction"]  # neither bounds it
    keep = np.setdiff1d(np.arange(lo.shape[1]), uncovered)
    assert np.array_equal(code[:, keep], ref_code[:, keep])
    assert (code != 0).sum() < code.size  # not all refused: something to compare
    for a, b in ((lo, ref_lo), (hi, ref_hi)):
        a, b = a[:, keep], b[:, keep]
        assert np.array_equal(np.isinf(a), np.isinf(b))
        fin = np.isfinite(b)
        assert np.allclose(a[fin], b[fin], rtol=1e-12, atol=1e-12 * np.abs(b[fin]).max(initial=1.0))


def test_a_counted_limit_without_a_worst_case_bound_is_refused_in_one_line(monkeypatch):
    """The traction limit gives no worst-case bound (`Limit.worst` None): counted, it is refused by name, never
    left admitting every load; present but not counted, the rest is bounded as usual."""
    case = load(EXAMPLES / "footprint.toml")
    structure = structure_of(case.robot, case.task, case.redundancy)
    assert worst_function(structure, True, ())[1] == without_worst_case(get_model(structure).limits) == ("traction",)
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    assert "traction" in res.options.counted
    # past the config check that refuses traction first (`guaranteed.check`), the worst case refuses it itself
    monkeypatch.setattr(guar, "counted_parts", lambda counted: ())
    with pytest.raises(ParameterError, match="^uncertainty: the traction limit has no worst-case bound over the box"):
        guar.guaranteed(res, WIDE)
    g = guar.guaranteed(evaluate(case.robot, case.task, case.redundancy, Options(counted="arm+tipover")), WIDE)
    assert 0 < g.m_load < g.nominal
