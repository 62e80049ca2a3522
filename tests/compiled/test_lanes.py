"""The lane emitter (`compiled/lanes.py`): each lane of a vector kernel gives the bits of the CasADi Function it
was written from, on random inputs and on the edge values of every operation, independently of the lane driver
(whose batch results tests/pipeline/test_batch.py compares with single `evaluate()` calls)."""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np
import pytest

from dlcc_sym.chain.structure import structure_of
from dlcc_sym.compiled import build, lanes, runtime, trig
from dlcc_sym.errors import CodegenError
from dlcc_sym.pipeline.evaluate import prepare

EDGES = np.array([0.0, -0.0, 1.0, -1.0, 0.5, np.inf, -np.inf, np.nan, 1e-300, -3.25, 2.0, 1e300])


def _aligned(n: int) -> np.ndarray:
    """n doubles aligned to 64 bytes (a lane vector of up to 8 doubles)."""
    raw = np.zeros(n + 8)
    off = (-raw.ctypes.data % 64) // 8
    return raw[off:off + n]


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to the bit, any NaN equal to any NaN (the payload is not a value)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    nan = np.isnan(a) & np.isnan(b)
    return bool(np.all(nan | (a.view(np.int64) == b.view(np.int64))))


class LaneCall:
    """`dlcc_lane_kernel` of a library: kernel `which` of `f` on per-lane inputs, its outputs per lane."""

    def __init__(self, lib: ctypes.CDLL) -> None:
        self.width = lib.dlcc_lane_width()
        self.fn = lib.dlcc_lane_kernel
        self.fn.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]

    def __call__(self, which: int, f: ca.Function, inputs: list[np.ndarray], scatter: frozenset[int] = frozenset(),
                 keep: frozenset[int] = frozenset()) -> list[np.ndarray]:
        """inputs[i]: (L, nnz_in(i)); returns per output (L, nnz_out(i))."""
        L = self.width
        args = []
        for i, v in enumerate(inputs):
            a = _aligned(max(1, f.nnz_in(i)) * L)
            a[:f.nnz_in(i) * L] = np.asarray(v).T.ravel()  # element e of lane l at e*L + l
            args.append(a)
        res = [_aligned(max(1, f.nnz_out(i)) * L) for i in range(f.n_out())]
        per_lane = {i: [np.full(f.nnz_out(i), -7.0) for _ in range(L)] for i in sorted(scatter)}
        sres = [a for i in sorted(scatter) for a in per_lane[i]] or [np.zeros(1)]
        arr = (ctypes.c_void_p * len(args))(*[a.ctypes.data for a in args])
        rarr = (ctypes.c_void_p * len(res))(*[a.ctypes.data for a in res])
        sarr = (ctypes.c_void_p * len(sres))(*[a.ctypes.data for a in sres])
        assert self.fn(which, arr, rarr, sarr) == 0
        outs = []
        for i in range(f.n_out()):
            lane = res[i][:f.nnz_out(i) * L].reshape(f.nnz_out(i), L).T
            if i in scatter:
                got = np.array(per_lane[i])
                if i in keep:
                    assert _same_bits(got, lane)
                lane = got
            outs.append(lane)
        return outs


def _reference(f: ca.Function, inputs: list[np.ndarray], lane: int) -> list[np.ndarray]:
    """CasADi's own evaluation of f on one lane's inputs (its virtual machine: the scalar kernels' bits)."""
    out = f.call([ca.DM(f.sparsity_in(i), np.asarray(v[lane], dtype=float)) for i, v in enumerate(inputs)])
    return [np.asarray(o, dtype=float).ravel(order="F") for o in out]


def _every_op_function() -> ca.Function:
    """One Function with every operation the emitter handles, each on the edge values' pairs."""
    x, y = ca.SX.sym("x", 4), ca.SX.sym("y", 4)
    a, b = x[0], y[0]
    exprs = [a + b, a - b, a * b, a / b, -a, a * a, ca.sqrt(a), ca.sin(a), ca.cos(a), ca.sin(x[1]), ca.tan(a),
             ca.exp(a), ca.log(a), ca.atan(a), ca.asin(a), ca.acos(a), ca.sinh(a), ca.cosh(a), ca.tanh(a),
             ca.floor(a), ca.ceil(a), ca.fmin(a, b), ca.fmax(a, b), ca.atan2(a, b), a ** b, ca.constpow(a, 2.5),
             ca.fmod(a, b), ca.fabs(a), a < b, a <= b, a == b, a != b, ca.logic_not(a), ca.logic_and(a, b),
             ca.logic_or(a, b),
             ca.if_else(a < b, x[2], 0), ca.if_else(a, y[3], 0), 2 * x[3], 1 / y[1], ca.cos(x[1]) * ca.sin(a),
             ca.SX(np.inf) + 0 * a, ca.SX(-0.0) * b, ca.SX(0.1) * a, ca.hypot(a, b), ca.sign(a), ca.log1p(a),
             ca.expm1(a), ca.copysign(a, b), ca.erf(a), ca.asinh(a), ca.acosh(a), ca.atanh(a), ca.remainder(a, b)]
    # sin/cos as the kernels compute them: trig.rewrite's arithmetic (the lanes have no sin/cos of their own)
    return trig.rewrite(ca.Function("every_op", [x, y], [ca.vertcat(*exprs)]))


@pytest.fixture(scope="module")
def every_op(tmp_path_factory):
    f = _every_op_function()
    ops = {f.instruction_id(k) for k in range(f.n_instructions())}
    assert lanes.SUPPORTED - ops <= {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}  # the test covers every handled op
    folder = tmp_path_factory.mktemp("lanes")
    (folder / "every_op.c").write_text(lanes.standalone([f]))
    cc = build.find_compiler()
    if cc is None:
        pytest.skip("no C compiler")
    build._run_compiler(cc, [*build.CACHE_FLAGS, str(folder / "every_op.c"), "-o", str(folder / "every_op.so"), "-lm"])
    return f, LaneCall(ctypes.CDLL(str(folder / "every_op.so")))


def test_every_operation_gives_the_scalar_bits_in_every_lane(every_op):
    """Every pair of edge values (±0, ±inf, NaN, ties for fmin/fmax, huge and tiny) and random values, in every
    lane position: a tie or NaN in one lane (fmin/fmax's exact fallback) must not change its neighbours."""
    f, call = every_op
    L = call.width
    rng = np.random.default_rng(5)
    pairs = [(u, v) for u in EDGES for v in EDGES]
    pairs += [tuple(rng.normal(0, 3, 2)) for _ in range(64)]
    rows = len(pairs) + (-len(pairs)) % L
    pairs += pairs[:rows - len(pairs)]
    perm = rng.permutation(rows)
    for start in range(0, rows, L):
        chunk = [pairs[i] for i in perm[start:start + L]]
        xs = np.array([[u, v, rng.normal(), rng.normal()] for u, v in chunk])
        ys = np.array([[v, u + 0.5, rng.normal(), u] for u, v in chunk])
        got = call(0, f, [xs, ys])
        for lane in range(L):
            want = _reference(f, [xs, ys], lane)
            assert _same_bits(got[0][lane], want[0]), (chunk[lane], got[0][lane], want[0])


def test_an_operation_without_a_lane_form_is_refused(cases, monkeypatch):
    """The emitter refuses an op it has no exact lane form for (never guesses one); a model whose kernels use one
    still compiles, with dlcc_many as the loop of scalar calls."""
    from dlcc_sym.compiled import csource

    x = ca.SX.sym("x")
    f = ca.Function("g", [x], [ca.erfinv(x) + ca.sin(x)])  # sin too: the kernels have it as trig.rewrite's
    with pytest.raises(CodegenError, match=r"lanes: g uses OP_ERFINV, OP_SIN, which have no exact lane form"):
        lanes.emit_kernel(f, "dlcc_v_g")
    c = cases["case1"]
    k = runtime.kernels_for(structure_of(c.robot, c.task, c.redundancy))
    assert "dlcc_lane_group(m, idx" in csource.sources(k)[csource.SOURCE]
    monkeypatch.setattr(lanes, "SUPPORTED", lanes.SUPPORTED - {ca.OP_FMAX})
    source = csource.sources(k)[csource.SOURCE]
    assert "no lanes: lanes: dlcc_step uses OP_FMAX" in source and "static void dlcc_lane_group(" not in source


def _kernel_inputs(k, f: ca.Function, c, rng: np.random.Generator, width: int) -> list[np.ndarray]:
    """Per lane, inputs near a real evaluation of case `c`: the robot's parameters and motors scaled, the path,
    a configuration near the start, times along the path, steps of the integrator's size, c from setup."""
    named = prepare(c.robot, c.task, c.redundancy, c.options).inputs
    total = float(np.sum(named["durations"]))
    lanes_in: list[np.ndarray] = []
    for i in range(f.n_in()):
        name, n = f.name_in(i), f.nnz_in(i)
        vals = np.empty((width, n))
        for lane in range(width):
            if name in named and name not in ("t", "q0"):
                base = np.asarray(named[name], dtype=float).ravel(order="F")
                vals[lane] = base * rng.uniform(0.9, 1.1, n)
            elif name == "q":
                vals[lane] = np.asarray(named["q0"]).ravel() + rng.normal(0, 0.05, n)
            elif name == "t":
                vals[lane] = rng.uniform(0, total, n) if lane else 0.0
            elif name in ("dt", "dt_prev"):
                vals[lane] = total / 300 * rng.uniform(0.5, 1.5, n)
            elif name == "history":
                vals[lane] = float(lane % 2)
            elif name == "code_after":
                vals[lane] = rng.integers(0, 3, n)
            else:
                vals[lane] = rng.normal(0, 1, n)
        lanes_in.append(vals)
    if "c" in f.name_in():
        inv = [lanes_in[f.name_in().index(nm)] if nm in f.name_in() else None for nm in k.invariant_inputs]
        at = f.name_in().index("c")
        for lane in range(width):
            ins = [v[lane] if v is not None else np.asarray(named[nm], dtype=float).ravel(order="F")
                   for v, nm in zip(inv, k.invariant_inputs, strict=True)]
            lanes_in[at][lane] = _reference(k.setup, [x[None] for x in ins], 0)[0]
    return lanes_in


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_model_kernels_in_lanes_equal_the_casadi_functions(cases, name):
    """Each lane kernel as compiled into the library (with their scattered outputs; post with its cut values
    read), against CasADi's Function on each lane's inputs."""
    c = cases[name]
    structure = structure_of(c.robot, c.task, c.redundancy)
    k = runtime.kernels_for(structure)
    lib = runtime.compiled(structure)._lib
    call = LaneCall(lib)
    if call.width == 0:
        pytest.skip("built without lanes")
    modes = lanes.kernel_modes(k)
    rng = np.random.default_rng(len(name))
    for which, (kname, f) in enumerate(zip(lanes.LANE_KERNELS, (k.step, k.substep, k.post), strict=True)):
        for _ in range(3):
            inputs = _kernel_inputs(k, f, c, rng, call.width)
            n_out = f.n_out()
            shape = f
            if kname == "post":  # its cut output is an input: the values of its own graph at these inputs
                n_out -= 1
                inputs.append(np.array([_reference(f, inputs, lane)[n_out] for lane in range(call.width)]))
                cut = ca.SX.sym("cut", f.nnz_out(n_out))
                sym = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
                shape = ca.Function("shape", [*sym, cut], f.call(sym))
            got = call(which, shape, inputs, *modes[kname])
            for lane in range(call.width):
                want = _reference(f, inputs[:f.n_in()], lane)
                for o in range(n_out):
                    assert _same_bits(got[o][lane], want[o]), (kname, f.name_out(o), lane)
