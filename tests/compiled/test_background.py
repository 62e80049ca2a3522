"""Compiling in the background (`compiled/background.py`): a cold evaluation never waits for the compiler, runs on
CasADi's virtual machine meanwhile with the same numbers, and switches to the library once it arrived."""

from __future__ import annotations

import json
import os
import pickle
import time

import numpy as np
import pytest

from dlcc_sym.chain.structure import structure_of
from dlcc_sym.compiled import background, build, runtime
from dlcc_sym.compiled.runtime import CompiledTrajectory
from dlcc_sym.errors import CodegenError
from dlcc_sym.io.report import result_dict
from dlcc_sym.pipeline.evaluate import evaluate, prepare

needs_cc = pytest.mark.skipif(build.find_compiler() is None, reason="no C compiler")


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    """An empty private cache in the background mode, a clean process memo."""
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv(background.MODE_ENV, "background")
    monkeypatch.delenv("DLCC_BACKEND", raising=False)
    runtime.clear_memo()
    yield tmp_path / "cache"
    runtime.clear_memo()


@needs_cc
def test_a_cold_evaluation_runs_on_the_vm_then_takes_the_library_with_the_same_result(cases, fresh):
    """The first evaluation of a structure the cache lacks returns at once from the virtual machine while a
    detached runner compiles the library; once its index entry is there the same call takes the compiled path,
    and the two Results are the same to the bit, field by field (the whole results.json entry). One compile of
    Case 1's library in the background (~3 s)."""
    c = cases["case1"]
    t0 = time.perf_counter()
    cold = evaluate(c.robot, c.task, c.redundancy, name="case1")
    assert time.perf_counter() - t0 < 60
    assert not isinstance(prepare(c.robot, c.task, c.redundancy, cold.options).trajectory_function(),
                          CompiledTrajectory)
    pending, _ = background.status()
    assert [p.label for p in pending] == ["the evaluator (2 links, base_position)"]
    assert background.wait(pending[0].index, timeout=600), background.failure(pending[0].index)
    warm = evaluate(c.robot, c.task, c.redundancy, name="case1")
    assert isinstance(prepare(c.robot, c.task, c.redundancy, warm.options).trajectory_function(), CompiledTrajectory)
    assert json.dumps(result_dict(warm)) == json.dumps(result_dict(cold))
    for part, names in (("motion", ("q", "qdot", "qddot", "det", "residual")), ("torques", ("tau_nl", "tau_l")),
                        ("capacity", ("allowable", "code"))):
        for name in names:
            a, b = getattr(getattr(warm, part), name), getattr(getattr(cold, part), name)
            assert np.array_equal(a, b, equal_nan=True), name
    log = [json.loads(line) for line in (fresh / "jobs" / "log.jsonl").read_text().splitlines()]
    assert [r["label"] for r in log] == ["the evaluator (2 links, base_position)"] and log[0]["ok"]
    assert len(log[0]["compiles"]) == 1 and log[0]["compiles"][0]["memory_mb"] > 0


def test_a_job_is_queued_once_and_a_failed_one_is_reported(fresh, monkeypatch):
    """Submitting the same job twice queues it once; a runner runs it (here a function that fails: no compile)
    and leaves its error, which the waiting process reads (`failure`) instead of waiting for ever; `ready` then
    raises the CodegenError that makes the backend warn and stay on the virtual machine."""
    index = fresh / "never.json"
    for _ in range(2):
        assert background.submit(fresh, "fails", "os:rmdir", (str(fresh / "no such folder"),), index=index,
                                 label="a job that fails")
    assert len(list((fresh / "jobs").glob("*fails.job*"))) <= 1
    assert not background.wait(index, timeout=120)
    assert "FileNotFoundError" in (background.failure(index) or "")
    assert json.loads((fresh / "jobs" / "log.jsonl").read_text().splitlines()[0])["ok"] is False


def test_the_runner_takes_jobs_by_priority_then_age(fresh):
    """A runner runs the lowest priority number first (the NLP's blocks before the NLPs before the evaluators'
    corrected structures), then the oldest; here in this process, on jobs that only write files."""
    folder = background.jobs_dir(fresh)
    folder.mkdir(parents=True)
    out = fresh / "order"
    for priority, name in ((3, "c"), (1, "a"), (2, "b"), (3, "d")):
        (folder / f"{priority}-{name}.job").write_bytes(pickle.dumps(
            {"target": "os:mkdir", "args": (str(out) + name,), "label": name}))
        time.sleep(0.01)
        os.utime(folder / f"{priority}-{name}.job")
    background._run(fresh)
    records = [json.loads(line) for line in (folder / "log.jsonl").read_text().splitlines()]
    assert [r["label"] for r in records] == ["a", "b", "c", "d"] and all(r["ok"] for r in records)
    assert not list(folder.glob("*.job*"))


def test_the_runner_lowers_itself_after_the_jobs_the_command_waits_for(fresh):
    """The NLP's quick blocks (priority 0), what the command computes on next, run at the command's priority; the
    runner lowers itself once, before its first other job (here jobs that only make folders, run in this process,
    and a `lower` that records how many jobs had run)."""
    folder = background.jobs_dir(fresh)
    folder.mkdir(parents=True)
    for priority, name in ((0, "quick"), (0, "quick2"), (1, "blocks"), (3, "evaluator")):
        (folder / f"{priority}-{name}.job").write_bytes(pickle.dumps(
            {"target": "os:mkdir", "args": (str(fresh / name),), "label": name}))
    lowered = []
    background._run(fresh, lower=lambda: lowered.append(len((folder / "log.jsonl").read_text().splitlines())))
    assert lowered == [2]
    assert [json.loads(line)["label"] for line in (folder / "log.jsonl").read_text().splitlines()][:2] \
        in (["quick", "quick2"], ["quick2", "quick"])


def test_without_a_compiler_the_background_mode_warns_once_and_evaluates(cases, fresh, monkeypatch, caplog):
    """No compiler: the same warning as before (the virtual machine, same results), no job queued."""
    monkeypatch.setattr(build, "find_compiler", lambda: None)
    c = cases["case1"]
    res = evaluate(c.robot, c.task, c.redundancy)
    assert res.m_load > 0 and not (fresh / "jobs").exists()
    assert sum("compiled path unavailable" in r.getMessage() for r in caplog.records) == 1
    with pytest.raises(CodegenError):
        runtime.ready(structure_of(c.robot, c.task, c.redundancy))
