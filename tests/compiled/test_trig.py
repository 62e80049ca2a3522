"""The kernels' own sin/cos (`compiled/trig.py`): accuracy against a reference checked against mpmath, NaN outside
the range, signed zeros, the same bits from the VM, the scalar C and the lanes, and the rewrite of the kernels."""

from __future__ import annotations

import ctypes
import math
import re

import casadi as ca
import numpy as np
import pytest

from dlcc_sym.chain.structure import structure_of
from dlcc_sym.compiled import build, csource, lanes, runtime, trig
from dlcc_sym.compiled.kernels import Kernels
from dlcc_sym.pipeline.evaluate import prepare

N = 20_000  # per range
EXACT_ENOUGH = np.finfo(np.longdouble).nmant >= 63  # x86's 80-bit long double: 11 bits beyond a double


def _points() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(12)
    n = rng.integers(-500_000, 500_001, N)
    near = n * (np.pi / 2)  # fl(n·π/2): the reduction's hard cases (y0 tiny, cancellation in every round)
    near[: N // 2] = np.nextafter(near[: N // 2], np.where(np.arange(N // 2) % 2, np.inf, -np.inf))
    tiny = np.concatenate([rng.uniform(-1, 1, N // 2) * 2.0 ** rng.integers(-1074, -20, N // 2),
                           [5e-324, -5e-324, 2.0 ** -1022, -(2.0 ** -1022), 2.0 ** -27, 1.5e-8]])
    return {"[-4, 4]": rng.uniform(-4, 4, N), "[-1e3, 1e3]": rng.uniform(-1e3, 1e3, N),
            "[-8e5, 8e5]": rng.uniform(-8e5, 8e5, N), "n·π/2": near, "tiny": tiny,
            "edges": np.array([trig.LIMIT, -trig.LIMIT, np.pi / 4, np.pi / 2, np.pi, 3 * np.pi / 4, 0.5, 1.0])}


@pytest.fixture(scope="module")
def sincos():
    """The rewrite of Function(x) -> (sin x, cos x), and its values (CasADi's VM) at every point."""
    x = ca.SX.sym("x")
    f = trig.rewrite(ca.Function("trig_sincos", [x], [ca.sin(x), ca.cos(x)], ["x"], ["s", "c"]))
    pts = _points()
    every = np.concatenate(list(pts.values()))
    s, c = (np.asarray(v).ravel() for v in f.map(every.size)(every[None, :]))
    return f, pts, every, s, c


def _ulps(got: np.ndarray, x: np.ndarray, fn) -> np.ndarray:
    """|got − fn(x)| in ulps of the exact value, fn(x) in long double."""
    ref = fn(x.astype(np.longdouble))
    return np.asarray(np.abs(got.astype(np.longdouble) - ref) / np.spacing(np.abs(ref).astype(float)), dtype=float)


@pytest.mark.skipif(not EXACT_ENOUGH, reason="long double is not 80-bit: no fast exact-enough reference")
def test_reference_is_exact_to_a_thousandth_of_an_ulp():
    """The long double reference, checked against mpmath (at 130 bits) on a sample of every range."""
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.prec = 130
    pts = _points()
    sample = np.concatenate([v[:: max(1, v.size // 120)] for v in pts.values()])
    for fn, ld in ((mpmath.sin, np.sin), (mpmath.cos, np.cos)):
        ref = ld(sample.astype(np.longdouble))
        for x, r in zip(sample.tolist(), ref, strict=True):
            exact = fn(mpmath.mpf(x))
            as_mp = mpmath.mpf(float(r)) + mpmath.mpf(float(r - np.longdouble(float(r))))
            assert abs(as_mp - exact) <= 1e-3 * np.spacing(abs(float(exact))), x


@pytest.mark.skipif(not EXACT_ENOUGH, reason="long double is not 80-bit: no fast exact-enough reference")
def test_within_one_ulp_everywhere(sincos):
    """Under 1 ulp on every range (measured: 0.76 ulp at most; glibc's 0.51)."""
    _, pts, _, s, c = sincos
    at = 0
    for name, x in pts.items():
        es, ec = _ulps(s[at:at + x.size], x, np.sin), _ulps(c[at:at + x.size], x, np.cos)
        at += x.size
        assert es.max() < 1 and ec.max() < 1, (name, es.max(), ec.max())


def test_signed_zeros_and_tiny_arguments_as_libm(sincos):
    """sin(±0) = ±0, cos(±0) = 1, and below 2^-27 sin(x) = x and cos(x) = 1 exactly, as libm (subnormals too)."""
    f, pts, *_ = sincos
    x = np.concatenate([[0.0, -0.0], pts["tiny"][np.abs(pts["tiny"]) < 2.0 ** -27]])
    s, c = (np.asarray(v).ravel() for v in f.map(x.size)(x[None, :]))
    assert np.array_equal(s.view(np.int64), np.sin(x).view(np.int64))
    assert np.array_equal(s.view(np.int64), x.view(np.int64))
    assert np.all(c == 1.0)


def test_nan_beyond_the_range_and_for_inf_and_nan(sincos):
    f, *_ = sincos
    big = np.nextafter(trig.LIMIT, np.inf)
    x = np.array([big, -big, 1e6, -3e6, 2.0 ** 60, 1e300, np.inf, -np.inf, np.nan])
    s, c = (np.asarray(v).ravel() for v in f.map(x.size)(x[None, :]))
    assert np.all(np.isnan(s)) and np.all(np.isnan(c))
    s, c = (float(v) for v in f(trig.LIMIT))  # the last argument in range is a number
    assert s == pytest.approx(math.sin(trig.LIMIT), rel=1e-15) and c == pytest.approx(math.cos(trig.LIMIT), abs=1e-15)


def _library(tmp_path, f: ca.Function) -> ctypes.CDLL:
    """f as CasADi's scalar C and as lane kernel 0, with a loop over points for each."""
    loops = """
int scalar_points(long long n, const double* x, double* s, double* c) {
  long long i;
  for (i = 0; i < n; ++i) { const double* arg[1]; double* res[2]; arg[0] = x + i; res[0] = s + i; res[1] = c + i;
    trig_sincos(arg, res, 0, 0, 0); }
  return 0;
}
int lane_points(long long n, const double* x, double* s, double* c) {  /* n a multiple of DLCC_L, aligned */
  long long i;
  double* none[1] = {0};
  for (i = 0; i < n; i += DLCC_L) { const double* arg[1]; double* res[2]; arg[0] = x + i; res[0] = s + i;
    res[1] = c + i; dlcc_lane_kernel(0, arg, res, none); }
  return 0;
}
"""
    cc = build.find_compiler()
    if cc is None:
        pytest.skip("no C compiler")
    src = lanes.standalone([f]).replace("#else\n#error lanes", loops + "#else\n#error lanes")
    (tmp_path / "trig.c").write_text(src)
    build._run_compiler(cc, [*build.CACHE_FLAGS, str(tmp_path / "trig.c"), "-o", str(tmp_path / "trig.so"), "-lm"])
    return ctypes.CDLL(str(tmp_path / "trig.so"))


def _aligned(n: int) -> np.ndarray:
    raw = np.zeros(n + 8)
    off = (-raw.ctypes.data % 64) // 8
    return raw[off:off + n]


def test_scalar_c_and_lanes_give_the_vm_bits(sincos, tmp_path):
    """The same IEEE operations everywhere: CasADi's C (the kernels' scalar path) and the vector lanes give the
    VM's bits on every point, NaNs and zeros included (constants printed exactly, floor exact in either form)."""
    f, _, every, s_vm, c_vm = sincos
    lib = _library(tmp_path, f)
    extra = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1e300, np.nextafter(trig.LIMIT, np.inf), trig.LIMIT])
    x = np.concatenate([every, extra])
    x = np.concatenate([x, x[: (-x.size) % 8]])
    s_vm, c_vm = (np.asarray(v).ravel() for v in f.map(x.size)(x[None, :]))
    xa = _aligned(x.size)
    xa[:] = x
    for entry in ("scalar_points", "lane_points"):
        s, c = _aligned(x.size), _aligned(x.size)
        fn = getattr(lib, entry)
        fn.argtypes = [ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        assert fn(x.size, xa.ctypes.data, s.ctypes.data, c.ctypes.data) == 0
        for got, want in ((s, s_vm), (c, c_vm)):
            nan = np.isnan(got) & np.isnan(want)
            assert np.all(nan | (got.view(np.int64) == want.view(np.int64))), entry


def test_rewrite_keeps_the_interface_and_shares_the_reduction():
    """Names, sparsities, the other operations and their values kept; sin and cos of one argument share one
    reduction (three floors per argument), including where CasADi's C overwrites the argument's work slot."""
    x = ca.SX.sym("x", 3)
    y = ca.SX.sym("y", ca.Sparsity.lower(2))
    a = x[0] * x[1] + 0.3
    outs = [ca.vertcat(ca.sin(a) * ca.cos(a), ca.cos(x[2]) + ca.sqrt(ca.fabs(x[1])), ca.sin(ca.sin(x[2]))),
            ca.SX(ca.Sparsity.diag(2), ca.vertcat(ca.cos(y[0, 0]), ca.fmax(y[1, 0], y[1, 1])))]
    f = ca.Function("g", [x, y], outs, ["x", "y"], ["u", "v"])
    g = trig.rewrite(f)
    assert trig.has_trig(f) and not trig.has_trig(g)
    assert (g.name(), g.name_in(), g.name_out()) == (f.name(), f.name_in(), f.name_out())
    for i in range(2):
        assert g.sparsity_in(i) == f.sparsity_in(i) and g.sparsity_out(i) == f.sparsity_out(i)
    floors = sum(g.instruction_id(k) == ca.OP_FLOOR for k in range(g.n_instructions()))
    assert floors == 3 * 4  # arguments a, x[2], sin(x[2]), y[0,0]
    rng = np.random.default_rng(3)
    for _ in range(20):
        xv, yv = rng.normal(0, 3, 3), ca.DM(ca.Sparsity.lower(2), rng.normal(0, 3, 3))
        for want, got in zip(f(xv, yv), g(xv, yv), strict=True):
            w, v = np.asarray(want.nonzeros()), np.asarray(got.nonzeros())
            assert np.all(np.abs(v - w) <= 4 * np.spacing(np.abs(w).max()))
    h = ca.Function("h", [x], [x * 2])
    assert trig.rewrite(h) is h


def _has_libm_trig(code: str) -> bool:
    return re.search(r"\b(sin|cos|sincos)\(", code) is not None


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_kernels_have_no_trig_and_equal_the_libm_ones(cases, name):
    """No kernel computes sin/cos, the generated C calls neither; at the real trajectory's points, the point
    kernel's det J_a and tip position are within 4 ulps (measured ≤ 2) of the kernel with libm's sin/cos (its
    other outputs, amplified by the solve and the intervals, are checked normwise in test_codegen's agreement
    tests)."""
    c = cases[name]
    structure = structure_of(c.robot, c.task, c.redundancy)
    k, libm = runtime.kernels_for(structure), Kernels(structure, trig="libm")
    assert not any(trig.has_trig(f) for f in k.functions) and trig.has_trig(libm.point)
    assert not _has_libm_trig(csource.sources(k)[csource.SOURCE])
    a = prepare(c.robot, c.task, c.redundancy, c.options).inputs
    q = np.asarray(libm.vm_trajectory(c.task.grid)(**a)["q"])
    named = {**a, "c": libm.setup(*[a[n] for n in libm.invariant_inputs])}
    for kk in range(q.shape[1]):
        ins = {**named, "q": q[:, kk], "t": float(np.ravel(a["t"])[kk])}
        got, want = (f.point(**{n: ins[n] for n in f.point.name_in()}) for f in (k, libm))
        for out in ("det", "tip"):
            v, w = np.asarray(got[out]).ravel(), np.asarray(want[out]).ravel()
            assert np.all(np.abs(v - w) <= 4 * np.spacing(np.abs(w).max())), (out, kk)
