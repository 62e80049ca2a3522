"""The not-a-knot cubic spline through samples (the interpolation of a joint trajectory given by positions alone).

The same interpolant as scipy's ``CubicSpline(t, y, bc_type="not-a-knot")`` (tests/model/test_spline.py compares
them), written here so that dlcc needs no scipy: C² everywhere, the third derivative continuous at the second and
the last-but-one knot. Two samples give the straight line, three the parabola through them.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError


def _moments(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The second derivatives M at the knots (rows), one column per series in y."""
    m = t.size
    h = np.diff(t)
    slope = np.diff(y, axis=0) / h[:, None]
    if m == 2:
        return np.zeros_like(y)
    if m == 3:  # not-a-knot on both interior conditions: one cubic through three points, i.e. the parabola
        second = 2 * (slope[1] - slope[0]) / (t[2] - t[0])
        return np.repeat(second[None, :], 3, axis=0)
    r = 6 * (slope[1:] - slope[:-1])  # rows 1..m-2
    # interior rows i = 1..m-2: h[i-1] M[i-1] + 2(h[i-1] + h[i]) M[i] + h[i] M[i+1] = r[i-1]; not-a-knot at both
    # ends eliminates M[0] = (1 + h0/h1) M[1] − (h0/h1) M[2] and likewise M[m-1], leaving a tridiagonal system
    k = m - 2
    lower, diag, upper = np.zeros(k), 2 * (h[:-1] + h[1:]), np.zeros(k)
    lower[1:] = h[1:-1]
    upper[:-1] = h[1:-1]
    a0 = h[0] / h[1]
    diag[0] += h[0] * (1 + a0)
    upper[0] -= h[0] * a0
    a1 = h[-1] / h[-2]
    diag[-1] += h[-1] * (1 + a1)
    lower[-1] -= h[-1] * a1
    rhs = r.astype(float).copy()
    c, d = np.zeros(k), np.zeros_like(rhs)  # Thomas algorithm, every series at once
    c[0] = upper[0] / diag[0]
    d[0] = rhs[0] / diag[0]
    for i in range(1, k):
        denom = diag[i] - lower[i] * c[i - 1]
        c[i] = upper[i] / denom if i < k - 1 else 0.0
        d[i] = (rhs[i] - lower[i] * d[i - 1]) / denom
    inner = np.zeros_like(rhs)
    inner[-1] = d[-1]
    for i in range(k - 2, -1, -1):
        inner[i] = d[i] - c[i] * inner[i + 1]
    first = (1 + a0) * inner[0] - a0 * inner[1]
    last = (1 + a1) * inner[-1] - a1 * inner[-2]
    return np.vstack([first[None, :], inner, last[None, :]])


class NotAKnotSpline:
    """The not-a-knot cubic spline through (t[i], y[i]) for every column of y: its value and first two derivatives
    at any times in [t[0], t[-1]] (`__call__`) and at the knots (`at_knots`)."""

    def __init__(self, t: np.ndarray, y: np.ndarray) -> None:
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        if t.ndim != 1 or t.size < 2 or y.shape[0] != t.size:
            raise ParameterError("spline: give at least two samples, one time per row")
        if not np.all(np.diff(t) > 0):
            raise ParameterError("spline: the sample times must increase")
        self.t, self.y = t, y
        self.m = _moments(t, y)

    def at_knots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, y', y'') at the knots."""
        t, y, m = self.t, self.y, self.m
        h = np.diff(t)[:, None]
        slope = np.diff(y, axis=0) / h
        d1 = np.empty_like(y)
        d1[:-1] = slope - h * (2 * m[:-1] + m[1:]) / 6
        d1[-1] = slope[-1] + h[-1] * (m[-2] + 2 * m[-1]) / 6
        return y.copy(), d1, m.copy()

    def __call__(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y, y', y'') at `times` (s), one row per time; times outside [t[0], t[-1]] are refused."""
        times = np.asarray(times, dtype=float)
        t, y, m = self.t, self.y, self.m
        span = t[-1] - t[0]
        if np.any(times < t[0] - 1e-12 * span) or np.any(times > t[-1] + 1e-12 * span):
            raise ParameterError(f"spline: times must lie in [{t[0]:g}, {t[-1]:g}] s")
        i = np.clip(np.searchsorted(t, times, side="right") - 1, 0, t.size - 2)
        h = (t[i + 1] - t[i])[:, None]
        a = (t[i + 1] - times)[:, None]
        b = (times - t[i])[:, None]
        m0, m1, y0, y1 = m[i], m[i + 1], y[i], y[i + 1]
        value = (m0 * a**3 + m1 * b**3) / (6 * h) + (y0 / h - m0 * h / 6) * a + (y1 / h - m1 * h / 6) * b
        d1 = (-m0 * a**2 + m1 * b**2) / (2 * h) + (y1 - y0) / h - (m1 - m0) * h / 6
        d2 = (m0 * a + m1 * b) / h
        return value, d1, d2
