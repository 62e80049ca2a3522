"""The compliant support's normal loads and the traction columns' certain loads (`limits.grip`) against an independent
computation (`reference.support_statics`: the elastic-energy programme solved through its dual by Newton's method,
linear programmes for what any distribution allows, the friction rule checked load by load).

The three footprints are the ones where casters lumped at their centroid quoted grip that is not there."""

from __future__ import annotations

import math
from functools import cache

import casadi as ca
import numpy as np
import pytest

from dlcc_sym.limits.grip import Grip
from dlcc_sym.limits.limits import LOAD_TORQUE_EPS
from dlcc_sym.model.support import caster_sets, contacts_size, piece_rows
from dlcc_sym.reference.support_statics import PointLines, best_pair, contact_loads, grips, wheel_bounds

# right wheel, left wheel, casters (m, base frame)
PENTAGON = ((0.0, -0.25), (0.0, 0.25), (0.45, 0.2), (0.45, -0.2), (-0.35, 0.0))  # casters in front and behind
RECTANGLE = ((0.0, -0.25), (0.0, 0.25), (0.5, 0.25), (0.5, -0.25))
PAPER = ((0.0, -0.25), (0.0, 0.25), (0.5, 0.2), (0.5, -0.2))  # presets.PAPER_SUPPORT's footprint
COLUMNS = ("right", "left", "lateral")


def _lumped(points, w, q):
    """The earlier model's loads (N_R, N_L, N_c): the casters at their centroid, three supports, statically
    determinate (and free to go negative)."""
    b = points[1][1]
    xc, yc = np.mean(points[2:], axis=0)
    n_c = q[0] / xc
    diff = (q[1] - yc * n_c) / b
    return (w - n_c - diff) / 2, (w - n_c + diff) / 2, n_c


def test_casters_in_front_and_behind_lumped_pull_the_compliant_model_does_not():
    """ZMP at (−0.10, 0) m on the pentagon: lumped, the casters pull (−0.545 W) and the wheels carry 1.545 W; no
    distribution with every load >= 0 gives the wheels more than 0.714 W (the rear caster must hold the moment);
    the compliant support's loads are such a distribution."""
    w, q = 1.0, (-0.10, 0.0)
    n_r, n_l, n_c = _lumped(PENTAGON, w, q)
    assert n_c == pytest.approx(-0.5454545, abs=1e-6) and n_r + n_l == pytest.approx(1.5454545, abs=1e-6)
    assert best_pair(PENTAGON, w, q, 0, 1) == pytest.approx(1 - 0.10 / 0.35, rel=1e-9)  # 0.714 W
    sol = contact_loads(PENTAGON, np.ones(5), w, q)
    assert sol.feasible and sol.normal.min() >= 0
    assert sol.normal.sum() == pytest.approx(w, rel=1e-12)
    assert sol.normal @ np.array(PENTAGON) == pytest.approx(q, abs=1e-12)
    assert sol.normal[0] + sol.normal[1] <= best_pair(PENTAGON, w, q, 0, 1) + 1e-12


def test_rectangle_lumped_starves_a_wheel_that_the_springs_load():
    """ZMP at (0.3203, 0.0887) m on the rectangle: the lumped right wheel carries 0.0023 W (so μ hardly moves the
    traction limit), equal springs give it 0.091 W (rigid base, each contact's load affine in its position)."""
    w, q = 1.0, (0.3203, 0.0887)
    assert _lumped(RECTANGLE, w, q)[0] == pytest.approx(0.0023, abs=1e-9)
    sol = contact_loads(RECTANGLE, np.ones(4), w, q)
    # a rectangle on equal springs with every contact down: N_i = W/4 + (Q − W·c)·(r_i − c)/Σ|r_i − c|² per axis
    c = np.array([0.25, 0.0])
    d = np.array(RECTANGLE) - c
    hand = w / 4 + d @ ((np.array(q) - w * c) / (d**2).sum(axis=0))
    np.testing.assert_allclose(sol.normal, hand, atol=1e-12)
    assert sol.normal[0] == pytest.approx(0.091, abs=1e-9)


def test_paper_footprint_left_right_split_of_the_lumped_model_is_not_conservative():
    """ZMP at (0.25, 0) m on the paper's footprint: lumped, each drive wheel carries 0.25 W; a diagonal distribution
    (right wheel and left caster) leaves the left wheel 0.05 W. Equal springs are symmetric: 0.25 W each, inside
    what the distributions allow."""
    w, q = 1.0, (0.25, 0.0)
    assert _lumped(PAPER, w, q)[:2] == pytest.approx((0.25, 0.25), abs=1e-12)
    lo, hi = wheel_bounds(PAPER, w, q, 1)
    assert lo == pytest.approx(0.05, abs=1e-12) and hi == pytest.approx(0.45, abs=1e-12)
    sol = contact_loads(PAPER, np.ones(4), w, q)
    np.testing.assert_allclose(sol.normal, 0.25, atol=1e-12)


@pytest.mark.parametrize("points", [PENTAGON, PAPER])
def test_each_contact_set_s_loads_are_the_programme_s_where_the_set_holds(points):
    """At random ZMPs inside the polygon and unequal stiffnesses, exactly the contact sets whose rows are all >= 0
    give the reference's loads (and the set with the loaded contacts is among them)."""
    rng = np.random.default_rng(3)
    pts = np.array(points)
    k = rng.uniform(0.5, 2.0, len(pts))
    rows = piece_rows(pts, k)
    sets = caster_sets(len(pts))
    found = 0
    for _ in range(60):
        z = rng.uniform(pts.min(axis=0), pts.max(axis=0))
        w = 400.0
        ref = contact_loads(pts, k, w, w * z)
        if not ref.feasible:
            continue
        b = np.array([w, *(w * z)])
        for s, rs in zip(sets, rows, strict=True):
            v = rs @ b
            if np.all(v >= -1e-9 * w):
                members = np.isin(np.arange(len(pts)), s)
                np.testing.assert_allclose(np.where(members, v, 0.0), ref.normal, atol=1e-9 * w)
                found += 1
        on = ref.normal > 1e-9 * w
        if on[0] and on[1]:  # both wheels down: the set of the loaded contacts holds
            s = sets.index((0, 1, *np.flatnonzero(on[2:]) + 2)) if on[2:].any() else None
            if s is not None:
                assert np.all(rows[s] @ b >= -1e-9 * w)
    assert found > 20


@cache
def _grip_function(contacts: int) -> ca.Function:
    rows = ca.SX.sym("rows", contacts_size(contacts))
    mu, w0, w1 = ca.SX.sym("mu"), ca.SX.sym("w0"), ca.SX.sym("w1")
    q0, q1, f = ca.SX.sym("q0", 2), ca.SX.sym("q1", 2), ca.SX.sym("f", 6)
    grip = Grip(rows, contacts, mu, w0, q0, w1, q1, ca.SX(1.0), ((f[0], f[1]), (f[2], f[3]), (f[4], f[5])),
                LOAD_TORQUE_EPS)
    lo, hi = zip(*grip.intervals(), strict=True)
    return ca.Function("grip", [rows, mu, w0, q0, w1, q1, f], [ca.vertcat(*lo), ca.vertcat(*hi)])


def _lines(rng: np.random.Generator) -> PointLines:
    q0, q1 = rng.normal(size=2) * 10, rng.normal(size=2) * np.array([5.0, 3.0])
    f = rng.normal(size=6) * np.array([50, 5, 50, 5, 30, 3])
    return PointLines((300.0, 9.81), tuple(q0), tuple(q1), (f[0], f[1]), (f[2], f[3]), (f[4], f[5]))


@pytest.mark.parametrize(("points", "seed"), [(PENTAGON, 1), (PAPER, 2)])
def test_certain_loads_hold_throughout_and_fail_just_beyond(points, seed):
    """Per column, the reported [c_lo, c_hi]: the friction rule holds (by the reference's loads) at c_lo, inside
    and at c_hi, fails just beyond c_hi, and fails at every load of a scan below c_lo (it is the first run)."""
    rng = np.random.default_rng(seed)
    pts = np.array(points)
    k = rng.uniform(0.5, 2.0, len(pts))
    fn = _grip_function(len(pts))
    rows = piece_rows(pts, k).ravel()
    mu = 0.8
    checked = 0
    for _ in range(6):
        line = _lines(rng)
        lo, hi = (np.asarray(v).ravel() for v in fn(rows, mu, line.w[0], line.q0, line.w[1], line.q1,
                                                       [*line.f_r, *line.f_l, *line.f_lat]))
        for j, name in enumerate(COLUMNS):

            def holds(m: float, name: str = name, line: PointLines = line) -> bool:
                return grips(pts, k, mu, 0, 1, line, m)[name]

            if lo[j] > hi[j]:  # none: a scan finds none either
                assert not any(holds(m) for m in np.linspace(0, 40, 41))
                continue
            top = hi[j] if math.isfinite(hi[j]) else lo[j] + 40.0
            for m in np.linspace(lo[j], top * (1 - 1e-9), 5):
                assert holds(float(m)), (name, m, lo[j], hi[j])
            if math.isfinite(hi[j]):
                assert not holds(hi[j] * (1 + 1e-7) + 1e-7), (name, lo[j], hi[j])
                checked += 1
            assert not any(holds(float(m)) for m in np.linspace(0, lo[j], 12)[:-1] if m < lo[j] * (1 - 1e-7))
    assert checked >= 6  # the comparison is not of infinities
