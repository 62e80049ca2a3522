"""The load NLP's compiled pieces in the disk cache (optim/nlp_cache.py): which functions each piece holds."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

import optim.nlp_blocks as nbl
import optim.nlp_build as nb
from dlcc_sym import Options
from optim import nlp_cache
from optim.nlp import LoadNLP, OptimSettings


@pytest.fixture
def fresh_memo():
    nb.clear_memo()
    yield
    nb.clear_memo()


def test_quick_blocks_of_a_called_stage_solve_hold_the_interval_derivatives_alone(cases, fresh_memo, monkeypatch,
                                                                                 tmp_path):
    """Where the interval block calls its stage solve (a long chain: `CALL_STAGES_ABOVE`, forced here on paper
    Case 1), the virtual machine spends nearly all of a Hessian's time in the interval's calls, so the quick blocks
    hold the interval's Jacobian and Hessian alone (a fraction of the blocks' C) and the other pieces stay on the
    virtual machine in the quick stage: the quick library exports no other block; the solve's functions, called
    many times per interval, are marked for -O1 in the -O0 file and the blocks' long bodies are not; and a solve
    in the quick stage gives the virtual machine's iterates to the bit."""
    monkeypatch.setattr(nbl, "CALL_STAGES_ABOVE", 0)
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv(nb.COMPILE_ENV, "1")
    monkeypatch.setenv("DLCC_COMPILE", "background")
    monkeypatch.setattr("dlcc_sym.compiled.background.submit", lambda *a, **k: True)
    c = cases["case1"]
    task = dataclasses.replace(c.task, grid=4)
    nlp = LoadNLP(c.robot, task, c.redundancy, Options(counted="arm+wheels"), OptimSettings(coefficients=1,
                                                                                            between=0))
    fns = nlp.functions
    assert fns.build.stage == "vm" and fns._upgrade.blocks.called
    zero = np.zeros((nlp.r, nlp.k))
    vm = nlp.solve(zero, 1.0)
    folder = nlp_cache.build_blocks(nlp.model, nlp.structure, quick=True)
    source = (folder / nlp_cache.BLOCKS_SOURCE).read_text()
    prefix = nlp_cache.block_prefix(nlp.model, nlp.structure)
    assert f"int {prefix}interval_jac(" in source and f"int {prefix}interval_hess(" in source
    for name in ("point_jac", "point_hess", "rest_jac", "rest_hess", "point_y", "interval_y"):
        assert f"int {prefix}{name}(" not in source, name
    assert not (folder / nlp_cache.BLOCKS_BIG_SOURCE).exists()
    hot = set(re.findall(rf"static int {re.escape(nlp_cache.HOT)} (casadi_f\d+)\(", source))
    bodies = set(re.findall(r"return (casadi_f\d+)\(arg, res, iw, w, mem\);", source))
    assert len(hot) >= 2 and len(bodies) == 2 and not hot & bodies
    fns._upgrade.quick_ready = True
    quick = nlp.solve(zero, 1.0)
    assert fns.build.stage == "quick"
    assert quick.iterations == vm.iterations and quick.load == vm.load and np.array_equal(quick.c, vm.c)
