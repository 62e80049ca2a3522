"""Smooth corrections of the redundancy variables: X_z(t) = straight line + Σ_i c_i B_i(t/T).

The B_i are clamped uniform cubic B-splines on the whole path duration T, combined so that the correction and its
rate vanish at t = 0 (the start configuration and the rest start are kept) and its rate vanishes at t = T (the
robot ends at rest); with `free_end=False` the correction also vanishes at t = T (the end task vector is kept).
With `free_start=True` one more coefficient, the first, is the start value's offset (shape B_0 + B_1: value 1 and
rate 0 at t = 0), so the redundancy variables may start elsewhere, the robot still at rest and the end effector's
start kept; the other K shapes are those of the kept start, so the kept family is a member (start offset 0).
The optimiser (`optim/`) searches over the coefficients; the ordinary evaluator takes them as an input.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ParameterError

DEGREE = 3


def bspline_basis(tau: ca.SX, count: int, degree: int = DEGREE) -> list[ca.SX]:
    """The `count` clamped uniform B-spline basis functions of `degree` on [0, 1] at tau (Cox–de Boor)."""
    inner = count - degree - 1
    if inner < 0:
        raise ParameterError(f"a degree-{degree} B-spline needs at least {degree + 1} basis functions")
    knots = [0.0] * (degree + 1) + [(j + 1) / (inner + 1) for j in range(inner)] + [1.0] * (degree + 1)
    last = len(knots) - degree - 2  # the interval that also holds tau = 1
    basis = []
    for i in range(len(knots) - 1):
        lo, hi = knots[i], knots[i + 1]
        if hi <= lo:
            basis.append(ca.SX(0))
        elif i == last:
            basis.append(ca.if_else(ca.logic_and(tau >= lo, tau <= hi), 1, 0))
        else:
            basis.append(ca.if_else(ca.logic_and(tau >= lo, tau < hi), 1, 0))
    for p in range(1, degree + 1):
        nxt = []
        for i in range(len(knots) - p - 1):
            term = ca.SX(0)
            if knots[i + p] > knots[i]:
                term += (tau - knots[i]) / (knots[i + p] - knots[i]) * basis[i]
            if knots[i + p + 1] > knots[i + 1]:
                term += (knots[i + p + 1] - tau) / (knots[i + p + 1] - knots[i + 1]) * basis[i + 1]
            nxt.append(term)
        basis = nxt
    return basis


@dataclass(frozen=True)
class PathCorrection:
    """K coefficients per redundancy variable.

    Attributes
    ----------
    coefficients : K >= 1, free coefficients per redundancy variable (unit: the variable's, m or rad).
    free_end : whether the end value of the redundancy variables may move (it always ends at rest).
    free_start : whether their start value may move (one more coefficient, the first; it always starts at rest):
        `count` = K + 1 coefficients per variable then.
    """

    coefficients: int
    free_end: bool = True
    free_start: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.coefficients, bool) or not isinstance(self.coefficients, int) or self.coefficients < 1:
            raise ParameterError(f"coefficients must be a whole number >= 1, got {self.coefficients!r}")

    @property
    def count(self) -> int:
        """Coefficients per redundancy variable: K, plus the start offset with a free start."""
        return self.coefficients + (1 if self.free_start else 0)

    @property
    def basis_size(self) -> int:
        """The number of clamped cubic B-splines the shapes are made of."""
        return self.coefficients + (3 if self.free_end else 4)

    def functions(self, tau: ca.SX) -> ca.SX:
        """(count,) the correction's shape functions at tau = t/T: zero slope at 0 and 1, zero value at 0 but for
        a free start's first shape."""
        b = bspline_basis(tau, self.basis_size)
        shapes = b[2:-2]
        if self.free_end:
            shapes = shapes + [b[-2] + b[-1]]  # equal last two coefficients: zero end slope, free end value
        if self.free_start:
            shapes = [b[0] + b[1]] + shapes  # equal first two: zero start slope, free start value
        return ca.vertcat(*shapes)

    def start_value(self, coefficients: np.ndarray) -> np.ndarray:
        """(r,) the correction at t = 0: the first coefficient with a free start (its shape is 1 there), else 0."""
        c = np.asarray(coefficients, dtype=float)
        return c[:, 0].copy() if self.free_start else np.zeros(c.shape[0])

    def knots(self) -> tuple[float, ...]:
        """Interior knots as fractions of the path duration: the correction's third derivative jumps there."""
        inner = self.basis_size - DEGREE - 1
        return tuple((j + 1) / (inner + 1) for j in range(inner))

    def offset(self, t: ca.SX, total: ca.SX, c: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """Correction of X_z and its first two time derivatives at time t; c is (r, K)."""
        s0, s1, s2 = _shape_function(self)(ca.fmin(ca.fmax(t / total, 0), 1))
        return ca.mtimes(c, s0), ca.mtimes(c, s1) / total, ca.mtimes(c, s2) / total**2


@functools.cache
def _shape_function(corr: PathCorrection) -> ca.Function:
    """tau -> the shapes and their first two tau-derivatives, built once per correction (Cox–de Boor on SX is
    ~0.1 s at K = 39 and every kernel's reference calls it; the call inlines the same instructions each time)."""
    tau = ca.SX.sym("tau")
    shape = corr.functions(tau)
    d1 = ca.jacobian(shape, tau)
    d2 = ca.jacobian(d1, tau)
    return ca.Function("shape", [tau], [shape, d1, d2])


def refit(source: PathCorrection, coefficients: np.ndarray, target: PathCorrection, samples: int = 400) -> np.ndarray:
    """Coefficients of `target` whose correction is closest (least squares over `samples` times) to `source`'s."""
    tau = ca.SX.sym("tau")
    f_src = ca.Function("src", [tau], [source.functions(tau)])
    f_tgt = ca.Function("tgt", [tau], [target.functions(tau)])
    ts = np.linspace(0.0, 1.0, samples)
    a = np.asarray(f_src.map(samples)(ts[None, :])).T  # (samples, K_src)
    b = np.asarray(f_tgt.map(samples)(ts[None, :])).T
    values = a @ np.asarray(coefficients, dtype=float).T  # (samples, r)
    solution, *_ = np.linalg.lstsq(b, values, rcond=None)
    return solution.T
