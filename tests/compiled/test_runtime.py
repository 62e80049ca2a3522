"""The compiled path (`compiled.runtime`, `compiled.kernels`): agreement with CasADi's VM and the numpy pipeline on
the paper's cases, random robots, corrections, jumps and the support limits; the kernels' pieces."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from compiled_io import (
    as_arrays,
    assert_agree,
    assert_bitwise,
    fresh_memo,  # noqa: F401 (autouse: a clean memo for every test)
    inputs,
    m_load,
    needs_cc,
)
from conftest import elbow_tool_case_n3, random_robot, three_link_case

from dlcc_sym import BasePosition, Redundancy, Task
from dlcc_sym.chain.model import Structure
from dlcc_sym.compiled import runtime
from dlcc_sym.compiled.kernels import Kernels, block_solve
from dlcc_sym.limits.limits import ON_JUMP
from dlcc_sym.pipeline.evaluate import evaluate, get_model, structure_of
from dlcc_sym.pipeline.start_pose import start_configuration
from dlcc_sym.reference import numpy_pipeline

pytestmark = pytest.mark.usefixtures("compiled_path")  # the library, compiled if the cache lacks it


def two_link_random(rng):
    robot = random_robot(2, rng)
    r = 0.6 * robot.reach
    task = Task(waypoints=((r, 0.0, 0.0, 0.0), (0.4 + r * math.cos(0.3), 0.3 + r * math.sin(0.3), 0.4, 0.3)),
                durations=(float(rng.uniform(1.5, 3.0)),), grid=40)
    return robot, task, Redundancy(BasePosition())


# ---------------------------------------------------------------------------------------------- agreement
@needs_cc
@pytest.mark.parametrize("name", ["case1", "case2"])
def test_paper_cases_agree(cases, name):
    c = cases[name]
    structure, args = inputs(c.robot, c.task, c.redundancy, c.options)
    compiled = runtime.compiled(structure)
    out_c = compiled(**args)
    out_v = as_arrays(runtime.kernels_for(structure).vm_trajectory(c.task.grid)(**args))
    out_n = numpy_pipeline.trajectory(structure, **args)
    out_ref = as_arrays(get_model(structure).trajectory(c.task.grid)(**args))  # dense-QR reference model
    assert_bitwise(out_c, out_v)  # the same kernels: compiled and VM give the same bits
    assert_agree(out_c, out_n)
    assert_agree(out_c, out_ref)
    loads = [m_load(c.robot, c.task, c.redundancy, c.options, o) for o in (out_c, out_n, out_ref)]
    assert loads[0] > 0
    assert loads[1] == pytest.approx(loads[0], rel=1e-12)
    assert loads[2] == pytest.approx(loads[0], rel=1e-12)
    assert evaluate(c.robot, c.task, c.redundancy, c.options).m_load == loads[0]  # evaluate uses the compiled path


@needs_cc
@pytest.mark.parametrize(("maker", "seed"), [("two_link", 1), ("two_link", 2), ("three_link", 1), ("three_link", 2),
                                             ("elbow_tool_n3", None)])
def test_random_robots_agree(maker, seed):
    rng = np.random.default_rng(seed)
    if maker == "two_link":
        robot, task, red = two_link_random(rng)
    elif maker == "three_link":
        robot, task, red = three_link_case(rng)
    else:
        robot, task, red = elbow_tool_case_n3()  # one fixed elbow/tool case
    structure, args = inputs(robot, task, red)
    out_c = runtime.compiled(structure)(**args)
    out_v = as_arrays(runtime.kernels_for(structure).vm_trajectory(task.grid)(**args))
    assert_bitwise(out_c, out_v)
    assert_agree(out_c, numpy_pipeline.trajectory(structure, **args))


@needs_cc
@pytest.mark.parametrize(("free_end", "free_start"), [(True, False), (False, False), (True, True)])
def test_path_corrections_agree(cases, free_end, free_start):
    """An optimiser-style corrected path (cubic B-spline offsets of the redundancy variables): compiled = VM to the
    bit, and the independent numpy B-splines agree."""

    from dlcc_sym.model.correction import PathCorrection

    c = cases["case2"]
    corr = PathCorrection(5, free_end, free_start)
    coef = 0.05 * np.random.default_rng(7).standard_normal((2, corr.count))
    task = dataclasses.replace(c.task, correction=corr, coefficients=tuple(map(tuple, coef)), grid=60)
    structure, args = inputs(c.robot, task, c.redundancy)
    args["coefficients"] = coef
    if free_start:  # the start configuration meets the shifted start (`Task.start_vector`)
        model = get_model(structure)
        start = np.asarray(model.kinematics(q=args["q0"], p=args["p"])["task"]).ravel()
        np.testing.assert_allclose(start[2:], np.asarray(task.waypoints[0])[2:] + coef[:, 0], atol=1e-12)
    out_c = runtime.compiled(structure)(**args)
    assert_bitwise(out_c, as_arrays(runtime.kernels_for(structure).vm_trajectory(task.grid)(**args)))
    out_n = numpy_pipeline.trajectory(structure, **args)
    assert_agree(out_c, out_n)
    straight = numpy_pipeline.trajectory(structure_of(c.robot, c.task, c.redundancy),
                                         **{k: v for k, v in inputs(c.robot, dataclasses.replace(task, correction=None,
                                                                                                  coefficients=None),
                                                                    c.redundancy)[1].items()})
    assert np.max(np.abs(out_n["q"] - straight["q"])) > 1e-3  # the correction does move the joints


# ---------------------------------------------------------------------------------------------- pieces
def test_block_solve_matches_dense_solve(cases):
    import casadi as ca

    for c in cases.values():
        model = get_model(structure_of(c.robot, c.task, c.redundancy))
        b = ca.SX.sym("b", model.nq)
        f = ca.Function("f", [model.q, model.params.p, b], [block_solve(model.ja, b), ca.solve(model.ja, b)])
        rng = np.random.default_rng(0)
        for _ in range(5):
            x1, x2 = f(rng.normal(size=model.nq), c.robot.parameter_vector(), rng.normal(size=model.nq))
            assert np.allclose(np.asarray(x1), np.asarray(x2), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_kernel_loop_reproduces_model_trajectory_bit_for_bit(cases, name):
    """With CasADi's dense solve and libm's sin/cos the fused kernels and driver loop give Model.trajectory's bits:
    only the block solve and the kernels' own sin/cos (trig.py) change rounding."""
    c = cases[name]
    structure, args = inputs(c.robot, c.task, c.redundancy, m=23)
    kernels = Kernels(structure, solve="qr", trig="libm")
    assert_bitwise(as_arrays(kernels.vm_trajectory(23)(**args)),
                   as_arrays(get_model(structure).trajectory(23)(**args)))


@needs_cc
def test_path_correction_is_an_input(cases):
    from dlcc_sym.model.correction import PathCorrection

    c = cases["case2"]
    base, args = inputs(c.robot, c.task, c.redundancy)
    structure = Structure(base.n, base.redundancy, base.segments, base.time_law, PathCorrection(3))
    args["coefficients"] = np.array([[0.01, 0.02, -0.01], [0.0, 0.01, 0.02]])
    fn = runtime.compiled(structure)
    assert fn.name_in()[-1] == "coefficients"
    out = fn(**args)
    assert_bitwise(out, as_arrays(runtime.kernels_for(structure).vm_trajectory(c.task.grid)(**args)))
    assert_agree(out, as_arrays(get_model(structure).trajectory(c.task.grid)(**args)))


@needs_cc
@pytest.mark.parametrize("law", ["linear", "trapezoid"])
def test_structurally_zero_outputs_stay_in_place(cases, law):
    """Under the linear law qddot of the holonomic part is structurally zero: the compiled driver must still put
    every entry in its row (a sparse output once shifted the nonzeros and left garbage in the last row)."""

    c = cases["case1"]
    task = dataclasses.replace(c.task, time_law=law)
    structure, args = inputs(c.robot, task, c.redundancy, c.options)
    out_c = runtime.compiled(structure)(**args)
    out_ref = as_arrays(get_model(structure).trajectory(task.grid)(**args))
    for k in ("qdot", "qddot", "tau_nl", "tau_l"):
        assert np.allclose(out_c[k], out_ref[k], rtol=1e-10, atol=1e-10), k


@needs_cc
@pytest.mark.parametrize(("law", "grid"), [("trapezoid", 72), ("trapezoid", 77), ("cubic", 72)])
def test_jumps_agree(law, grid):
    """A three-segment path whose knees and waypoints fall on grid points (72: the both-sides check there) or
    inside integrator steps (77: the split restart step): compiled = VM to the bit, = the reference model with
    the same dense solve and libm's sin/cos to the bit, and the independent numpy pipeline agrees, its jump flags
    included."""
    from pathlib import Path

    from dlcc_sym.io import config

    c = config.load(Path(__file__).resolve().parents[2] / "examples" / "multi_waypoint.toml")
    task = dataclasses.replace(c.task, time_law=law, grid=grid)
    structure, args = inputs(c.robot, task, c.redundancy)
    out_c = runtime.compiled(structure)(**args)
    assert_bitwise(out_c, as_arrays(runtime.kernels_for(structure).vm_trajectory(grid)(**args)))
    assert_bitwise(as_arrays(Kernels(structure, solve="qr", trig="libm").vm_trajectory(grid)(**args)),
                   as_arrays(get_model(structure).trajectory(grid)(**args)))
    out_n = numpy_pipeline.trajectory(structure, **args)
    assert_agree(out_c, out_n)
    assert np.array_equal(out_c["jump"], out_n["jump"])
    on_jump = (out_c["jump"] == ON_JUMP).sum()
    assert on_jump == {("trapezoid", 72): 8, ("cubic", 72): 2, ("trapezoid", 77): 0}[law, grid]


@needs_cc
def test_support_limits_agree_compiled_vm_and_model():
    """A robot with a support polygon and traction on a path with acceleration jumps on grid points: the compiled
    library (with its `support` input and DLCC_NC capacity columns) equals the VM to the bit, and the VM with the
    dense solve equals the reference model's trajectory Function to the bit, every output (tip-over and traction
    intervals, the ZMP, normal loads, the both-sides check) included."""
    from pathlib import Path

    from dlcc_sym.io import config
    from dlcc_sym.model.support import Support
    from dlcc_sym.pipeline.evaluate import Options, trajectory_inputs

    c = config.load(Path(__file__).resolve().parents[2] / "examples" / "multi_waypoint.toml")
    sup = Support(((0.0, -0.25), (0.0, 0.25), (0.5, 0.2), (0.5, -0.2)), h_base=0.25, h_arm=0.6, margin=0.01, mu=0.7)
    robot = dataclasses.replace(c.robot, support=sup)
    task = dataclasses.replace(c.task, time_law="trapezoid", grid=72)
    structure = structure_of(robot, task, c.redundancy)
    model = get_model(structure)
    args = trajectory_inputs(robot, task, Options(), start_configuration(model, robot.parameter_vector(), task))
    out_c = runtime.compiled(structure)(**args)
    assert out_c["c_hi"].shape[0] == len(model.limits.columns) == robot.n + 2 + 4 + 3
    assert out_c["jump"].sum() > 0
    assert_bitwise(out_c, as_arrays(runtime.kernels_for(structure).vm_trajectory(task.grid)(**args)))
    assert_bitwise(as_arrays(Kernels(structure, solve="qr", trig="libm").vm_trajectory(task.grid)(**args)),
                   as_arrays(model.trajectory(task.grid)(**args)))
