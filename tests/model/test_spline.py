"""The not-a-knot cubic spline against scipy's CubicSpline (a second implementation)."""

from __future__ import annotations

import numpy as np
import pytest

from dlcc_sym.errors import ParameterError
from dlcc_sym.model.spline import NotAKnotSpline


@pytest.mark.parametrize("m", [2, 3, 4, 5, 11, 60])
def test_values_and_derivatives_match_scipy(m):
    interpolate = pytest.importorskip("scipy.interpolate")
    rng = np.random.default_rng(m)
    t = np.cumsum(rng.uniform(0.05, 0.8, m))
    y = rng.normal(size=(m, 3))
    ours = NotAKnotSpline(t, y)
    ref = interpolate.CubicSpline(t, y, bc_type="not-a-knot")
    value, d1, d2 = ours.at_knots()
    assert np.allclose(value, y, rtol=0, atol=1e-14)
    assert np.allclose(d1, ref(t, 1), rtol=0, atol=1e-11)
    assert np.allclose(d2, ref(t, 2), rtol=0, atol=1e-11)
    between = np.linspace(t[0], t[-1], 97)
    for ours_k, k in zip(ours(between), range(3), strict=True):
        assert np.allclose(ours_k, ref(between, k), rtol=0, atol=1e-11)


def test_a_cubic_is_reproduced_exactly():
    """Not-a-knot reproduces every cubic polynomial (no end condition pulls it away)."""
    t = np.array([0.0, 0.3, 0.7, 1.0, 1.6, 2.0])
    y = 1 - 2 * t + 0.5 * t**2 + 0.25 * t**3
    _, d1, d2 = NotAKnotSpline(t, y).at_knots()
    assert np.allclose(d1[:, 0], -2 + t + 0.75 * t**2, atol=1e-12)
    assert np.allclose(d2[:, 0], 1 + 1.5 * t, atol=1e-12)


def test_times_must_increase():
    with pytest.raises(ParameterError, match="increase"):
        NotAKnotSpline(np.array([0.0, 1.0, 1.0]), np.zeros(3))
