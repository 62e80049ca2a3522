"""The point outputs in lanes (`dlcc_trajectory` with DLCC_POINT_LANES): the step kernel integrates, the post kernel
computes each four (two with SSE2) points' outputs in lanes, the remainder and the last point take the scalar
point kernel. Every case where the lanes meet a rare path is compared to the bit with CasADi's VM, which runs the
unsplit fused kernel (and with the scalar C build, `-DDLCC_NO_LANES`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym.chain.structure import get_model, structure_of
from dlcc_sym.compiled import build, csource, lanes, runtime
from dlcc_sym.io import config
from dlcc_sym.limits.limits import AT_END, AT_START, BEFORE, NONFINITE, ON_JUMP
from dlcc_sym.limits.registry import OVERSPEED
from dlcc_sym.pipeline.start_pose import start_configuration

pytestmark = pytest.mark.skipif(build.find_compiler() is None, reason="no C compiler")


def _args(c, task, m=None, t=None):
    structure = structure_of(c.robot, task, c.redundancy)
    p = c.robot.parameter_vector()
    stall, no_load = c.robot.motor_vectors()
    if t is None:
        t = task.times() if m is None else np.arange(m) * (task.duration / m)
    args = dict(q0=start_configuration(get_model(structure), p, task), t=np.asarray(t, float)[None, :], p=p,
                waypoints=task.waypoint_matrix(), durations=np.array(task.durations), trial_load=1.0, stall=stall,
                no_load=no_load)
    return structure, args


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all((np.isnan(a) & np.isnan(b)) | (a.view(np.int64) == b.view(np.int64))))


def _vm(structure, m, args):
    return {k: np.asarray(v) for k, v in runtime.kernels_for(structure).vm_trajectory(m)(**args).items()}


def _check(structure, args) -> dict[str, np.ndarray]:
    m = args["t"].size
    out = runtime.compiled(structure)(**args)
    want = _vm(structure, m, args)
    for name in want:
        assert _same_bits(out[name], want[name]), name
    return out


def test_the_library_has_point_lanes(cases):
    c = cases["case1"]
    k = runtime.kernels_for(structure_of(c.robot, c.task, c.redundancy))
    source = csource.sources(k)[csource.SOURCE]
    assert "#define DLCC_POINT_LANES 1" in source and "dlcc_point_lanes(done, t," in source
    # the post kernel recomputes nothing the step kernel gives it: it computes fewer values than fused minus the
    # step alone (uncut, it would compute ~540 of fused's 701 for Case 1)
    text, _ = lanes.emit_kernel(k.post, "x", frozenset(range(k.post.n_out() - 1)), cut=k.post.n_out() - 1)
    computed = [line for line in text.splitlines() if line.startswith("  w") and "= arg[" not in line]
    assert len(computed) < k.fused.n_instructions() - k.substep.n_instructions()


@pytest.mark.parametrize("name", ["case1", "case2"])
@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 6, 7, 9, 13])
def test_short_grids_and_remainders(cases, name, m):
    """m = 1 (the last point only), fewer points than lanes, and every remainder of a block of four."""
    c = cases[name]
    _check(*_args(c, c.task, m=m))


@pytest.mark.parametrize(("law", "grid"), [("trapezoid", 72), ("trapezoid", 77), ("cubic", 41)])
def test_jumps_in_lane_blocks(law, grid):
    """Acceleration jumps on grid points (72: the before side on points inside lane blocks and in the remainder)
    and inside steps (77: split restart steps)."""
    c = config.load(Path(__file__).resolve().parents[2] / "examples" / "multi_waypoint.toml")
    task = dataclasses.replace(c.task, time_law=law, grid=grid)
    out = _check(*_args(c, task))
    assert (out["jump"] == ON_JUMP).sum() == {72: 8, 77: 0, 41: 0}[grid]
    assert out["jump"][0, 0] == AT_START and out["jump"][0, -1] == (AT_END if task.include_end else 0)
    if grid == 72:
        jumps = np.flatnonzero(out["jump"][0] == ON_JUMP)
        assert {k % 4 for k in jumps} > {0} and (out["side"][:, jumps] == BEFORE).any()


def test_restarts_on_an_irregular_grid(cases):
    """A repeated grid time (a zero step), a step-size jump and a long step: RK4 restarts between lane blocks."""
    c = cases["case1"]
    t = np.sort(np.concatenate([np.linspace(0, c.task.duration * 0.5, 17), np.linspace(c.task.duration * 0.5,
                                                                                        c.task.duration * 0.99, 6)]))
    t[5] = t[4]
    _check(*_args(c, c.task, t=t))


def test_overspeed_unrealizable_singular_and_nonfinite_points(cases):
    """Slow motors (overspeed), weak motors (no admissible load), a start at the arm's singularity, and a NaN in
    the parameters: the codes and intervals of every point as the VM's."""
    c = cases["case1"]
    structure, args = _args(c, c.task, m=23)
    slow = dict(args, no_load=args["no_load"] * 1e-3)
    assert (_check(structure, slow)["code"] == OVERSPEED).any()
    _check(structure, dict(args, stall=args["stall"] * 1e-4))
    straight = args["q0"].copy()
    straight[-1] = 0.0  # the last arm joint folded straight: det J_a = 0
    _check(structure, dict(args, q0=straight))
    p = args["p"].copy()
    p[0] = np.nan
    out = _check(structure, dict(args, p=p))
    assert not np.isfinite(out["q"]).all()
    _check(structure, dict(args, t=np.where(np.arange(23) == 14, np.inf, args["t"])))
    assert NONFINITE != OVERSPEED  # the limits module's codes are distinct


def test_scalar_build_gives_the_same_bits(cases, tmp_path):
    """The library built with -DDLCC_NO_LANES (the fused kernel at every point, the path of compilers without
    vector extensions) against the lane build, on a grid with remainders and a NaN-free and a NaN case.
    One extra compile (~2 s)."""
    c = cases["case1"]
    structure, args = _args(c, c.task, m=42)
    k = runtime.kernels_for(structure)
    info = build.build_library(k, directory=tmp_path, flags=(*build.CACHE_FLAGS, "-DDLCC_NO_LANES"))
    scalar = runtime.CompiledTrajectory(k, info)
    assert scalar._lib.dlcc_lane_width() == 0
    lane = runtime.compiled(structure)
    p = args["p"].copy()
    p[3] = np.nan
    for a in (args, dict(args, p=p), dict(args, no_load=args["no_load"] * 1e-3)):
        got, want = lane(**a), scalar(**a)
        for name in want:
            assert _same_bits(got[name], want[name]), name
    # dlcc_many, with and without outputs (the scalar build: each design into its own block, then dlcc_reduce)
    # against the lane build's groups with their reduction in lanes; six designs (a group and a padded pair), one
    # with a NaN parameter
    from dlcc_sym.pipeline.batch import stack_designs

    tasks = [dataclasses.replace(c.task, grid=42, durations=(d,)) for d in (2.0, 1.7, 2.6, 3.1, 2.2, 1.9)]
    call = stack_designs(c.robot, tasks, c.redundancy, c.options)
    call.inputs["p"][4, 3] = np.nan
    runs = {}
    for name, fn in (("lane", lane), ("scalar", scalar)):
        for outputs in (True, False):
            runs[name, outputs] = fn.evaluate_stacked(call.inputs, call.counted, call.options.singular_tol,
                                                      call.options.residual_tol, outputs)
    assert runs["lane", False][0] is None and runs["scalar", False][0] is None
    assert _same_bits(runs["lane", True][0], runs["scalar", True][0])
    caps = {key: bytes(run[2]) for key, run in runs.items()}
    assert len(set(caps.values())) == 1
    nan = runs["lane", True][2][4]
    assert (nan.m_load, nan.n_unrealizable) == (0.0, 42 * 2)  # every point non-finite, for both counted joints
    assert all(runs["lane", True][2][i].m_load > 0 for i in (0, 1, 2, 3, 5))
