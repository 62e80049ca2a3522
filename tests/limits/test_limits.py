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
    """The intersection of a point's intervals with its other side's: the tighter end of each, a bad code from
    either side (the point's first), an empty overlap is NO_FIT; `side` is the other side's code where it decided,
    the point's own elsewhere (so a second intersection keeps the first one's verdict)."""
    from dlcc_sym.limits.limits import AFTER, BEFORE, REST_AFTER, intersect_function

    f = intersect_function(1)
    cases = [  # (point: lo, hi, code, side), (other: lo, hi, code, side) -> lo, hi, code, side
        ((0.0, 5.0, OK, AFTER), (1.0, 3.0, OK, BEFORE), (1.0, 3.0, OK, BEFORE)),
        ((0.0, 3.0, OK, AFTER), (0.0, 5.0, OK, BEFORE), (0.0, 3.0, OK, AFTER)),
        ((0.0, 3.0, OK, 0), (math.inf, 0.0, NO_FIT, REST_AFTER), (math.inf, 0.0, NO_FIT, REST_AFTER)),
        ((math.inf, 0.0, OVERSPEED, AFTER), (math.inf, 0.0, NO_FIT, BEFORE), (math.inf, 0.0, OVERSPEED, AFTER)),
        ((4.0, 6.0, OK, AFTER), (0.0, 3.0, OK, BEFORE), (math.inf, 0.0, NO_FIT, BEFORE)),  # no common load
        ((0.0, math.inf, OK, 0), (0.0, math.inf, OK, REST_AFTER), (0.0, math.inf, OK, 0)),
        ((0.0, 3.0, OK, BEFORE), (0.0, 2.0, OK, REST_AFTER), (0.0, 2.0, OK, REST_AFTER)),  # a second other side
        ((0.0, 3.0, OK, BEFORE), (0.0, 4.0, OK, REST_AFTER), (0.0, 3.0, OK, BEFORE)),
    ]
    for point, other, want in cases:
        got = [float(v) for v in f(*point, *other)]
        assert got == list(want), (point, other)
