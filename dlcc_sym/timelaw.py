"""Time laws s(tau) along a straight segment, tau = t/T in [0, 1], s(0) = 0, s(1) = 1.

Derivatives are taken by CasADi, not typed in. With `linear` the end effector does not accelerate on a straight line,
so the load torque is zero and the capacity is unbounded (NOTES.md): the time law matters.
"""

from __future__ import annotations

import casadi as ca

from .errors import ParameterError

TRAPEZOID_ACCEL_FRACTION = 1.0 / 3.0
"""Share of the segment spent accelerating (and, again, decelerating) under the `trapezoid` law."""


def _trapezoid(tau: ca.SX) -> ca.SX:
    a = TRAPEZOID_ACCEL_FRACTION
    v = 1.0 / (1.0 - a)
    rise = v * tau**2 / (2 * a)
    cruise = v * (tau - a / 2)
    fall = 1 - v * (1 - tau) ** 2 / (2 * a)
    return ca.if_else(tau < a, rise, ca.if_else(tau <= 1 - a, cruise, fall))


TIME_LAWS = {
    "linear": lambda tau: tau,
    "cubic": lambda tau: 3 * tau**2 - 2 * tau**3,
    "quintic": lambda tau: 10 * tau**3 - 15 * tau**4 + 6 * tau**5,
    "trapezoid": _trapezoid,
}


def breakpoint_fractions(name: str) -> tuple[float, ...]:
    """Fractions tau of a segment where the law's acceleration jumps (its start always; the trapezoid's knees).

    The trajectory integrator restarts its multistep scheme at these instants (`model.restart_expr`)."""
    check_time_law(name)
    if name == "trapezoid":
        return (0.0, TRAPEZOID_ACCEL_FRACTION, 1.0 - TRAPEZOID_ACCEL_FRACTION)
    return (0.0,)


def check_time_law(name: str) -> None:
    if name not in TIME_LAWS:
        raise ParameterError(f"time_law '{name}' is unknown; choose one of {', '.join(TIME_LAWS)}")


def profile(name: str, tau: ca.SX, *, owns: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(s, ds/dtau, d²s/dtau²) at tau (clipped to [0, 1]: before and after the segment the path rests).

    The rates count only where the segment `owns` the instant, decided by the caller on the instants themselves
    (`Model.reference_expr`: [start, end), the last segment [start, end]): at a shared waypoint instant only the
    next segment's rates count (adding both would double the velocity there), and (t − start)/d can round below 1
    at the end instant, so tau cannot decide it.
    """
    check_time_law(name)
    t = ca.SX.sym("tau")
    s = TIME_LAWS[name](t)
    ds = ca.jacobian(s, t)
    dds = ca.jacobian(ds, t)
    f = ca.Function("s", [t], [s, ds, dds])
    s_v, ds_v, dds_v = f(ca.fmin(ca.fmax(tau, 0), 1))
    return s_v, ca.if_else(owns, ds_v, 0), ca.if_else(owns, dds_v, 0)
