"""The chain's `Model` (`chain.model`): its kinematics and trajectory resolution against closed forms, finite
differences and an independent integrator."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import elbow_tool_case_n3, three_link_case

from dlcc_sym import evaluate, get_model
from dlcc_sym.pipeline.evaluate import structure_of
from dlcc_sym.pipeline.start_pose import start_configuration


def _model(case):
    return _model_for(case.robot, case.task, case.redundancy)


def _model_for(robot, task, red):
    return get_model(structure_of(robot, task, red))


def _problem(cases, which):
    if which in cases:
        c = cases[which]
        return c.robot, c.task, c.redundancy
    return three_link_case() if which == "n3_base" else elbow_tool_case_n3()


def _random_q(rng, nq):
    q = rng.uniform(-1, 1, nq)
    q[2:] = rng.uniform(-np.pi, np.pi, nq - 2)
    return q


def test_det_ja_closed_form_case1(cases):
    case = cases["case1"]
    model = _model(case)
    p = case.robot.parameter_vector()
    l0, l1, l2 = 0.40, 0.50, 0.50
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = _random_q(rng, model.nq)
        det = float(model.kinematics(q, p)[6])
        assert abs(abs(det) - l0 * l1 * l2 * abs(np.sin(q[4]))) < 1e-12


def test_det_ja_closed_form_case2(cases):
    case = cases["case2"]
    model = _model(case)
    p = case.robot.parameter_vector()
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = _random_q(rng, model.nq)
        assert abs(abs(float(model.kinematics(q, p)[6])) - 0.40) < 1e-12


def test_no_slip_row_is_paper_a4(cases):
    """J_c derived from 'G has no lateral velocity' equals A-4's row (sin θ0, −cos θ0, l0, 0, 0) up to sign."""
    model = _model(cases["case1"])
    p = cases["case1"].robot.parameter_vector()
    jc = ca.Function("jc", [model.q, model.params.p], [model.jc])
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = _random_q(rng, model.nq)
        row = np.asarray(jc(q, p)).ravel()
        a4 = np.array([np.sin(q[2]), -np.cos(q[2]), 0.40, 0, 0])
        assert np.allclose(row, -a4, atol=1e-14)


def test_case1_heading_matches_closed_form(cases):
    """F moves on a straight line, so A-4 integrates in closed form: with u = θ0 − ψ (ψ the line's direction),
    du/ds = −|d| sin(u)/l0, hence tan(u/2) = tan(u0/2)·exp(−|d|·s/l0). θ1, θ2 then follow from planar IK."""
    case = cases["case1"]
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    tau = res.motion.t / case.task.duration
    s = 3 * tau**2 - 2 * tau**3
    d = np.array([0.5, 0.75])
    psi = np.arctan2(d[1], d[0])
    u = 2 * np.arctan(np.tan((0 - psi) / 2) * np.exp(-np.linalg.norm(d) * s / 0.40))
    theta0 = psi + u
    # the integration error at STEPS_PER_SEGMENT = 300 (8 steps per interval here): measured 1.4e-9, 2.4e-9, 1.5e-9
    assert np.max(np.abs(res.motion.q[:, 2] - theta0)) < 5e-9
    # elbow and shoulder by planar IK (elbow branch theta2 > 0)
    e = np.array([0.5, 0.0]) + s[:, None] * np.array([1.0, 0.75])
    f = s[:, None] * d
    r = e - f
    c2 = (np.sum(r**2, axis=1) - 0.5) / 0.5
    th2 = np.arccos(np.clip(c2, -1, 1))
    th1 = np.arctan2(r[:, 1], r[:, 0]) - np.arctan2(0.5 * np.sin(th2), 0.5 + 0.5 * np.cos(th2)) - theta0
    assert np.max(np.abs(res.motion.q[:, 4] - th2)) < 5e-9
    assert np.max(np.abs(np.angle(np.exp(1j * (res.motion.q[:, 3] - th1))))) < 5e-9


def _cvodes_reference(model, robot, task, q0, t):
    """qdot = J_a⁻¹ [Xdot; 0] integrated by CVODES at tight tolerances: an integrator independent of our RK4."""
    p = robot.parameter_vector()
    time = ca.SX.sym("time")
    w = task.waypoint_matrix()
    d = np.array(task.durations)
    _, xd, _ = model.reference_expr(time, ca.DM(w), ca.DM(d))
    qdot = ca.substitute(model.qdot_expr(xd), model.params.p, ca.DM(p))
    ode = {"x": model.q, "t": time, "ode": qdot}
    sim = ca.integrator("ref", "cvodes", ode, 0.0, t[1:], {"abstol": 1e-14, "reltol": 1e-13, "max_num_steps": 100000})
    return np.hstack([q0[:, None], np.asarray(sim(x0=q0)["xf"])]).T


@pytest.mark.parametrize(("which", "q_bound", "drift_bound", "load_bound"), [
    ("case2", 1.5e-8, 6e-9, 1e-9),  # measured 6.0e-9, 2.4e-9, 3.8e-10
    ("case1", 5e-8, 2e-10, 3e-6),  # 2.1e-8, 6.6e-11, 1.3e-6: its last points lie next to the straight-arm singularity
])
def test_accuracy_at_the_largest_step_the_step_rule_allows(cases, monkeypatch, which, q_bound, drift_bound,
                                                           load_bound):
    """docs/design.md's accuracy claim for STEPS_PER_SEGMENT at its largest step: on m = STEPS_PER_SEGMENT points
    every interval is one step of T/m. q against CVODES, the task drift (far below Options.residual_tol = 1e-6,
    which a coarser rule crossed: Case 2 at 40 steps was "not followed", 0 kg) and m_load against four times as many
    steps (the VM rebuilt with the finer rule)."""
    import dataclasses

    from dlcc_sym.chain import steps as chain_model
    from dlcc_sym.compiled import runtime

    c = cases[which]
    task = dataclasses.replace(c.task, grid=chain_model.STEPS_PER_SEGMENT)
    model = _model_for(c.robot, task, c.redundancy)
    assert model.substeps(task.grid) == 1
    res = evaluate(c.robot, task, c.redundancy, c.options)
    ref = _cvodes_reference(model, c.robot, task, res.motion.q[0], res.motion.t)
    assert np.max(np.abs(res.motion.q - ref)) < q_bound
    assert np.max(res.motion.residual) < drift_bound
    monkeypatch.setattr(chain_model, "STEPS_PER_SEGMENT", 4 * chain_model.STEPS_PER_SEGMENT)
    monkeypatch.setenv("DLCC_BACKEND", "vm")
    runtime.clear_memo()
    try:
        fine = evaluate(c.robot, task, c.redundancy, c.options)
    finally:
        runtime.clear_memo()
    assert abs(res.m_load - fine.m_load) < load_bound * fine.m_load


@pytest.mark.parametrize("which", ["case2", "n3_base", "n3_elbow"])
def test_resolution_matches_cvodes(cases, which):
    robot, task, red = _problem(cases, which)
    model = _model_for(robot, task, red)
    res = evaluate(robot, task, red)
    ref = _cvodes_reference(model, robot, task, res.motion.q[0], res.motion.t)
    assert np.max(np.abs(res.motion.q - ref)) < 1e-8  # measured 4.6e-9 (case2), 1.4e-9, 4.6e-9 at 300 steps
    assert np.max(res.motion.residual) < 5e-9  # 1.7e-9, 9e-11, 1.2e-9


def test_resolution_is_fourth_order(cases):
    """The task residual h(q) − X(t) is the integrator's own drift (no reference solution needed): halving the step
    must shrink it about 16x for a fourth-order scheme (8x would betray a wrong weight, 4x a lost derivative)."""
    import dataclasses

    c = cases["case2"]
    drift = [evaluate(c.robot, dataclasses.replace(c.task, grid=m), c.redundancy).motion.residual.max()
             for m in (1000, 2000)]
    assert drift[1] > 1e-15  # still above round-off, so the ratio measures truncation
    assert 12 < drift[0] / drift[1] < 20


@pytest.mark.parametrize("law", ["cubic", "trapezoid"])
def test_restarts_keep_accuracy_across_acceleration_jumps(cases, law):
    """Two segments under a law whose acceleration jumps at the waypoint (and, trapezoid, at its knees inside each
    segment): the two-step scheme must restart there, or its interpolated rates straddle the jump (error ~1e-6)."""
    import dataclasses

    c = cases["case2"]
    w0, w1 = np.array(c.task.waypoints[0]), np.array(c.task.waypoints[1])
    mid = (w0 + w1) / 2 + np.r_[0.1, -0.1, 0.0, 0.0]
    task = dataclasses.replace(c.task, waypoints=(tuple(w0), tuple(mid), tuple(w1)), durations=(1.2, 0.8),
                               time_law=law, grid=50)
    model = _model_for(c.robot, task, c.redundancy)
    res = evaluate(c.robot, task, c.redundancy)
    ref = _cvodes_reference(model, c.robot, task, res.motion.q[0], res.motion.t)
    assert np.max(np.abs(res.motion.q - ref)) < 5e-9  # measured 1.4e-9 (cubic), 1.2e-9 at 2 x 300 steps


@pytest.mark.parametrize("durations, law, grid, include_end", [
    ((3.0,), "trapezoid", 121, False),  # a substep lands on the knee 2.0 exactly; t − dt_prev rounds above it
    ((1.26, 0.66, 0.84), "cubic", 45, True),  # (t − start)/d rounds below 1 at a waypoint instant
])
def test_breakpoints_on_step_points_despite_rounding(cases, durations, law, grid, include_end):
    """Grids whose step points fall on a breakpoint only up to rounding (the path then left the task and the load
    was 0): the restart must still happen, and the waypoint instant belongs to one segment."""
    import dataclasses

    c = cases["case2"]
    w0, w1 = np.array(c.task.waypoints[0]), np.array(c.task.waypoints[1])
    inner = [w0 + (w1 - w0) * f + off for f, off in ((0.3, np.r_[0.1, -0.1, 0, 0]), (0.7, np.r_[-0.05, 0.1, 0, 0]))]
    waypoints = (tuple(w0), *map(tuple, inner[:len(durations) - 1]), tuple(w1))
    task = dataclasses.replace(c.task, waypoints=waypoints, durations=durations, time_law=law, grid=grid,
                               include_end=include_end)
    model = _model_for(c.robot, task, c.redundancy)
    res = evaluate(c.robot, task, c.redundancy)
    ref = _cvodes_reference(model, c.robot, task, res.motion.q[0], res.motion.t)
    assert np.max(np.abs(res.motion.q - ref)) < 1e-8  # measured 3.6e-9 (trapezoid), 1.6e-9 (cubic)
    assert res.capacity.realizable and res.m_load > 0


def test_linear_law_corner_on_a_step_point(cases):
    """Under the linear law the velocity jumps at an interior waypoint; a step that ends there must stay on the
    piece it integrates (a restart there took the next segment's velocity in RK4's last stage, and the path left
    the task). With no acceleration anywhere the load is unbounded."""
    import dataclasses

    c = cases["case1"]
    w0, w1 = np.array(c.task.waypoints[0]), np.array(c.task.waypoints[1])
    mid = (w0 + w1) / 2 + np.r_[0.1, -0.1, 0.05, -0.05]
    task = dataclasses.replace(c.task, waypoints=(tuple(w0), tuple(mid), tuple(w1)), durations=(1.0, 1.0),
                               time_law="linear")
    res = evaluate(c.robot, task, c.redundancy)
    assert res.motion.residual.max() < 5e-8  # the integration drift at 2 x 300 steps, measured 1.5e-8
    assert res.capacity.realizable and res.m_load == np.inf


def test_singular_end_is_reached_accurately(cases):
    """Case 1 ends with the arm exactly straight: on a grid that includes t = T the integration must get there
    (det ratio ~3e-9 at 300 steps, far below the 1e-4 singular tolerance), not stop short of the singularity."""
    import dataclasses

    c = cases["case1"]
    res = evaluate(c.robot, dataclasses.replace(c.task, grid=41, include_end=True), c.redundancy)
    assert res.motion.det_ratio[-1] < 1e-8
    assert res.motion.residual.max() < 1e-10


@pytest.mark.parametrize("durations", [(1.1, 1.2, 1.1), (0.3, 0.7, 0.1, 0.9), (2.0,)])
def test_the_grid_end_belongs_to_the_last_segment(cases, durations):
    """With include_end the last grid instant is T; the last segment must own it (cubic law: a nonzero end
    acceleration). T is the durations added as the model adds them (Python 3.12's sum rounds differently)."""
    import dataclasses

    c = cases["case2"]
    w0, w1 = np.array(c.task.waypoints[0]), np.array(c.task.waypoints[1])
    inner = [tuple(w0 + (w1 - w0) * (i + 1) / len(durations)) for i in range(len(durations) - 1)]
    task = dataclasses.replace(c.task, waypoints=(tuple(w0), *inner, tuple(w1)), durations=durations,
                               include_end=True)
    model = _model_for(c.robot, task, c.redundancy)
    xdd = np.asarray(model.reference(task.times()[-1], task.waypoint_matrix(), np.array(durations))[2]).ravel()
    assert np.abs(xdd[:2]).max() > 1e-3


def test_repeated_grid_time(cases):
    """A repeated instant in the grid (a zero-length interval) is a zero step, not a 0/0 in the step weights."""
    from dlcc_sym.compiled.backend import trajectory_function
    from dlcc_sym.reference import numpy_pipeline

    c = cases["case2"]
    structure = structure_of(c.robot, c.task, c.redundancy)
    model = get_model(structure)
    p = c.robot.parameter_vector()
    stall, no_load = c.robot.motor_vectors()
    t = np.r_[np.linspace(0, 1, 20), np.linspace(1, 2, 20)]
    args = dict(q0=start_configuration(model, p, c.task), t=t[None, :], p=p, waypoints=c.task.waypoint_matrix(),
                durations=np.array(c.task.durations), trial_load=1.0, stall=stall, no_load=no_load)
    for backend in ("compiled", "vm", "model"):
        q = np.asarray(trajectory_function(model, t.size, backend)(**args)["q"])
        assert np.all(np.isfinite(q)), backend
        assert np.array_equal(q[:, 19], q[:, 20]), backend  # no time passes between the two equal instants
    assert np.all(np.isfinite(numpy_pipeline.trajectory(structure, **args)["q"]))


def test_restart_rule(cases):
    """Where the generated step kernel must give up the two-step formula for an RK4 step: no history, a step size
    change beyond 2x or a zero step, a breakpoint (here the path's start 0 and end 2 s) in [t − dt_prev, t + dt),
    up to 1e-6 of a step against rounding."""
    from dlcc_sym.compiled import runtime

    c = cases["case1"]
    k = runtime.kernels_for(structure_of(c.robot, c.task, c.redundancy))
    m = k.model
    t, dt, dtp, hist, d = (ca.SX.sym(n) for n in ("t", "dt", "dtp", "hist", "d"))
    rule = ca.Function("rule", [t, dt, dtp, hist, d], [m.restart_expr(t, dt, dtp, hist, d)])
    expect = [((1.0, 0.1, 0.1, 1), 0), ((1.0, 0.1, 0.1, 0), 1),  # smooth / no history
              ((1.0, 0.1, 0.04, 1), 1), ((1.0, 0.1, 0.05, 1), 0),  # ratio 2.5 / exactly 2
              ((1.9, 0.1, 0.1, 1), 0),  # the end T = 2 is the step's end: the step itself is smooth
              ((1.9 + 1e-12, 0.1, 0.1, 1), 0),  # ... also where t + dt rounds just above it
              ((1.95, 0.1, 0.1, 1), 1), ((2.0, 0.1, 0.1, 1), 1),  # T inside the step / at its start
              ((0.1, 0.1, 0.1, 1), 1), ((0.2, 0.1, 0.1, 1), 0),  # start 0 at the history's start / before it
              ((0.1 + 1e-12, 0.1, 0.1, 1), 1),  # ... and where t − dt_prev rounds just above it
              ((1.0, 0.0, 0.0, 1), 1)]  # a zero step (a repeated grid time)
    for (ti, h, hp, hi), want in expect:
        assert float(rule(ti, h, hp, hi, 2.0)) == want, (ti, h, hp, hi)


@pytest.mark.parametrize("which", ["case1", "case2", "n3_base"])
def test_rates_match_finite_differences(cases, which):
    """qdot and qddot (eqs 8–9, Jdot by jtimes) against central differences of the resolved positions."""
    robot, task, red = _problem(cases, which)
    model = _model_for(robot, task, red)
    res = evaluate(robot, task, red)
    p = robot.parameter_vector()
    w = task.waypoint_matrix()
    d = np.array(task.durations)
    step = model.step(20)
    h = 1e-4
    for k in range(3, task.grid - 1, 7):
        t, q = res.motion.t[k], res.motion.q[k]
        qp = np.asarray(step(q, t, t + h, p, w, d)).ravel()
        qm = np.asarray(step(q, t, t - h, p, w, d)).ravel()
        assert np.allclose((qp - qm) / (2 * h), res.motion.qdot[k], atol=1e-7, rtol=1e-7)
        assert np.allclose((qp - 2 * q + qm) / h**2, res.motion.qddot[k], atol=2e-5, rtol=1e-6)


def test_waypoint_instant_counted_once(cases):
    """A straight line split into two collinear halves under the linear law is the same motion as the unsplit
    line: at the shared waypoint instant only one segment's velocity may count (it was once counted twice)."""
    import dataclasses

    c = cases["case2"]
    w0, w1 = np.array(c.task.waypoints[0]), np.array(c.task.waypoints[1])
    whole = dataclasses.replace(c.task, time_law="linear")
    split = dataclasses.replace(whole, waypoints=(tuple(w0), tuple((w0 + w1) / 2), tuple(w1)), durations=(1.0, 1.0))
    a, b = (evaluate(c.robot, t, c.redundancy) for t in (whole, split))
    assert np.allclose(a.motion.qdot, b.motion.qdot, atol=1e-9)
    assert np.allclose(a.motion.q, b.motion.q, atol=1e-9)
    assert b.motion.residual.max() < 1e-10


@pytest.mark.parametrize(("law", "grid", "bound"), [
    ("trapezoid", 90, 1e-9),  # every knee and waypoint on a step point
    ("trapezoid", 77, 1e-9),  # knees and waypoints inside steps: the restart splits the step there
    ("cubic", 77, 1e-9),
    ("quintic", 90, 6e-9),  # the largest higher derivatives of the four laws
])
def test_multi_waypoint_resolution_bound(law, grid, bound):
    """The documented bound on the examples' three-segment path against CVODES. The error is the
    scheme's fourth-order truncation (measured: 16x smaller on a 2x finer step), largest in the base heading at the
    end of the first accelerating phase; where a jump fell inside a step, that step was only first-order accurate
    (1.2e-6 rad on 77 points) until the restart step was split at the jump."""
    import dataclasses
    from pathlib import Path

    from dlcc_sym.io.config import load

    c = load(Path(__file__).resolve().parents[2] / "examples" / "multi_waypoint.toml")
    task = dataclasses.replace(c.task, time_law=law, grid=grid)
    model = _model_for(c.robot, task, c.redundancy)
    res = evaluate(c.robot, task, c.redundancy)
    ref = _cvodes_reference(model, c.robot, task, res.motion.q[0], res.motion.t)
    assert np.max(np.abs(res.motion.q - ref)) < bound
