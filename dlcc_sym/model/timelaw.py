"""Time laws s(tau) along a straight segment, tau = t/T in [0, 1], s(0) = 0, s(1) = 1.

Derivatives are taken by CasADi, not typed in. With `linear` the end effector does not accelerate on a straight line,
so the load torque is zero and the capacity is unbounded (NOTES.md): the time law matters.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca

from ..errors import ParameterError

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


def pieces(name: str) -> tuple[tuple[float, Callable[[ca.SX], ca.SX]], ...]:
    """The law's smooth pieces: (fraction tau where the piece starts, s(tau) on it), in order. One piece for the
    polynomial laws; the trapezoid's three (accelerating, cruising, braking), whose acceleration jumps at the
    knees between them."""
    check_time_law(name)
    return _TRAPEZOID_PIECES if name == "trapezoid" else ((0.0, TIME_LAWS[name]),)


def breakpoint_fractions(name: str) -> tuple[float, ...]:
    """Fractions tau of a segment where the law's acceleration jumps (its start always; the trapezoid's knees).

    The trajectory integrator restarts its multistep scheme at these instants (`model.restart_expr`)."""
    return tuple(start for start, _ in pieces(name))


def check_time_law(name: str) -> None:
    if name not in TIME_LAWS:
        raise ParameterError(f"time_law '{name}' is unknown; choose one of {', '.join(TIME_LAWS)}")


def profile(name: str, tau: ca.SX, *, active: Sequence[ca.SX]) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(s, ds/dtau, d²s/dtau²) at tau (clipped to [0, 1]: before and after the segment the path rests).

    The rates are those of the piece whose flag in `active` (one per `pieces(name)`) is set, zero where none is:
    the caller decides on the instants themselves which piece owns an instant (`Model.reference_expr`: each piece
    [start, end), the path's last [start, end]; or, for the other side of a jump, (start, end]), because at a
    shared instant only one piece's rates may count (adding both would double the velocity at a waypoint) and
    (t − start)/d can round across a knee or below 1 at the end instant, so tau cannot decide it. s itself is
    continuous, so which piece gives it does not matter.
    """
    check_time_law(name)
    t = ca.SX.sym("tau")
    tau_c = ca.fmin(ca.fmax(tau, 0), 1)
    s_v = ca.Function("s", [t], [TIME_LAWS[name](t)])(tau_c)
    ds_v: ca.SX = ca.SX(0)
    dds_v: ca.SX = ca.SX(0)
    for (_, piece), on in reversed(list(zip(pieces(name), active, strict=True))):
        s = piece(t)
        ds = ca.jacobian(s, t)
        rates = ca.Function("rates", [t], [ds, ca.jacobian(ds, t)])(tau_c)
        ds_v = ca.if_else(on, rates[0], ds_v)
        dds_v = ca.if_else(on, rates[1], dds_v)
    return s_v, ds_v, dds_v
