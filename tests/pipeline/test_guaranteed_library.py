"""The guaranteed load's compiled Functions: the end pose against the evaluator's own integration, the compiled
library against the virtual machine (the same bits), and the disk cache (compiled once, found again)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlcc_sym import Options, evaluate
from dlcc_sym.chain.structure import get_model, structure_of
from dlcc_sym.compiled import build, function_cache
from dlcc_sym.io.presets import PAPER_TOLERANCES, paper_cases
from dlcc_sym.model.uncertainty import Tolerance
from dlcc_sym.pipeline import guaranteed_library
from dlcc_sym.pipeline.evaluate import trajectory_inputs
from dlcc_sym.pipeline.guaranteed import functions, guaranteed


def _advance_end_pose(model, result) -> np.ndarray:
    """q(T) by `Model.advance` itself: the grid's intervals accumulated, then one interval more to T."""
    motion, robot, task = result.motion, result.robot, result.task
    m = motion.t.size
    ins = trajectory_inputs(robot, task, result.options, motion.q[0])
    ref = [ins[k] for k in model.task_symbols()[1]]
    steps = model.advance(model.substeps(m))
    zero = np.zeros(motion.q.shape[1])
    dt0 = (motion.t[1] - motion.t[0]) / model.substeps(m)
    acc = steps.mapaccum("integrate", m - 1, 5)(motion.q[0], zero, zero, dt0, 0, motion.t[None, :-1],
                                                motion.t[None, 1:], ins["p"], *ref)
    carry = [np.asarray(a, dtype=float)[:, -1] for a in acc]
    return np.asarray(steps(*carry, motion.t[-1], task.duration, ins["p"], *ref)[0], dtype=float)


@pytest.mark.parametrize("grid", [40, 600])
def test_the_end_pose_is_the_evaluators_integration_to_the_bit(grid):
    case = paper_cases()[0]
    task = dataclasses.replace(case.task, grid=grid)  # 40 points: 8 substeps per interval; 600: one
    res = evaluate(case.robot, task, case.redundancy, case.options)
    structure = structure_of(case.robot, task, case.redundancy)
    model = get_model(structure)
    ins = trajectory_inputs(case.robot, task, res.options, res.motion.q[0])
    q_end = guaranteed_library.end_pose(functions(structure).substep, model.substeps(grid), res.motion.q[0],
                                        res.motion.t, task.duration, ins["p"],
                                        [ins[k] for k in model.task_symbols()[1]])
    assert np.array_equal(q_end, _advance_end_pose(model, res))


def test_compiled_functions_give_the_virtual_machines_bits_and_are_compiled_once(monkeypatch, compiled_path):
    case = paper_cases()[0]
    res = evaluate(case.robot, case.task, case.redundancy, Options(counted="arm+wheels"))
    on_vm = guaranteed(res, PAPER_TOLERANCES)
    monkeypatch.setenv(guaranteed_library.COMPILE_ENV, "1")
    structure = structure_of(case.robot, case.task, case.redundancy)
    monkeypatch.setattr(guaranteed_library, "_ready", {})
    compiled = guaranteed(res, PAPER_TOLERANCES)  # DLCC_COMPILE=wait (compiled_path): compiled in the foreground
    keys = {key[0]: key for key in guaranteed_library._ready if key[1] == structure}
    assert set(keys) == {"base", "worst"}  # the sensitivities' library and the worst case's
    assert all(f.is_a("External") for key in keys.values() for f in guaranteed_library._ready[key].values())
    assert compiled.m_load == on_vm.m_load
    for field in ("allowable", "code", "sides"):
        assert np.array_equal(getattr(compiled.capacity, field), getattr(on_vm.capacity, field))
    assert compiled.vertex.moved == on_vm.vertex.moved
    # a new process finds the library through its index entry: nothing compiled again
    runs = []
    monkeypatch.setattr(build, "_run_compiler", lambda cc, args: runs.append(args))
    monkeypatch.setattr(guaranteed_library, "_ready", {})
    monkeypatch.setattr(function_cache, "_loaded", {})
    again = guaranteed(res, PAPER_TOLERANCES)
    assert runs == [] and again.m_load == on_vm.m_load
    assert all(f.is_a("External") for key in keys.values() for f in guaranteed_library._ready[key].values())


def test_nothing_is_compiled_when_compiling_is_off(monkeypatch):
    case = paper_cases()[1]
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    runs = []
    monkeypatch.setattr(build, "_run_compiler", lambda cc, args: runs.append(args))
    monkeypatch.setenv(guaranteed_library.COMPILE_ENV, "1")
    monkeypatch.setenv("DLCC_COMPILE", "off")
    monkeypatch.setattr(guaranteed_library, "_ready", {})
    g = guaranteed(res, PAPER_TOLERANCES)
    assert runs == [] and guaranteed_library._ready == {} and 0 < g.m_load < res.m_load


def test_a_bad_compile_switch_is_refused(monkeypatch):
    from dlcc_sym import ParameterError

    monkeypatch.setenv(guaranteed_library.COMPILE_ENV, "yes")
    with pytest.raises(ParameterError, match="DLCC_GUARANTEED_COMPILE must be 0 or 1"):
        guaranteed_library.compile_enabled()


@pytest.mark.parametrize("case", [0, 1])
def test_the_end_pose_from_the_last_point_is_the_kernels_integration(case):
    """With one integrator step per interval (600 points) q(T) is one step from the motion's last point with the
    rates the kernels carry (the point before's own): `Model.advance`'s q(T) to rounding (its grid's q differ from
    the kernels' in the last digits)."""
    c = paper_cases()[case]
    task = dataclasses.replace(c.task, grid=600)
    res = evaluate(c.robot, task, c.redundancy, c.options)
    structure = structure_of(c.robot, task, c.redundancy)
    model = get_model(structure)
    assert model.substeps(600) == 1
    ins = trajectory_inputs(c.robot, task, res.options, res.motion.q[0])
    mo = res.motion
    ref = [ins[k] for k in model.task_symbols()[1]]
    q_end = guaranteed_library.end_pose(functions(structure).substep, 1, mo.q[0], mo.t, task.duration, ins["p"],
                                        ref, last=(mo.q[-1], mo.qdot[-2], mo.qddot[-2]))
    whole = _advance_end_pose(model, res)
    assert np.allclose(q_end, whole, rtol=0, atol=1e-12) and not np.allclose(q_end, mo.q[-1], rtol=0, atol=1e-6)


def test_the_compiled_blocks_give_the_virtual_machines_bits(monkeypatch, compiled_path):
    """The library's block twins (maps over 16, 64, 256, 1024 columns, the substep accumulated over as many steps):
    q(T) integrated in blocks (led by steps of length 0) is the evaluator's to the bit, and a mapped call in blocks
    (the last padded) gives the virtual machine's map column for column."""
    monkeypatch.setenv(guaranteed_library.COMPILE_ENV, "1")
    case = paper_cases()[0]
    task = dataclasses.replace(case.task, grid=40)
    res = evaluate(case.robot, task, case.redundancy, case.options)
    structure = structure_of(case.robot, task, case.redundancy)
    model = get_model(structure)
    fns = guaranteed_library.compiled(structure, model, functions(structure).by_name())
    assert fns is not None
    blocks = guaranteed_library.blocks_of(fns, "substep")
    assert sorted(blocks) == sorted(guaranteed_library.BLOCKS)
    ins = trajectory_inputs(case.robot, task, res.options, res.motion.q[0])
    ref = [ins[k] for k in model.task_symbols()[1]]
    q_end = guaranteed_library.end_pose(fns["substep"], model.substeps(40), res.motion.q[0], res.motion.t,
                                        task.duration, ins["p"], ref, blocks)
    assert model.substeps(40) * 40 % 16 == 0 and np.array_equal(q_end, _advance_end_pose(model, res))
    q_odd = guaranteed_library.end_pose(fns["substep"], 7, res.motion.q[0], res.motion.t, task.duration, ins["p"],
                                        ref, blocks)  # 280 steps: 8 of length 0 first
    q_vm = guaranteed_library.end_pose(functions(structure).substep, 7, res.motion.q[0], res.motion.t, task.duration,
                                       ins["p"], ref)
    assert np.array_equal(q_odd, q_vm)
    rng = np.random.default_rng(3)
    sides = functions(structure).sides
    for count in (1, 15, 17, 200, 1100):
        t = np.sort(rng.uniform(0, task.duration, count))
        t[count // 2] = task.duration  # a point on T and one on 0: both flagged
        t[0] = 0.0
        vm = guaranteed_library.call(sides, count, [t], [ins["durations"]])
        blocked = guaranteed_library.call(fns["sides"], count, [t], [ins["durations"]],
                                          guaranteed_library.blocks_of(fns, "sides"))
        assert all(np.array_equal(a, b) for a, b in zip(vm, blocked, strict=True))


def test_the_blocks_cover_every_column_once():
    for count in range(1, 2600):
        plan = guaranteed_library._plan(count)
        at = 0
        for start, size, used in plan:
            assert start == at and size in guaranteed_library.BLOCKS and 0 < used <= size
            at += used
        assert at == count
        assert len(plan) <= count // 1024 + 10  # the large blocks, then at most 3 of each smaller size and one
        assert sum(size for _, size, _ in plan) - count <= max(15, count // 7)  # padded: little


def test_the_c_reduction_of_the_guaranteed_intervals_is_numpys(monkeypatch, compiled_path):
    """Where the evaluator's library is loaded, the guaranteed capacity is reduced by its own `dlcc_reduce` over
    the guaranteed intervals: the same capacity as `capacity.capacity` (m_load, bounds, the limiting point,
    column and side, the tables), also where a wide box leaves some points without any admissible load."""
    from dlcc_sym.compiled import runtime

    case = paper_cases()[0]
    res = evaluate(case.robot, case.task, case.redundancy, Options(counted="arm+wheels"))
    structure = structure_of(case.robot, case.task, case.redundancy)
    assert runtime.loaded(structure) is not None
    wide = dataclasses.replace(PAPER_TOLERANCES, stall_torque=Tolerance(0.9))
    for unc in (PAPER_TOLERANCES, wide):
        in_c = guaranteed(res, unc)
        with monkeypatch.context() as mp:
            mp.setattr(runtime, "loaded", lambda s: None)
            in_numpy = guaranteed(res, unc)
        a, b = in_c.capacity, in_numpy.capacity
        assert (a.m_load, a.c_max, a.c_min, a.limiting) == (b.m_load, b.c_max, b.c_min, b.limiting)
        for field in ("allowable", "code", "jump", "sides"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
        assert a.unrealizable == b.unrealizable
    assert in_c.m_load == 0 and a.unrealizable  # the wide box: points where no load fits every robot
