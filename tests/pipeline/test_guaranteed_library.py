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
    assert structure in guaranteed_library._ready
    assert all(f.is_a("External") for f in guaranteed_library._ready[structure].values())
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
    assert all(f.is_a("External") for f in guaranteed_library._ready[structure].values())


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
