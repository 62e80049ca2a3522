"""The compiled libraries' disk cache and the compiler (`compiled.build`): one library per structure for every
grid, reused across processes and invalidated by what changes the code, a build another process holds waited
for, a compiler without an optional flag, and the VM when there is no compiler."""

from __future__ import annotations

import dataclasses
import functools
import logging

import numpy as np
import pytest
from compiled_io import (
    HAVE_CC,
    as_arrays,
    assert_bitwise,
    fresh_memo,  # noqa: F401 (autouse: a clean memo for every test)
    inputs,
    needs_cc,
)

from dlcc_sym.chain.model import Structure
from dlcc_sym.compiled import build, csource, runtime
from dlcc_sym.compiled.backend import trajectory_function
from dlcc_sym.compiled.kernels import Kernels
from dlcc_sym.errors import CodegenError
from dlcc_sym.limits.limits import LimitSet
from dlcc_sym.limits.motors import MotorBand, NoLoadSpeed
from dlcc_sym.limits.tipover import TipOver
from dlcc_sym.model.support import SupportLayout
from dlcc_sym.pipeline.evaluate import get_model, structure_of

pytestmark = pytest.mark.usefixtures("compiled_path")  # the library, compiled if the cache lacks it


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private, empty disk cache: for the tests of the cache and of the compiler itself."""
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


QUICK_FLAGS = tuple("-O0" if f == "-O3" else f for f in build.CACHE_FLAGS)
"""The cache's flags at -O0: for the tests of the cache and of the compiler's handling, which compile into private
caches and check what is compiled when, not the optimised code (the flags are part of the key like any other):
case 1's library in ~2 s of gcc instead of ~10 s at -O3."""


@pytest.fixture
def quick_build(monkeypatch):
    """The evaluator's libraries built with `QUICK_FLAGS` during the test."""
    monkeypatch.setattr(runtime, "build_library", functools.partial(build.build_library, flags=QUICK_FLAGS))


@pytest.fixture
def compiler_calls(monkeypatch, quick_build):
    """The argument lists of every compiler invocation during the test (the compiler still runs, with
    `QUICK_FLAGS`)."""
    calls = []
    real = build._run_compiler
    monkeypatch.setattr(build, "_run_compiler", lambda cc, a: (calls.append(a), real(cc, a)))
    return calls


@needs_cc
def test_one_library_serves_every_grid(cases, cache, compiler_calls):
    c = cases["case2"]
    calls = compiler_calls
    structure = structure_of(c.robot, c.task, c.redundancy)
    for m in (1, 2, 3, 17, 250):
        _, args = inputs(c.robot, c.task, c.redundancy, m=m)
        out = trajectory_function(get_model(structure), m)(**args)
        assert out["q"].shape == (5, m)
        assert_bitwise(out, as_arrays(runtime.kernels_for(structure).vm_trajectory(m)(**args)))
    assert len(calls) == 1


@needs_cc
def test_cache_reused_and_invalidated(cases, cache, compiler_calls, monkeypatch):
    """What is compiled again and what is taken from the cache, by structure and by source (five libraries, at
    -O0: `quick_build`)."""
    c = cases["case1"]
    calls = compiler_calls
    structure = structure_of(c.robot, c.task, c.redundancy)
    first = runtime.compiled(structure)
    assert len(calls) == 1 and not first.info.cached
    assert first.info.path.is_relative_to(cache)

    runtime.clear_memo()  # a new process: only the disk cache is left
    second = runtime.compiled(structure)
    assert len(calls) == 1 and second.info.cached and second.info.path == first.info.path
    # found through the index without building the SX kernels, and it computes the same
    assert "_hoisted" not in vars(second.kernels)
    _, args = inputs(c.robot, c.task, c.redundancy)
    assert_bitwise(second(**args), first(**args))

    runtime.clear_memo()  # another model structure: its own library
    other = Structure(structure.n, structure.redundancy, structure.segments, "quintic")
    assert runtime.compiled(other).info.key != first.info.key
    assert len(calls) == 2

    runtime.clear_memo()  # differing only in the support layout (the index once mixed these up: a segfault)
    with_support = Structure(structure.n, structure.redundancy, structure.segments,
                             limits=LimitSet((MotorBand(), NoLoadSpeed(), TipOver(SupportLayout(4, False))),
                                             structure.n))
    supported = runtime.compiled(with_support)
    assert len(calls) == 3 and supported.info.key != first.info.key
    assert supported.name_out() != first.name_out()

    # differing only in the motor model, which h(q) does not show (the index once mixed these up: the box model's
    # structure loaded the line model's library and gave its numbers)
    runtime.clear_memo()
    box = dataclasses.replace(structure, limits=LimitSet((MotorBand(True), NoLoadSpeed()), structure.n))
    boxed = runtime.compiled(box)
    assert len(calls) == 4 and boxed.info.key != first.info.key
    out_box = boxed(**args)
    assert_bitwise(out_box, as_arrays(runtime.kernels_for(box).vm_trajectory(c.task.grid)(**args)))
    assert not np.array_equal(out_box["c_hi"], first(**args)["c_hi"])  # the arm moves: the two bands differ

    runtime.clear_memo()  # the Python code changes but generates the same source: the same library, no compiler
    monkeypatch.setattr(build, "code_hash", lambda *folders: "edited")
    same = runtime.compiled(structure)
    assert len(calls) == 4 and same.info.key == first.info.key

    runtime.clear_memo()  # the model's code changes (any change of the generated source): rebuilt
    real_driver = csource._driver
    monkeypatch.setattr(csource, "_driver", lambda k: real_driver(k) + "\n/* changed */\n")
    monkeypatch.setattr(build, "code_hash", lambda *folders: "edited again")
    changed = runtime.compiled(structure)
    assert len(calls) == 5 and changed.info.key != first.info.key


def test_a_structure_another_process_is_building_is_waited_for(cases, cache, monkeypatch):
    """While another process holds a structure's build lock, `build_library` waits, then takes the library that
    process left in the cache instead of building (and compiling) it a second time."""
    import json
    import threading

    c = cases["case1"]
    kernels = Kernels(structure_of(c.robot, c.task, c.redundancy))
    cc, flags = build.find_compiler() or "cc", build.CACHE_FLAGS
    index = cache / "index" / f"{build.lookup_key(kernels, cc, flags)}.json"
    built = []
    monkeypatch.setattr(build, "_build", lambda *a: built.append(a))
    got = []
    with build._locked(index):  # "another process" (flock: another open file, here in this process)
        waiting = threading.Thread(target=lambda: got.append(build.build_library(kernels, cc=cc, directory=cache)))
        waiting.start()
        waiting.join(0.3)
        assert waiting.is_alive()  # blocked on the lock, not building
        (cache / "theirs").mkdir()
        (cache / "theirs" / build.LIBRARY).write_bytes(b"")
        index.write_text(json.dumps({"key": "theirs", "rows": [], "outputs": ["q"]}))
    waiting.join(10)
    assert not built and got[0].cached and got[0].key == "theirs"


@needs_cc
def test_compiler_without_an_optional_flag(cases, tmp_path, monkeypatch):
    """A compiler that rejects a speed-only flag still builds the library, without that flag."""
    c = cases["case2"]
    calls = []
    real = build._run_compiler

    def old_compiler(cc, a):
        calls.append(a)
        if "-fno-semantic-interposition" in a:
            raise CodegenError("cc: error: unrecognized command-line option")
        real(cc, a)

    monkeypatch.setattr(build, "_run_compiler", old_compiler)
    kernels = runtime.kernels_for(structure_of(c.robot, c.task, c.redundancy))
    info = build.build_library(kernels, directory=tmp_path, flags=QUICK_FLAGS)
    assert info.path.exists() and len(calls) == 2 and "-fno-semantic-interposition" not in calls[1]
    _, args = inputs(c.robot, c.task, c.redundancy)
    assert_bitwise(runtime.CompiledTrajectory(kernels, info)(**args),
                   as_arrays(kernels.vm_trajectory(c.task.grid)(**args)))


def test_cache_dir_respects_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("DLCC_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert build.cache_dir() == tmp_path / "xdg" / "dlcc"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert build.cache_dir() == tmp_path / "home" / ".cache" / "dlcc"
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path / "own"))
    assert build.cache_dir() == tmp_path / "own"


def test_no_compiler_falls_back_to_vm_once(cases, cache, quick_build, monkeypatch, caplog):
    c = cases["case1"]
    monkeypatch.setenv("CC", "/nonexistent/cc")
    structure, args = inputs(c.robot, c.task, c.redundancy)
    with caplog.at_level(logging.WARNING, logger="dlcc"):
        fn = trajectory_function(get_model(structure), c.task.grid)
        trajectory_function(get_model(structure), c.task.grid)
    assert [r.name for r in caplog.records] == ["dlcc"]
    assert "virtual machine" in caplog.records[0].getMessage()
    out = as_arrays(fn(**args))
    if HAVE_CC:
        monkeypatch.delenv("CC")
        assert_bitwise(runtime.compiled(structure)(**args), out)
