"""Tip-over and traction limits: the edge moments and normal loads against independent hand derivations.

The references here are statics and rigid-body kinematics written out in numpy from the robot's geometry, not the
model's symbolic expressions: the tipping load of a robot at rest, Σ m_i d_i / d_load, and a robot translating
with a known acceleration, where each body adds its d'Alembert force −m·a at its height.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dlcc_sym import BasePosition, Options, ParameterError, Redundancy, Task, evaluate
from dlcc_sym.io.presets import paper_robot
from dlcc_sym.model.support import Support

FOOTPRINT = ((0.0, -0.25), (0.0, 0.25), (0.5, 0.2), (0.5, -0.2))
G = 9.81


def _support(**kw) -> Support:
    return Support(FOOTPRINT, h_base=kw.pop("h_base", 0.25), h_arm=kw.pop("h_arm", 0.6), **kw)


def _bodies(robot, q):
    """(mass, base-frame position (2,), height) of the base, the links' mass centres and the end effector, from q
    by plane geometry (G at the origin, x along the heading)."""
    sup = robot.support
    th0 = q[2]
    out = [(robot.base.mass, np.zeros(2), sup.h_base)]
    x, y, phi = robot.base.l0, 0.0, 0.0  # F in the base frame
    for i, link in enumerate(robot.links):
        phi += q[3 + i]
        out.append((link.mass, np.array([x + link.com * math.cos(phi), y + link.com * math.sin(phi)]), sup.h_arm))
        x, y = x + link.length * math.cos(phi), y + link.length * math.sin(phi)
    out.append((robot.ee_mass, np.array([x, y]), sup.h_arm))
    assert abs(th0) < 1e-12  # the cases below keep the heading at 0: base frame = world frame shifted to G
    return out, np.array([x, y])


def _translating_case(robot, time_law="cubic", grid=20):
    """The whole robot translates along x without turning: F and the end effector move by the same 1 m, so the arm
    keeps its pose and every body has F's acceleration."""
    task = Task(waypoints=((0.85, 0.3, 0.0, 0.0), (1.85, 0.3, 1.0, 0.0)), durations=(2.0,), time_law=time_law,
                grid=grid, include_end=True)
    return task, Redundancy(BasePosition())


def test_static_tipping_load_is_the_lever_rule():
    """At rest with zero acceleration (the quintic law's start), the front edge x = 0.5 m holds a tip load of
    Σ m_i d_i / d_load: d_i how far each body lies behind the edge, d_load how far the tip lies beyond it."""
    robot = dataclasses.replace(paper_robot(), support=_support(), ee_mass=1.5)
    task, red = _translating_case(robot, time_law="quintic")
    res = evaluate(robot, task, red, Options(counted="tipover"))
    q = res.motion.q[0]
    assert np.abs(res.motion.qdot[0]).max() < 1e-12 and np.abs(res.motion.qddot[0]).max() < 1e-12
    bodies, tip = _bodies(robot, q)
    front = 0.5
    holding = sum(m * (front - p[0]) for m, p, _ in bodies)
    lever = tip[0] - front
    assert lever > 0.4  # the tip is well beyond the front edge
    expected = holding / lever
    cols = [j for j, kind in enumerate(res.capacity.kinds) if kind == "tipover"]
    allowed = res.capacity.allowable[0, cols]
    assert allowed.min() == pytest.approx(expected, rel=1e-12)
    assert res.capacity.columns[cols[int(np.argmin(allowed))]] == "tipover_e2"  # the front edge, (0.5, ±0.2)


@pytest.mark.parametrize("margin", [0.0, 0.05])
def test_translating_robot_adds_dalembert_forces_at_their_heights(margin):
    """Uniform translation: every body has F's acceleration a (the time law's, along x), so about the front edge
    S = Σ m_i (g (d_i − δ) + z_i a) − m_L (g (d_L + δ) − h_arm a) >= 0; the tip-over allowable load at every point
    is the root of that line in m_L (where it bounds it)."""
    robot = dataclasses.replace(paper_robot(), support=_support(margin=margin))
    task, red = _translating_case(robot)
    res = evaluate(robot, task, red, Options(counted="tipover"))
    t, T = res.motion.t, task.duration
    a = (6 - 12 * t / T) / T**2 * 1.0  # the cubic law's acceleration for a 1 m move
    np.testing.assert_allclose(res.motion.qddot[:, 0], a, atol=1e-9)
    bodies, tip = _bodies(robot, res.motion.q[0])
    front = 0.5 - margin
    hold = sum(m * (G * (front - p[0]) + z * a) for m, p, z in bodies)
    per_kg = G * (front - tip[0]) + robot.support.h_arm * a
    col = res.capacity.columns.index("tipover_e2")
    got = res.capacity.allowable[:, col]
    expected = np.where(per_kg < 0, hold / -per_kg, np.inf)
    # at t = 0 and T (on this grid) the robot also stands still in that pose: a = 0 there, the lever rule
    at_rest = sum(m * G * (front - p[0]) for m, p, _ in bodies) / (G * (tip[0] - front))
    expected[[0, -1]] = np.minimum(expected[[0, -1]], at_rest)
    assert at_rest < expected[1]  # the cubic law starts accelerating forward: the rest before it binds harder
    bounded = per_kg < 0
    assert bounded.sum() > 5
    np.testing.assert_allclose(got[bounded], expected[bounded], rtol=1e-9)
    # the ZMP the result reports lies `margin` inside the front edge at the tip-over limit
    k = int(np.argmin(np.where(bounded, got, np.inf)))
    dist = res.balance.edge_distance(res.motion.q, got[k])[k]
    assert dist[col - robot.n - 2] == pytest.approx(margin, abs=1e-12)


def test_traction_matches_hand_statics():
    """Uniform translation on the footprint on equal springs: the wheels push (M + m_L)·a between them; while all
    four contacts bear, the normal loads are the least-norm solution of the equilibrium (W, the moments about G
    from the bodies by hand, numpy's pseudo-inverse), and the longitudinal friction rows |F_i| <= mu N_i / √2 give
    each wheel's allowable load as a root in m_L."""
    mu = 0.6
    robot = dataclasses.replace(paper_robot(), support=_support(mu=mu))
    task, red = _translating_case(robot)
    res = evaluate(robot, task, red, Options(counted="traction"))
    bal = res.balance
    a = res.motion.qddot[:, 0]
    bodies, tip = _bodies(robot, res.motion.q[0])
    mass = sum(m for m, _, _ in bodies)
    # the sum of the wheels' longitudinal forces drives the whole robot (no turning: equal shares are not assumed)
    np.testing.assert_allclose(bal.wheel_force_nl.sum(axis=1), mass * a, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(bal.wheel_force_l.sum(axis=1), a, rtol=1e-10, atol=1e-12)
    # normal loads: vertical balance and moments about G, the springs' least-norm split (contact order: right
    # wheel, left wheel, then the casters as listed)
    pts = np.array(FOOTPRINT)[[0, 1, 2, 3]]
    split = np.linalg.pinv(np.vstack([np.ones(4), pts.T]))
    w = G * mass
    qx = sum(m * (G * p[0] - z * a) for m, p, z in bodies)
    qy = sum(m * (G * p[1]) for m, p, z in bodies)
    n0 = (split @ np.vstack([np.full_like(a, w), qx, np.full_like(a, qy)])).T
    assert n0.min() > 0.05 * w  # every contact bears: the least-norm split is the springs' loads
    np.testing.assert_allclose(bal.normal_nl, n0, rtol=1e-10)
    # per kg of load at the tip (height h_arm, the whole robot's acceleration a)
    n1 = (split @ np.vstack([np.full_like(a, G), G * tip[0] - robot.support.h_arm * a, np.full_like(a, G * tip[1])])).T
    k = mu / math.sqrt(2)
    for j, name in enumerate(("traction_right", "traction_left")):
        f0, f1 = bal.wheel_force_nl[:, j], bal.wheel_force_l[:, j]
        hi = np.full(len(a), np.inf)
        for sign in (1, -1):
            b = k * n1[:, j] - sign * f1
            with np.errstate(divide="ignore"):
                root = -(k * n0[:, j] - sign * f0) / b
            hi = np.where(b < -1e-12, np.minimum(hi, root), hi)
        fin = np.isfinite(hi)
        still = ((n0 + hi[:, None] * n1) > 0).all(axis=1) & fin  # every contact still bears at that load
        col = res.capacity.columns.index(name)
        moving = np.array([res.capacity.side_at(i, col) not in ("rest_before", "rest_after") for i in range(len(a))])
        assert (still & moving).sum() > 3  # where the robot at rest decides, it is checked on its own
        got = res.capacity.allowable[:, col]
        np.testing.assert_allclose(got[still & moving], hi[still & moving], rtol=1e-9)
        assert np.all(got[still] <= hi[still] * (1 + 1e-12))


def test_tipover_binds_on_a_small_footprint_and_a_motor_on_a_large_one(cases):
    """Case 1 on the assumed footprint tips over well before a motor saturates; on a 10 m x 10 m footprint the
    tip-over limit never binds and m_load is the motors' value to the bit."""
    c = cases["case1"]
    motors = evaluate(c.robot, c.task, c.redundancy, c.options)
    small = evaluate(dataclasses.replace(c.robot, support=_support()), c.task, c.redundancy, Options())
    assert small.options.counted == "arm+tipover"
    assert small.capacity.limiting.joint_name.startswith("tipover")
    assert 0 < small.m_load < 0.5 * motors.m_load
    wide = Support(((-5, -5), (-5, 5), (5, 5), (5, -5)), h_base=0.25, h_arm=0.6)
    large = evaluate(dataclasses.replace(c.robot, support=wide), c.task, c.redundancy, Options())
    assert large.capacity.limiting.joint_name == motors.capacity.limiting.joint_name
    assert large.m_load == motors.m_load


def test_zmp_outputs_agree_with_the_allowable_load(cases):
    """The reported ZMP at the tip-over allowable load of each point lies on its binding edge (the kernel's
    intervals and the Result's ZMP come from different formulas)."""
    c = cases["case2"]
    res = evaluate(dataclasses.replace(c.robot, support=_support()), c.task, c.redundancy, Options())
    cols = [j for j, kind in enumerate(res.capacity.kinds) if kind == "tipover"]
    allowed = res.capacity.allowable[:, cols]
    load = allowed.min(axis=1)
    ok = np.isfinite(load) & (load > 0)
    assert ok.sum() > 30
    dist = res.balance.edge_distance(res.motion.q, np.where(ok, load, 0.0))[ok]
    np.testing.assert_allclose(dist.min(axis=1), 0.0, atol=1e-12)
    np.testing.assert_array_equal(np.argmin(dist, axis=1), np.argmin(allowed[ok], axis=1))


@pytest.mark.parametrize(("points", "match"), [
    (((0, -0.25), (0, 0.25)), "at least 3"),
    (((0, -0.25), (0, 0.0), (0, 0.25)), "one line"),
    (((0.1, -0.25), (0.1, 0.25), (0.5, 0.2)), "outside the support polygon"),
    (((0, -0.25), (0, 0.25), (0.5, float("nan"))), "finite"),
])
def test_bad_support_is_one_clear_error(points, match):
    with pytest.raises(ParameterError, match=match):
        Support(points, h_base=0.25, h_arm=0.6)


def test_g_on_an_edge_is_allowed_and_bad_heights_are_refused():
    Support(((0, -0.25), (0, 0.25), (0.5, 0.0)), h_base=0.25, h_arm=0.6)  # G on the axle edge
    with pytest.raises(ParameterError, match="h_arm"):
        Support(FOOTPRINT, h_base=0.25, h_arm=-1)
    with pytest.raises(ParameterError, match="mu"):
        Support(FOOTPRINT, h_base=0.25, h_arm=0.6, mu=0)
    robot = paper_robot()
    with pytest.raises(ParameterError, match="drive wheels"):
        dataclasses.replace(robot, support=Support(((0, -0.3), (0, 0.3), (0.5, 0)), h_base=0.2, h_arm=0.5, mu=0.5))
