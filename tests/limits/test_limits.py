"""The motor band and the intersection of two sides' intervals, against hand values."""

from __future__ import annotations

import math

import pytest

from dlcc_sym.limits.limits import NO_FIT, OK, OVERSPEED, motor_intervals


def _interval(tau_nl, tau_l, speed=0.0, stall=50.0, no_load=5.0):
    lo, hi, code = motor_intervals(1)(tau_nl, tau_l, speed, stall, no_load)
    return float(lo), float(hi), int(code)


@pytest.mark.parametrize(
    ("tau_nl", "tau_l", "speed", "expect"),
    [
        (10.0, 2.0, 0.0, (0.0, 20.0, OK)),  # eq 19: upper line binds, (50 − 10)/2
        (10.0, -4.0, 0.0, (0.0, 15.0, OK)),  # eq 20: lower line binds, (−50 − 10)/−4
        (60.0, -2.0, 0.0, (5.0, 55.0, OK)),  # eq 21: above the band, the load pulls it back in [5, 55]
        (60.0, 2.0, 0.0, (math.inf, 0.0, NO_FIT)),  # above the band and the load pushes further out
        (10.0, 0.0, 0.0, (0.0, math.inf, OK)),  # no load torque: any load
        (10.0, 2.0, 2.5, (0.0, 7.5, OK)),  # T+ = 50 − 10·2.5 = 25: (25 − 10)/2
        (10.0, 2.0, -6.0, (math.inf, 0.0, OVERSPEED)),  # faster than the no-load speed
    ],
)
def test_interval_by_hand(tau_nl, tau_l, speed, expect):
    lo, hi, code = _interval(tau_nl, tau_l, speed)
    assert code == expect[2]
    assert lo == pytest.approx(expect[0])
    assert hi == pytest.approx(expect[1])


def test_sides_intersect_by_hand():
    """The intersection of two sides' intervals: the tighter end of each, a bad code from either side (the side
    after's first), an empty overlap is NO_FIT; `before` says which side decided."""
    from dlcc_sym.limits.limits import intersect_function

    f = intersect_function(1)
    cases = [  # (after: lo, hi, code), (before: lo, hi, code) -> lo, hi, code, before
        ((0.0, 5.0, OK), (1.0, 3.0, OK), (1.0, 3.0, OK, 1)),
        ((0.0, 3.0, OK), (0.0, 5.0, OK), (0.0, 3.0, OK, 0)),
        ((0.0, 3.0, OK), (math.inf, 0.0, NO_FIT), (math.inf, 0.0, NO_FIT, 1)),
        ((math.inf, 0.0, OVERSPEED), (math.inf, 0.0, NO_FIT), (math.inf, 0.0, OVERSPEED, 0)),
        ((4.0, 6.0, OK), (0.0, 3.0, OK), (math.inf, 0.0, NO_FIT, 1)),  # each fine, no common load
        ((0.0, math.inf, OK), (0.0, math.inf, OK), (0.0, math.inf, OK, 0)),
    ]
    for after, before, want in cases:
        got = [float(v) for v in f(*after, *before)]
        assert got == list(want), (after, before)
