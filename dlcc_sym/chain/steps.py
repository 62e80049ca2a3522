"""The integrator's step sizes and its two-step Hermite scheme, shared by the symbolic model, the generated C and the
numpy reference."""

from __future__ import annotations

import math

STEPS_PER_SEGMENT = 300
"""Integrator steps per path segment at least: on an m-point grid every interval gets
ceil(STEPS_PER_SEGMENT·segments / m) steps (`substeps`), so the step is at most T/(300·segments). The accuracy this
gives was measured against CVODES on the paper's cases and the examples (docs/design.md, "Trajectory resolution")."""


def min_total_steps(segments: int) -> int:
    """The integrator steps per path duration at least, for a path of `segments` segments."""
    return STEPS_PER_SEGMENT * max(segments, 1)


def substeps(m: int, segments: int) -> int:
    """Integrator steps per grid interval on an m-point grid: ceil(min_total_steps(segments) / m), at least one."""
    return max(1, math.ceil(min_total_steps(segments) / max(m, 1)))


RESTART_RATIO = 2.0
"""The two-step scheme restarts (one RK4 step) where the step size changes by more than this factor."""
JUMP_TOL = 1e-12
"""A time within this fraction of the path duration T of a breakpoint lies on it: grid times and breakpoints are
sums and products of the inputs, equal only up to rounding (a few 1e-16·T). Far below any meaningful distance, so
a point 1e-9·T from a knee is on one side of it, not on it."""
WINDOW_MARGIN = 1e-6
"""The restart window [t − dt_prev, t + dt) reaches this fraction of a step further back and stops this fraction
short of t + dt, against the rounding of the step times."""


def hermite_step(q, f, g, f_prev, g_prev, dt, dt_prev):  # noqa: ANN001, ANN201 (SX, MX or floats alike)
    """q one step dt ahead by the two-step Hermite scheme (order 4, one evaluation of the rates per step).

    f, g are qdot, qddot at the current point and f_prev, g_prev at the previous one, dt_prev before: their cubic
    Hermite interpolant, integrated over the next step. With rho = dt/dt_prev (1 on a uniform grid: weights 3/2,
    -1/2 on f_prev, f and 7/12, 17/12 on dt²·g_prev, dt²·g):
    q + dt·(f + (rho² + rho³/2)(f_prev − f)) + dt²·((rho/3 + rho²/4) g_prev + (1/2 + 2rho/3 + rho²/4) g).
    """
    rho = dt / dt_prev
    w_f = rho * rho * (1 + 0.5 * rho)
    w_gp = rho * (1 / 3 + 0.25 * rho)
    w_g = 0.5 + rho * (2 / 3 + 0.25 * rho)
    return q + dt * (f + w_f * (f_prev - f)) + dt * dt * (w_gp * g_prev + w_g * g)
