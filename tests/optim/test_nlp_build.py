"""The NLP built once per structure (optim/nlp_build.py): every number an input, compiled into the disk cache."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
import pytest

import optim.nlp_assembly as na
import optim.nlp_blocks as nbl
import optim.nlp_build as nb
from dlcc_sym import Options
from dlcc_sym.model.robot import Motor
from optim.nlp import LoadNLP, OptimSettings, optimize

WHEELS = Options(counted="arm+wheels")


@pytest.fixture
def fresh_memo():
    nb.clear_memo()
    yield
    nb.clear_memo()


def test_regression_pin_of_the_optimum(cases, fresh_memo):
    """A regression pin, not a correctness check: the optimum of one small free-start problem as the NLP gave it
    before it was rebuilt from mapped blocks with every number an input (main at ffab7f5, values printed there).
    The rebuilt NLP has the same constraint values bit for bit, so the optimum may differ only by rounding. Only the
    NLP's own results are pinned: the evaluator's check of them moved with its integration steps since (its own
    pins are in tests/test_regression.py)."""
    c = cases["case2"]
    task = dataclasses.replace(c.task, grid=6)
    res = optimize(c.robot, task, c.redundancy, WHEELS,
                   OptimSettings(coefficients=2, free_start=True, between=0, max_drop=1.0))
    assert res.m_load_nlp == pytest.approx(230.44598443650307, rel=1e-9)
    np.testing.assert_allclose(res.coefficients, [[0.9397907679911456, -0.4529093839417951, -0.1125883896086191],
                                                  [0.7652518878489444, 1.0000000000948757, -0.329576464614688]],
                               rtol=0, atol=1e-7)


def test_one_nlp_serves_every_robot_and_task_of_a_structure(cases, fresh_memo):
    """Another robot (motors, masses, lengths) and another task (durations, waypoints) of the same structure reuse
    the NLP's functions, and their numbers reach it: its optimum is the ordinary evaluator's for that robot."""
    c = cases["case1"]
    task = dataclasses.replace(c.task, grid=6)
    settings = OptimSettings(coefficients=2, between=0, max_drop=1.0)
    first = LoadNLP(c.robot, task, c.redundancy, WHEELS, settings)
    links = tuple(dataclasses.replace(lk, mass=1.3 * lk.mass, length=0.95 * lk.length) for lk in c.robot.links)
    robot = dataclasses.replace(c.robot, links=links, arm_motors=tuple(Motor(0.8 * m.stall_torque, m.no_load_speed)
                                                                        for m in c.robot.arm_motors))
    end = list(task.waypoints[-1])
    end[0] -= 0.05
    other = dataclasses.replace(task, durations=(1.2 * task.durations[0],), waypoints=(task.waypoints[0], tuple(end)))
    second = LoadNLP(robot, other, c.redundancy, WHEELS, settings)
    assert second.functions is first.functions
    assert not np.array_equal(second.p, first.p)
    res = optimize(robot, other, c.redundancy, WHEELS, settings)
    assert res.agreement < 1e-6 * res.m_load
    assert res.m_load != pytest.approx(optimize(c.robot, task, c.redundancy, WHEELS, settings).m_load, rel=1e-3)


def test_each_compiled_stage_solves_bit_for_bit_as_the_uncompiled_nlp(cases, fresh_memo, monkeypatch, tmp_path):
    """A cold NLP solves on the virtual machine, then with the quick blocks' derivatives (all at -O0), then with
    the compiled blocks' (the assembly still on the VM), then from the whole library (`NlpFunctions.refresh` takes
    each piece as it arrives): every stage gives the same iterates to the bit, so when a compile finishes does not
    change an optimum. A fresh process (memo cleared) then loads the library from the disk cache without building a
    graph or compiling. GCC's -fira-* rejected (clang) gives the plain -O1 build; a block past `O0_ABOVE` is
    compiled at -O0 in a file of its own, with the same bits, once: the -O1 blocks take the quick blocks' object.
    (Slow: Case 1's blocks twice and NLP compiled, ~20 s.)"""
    from dlcc_sym.compiled import build
    from dlcc_sym.errors import CodegenError
    from optim import nlp_cache

    c = cases["case1"]
    task = dataclasses.replace(c.task, grid=4)
    settings = OptimSettings(coefficients=1, between=0)
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv(nb.COMPILE_ENV, "1")
    monkeypatch.setenv("DLCC_COMPILE", "background")
    submitted = []
    monkeypatch.setattr("dlcc_sym.compiled.background.submit", lambda *a, **k: submitted.append(k["label"]) or True)
    nlp = LoadNLP(c.robot, task, c.redundancy, WHEELS, settings)
    fns = nlp.functions
    assert fns.build.stage == "vm" and fns._upgrade is not None
    assert [label.split(" (")[0] for label in submitted] == ["the NLP's quick blocks", "the NLP's blocks", "the NLP"]
    zero = np.zeros((nlp.r, nlp.k))
    runs = {"vm": nlp.solve(zero, 1.0)}
    calls, real = [], build._run_compiler

    def without_ira(cc, args):  # a compiler without GCC's -fira-* (clang): the plain -O1 build instead
        calls.append(args)
        if any(f.startswith("-fira") for f in args):
            raise CodegenError("cc: error: unknown argument: '-fira-region=one'")
        real(cc, args)

    monkeypatch.setattr(build, "_run_compiler", without_ira)
    monkeypatch.setattr(nlp_cache, "O0_ABOVE", 3000)  # the interval Hessian (~2e4 instructions) in its -O0 file
    fns._upgrade.quick_ready = True  # told before the quick blocks are there: the stage stays
    assert nlp.solve(zero, 1.0).load == runs["vm"].load and fns.build.stage == "vm"
    nlp_cache.build_blocks(nlp.model, nlp.structure, quick=True)  # what the first background job does
    runs["quick"] = nlp.solve(zero, 1.0)
    assert fns.build.stage == "quick"
    nlp_cache.build_blocks(nlp.model, nlp.structure)  # what the background job does
    fns._upgrade.blocks_ready = True
    runs["blocks"] = nlp.solve(zero, 1.0)
    assert fns.build.stage == "blocks"
    nlp_cache.build_library(nlp.model, nlp.structure)
    fns._upgrade.library_ready = True
    runs["library"] = nlp.solve(zero, 1.0)
    assert fns.build.stage == "library" and fns.library is not None and fns._upgrade is None
    compiled = [(a[0], any(f.startswith("-fira") for f in a), next(f for f in a if f.endswith(".c")).split("/")[-1])
                for a in calls if "-c" in a]
    # the quick blocks' two files at -O0, then the -O1 file (its -O0 file the quick one's object)
    assert compiled == [("-O0", False, "dlcc_blocks.c"), ("-O0", False, "dlcc_blocks_big.c"),
                        ("-O1", True, "dlcc_blocks.c"), ("-O1", False, "dlcc_blocks.c"),
                        ("-O1", True, "dlcc_nlp.c"), ("-O1", False, "dlcc_nlp.c")]
    for stage, run in runs.items():
        assert run.iterations == runs["vm"].iterations and run.load == runs["vm"].load, stage
        assert np.array_equal(run.c, runs["vm"].c), stage
    nb.clear_memo()

    def no_build(*args, **kwargs):
        raise AssertionError("the NLP was built again: the disk cache was not used")

    monkeypatch.setattr(nb, "build_functions", no_build)
    monkeypatch.setattr(nb, "block_set", no_build)
    monkeypatch.setattr("dlcc_sym.compiled.build._run_compiler", no_build)
    again = LoadNLP(c.robot, task, c.redundancy, WHEELS, settings)
    assert again.functions.build.cached and again.functions.build.stage == "library"
    run = again.solve(zero, 1.0)
    assert run.load == runs["vm"].load and np.array_equal(run.c, runs["vm"].c)


def test_the_blocks_are_the_same_for_every_k(cases):
    """One blocks library serves every K of a structure (windows narrower than `PAD_WIDTH` padded) and every
    number of constraint points: its source is the same for K = 2, 4, 8 and 12 on different grids, and its names
    are its block structure's, different with a free start (which has a start block). No compile."""
    import casadi as ca

    from optim import nlp_cache
    from optim.nlp import nlp_structure
    from optim.nlp_blocks import block_set

    c = cases["case1"]
    sources, prefixes = [], []
    for k, grid, free_start in ((8, 12, False), (12, 20, False), (2, 12, False), (4, 7, False), (4, 12, True)):
        model, st = nlp_structure(c.robot, dataclasses.replace(c.task, grid=grid), c.redundancy, WHEELS,
                                  OptimSettings(coefficients=k, between=0, free_start=free_start))
        assert st.width == 5
        prefix = nlp_cache.block_prefix(model, st)
        cg = ca.CodeGenerator("b.c", {"with_header": False})
        for p in block_set(model, st, prefix).pieces.values():
            for f in (p.y, p.jac, p.hess):
                cg.add(f)
        sources.append(cg.dump())
        prefixes.append(prefix)
    assert len(set(sources[:4])) == 1 and len(set(prefixes[:4])) == 1
    assert prefixes[4] != prefixes[0] and sources[4] != sources[0]


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_a_padded_window_changes_no_bit(cases, fresh_memo, monkeypatch, name):
    """K = 2's windows padded from width 2 to 5 (slots that read a zero, zero B-spline values): the constraints,
    the Jacobian and the Hessian at a random point and the whole IPOPT run are the same to the bit as unpadded."""
    from optim import nlp_layout

    c = cases[name]
    task = dataclasses.replace(c.task, grid=10)
    out = {}
    for pad in (0, nlp_layout.PAD_WIDTH):
        monkeypatch.setattr(nlp_layout, "PAD_WIDTH", pad)
        nb.clear_memo()
        nlp = LoadNLP(c.robot, task, c.redundancy, WHEELS, OptimSettings(coefficients=2, between=0))
        rng = np.random.default_rng(1)
        x = nlp.initial_guess(0.05 * rng.standard_normal((nlp.r, nlp.k)), 1.0)
        lam = rng.standard_normal(nlp.lbg.size)
        s = nlp.solver
        out[pad] = (nlp.structure.width, np.asarray(s.get_function("nlp_g")(x, nlp.p)).ravel(),
                    np.asarray(s.get_function("nlp_jac_g")(x, nlp.p)[1].nonzeros()),
                    np.asarray(s.get_function("nlp_hess_l")(x, nlp.p, 1.0, lam).nonzeros()),
                    nlp.solve(np.zeros((nlp.r, nlp.k)), 1.0))
    plain, padded = out[0], out[nlp_layout.PAD_WIDTH]
    assert (plain[0], padded[0]) == (2, 5)
    for a, b in zip(plain[1:4], padded[1:4], strict=True):
        assert np.array_equal(a, b)
    assert plain[4].iterations == padded[4].iterations and plain[4].load == padded[4].load
    assert np.array_equal(plain[4].c, padded[4].c)


def test_a_failing_compiler_falls_back_to_the_uncompiled_nlp(cases, fresh_memo, monkeypatch, tmp_path, caplog):
    """A compiler that fails gives one warning and the uncompiled NLP, which still solves."""
    c = cases["case2"]
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv(nb.COMPILE_ENV, "1")
    monkeypatch.setenv("DLCC_COMPILE", "wait")
    monkeypatch.setenv("CC", "false")
    monkeypatch.setattr(nb, "_warned", [])
    nlp = LoadNLP(c.robot, dataclasses.replace(c.task, grid=4), c.redundancy, WHEELS,
                  OptimSettings(coefficients=1, between=0))
    assert not nlp.functions.build.compiled
    assert [r.getMessage() for r in caplog.records if "uncompiled" in r.getMessage()][0].startswith(
        "compiling the optimiser's NLP failed")
    assert nlp.solve(np.zeros((nlp.r, nlp.k)), 1.0).converged


def test_small_solve_equals_a_dense_solve_on_both_jacobian_patterns(cases):
    """The NLP's stage solve (block triangular form, blocks up to 4x4 by the adjugate) gives J_a⁻¹ b as numpy's
    LU does, on Case 1's J_a (blocks 1+1+1+2) and Case 2's (1+4), at random poses."""
    import casadi as ca

    from dlcc_sym.chain.structure import get_model, structure_of

    rng = np.random.default_rng(5)
    for name in ("case1", "case2"):
        c = cases[name]
        model = get_model(structure_of(c.robot, c.task, c.redundancy))
        b = ca.SX.sym("b", model.nq, 2)
        solve = ca.Function("s", [model.q, model.params.p, b], [nbl.small_solve(model.ja, b)])
        ja = ca.Function("ja", [model.q, model.params.p], [model.ja])
        p = c.robot.parameter_vector()
        for _ in range(3):
            q, rhs = rng.uniform(-1.5, 1.5, model.nq), rng.standard_normal((model.nq, 2))
            want = np.linalg.solve(np.asarray(ja(q, p)), rhs)
            np.testing.assert_allclose(np.asarray(solve(q, p, rhs)), want, rtol=1e-10, atol=1e-12)


def test_summed_nonzeros_add_their_sources_in_the_order_of_the_zero_one_product():
    """The NLP's Jacobian and Hessian entries are sums of the mapped blocks' nonzeros. `summed` adds them without
    the sparse product by a constant 0/1 matrix they were assembled with before; IPOPT's iterates stay the same only
    if every sum is the same bit for bit, i.e. its sources are added in the product's order (increasing source
    index). Sources of mixed magnitude make the order visible: (1e16 + 1) - 1e16 = 0, but (1e16 - 1e16) + 1 = 1."""
    import casadi as ca

    rng = np.random.default_rng(3)
    n_src, shape = 400, (30, 20)
    src_rows, src_cols = rng.integers(0, shape[0], n_src), rng.integers(0, shape[1], n_src)
    src_rows[:60], src_cols[:60] = 3, 7  # one entry with 60 sources, many with a few
    triplets = [(src_rows[:250], src_cols[:250], np.arange(250)),
                (src_rows[250:], src_cols[250:], np.arange(250, n_src))]
    sp, levels, where = na.assembly(triplets, shape)
    values = rng.choice([1e16, -1e16, 1.0, -1.0, 0.1, 3e-17, 0.0], n_src) * rng.uniform(0.5, 2.0, n_src)
    x = ca.MX.sym("x", n_src)
    summed = np.asarray(ca.Function("s", [x], [na.summed(x, levels, where)])(values)).ravel()
    # the product the NLP was assembled with: row k of the 0/1 matrix picks the sources of nonzero k
    rr, cc = (np.array(v) for v in sp.get_triplet())
    nz = {(r, c): k for k, (r, c) in enumerate(zip(rr, cc, strict=True))}
    target = [nz[(r, c)] for r, c in zip(src_rows, src_cols, strict=True)]
    product = ca.DM(ca.Sparsity.triplet(sp.nnz(), n_src, target, list(range(n_src))), 1.0)
    want = np.asarray(ca.mtimes(product, ca.DM(values))).ravel()
    assert sp.nnz() == len(set(zip(src_rows, src_cols, strict=True)))
    assert len(levels) == 60
    np.testing.assert_array_equal(summed, want)  # bit for bit (exact zeros compare equal whatever their sign)
    assert not np.array_equal(want, [sum(values[np.flatnonzero(np.array(target) == k)][::-1])
                                     for k in range(sp.nnz())])  # the order matters for these sources


@pytest.mark.parametrize("free_start", [False, True])
def test_jacobian_and_hessian_equal_finite_differences(cases, fresh_memo, free_start):
    """The NLP's constraint Jacobian and Lagrangian Hessian (blocks differentiated by CasADi through the stage
    solves, assembled by index maps) equal central differences of its constraints and of Jᵀλ at a random point."""
    c = cases["case2"]
    nlp = LoadNLP(c.robot, dataclasses.replace(c.task, grid=3), c.redundancy, WHEELS,
                  OptimSettings(coefficients=2, between=0, free_start=free_start))
    s = nlp.solver
    g, jac, hess = (s.get_function(n) for n in ("nlp_g", "nlp_jac_g", "nlp_hess_l"))
    rng = np.random.default_rng(7)
    x = nlp.initial_guess(0.1 * rng.standard_normal((nlp.r, nlp.k)), 3.0) + 1e-3 * rng.standard_normal(nlp.lbx.size)
    lam = rng.standard_normal(nlp.lbg.size)
    j = np.asarray(ca_dense(jac(x, nlp.p)[1]))
    h = np.asarray(ca_dense(hess(x, nlp.p, 1.0, lam)))
    h = np.triu(h) + np.triu(h, 1).T
    eps = 1e-6
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = eps
        dg = (np.asarray(g(x + e, nlp.p)).ravel() - np.asarray(g(x - e, nlp.p)).ravel()) / (2 * eps)
        np.testing.assert_allclose(j[:, i], dg, rtol=1e-5, atol=1e-6)
        dj = (np.asarray(ca_dense(jac(x + e, nlp.p)[1])) - np.asarray(ca_dense(jac(x - e, nlp.p)[1]))) / (2 * eps)
        np.testing.assert_allclose(h[:, i], dj.T @ lam, rtol=1e-5, atol=1e-5)


def ca_dense(m):
    import casadi as ca

    return ca.densify(ca.DM(m)).full()


# ---------------------------------------------------------------------------------------------- builds in threads
class _SlowBuild:
    """A stand-in for `_load_or_build`: counts its calls per structure, takes `seconds`, fails where told."""

    def __init__(self, seconds: float = 0.2, fail: bool = False):
        self.calls: dict[object, int] = {}
        self.seconds, self.fail = seconds, fail
        self.lock = threading.Lock()

    def __call__(self, model, st):  # noqa: ANN001, ANN204
        with self.lock:
            self.calls[st] = self.calls.get(st, 0) + 1
        time.sleep(self.seconds)
        if self.fail:
            raise RuntimeError("gcc said no")
        return ("functions of", st)


def test_one_build_per_structure_when_threads_ask_at_once(monkeypatch, fresh_memo):
    """Threads asking for the same structure while it is built wait for that build (it used to be one global lock:
    a background build of K = 12 held up the main thread's K = 4); a failed build is not remembered."""
    from concurrent.futures import ThreadPoolExecutor

    slow = _SlowBuild()
    b_started = threading.Event()

    def build(model, st):  # noqa: ANN001, ANN202 (a's build needs b's to have started: not under one lock)
        if st == "a" and not b_started.wait(5.0):
            raise TimeoutError("b's build never started while a's ran")
        if st == "b":
            b_started.set()
        return slow(model, st)

    monkeypatch.setattr(nb, "_load_or_build", build)
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda st: nb.nlp_functions(None, st), ["a", "a", "b", "a"]))
    assert got == [("functions of", "a")] * 2 + [("functions of", "b"), ("functions of", "a")]
    assert slow.calls == {"a": 1, "b": 1} and got[0] is got[1] is got[3]
    assert nb.nlp_functions(None, "b") is got[2] and slow.calls == {"a": 1, "b": 1}  # memoised
    failing = _SlowBuild(fail=True)
    monkeypatch.setattr(nb, "_load_or_build", failing)
    with ThreadPoolExecutor(2) as pool:  # whether the second caller shares the build or makes its own, it fails
        futures = [pool.submit(nb.nlp_functions, None, "c") for _ in range(2)]
    assert all(isinstance(f.exception(), RuntimeError) for f in futures)
    before = failing.calls["c"]
    with pytest.raises(RuntimeError, match="gcc said no"):
        nb.nlp_functions(None, "c")
    assert failing.calls["c"] == before + 1 and "c" not in nb._building  # a failure is not remembered


def test_compile_ahead_queues_only_what_is_neither_built_nor_cached(monkeypatch, tmp_path, fresh_memo):
    """`compile_ahead` queues the background compiles (blocks, then NLP) of the structures that are neither built
    in this process nor in the disk cache's index, without building any (it returns at once), and queues nothing
    uncompiled or in the "wait" mode."""
    import dlcc_sym.compiled.build as build
    from optim import nlp_cache

    queued = []
    monkeypatch.setattr(nb, "_submit", lambda model, st, cc, up=None: queued.append(st) or True)
    monkeypatch.setattr(nlp_cache, "library_index", lambda model, st, cc: tmp_path / f"key-{st}.json")
    monkeypatch.setattr(build, "find_compiler", lambda: "gcc")
    (tmp_path / "key-cached.json").write_text("{}")
    monkeypatch.setenv(nb.COMPILE_ENV, "1")
    monkeypatch.setenv("DLCC_COMPILE", "background")
    nb._memo["built"] = "functions of built"
    assert nb.compile_ahead([(None, "k4"), (None, "k8"), (None, "cached"), (None, "built")]) == []
    assert queued == ["k4", "k8"]
    monkeypatch.setenv("DLCC_COMPILE", "wait")
    nb.compile_ahead([(None, "k12")])
    monkeypatch.setenv("DLCC_COMPILE", "background")
    monkeypatch.setenv(nb.COMPILE_ENV, "0")
    nb.compile_ahead([(None, "k12")])
    assert queued == ["k4", "k8"]


def test_the_called_stage_solve_gives_the_inline_blocks_values(cases, monkeypatch):
    """On a long chain the interval block calls the stage solve as a function (a call node) instead of inlining its
    copies; forced here on Case 2 (whose stages are inlined), its value, Jacobian and Hessian agree with the
    inlined block's to rounding at random inputs, and its graph is smaller. No compile."""
    from optim.nlp import nlp_structure
    from optim.nlp_blocks import Blocks

    c = cases["case2"]
    model, st = nlp_structure(c.robot, dataclasses.replace(c.task, grid=6), c.redundancy, WHEELS,
                              OptimSettings(coefficients=4, between=0))
    inline = Blocks(model, st)
    assert not inline.called
    monkeypatch.setattr(nbl, "CALL_STAGES_ABOVE", 0)
    called = Blocks(model, st)
    assert called.called
    a, b = inline.functions("interval", inline.interval), called.functions("interval", called.interval)
    assert a.sp_jac == b.sp_jac and a.sp_hess == b.sp_hess
    assert b.hess.n_instructions() < a.hess.n_instructions() / 2
    rng = np.random.default_rng(11)
    robot = c.robot
    glob = [robot.parameter_vector(), *robot.motor_vectors(), c.task.waypoint_matrix(), np.array(c.task.durations)]
    for _ in range(3):
        u = rng.uniform(-0.4, 0.4, a.y.size1_in(0)) + np.r_[np.zeros(2), 0.3, np.zeros(a.y.size1_in(0) - 3)]
        data = np.r_[0.2, 0.25, rng.uniform(-0.2, 0.2, a.y.size1_in(1) - 2)]
        lam = rng.standard_normal(a.y.size1_out(0))
        for fa, fb, args in ((a.y, b.y, (u, data)), (a.jac, b.jac, (u, data)), (a.hess, b.hess, (u, lam, data))):
            want, got = (np.asarray(f(*args, *glob)).ravel() for f in (fa, fb))
            np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11 * np.max(np.abs(want)))


def test_a_compile_that_arrives_during_a_run_is_taken_with_the_same_iterates(cases, fresh_memo, monkeypatch):
    """An uncompiled run waiting for the background gives IPOPT switching callbacks: when the blocks' library
    arrives during the run (here: made to arrive at the 5th Hessian evaluation), the remaining evaluations use it,
    and the run's iterates are those of a run on the virtual machine alone. (Case 1's blocks compiled once per
    test run, in the run's cache.)"""
    from optim import nlp_cache

    c = cases["case1"]
    task = dataclasses.replace(c.task, grid=4)
    settings = OptimSettings(coefficients=1, between=0)
    monkeypatch.setenv(nb.COMPILE_ENV, "1")
    monkeypatch.setenv("DLCC_COMPILE", "background")
    monkeypatch.setattr("dlcc_sym.compiled.background.submit", lambda *a, **k: True)
    monkeypatch.setattr(nb.nlp_cache, "cached_blocks", lambda *a: None)  # cold, even if the run's cache has them
    nlp = LoadNLP(c.robot, task, c.redundancy, WHEELS, settings)
    monkeypatch.undo()
    monkeypatch.setenv(nb.COMPILE_ENV, "1")
    monkeypatch.setenv("DLCC_COMPILE", "background")
    fns = nlp.functions
    assert fns.build.stage == "vm"
    # nothing has arrived yet, even where the run's cache (a kept DLCC_TEST_CACHE) already holds the pieces
    fns._upgrade.blocks_ready = fns._upgrade.quick_ready = fns._upgrade.library_ready = False
    zero = np.zeros((nlp.r, nlp.k))
    up, fns._upgrade = fns._upgrade, None  # first a run on the VM alone
    alone = nlp.solve(zero, 1.0)
    fns._upgrade = up
    fns._solvers.clear()
    nlp_cache.build_blocks(nlp.model, nlp.structure)
    calls, real = [], nb.NlpFunctions.current

    def current(self, name):
        calls.append((name, self.build.stage))
        if name == "nlp_hess_l" and sum(n == name for n, _ in calls) == 5:
            self._upgrade.blocks_ready = True
        return real(self, name)

    monkeypatch.setattr(nb.NlpFunctions, "current", current)
    switched = nlp.solve(zero, 1.0)
    stages = [stage for name, stage in calls if name == "nlp_hess_l"]
    assert stages[:5] == ["vm"] * 5 and set(stages[5:]) == {"blocks"} and len(stages) > 6
    assert switched.iterations == alone.iterations and switched.load == alone.load
    assert np.array_equal(switched.c, alone.c)
