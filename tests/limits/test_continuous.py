"""The continuous torque's time average and its interval of loads (`limits.continuous`), against numpy's
trapezoidal rule and a load-by-load search of the RMS written here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dlcc_sym.limits.continuous import continuous_capacity, quadratic_interval, weights


def _rms(nl, ld, w, hold_nl, hold_l, dwell, cycle, m):  # noqa: ANN001, ANN202
    """The RMS torque at each load of `m` (an array), summed point by point."""
    m = np.atleast_1d(np.asarray(m, dtype=float))
    tau, hold = nl[:, None] + m[None, :] * ld[:, None], hold_nl[:, None] + m[None, :] * hold_l[:, None]
    return np.sqrt(((w[:, None] * tau * tau).sum(0) + (np.asarray(dwell)[:, None] * hold * hold).sum(0)) / cycle)


def _search(f, limit: float, top: float = 1e4) -> tuple[float, float]:  # noqa: ANN001
    """[lo, hi] of the loads in [0, top] with f(m) <= limit, f convex: a dense scan, then bisection at each end."""
    m = np.linspace(0.0, top, 200001)
    ok = f(m) <= limit
    if not ok.any():
        return math.inf, 0.0
    i, j = int(np.argmax(ok)), len(ok) - 1 - int(np.argmax(ok[::-1]))

    def edge(a: float, b: float, inside_at_a: bool) -> float:
        for _ in range(200):
            c = (a + b) / 2
            if bool(f(c)[0] <= limit) == inside_at_a:
                a = c
            else:
                b = c
        return (a + b) / 2

    lo = 0.0 if i == 0 else edge(m[i - 1], m[i], False)
    hi = math.inf if j == len(m) - 1 else edge(m[j], m[j + 1], True)
    return lo, hi


def test_weights_are_the_trapezoidal_rule():
    """On a grid from 0 to T the weights integrate as numpy's trapezoid; on the paper's grid, short of T, the last
    point's value is held over [t_m, T]; they sum to T either way."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 2.0, 41)
    f = rng.normal(size=t.size)
    assert weights(t, 2.0) @ f == pytest.approx(np.trapezoid(f, t), rel=1e-13)
    short = np.arange(40) * (2.0 / 40)
    held = np.trapezoid(np.append(f[:40], f[39]), np.append(short, 2.0))
    assert weights(short, 2.0) @ f[:40] == pytest.approx(held, rel=1e-13)
    assert weights(short, 2.0).sum() == pytest.approx(2.0, rel=1e-15)


@pytest.mark.parametrize("seed", range(8))
def test_interval_is_where_the_rms_fits(seed):
    """Random torques, holding torques and dwells: the interval of loads equals a load-by-load search of the RMS,
    including a robot that alone exceeds its continuous torque (the load then helps, or nothing fits)."""
    rng = np.random.default_rng(seed)
    m, nm = 30, 3
    t = np.sort(rng.uniform(0, 3.0, m))
    t[0] = 0.0
    nl = rng.normal(0, 5, (m, nm))
    ld = rng.normal(0, 0.5, (m, nm))
    ld[:, 1] = -nl[:, 1] / 20 + rng.normal(0, 0.01, m)  # motor 2: the load cancels the robot's own torque
    hold_nl, hold_l = rng.normal(0, 2, (2, nm)), rng.normal(0, 0.2, (2, nm))
    dwell = (rng.uniform(0, 1), rng.uniform(0, 1))
    w = weights(t, 3.0)
    cycle = 3.0 + sum(dwell)
    rms0 = np.array([_rms(nl[:, j], ld[:, j], w, hold_nl[:, j], hold_l[:, j], dwell, cycle, 0.0)[0]
                     for j in range(nm)])
    limit = rms0 * np.array([1.5, 0.8, 0.5])  # motor 1 fits at no load, motor 2 needs a load, motor 3 depends
    cont = continuous_capacity(nl, ld, hold_nl, hold_l, t, 3.0, limit, dwell, np.ones(nm, bool))
    for j in range(nm):
        def f(x, j=j):  # noqa: ANN001, ANN202
            return _rms(nl[:, j], ld[:, j], w, hold_nl[:, j], hold_l[:, j], dwell, cycle, x)

        lo, hi = _search(f, limit[j])
        if lo > hi:
            assert cont.lo[j] > cont.hi[j]
            continue
        assert cont.lo[j] == pytest.approx(lo, rel=1e-9, abs=1e-9)
        assert cont.hi[j] == pytest.approx(hi, rel=1e-9)
    assert cont.lo[1] > 0  # the robot alone is over, its load brings the RMS down
    assert cont.rms_nl == pytest.approx(rms0, rel=1e-12)


def test_quadratic_interval_edges():
    """No load torque: every load or none; a double root; a minimum above the limit; a root pair below zero."""
    assert quadratic_interval(0.0, 0.0, 1.0, 2.0) == (0.0, math.inf)
    assert quadratic_interval(0.0, 0.0, 5.0, 2.0) == (math.inf, 0.0)
    assert quadratic_interval(1.0, -4.0, 8.0, 2.0) == pytest.approx((2.0, 2.0))  # (m − 2)² + 4 <= 4
    lo, hi = quadratic_interval(1.0, -4.0, 9.0, 2.0)  # (m − 2)² + 5 > 4 everywhere
    assert lo > hi
    lo, hi = quadratic_interval(1.0, 6.0, 9.0, 2.0)  # (m + 3)² <= 4 only for m in [−5, −1]
    assert lo > hi


def test_the_same_bits_whatever_the_torques_memory_order():
    """The evaluator's compiled path and CasADi's virtual machine hand back the same torques in different memory
    layouts: the coefficients (and so the RMS and the loads) must not depend on it (a matrix product's BLAS kernel
    sums in a layout-dependent order and differed in the last bits)."""
    rng = np.random.default_rng(7)
    m, k = 237, 9
    nl, ld = 30 * rng.standard_normal((m, k)), rng.standard_normal((m, k))
    hold_nl, hold_l = rng.standard_normal((2, k)), rng.standard_normal((2, k))
    t = np.sort(rng.random(m)) * 2.0
    args = (t, 2.0, np.full(k, 25.0), (0.5, 0.25), np.ones(k, dtype=bool))
    ref = continuous_capacity(nl, ld, hold_nl, hold_l, *args)
    for layout in (np.asfortranarray, lambda a: np.ascontiguousarray(a.T).T, lambda a: np.repeat(a, 2, axis=1)[:, ::2]):
        got = continuous_capacity(layout(nl), layout(ld), layout(hold_nl), layout(hold_l), *args)
        assert np.array_equal(got.coefficients, ref.coefficients)
        assert np.array_equal(got.lo, ref.lo) and np.array_equal(got.hi, ref.hi)
