"""The free law's compiled NLP (`optim.law_cache`): the library's functions are the virtual machine's (the same
expressions in generated C), an IPOPT run on it reaches the same optimum, and a second process finds it by its
lookup key without compiling."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from dlcc_sym.model.timelaw import spline_fit
from optim import law_cache
from optim.law_nlp import LawNLP, LawSettings


def test_the_compiled_nlp_is_the_virtual_machines(cases, monkeypatch):
    monkeypatch.setattr(law_cache, "_submitted", set())  # a module-global another test may have filled
    monkeypatch.setenv("DLCC_NLP_COMPILE", "1")
    monkeypatch.setenv("DLCC_COMPILE", "wait")  # in the foreground, into the run's cache
    case = cases["case2"]
    task = dataclasses.replace(case.task, grid=6)
    nlp = LawNLP(case.robot, task, case.redundancy, case.options, LawSettings(law_coefficients=6))
    lib = law_cache.library(nlp.structure)
    assert lib is not None and lib.exists()
    monkeypatch.setenv("DLCC_COMPILE", "background")  # the cache's entry, found by its key: nothing queued
    assert law_cache.library(nlp.structure) == lib and not law_cache._submitted

    rng = np.random.default_rng(3)
    lay = nlp.functions.layout
    x = nlp.initial_guess(spline_fit("cubic", 6), None, task.duration, 10.0) + 1e-3 * rng.standard_normal(lay.nvar)
    lam = rng.standard_normal(lay.ncon)
    for name in law_cache.NAMES:
        vm = nlp.functions.functions[name]
        args = [x, nlp.p, 1.0, lam][:vm.n_in()]
        for a, b in zip(vm.call(args), ca.external(name, str(lib)).call(args), strict=True):
            a, b = np.asarray(ca.DM(a)), np.asarray(ca.DM(b))
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(a), initial=0.0))))

    law0 = spline_fit("cubic", 6)
    compiled = nlp.solve(law0, None, task.duration, 0.0, duration=task.duration)
    monkeypatch.setenv("DLCC_NLP_COMPILE", "0")
    vm = nlp.solve(law0, None, task.duration, 0.0, duration=task.duration)
    assert compiled.compiled and not vm.compiled and compiled.converged and vm.converged
    assert compiled.load == pytest.approx(vm.load, rel=1e-9)
    assert np.allclose(compiled.law, vm.law, atol=1e-8)
