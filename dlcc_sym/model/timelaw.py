"""Time laws s(tau) along a straight segment, tau = t/T in [0, 1], s(0) = 0, s(1) = 1.

Derivatives are taken by CasADi, not typed in. With `linear` the end effector does not accelerate on a straight line,
so the load torque is zero and the capacity is unbounded (NOTES.md): the time law matters.

Besides the fixed laws, a *spline* law s(tau) = Σ_j a_j B_j(tau) over the clamped uniform cubic B-splines on
[0, 1] (`SplineLaw`): its coefficients a are a model input (`Task.law`), so one compiled model serves every spline
law of a size, and the optimiser's free law (`optim/`) is exactly a law `dlcc run` can evaluate. A law given as
samples of s at equally spaced instants (`samples_to_spline`) becomes the spline through them.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ParameterError
from .correction import DEGREE, bspline_basis

TRAPEZOID_ACCEL_FRACTION = 1.0 / 3.0
"""Share of the segment spent accelerating (and, again, decelerating) under the `trapezoid` law."""


_A = TRAPEZOID_ACCEL_FRACTION
_V = 1.0 / (1.0 - _A)
_TRAPEZOID_PIECES: tuple[tuple[float, Callable[[ca.SX], ca.SX]], ...] = (
    (0.0, lambda tau: _V * tau**2 / (2 * _A)),  # accelerating
    (_A, lambda tau: _V * (tau - _A / 2)),  # cruising
    (1.0 - _A, lambda tau: 1 - _V * (1 - tau) ** 2 / (2 * _A)),  # braking
)


def _trapezoid(tau: ca.SX) -> ca.SX:
    rise, cruise, fall = (piece(tau) for _, piece in _TRAPEZOID_PIECES)
    return ca.if_else(tau < _A, rise, ca.if_else(tau <= 1 - _A, cruise, fall))


TIME_LAWS = {
    "linear": lambda tau: tau,
    "cubic": lambda tau: 3 * tau**2 - 2 * tau**3,
    "quintic": lambda tau: 10 * tau**3 - 15 * tau**4 + 6 * tau**5,
    "trapezoid": _trapezoid,
}
SPLINE = "spline"
"""A task's time law given by its B-spline coefficients (`Task.law`); the model's structure is a `SplineLaw`."""
LAW_NAMES = (*TIME_LAWS, SPLINE)
"""Every time law a task can name."""
SAMPLES = "samples"
"""A config's spline law given by samples of s (`samples_to_spline`)."""
LAW_TOL = 1e-9
"""How far a spline law's s(0) and s(1) may be from 0 and 1, and its slope below 0 (rounding of given values)."""


@dataclass(frozen=True)
class SplineLaw:
    """The structure of a spline time law: s(tau) = Σ_j a_j B_j(tau) over the `count` clamped uniform cubic
    B-splines on [0, 1] (`correction.bspline_basis`). The coefficients a are a model input ("law", `Task.law`):
    s(0) = a_1, s(1) = a_count, ds/dtau(0) = 3(count − 3)(a_2 − a_1) and the same at the end, so a law that starts
    and ends at rest repeats its first two and its last two coefficients.
    """

    count: int

    def __post_init__(self) -> None:
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < DEGREE + 1:
            raise ParameterError(f"a spline time law needs at least {DEGREE + 1} coefficients, got {self.count!r}")

    def knots(self) -> tuple[float, ...]:
        """The interior knots (fractions of a segment): the law's third derivative jumps there."""
        inner = self.count - DEGREE - 1
        return tuple((j + 1) / (inner + 1) for j in range(inner))

    def __str__(self) -> str:
        return SPLINE


def law_name(law: str | SplineLaw) -> str:
    """The law's name as a task and results.json give it."""
    return SPLINE if isinstance(law, SplineLaw) else law


def pieces(law: str | SplineLaw) -> tuple[tuple[float, Callable[[ca.SX], ca.SX] | None], ...]:
    """The law's smooth pieces: (fraction tau where the piece starts, s(tau) on it), in order. One piece for the
    polynomial laws and a spline (whose s needs its coefficients: `profile`); the trapezoid's three
    (accelerating, cruising, braking), whose acceleration jumps at the knees between them."""
    check_time_law(law)
    if isinstance(law, SplineLaw):
        return ((0.0, None),)
    return _TRAPEZOID_PIECES if law == "trapezoid" else ((0.0, TIME_LAWS[law]),)


def breakpoint_fractions(law: str | SplineLaw) -> tuple[float, ...]:
    """Fractions tau of a segment where the law's acceleration jumps (its start always; the trapezoid's knees).

    The trajectory integrator restarts its multistep scheme at these instants (`model.restart_expr`)."""
    return tuple(start for start, _ in pieces(law))


def knot_fractions(law: str | SplineLaw) -> tuple[float, ...]:
    """Fractions tau of a segment where the law's third derivative jumps without its acceleration jumping (a
    spline's interior knots): the integrator restarts there too, no other side is checked."""
    return law.knots() if isinstance(law, SplineLaw) else ()


def check_time_law(law: str | SplineLaw) -> None:
    if isinstance(law, SplineLaw):
        return
    if law not in LAW_NAMES:
        raise ParameterError(f"time_law '{law}' is unknown; choose one of {', '.join(LAW_NAMES)}")


@functools.cache
def spline_function(count: int) -> ca.Function:
    """(tau, a) -> s, ds/dtau, d²s/dtau² of the spline law with coefficients a (count), tau in [0, 1]."""
    t, a = ca.SX.sym("tau"), ca.SX.sym("a", count)
    s = ca.dot(a, ca.vertcat(*bspline_basis(t, count)))
    ds = ca.jacobian(s, t)
    return ca.Function("spline_law", [t, a], [s, ds, ca.jacobian(ds, t)], ["tau", "a"], ["s", "ds", "dds"])


def profile(law: str | SplineLaw, tau: ca.SX, *, active: Sequence[ca.SX], coefficients: ca.SX | None = None
            ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(s, ds/dtau, d²s/dtau²) at tau (clipped to [0, 1]: before and after the segment the path rests).

    The rates are those of the piece whose flag in `active` (one per `pieces(law)`) is set, zero where none is:
    the caller decides on the instants themselves which piece owns an instant (`Model.reference_expr`: each piece
    [start, end), the path's last [start, end]; or, for the other side of a jump, (start, end]), because at a
    shared instant only one piece's rates may count (adding both would double the velocity at a waypoint) and
    (t − start)/d can round across a knee or below 1 at the end instant, so tau cannot decide it. s itself is
    continuous, so which piece gives it does not matter. A spline law takes its `coefficients`.
    """
    check_time_law(law)
    t = ca.SX.sym("tau")
    tau_c = ca.fmin(ca.fmax(tau, 0), 1)
    if isinstance(law, SplineLaw):
        if coefficients is None:
            raise ParameterError("a spline time law needs its coefficients")
        s_v, ds, dds = spline_function(law.count)(tau_c, coefficients)
        return s_v, ca.if_else(active[0], ds, 0), ca.if_else(active[0], dds, 0)
    s_v = ca.Function("s", [t], [TIME_LAWS[law](t)])(tau_c)
    ds_v: ca.SX = ca.SX(0)
    dds_v: ca.SX = ca.SX(0)
    for (_, piece), on in reversed(list(zip(pieces(law), active, strict=True))):
        s = piece(t)
        ds = ca.jacobian(s, t)
        rates = ca.Function("rates", [t], [ds, ca.jacobian(ds, t)])(tau_c)
        ds_v = ca.if_else(on, rates[0], ds_v)
        dds_v = ca.if_else(on, rates[1], dds_v)
    return s_v, ds_v, dds_v


# ---------------------------------------------------------------------------------------- spline laws, numerically
def spline_values(coefficients: Sequence[float], tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s, ds/dtau, d²s/dtau² of the spline law with these coefficients at the fractions tau (each (len(tau),))."""
    a = np.asarray(coefficients, dtype=float).ravel()
    tau = np.atleast_1d(np.asarray(tau, dtype=float))
    out = spline_function(a.size).map(tau.size)(tau[None, :], a)
    return tuple(np.asarray(v, dtype=float).ravel() for v in out)  # type: ignore[return-value]


def check_spline(coefficients: Sequence[float], key: str = "law", fix: str = "make the coefficients non-decreasing"
                 ) -> tuple[float, ...]:
    """The coefficients of a spline law as floats, or a `ParameterError` naming `key`: at least four, finite,
    s(0) = 0 and s(1) = 1, and s never decreasing (checked on its coefficients' differences, which suffice, else
    on 64 samples per knot span)."""
    try:
        a = np.asarray(coefficients, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"{key}: give the spline time law's coefficients as numbers") from None
    if a.size < DEGREE + 1:
        raise ParameterError(f"{key}: a spline time law needs at least {DEGREE + 1} coefficients, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{key}: the spline time law's coefficients must be finite")
    if abs(a[0]) > LAW_TOL or abs(a[-1] - 1) > LAW_TOL:
        raise ParameterError(f"{key}: a time law goes from s = 0 to s = 1: the first coefficient must be 0 and the "
                             f"last 1, got {a[0]:g} and {a[-1]:g}")
    if np.any(np.diff(a) < -LAW_TOL):
        tau = np.linspace(0.0, 1.0, 64 * (a.size - DEGREE) + 1)
        ds = spline_values(a, tau)[1]
        if ds.min() < -LAW_TOL:
            where = tau[int(np.argmin(ds))]
            raise ParameterError(f"{key}: the time law must not go back along the path (ds/dt >= 0), but it falls "
                                 f"at t/T = {where:.4g}; {fix}")
    return tuple(float(v) for v in a)


def samples_to_spline(values: Sequence[float], key: str = "law") -> tuple[float, ...]:
    """The spline law through samples s_1..s_M of s at the equally spaced fractions tau_i = (i − 1)/(M − 1)
    (s_1 = 0, s_M = 1), starting and ending at rest (zero slope): the clamped uniform cubic spline with its knots
    at the samples, M + 2 coefficients (`check_spline` applies to the result)."""
    try:
        s = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"{key}: give the time law's samples as numbers") from None
    if s.size < 2 or not np.all(np.isfinite(s)):
        raise ParameterError(f"{key}: give at least two finite samples of s (at t/T = 0 and 1), got {s.size}")
    count = s.size + 2
    tau = np.linspace(0.0, 1.0, s.size)
    t = ca.SX.sym("tau")
    b = ca.vertcat(*bspline_basis(t, count))
    basis = ca.Function("basis", [t], [b, ca.jacobian(b, t)]).map(s.size)
    values_b, slopes_b = (np.asarray(v, dtype=float) for v in basis(tau[None, :]))
    rows = np.vstack([values_b.T, slopes_b[:, [0]].T, slopes_b[:, [-1]].T])
    a = np.linalg.solve(rows, np.concatenate([s, [0.0, 0.0]]))
    a[0], a[-1] = s[0], s[-1]  # exact at the ends (the clamped spline's end values are its end coefficients)
    return check_spline(a, key, "the spline through these samples overshoots: give non-decreasing samples, more "
                              "of them where s bends")


def spline_fit(law: str, count: int, samples: int = 400) -> np.ndarray:
    """The `count` spline coefficients closest to a fixed law (least squares over `samples` fractions, the ends
    exact): exact for the linear and cubic laws, whose polynomials the cubic B-splines reproduce."""
    check_time_law(law)
    tau = np.linspace(0.0, 1.0, samples)
    t = ca.SX.sym("tau")
    target = ca.Function("law", [t], [TIME_LAWS[law](t)]).map(samples)(tau[None, :])
    basis = ca.Function("basis", [t], [ca.vertcat(*bspline_basis(t, count))]).map(samples)(tau[None, :])
    b, y = np.asarray(basis, dtype=float).T, np.asarray(target, dtype=float).ravel()
    inner = np.linalg.lstsq(b[:, 1:-1], y - b[:, -1], rcond=None)[0]  # a_1 = 0 and a_count = 1 held
    return np.concatenate([[0.0], inner, [1.0]])
