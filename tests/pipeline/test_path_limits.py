"""The continuous torque counted by the evaluation (`pipeline.path_limits`): the load it gives against the RMS
recomputed here from the result's own per-point torques (numpy's trapezoid, a load-by-load search), the holding
torques of a URDF arm at rest against Pinocchio's rnea on the whole robot, evaluate_many against evaluate."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym import Options, evaluate, evaluate_many
from dlcc_sym.pipeline.path_limits import end_pose

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _max_load(t, duration, tau_nl, tau_l, hold, dwell, limit, top=1e4):  # noqa: ANN001, ANN202
    """The largest load whose RMS over the cycle stays within `limit` for one motor: the trapezoid over the grid
    and T (the last torque held over [t_m, T]) by numpy, the dwells at their holding torques (hold: ((nl, l) at the
    start, (nl, l) at the end)), the load found by bisection (the RMS grows with the load past its minimum)."""
    ts = np.append(t, duration) if t[-1] < duration * (1 - 1e-12) else t

    def rms(m: float) -> float:
        tau = tau_nl + m * tau_l
        tau = np.append(tau, tau[-1]) if ts.size > t.size else tau
        rest = dwell[0] * (hold[0][0] + m * hold[0][1]) ** 2 + dwell[1] * (hold[1][0] + m * hold[1][1]) ** 2
        return math.sqrt((np.trapezoid(tau * tau, ts) + rest) / (duration + sum(dwell)))

    assert rms(0.0) <= limit
    a, b = 0.0, top
    for _ in range(200):
        c = (a + b) / 2
        a, b = (c, b) if rms(c) <= limit else (a, c)
    return a


def test_case1_load_is_the_rms_of_its_own_torques(cases):
    """The paper's Case 1 with continuous torques on the arm and a dwell: m_load is the largest load whose RMS
    (recomputed from the result's tau_nl and tau_l) stays within joint 1's continuous torque, below what the motor
    bands allow, and no point decides it."""
    case = cases["case1"]
    robot = dataclasses.replace(case.robot, continuous_torque=(20.0, 30.0, None, None), dwell=(0.5, 1.0))
    peak = evaluate(case.robot, case.task, case.redundancy, case.options)
    res = evaluate(robot, case.task, case.redundancy, case.options)
    tor, t = res.torques, res.motion.t
    zero = ((0.0, 0.0), (0.0, 0.0))  # a planar arm held still in its horizontal plane: no torque
    loads = [_max_load(t, 2.0, tor.tau_nl[:, j], tor.tau_l[:, j], zero, (0.5, 1.0), limit)
             for j, limit in ((0, 20.0), (1, 30.0))]
    assert res.m_load == pytest.approx(min(loads), rel=1e-9)
    assert res.m_load < 0.9 * peak.m_load
    cont = res.capacity.path("continuous_torque")
    assert res.capacity.limiting is None and cont.binding == 0 and res.capacity.status == "ok"
    assert cont.rms(res.m_load)[0] == pytest.approx(20.0, rel=1e-9)
    assert np.all(cont.hold_nl == 0) and np.all(cont.hold_l == 0)
    # only the counted columns count: the wheels' continuous torque is reported, not counted under "arm"
    wheels = dataclasses.replace(case.robot, continuous_torque=(None, None, 0.5, 0.5))
    loose = evaluate(wheels, case.task, case.redundancy, case.options)
    assert loose.m_load == peak.m_load and not loose.capacity.path("continuous_torque").counted.any()


def test_over_at_no_load_is_unrealizable_with_its_reason(cases):
    """A continuous torque below the robot's own RMS, where the load only adds: no load, and the status says which
    motor and by how much."""
    case = cases["case1"]
    robot = dataclasses.replace(case.robot, continuous_torque=(1.0, None, None, None))
    res = evaluate(robot, case.task, case.redundancy, case.options)
    assert res.m_load == 0.0 and not res.capacity.realizable
    rms0 = res.capacity.path("continuous_torque").rms_nl[0]
    assert rms0 > 1.0
    assert res.capacity.status == (f"unrealizable: joint1: the RMS of its torque over the cycle ({rms0:.6g} N·m "
                                   "without load) exceeds its continuous torque 1 N·m for every load")


def _panda_rising():
    from dlcc_sym.io import config

    case = config.load(EXAMPLES / "panda_on_base.toml")
    w0, w1 = (np.array(w) for w in case.task.waypoints)
    w1[0], w1[2], w1[3] = w0[0] + 0.5, w0[2] + 0.2, 0.5
    return case, dataclasses.replace(case.task, waypoints=(tuple(w0), tuple(w1)))


@pytest.mark.parametrize("include_end", [True, False])
def test_urdf_arm_dwell_holds_what_pinocchio_says(include_end):
    """A Panda on the base whose arm holds its weight: with a dwell before and after, the holding torques at rest
    in the start and end pose are Pinocchio's rnea at zero rates (without load and per kg), and m_load is the RMS
    search from the result's torques and those holds. On the paper's grid q(T) is integrated past the last point."""
    pytest.importorskip("pinocchio")
    from dlcc_sym.reference import pinocchio_spatial

    case, task = _panda_rising()
    n = case.robot.n
    limits = (5.0, 5.0, 5.0, 24.0, 5.0, 4.0, 2.0)  # joint 4 holds ~20 N·m of its own
    robot = dataclasses.replace(case.robot, continuous_torque=(*limits, None, None), dwell=(1.0, 2.0))
    options = Options(counted="arm")
    fine = evaluate(robot, dataclasses.replace(task, grid=41, include_end=True), case.redundancy, options)
    res = fine if include_end else evaluate(robot, task, case.redundancy, options)
    poses = np.stack([res.motion.q[0], fine.motion.q[-1]])  # q(T): the last point of the grid that ends on T
    models = (pinocchio_spatial.build_model(robot), pinocchio_spatial.build_model(robot, 1.0))
    zero = np.zeros_like(poses)
    hold_nl, hold_l = pinocchio_spatial.joint_torques(robot, models, poses, zero, zero)
    cont = res.capacity.path("continuous_torque")
    tol = 1e-9 if include_end else 1e-6
    assert cont.hold_nl[:, :n] == pytest.approx(hold_nl[:, :n], rel=tol, abs=1e-9)
    assert cont.hold_l[:, :n] == pytest.approx(hold_l[:, :n], rel=tol, abs=1e-9)
    tor, t = res.torques, res.motion.t
    loads = [_max_load(t, task.duration, tor.tau_nl[:, j], tor.tau_l[:, j],
                       ((hold_nl[0, j], hold_l[0, j]), (hold_nl[1, j], hold_l[1, j])), (1.0, 2.0), limits[j])
             for j in range(n)]
    assert res.m_load == pytest.approx(min(loads), rel=tol)
    assert cont.binding == int(np.argmin(loads)) and res.capacity.limiting is None


def test_end_pose_on_the_papers_grid():
    """q(T) integrated past the last point of the paper's grid is the last point of a grid that ends on T."""
    case, task = _panda_rising()
    from dlcc_sym.chain.structure import get_model, structure_of

    fine = evaluate(case.robot, dataclasses.replace(task, grid=41, include_end=True), case.redundancy)
    res = evaluate(case.robot, task, case.redundancy)
    model = get_model(structure_of(case.robot, task, case.redundancy))
    q_end = end_pose(model, case.robot, task, res.motion.t, res.motion.q)
    assert np.max(np.abs(q_end - fine.motion.q[-1])) < 1e-7
    assert np.max(np.abs(res.motion.q[-1] - fine.motion.q[-1])) > 1e-4  # the last point is not the end


def test_a_singular_end_pose_is_the_closed_form_stretched_arm(cases):
    """Case 1 ends with its arm stretched out (|E − F| = l1 + l2 = 1 m, a singular J_a, where the joint rates stay
    finite as the task's rate goes to zero): q(T) past the paper's grid (t_m = 1.95 s) is the planar arm's closed
    form there, F the task's end, θ2 = 0 and the stretched arm pointing from F to E (θ0 + θ1 = atan2(E − F)), to
    the evaluator's integration error (a grid that ends on T: −7e-8 rad). An RK4 step from the last point,
    whose last stage reads the zero task rate at T, gave θ2 = 1.8e-3 rad."""
    from dlcc_sym.chain.structure import get_model, structure_of

    case = cases["case1"]
    res = evaluate(case.robot, case.task, case.redundancy)
    assert res.motion.t[-1] < case.task.duration
    model = get_model(structure_of(case.robot, case.task, case.redundancy))
    q_end = end_pose(model, case.robot, case.task, res.motion.t, res.motion.q)
    (x_e, y_e, x_f, y_f) = case.task.waypoints[-1]
    assert math.hypot(x_e - x_f, y_e - y_f) == pytest.approx(sum(link.length for link in case.robot.links))
    assert q_end[:2] == pytest.approx([x_f, y_f], abs=1e-12)
    assert abs(q_end[4]) < 1e-6
    assert q_end[2] + q_end[3] == pytest.approx(math.atan2(y_e - y_f, x_e - x_f), abs=1e-6)


@pytest.mark.parametrize("grid", [40, 400])
def test_the_end_pose_is_the_kernels_to_the_integrators_rounding(cases, grid):
    """q(T), restarted at the next-to-last point, against the pose the kernels' rest after the end is in (the
    evaluator's integration from q(0) over the whole grid and one interval more: `guaranteed_library.end_pose`, equal
    to `Model.advance` to the bit), on both paper cases: on Case 1's stretched arm within a tenth of the kernels' own
    distance from the closed form θ2(T) = 0 (3e-8 to 8e-8 rad), on Case 2 within 1e-10 rad."""
    from dlcc_sym.chain.structure import get_model, structure_of
    from dlcc_sym.pipeline import guaranteed_library
    from dlcc_sym.pipeline.path_limits import _substep

    for case in (cases["case1"], cases["case2"]):
        task = dataclasses.replace(case.task, grid=grid)
        res = evaluate(case.robot, task, case.redundancy)
        model = get_model(structure_of(case.robot, task, case.redundancy))
        given = {"waypoints": task.waypoint_matrix(), "durations": np.array(task.durations)}
        kernels = guaranteed_library.end_pose(_substep(model.structure), model.substeps(grid), res.motion.q[0],
                                              res.motion.t, task.duration, case.robot.parameter_vector(),
                                              [given[k] for k in model.task_symbols()[1]]).ravel()
        q_end = end_pose(model, case.robot, task, res.motion.t, res.motion.q)
        off = np.max(np.abs(q_end - kernels))
        assert off < (0.1 * abs(kernels[4]) if case.name == "case1" else 1e-10)


@pytest.mark.parametrize("outputs", ["all", "loads"])
def test_evaluate_many_counts_it(cases, outputs, compiled_path):
    """evaluate_many of designs with and without continuous torques: each design's load and continuous limit
    those of its own evaluate (the compiled batch and single call)."""
    case = cases["case1"]
    robots = [case.robot, dataclasses.replace(case.robot, continuous_torque=(20.0, 30.0, None, None)),
              dataclasses.replace(case.robot, continuous_torque=(25.0, None, None, None), dwell=(1.0, 0.0))]
    batch = evaluate_many(robots, case.task, case.redundancy, case.options, outputs=outputs)
    for i, robot in enumerate(robots):
        one = evaluate(robot, case.task, case.redundancy, case.options)
        assert batch.m_load[i] == one.m_load and batch.summary(i).m_load == one.m_load
        got, want = batch[i].capacity.path("continuous_torque"), one.capacity.path("continuous_torque")
        assert (got is None) == (want is None)
        if want is not None:
            assert np.array_equal(got.hi, want.hi) and got.binding == want.binding
    assert batch.m_load[1] < batch.m_load[0]


def test_a_joint_trajectory_counts_it_over_its_samples(cases):
    """Along a given joint trajectory (Case 1's own motion) the cycle is the samples' span: the binding motor's RMS
    at m_load, by numpy's trapezoid over the samples and the dwell, is its continuous torque."""
    from dlcc_sym import evaluate_motion
    from dlcc_sym.model.joint_trajectory import from_arrays

    case = cases["case1"]
    path = evaluate(case.robot, case.task, case.redundancy, case.options)
    robot = dataclasses.replace(case.robot, continuous_torque=(15.0, None, None, None), dwell=(0.0, 1.0))
    res = evaluate_motion(robot, from_arrays(robot, path.motion.t, path.motion.q), case.options)
    t = res.motion.t
    tau = res.torques.tau_nl[:, 0] + res.m_load * res.torques.tau_l[:, 0]
    rms = math.sqrt(np.trapezoid(tau * tau, t) / (t[-1] - t[0] + 1.0))
    assert res.capacity.limiting is None and rms == pytest.approx(15.0, rel=1e-9)
