"""Capacity stage: the load-coefficient intervals, m_load and its limiting point, unrealizable reasons."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import elbow_tool_case_n3, three_link_case

from dlcc_sym import BasePosition, Options, ParameterError, Redundancy, Task, TaskError, evaluate, get_model
from dlcc_sym.limits.limits import AFTER, AT_END, AT_START, BEFORE, ON_JUMP, REST_AFTER, REST_BEFORE
from dlcc_sym.pipeline.capacity import NO_FIT, NOT_FOLLOWED, OK, OVERSPEED, SINGULAR
from dlcc_sym.pipeline.evaluate import structure_of


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_m_load_independent_of_trial_load(cases, name):
    c = cases[name]
    a = evaluate(c.robot, c.task, c.redundancy, Options(trial_load=1.0))
    b = evaluate(c.robot, c.task, c.redundancy, Options(trial_load=13.7))
    assert b.m_load == pytest.approx(a.m_load, rel=1e-12)
    assert np.allclose(a.torques.tau_l, b.torques.tau_l, rtol=1e-12, atol=1e-12)  # per kg: linear in the load


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_limiting_joint_sits_on_its_motor_line(cases, name):
    """With m_load on board, the limiting joint's torque equals T+ or T− at the limiting point (and no joint
    leaves its band anywhere)."""
    c = cases[name]
    res = evaluate(c.robot, c.task, c.redundancy, c.options)
    lim = res.capacity.limiting
    tor = res.torques
    tau = tor.tau_nl + res.m_load * tor.tau_l
    k, j = lim.row, lim.column
    assert min(abs(tau[k, j] - tor.upper[k, j]), abs(tau[k, j] - tor.lower[k, j])) < 1e-9
    arm = slice(0, c.robot.n)
    assert np.all(tau[:, arm] <= tor.upper[:, arm] + 1e-9)
    assert np.all(tau[:, arm] >= tor.lower[:, arm] - 1e-9)
    # and a little more load breaks it
    tau_more = tor.tau_nl + 1.001 * res.m_load * tor.tau_l
    assert np.any((tau_more[:, arm] > tor.upper[:, arm]) | (tau_more[:, arm] < tor.lower[:, arm]))


def test_weak_wheel_motors_can_decide_the_load(cases):
    """Counted wheels matter once their motors are weak: a wheel then limits, below the arm-only value, and the
    limiting wheel's torque sits on its motor line."""
    from dlcc_sym import Motor

    c = cases["case2"]
    weak = dataclasses.replace(c.robot, wheel_motors=(Motor(12.0, 25.0), Motor(12.0, 25.0)))
    arm = evaluate(weak, c.task, c.redundancy, Options(counted="arm"))
    both = evaluate(weak, c.task, c.redundancy, Options(counted="arm+wheels"))
    lim = both.capacity.limiting
    assert lim.joint_name.startswith("wheel")
    assert both.m_load < arm.m_load
    tau = both.torques.tau_nl[lim.row, lim.column] + both.m_load * both.torques.tau_l[lim.row, lim.column]
    edge = min(abs(tau - both.torques.upper[lim.row, lim.column]), abs(tau - both.torques.lower[lim.row, lim.column]))
    assert edge < 1e-9


@pytest.mark.parametrize("make", [three_link_case, elbow_tool_case_n3])
def test_three_link_arm_runs(make):
    robot, task, red = make()
    res = evaluate(robot, task, red, Options())
    assert res.motion.q.shape == (task.grid, 6)
    assert np.all(np.isfinite(res.torques.tau_nl))
    assert 0 < res.m_load < np.inf
    assert res.capacity.status == "ok"


def _case1(cases, **task_changes):
    c = cases["case1"]
    return c.robot, dataclasses.replace(c.task, **task_changes), c.redundancy


def test_overspeed_is_unrealizable_not_nan(cases):
    robot, task, red = _case1(cases, durations=(0.4,))
    res = evaluate(robot, task, red)
    assert res.m_load == 0.0
    assert "no-load speed" in res.capacity.status
    assert np.any(res.capacity.code == OVERSPEED)
    assert not np.any(np.isnan(res.capacity.allowable))


def test_singular_point_is_reported(cases):
    """Case 1 ends with the arm exactly straight: with the end point on the grid, J_a is singular there."""
    robot, task, red = _case1(cases, include_end=True)
    res = evaluate(robot, task, red)
    assert res.capacity.code[-1, 0] == SINGULAR
    assert res.m_load == 0.0
    assert "singular" in res.capacity.status
    assert res.motion.det_ratio[-1] < res.options.singular_tol


def test_unreachable_path_is_reported(cases):
    """F ends 1.2 m from the tip while the arm reaches 1.0 m: the path leaves the workspace midway."""
    robot, task, red = _case1(cases, waypoints=((0.5, 0.0, 0.0, 0.0), (1.5, 0.75, 0.3, 0.75)))
    res = evaluate(robot, task, red)
    assert res.m_load == 0.0
    codes = res.capacity.code[:, 0]
    assert codes[0] == OK and codes[-1] in (SINGULAR, NOT_FOLLOWED)
    assert not np.isnan(res.m_load)


def test_no_fit_is_reported(cases):
    """Heavy links: the arm cannot even move itself along the path, whatever the load."""
    from dlcc_sym import Link, Robot

    c = cases["case2"]
    heavy = Robot(links=(Link.uniform(0.5, 60.0), Link.uniform(0.5, 60.0)), base=c.robot.base,
                  arm_motors=c.robot.arm_motors, wheel_motors=c.robot.wheel_motors)
    res = evaluate(heavy, c.task, c.redundancy)
    assert res.m_load == 0.0
    assert np.any(res.capacity.code == NO_FIT)
    assert "cannot follow" in res.capacity.status


def test_unreachable_start_is_a_clear_error(cases):
    robot, task, red = _case1(cases, waypoints=((2.5, 0.0, 0.0, 0.0), (1.5, 0.75, 0.5, 0.75)))
    with pytest.raises(TaskError, match="unreachable.*misses"):
        evaluate(robot, task, red)


def test_inconsistent_q0_is_a_clear_error(cases):
    robot, task, red = _case1(cases, q0=(0.0, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(TaskError, match="inconsistent"):
        evaluate(robot, task, red)


def test_singular_start_is_a_clear_error(cases):
    robot, task, red = _case1(cases, waypoints=((1.0, 0.0, 0.0, 0.0), (1.5, 0.75, 0.5, 0.75)))
    with pytest.raises(TaskError, match="singular"):
        evaluate(robot, task, red)


def test_redundancy_of_wrong_size(cases):
    robot, task, _ = _case1(cases)
    from dlcc_sym import JointAngles

    with pytest.raises(ParameterError, match="needs exactly 2"):
        evaluate(robot, task, Redundancy(BasePosition(), JointAngles((2,))))


def test_waypoints_of_wrong_length(cases):
    robot, task, red = _case1(cases, waypoints=((0.5, 0.0, 0.0), (1.5, 0.75, 0.5)))
    with pytest.raises(ParameterError, match="needs 4 values"):
        evaluate(robot, task, red)


BAD_PARAMETERS = [
    (lambda r, L, B, M: L(-0.5, 5, 0.25, 0.1), "links[0].length must be positive"),
    (lambda r, L, B, M: L(0.5, -5, 0.25, 0.1), "links[0].mass must be non-negative"),
    (lambda r, L, B, M: L(0.5, 5, 0.7, 0.1), "links[0].com = 0.7 m lies beyond the link"),
    (lambda r, L, B, M: L(0.5, 5, 0.25, float("nan")), "links[0].inertia must be finite"),
    (lambda r, L, B, M: B(0.0, 50, 2, 0.1, 0.25), "base.l0 must be positive"),
    (lambda r, L, B, M: B(0.4, 50, 2, 0.1, -1), "base.half_track must be positive"),
    (lambda r, L, B, M: M(0.0, 3.5), "stall_torque must be positive"),
    (lambda r, L, B, M: M(63.22, float("inf")), "no_load_speed must be finite"),
    (lambda r, L, B, M: M("63", 3.5), "stall_torque must be a number"),
]


@pytest.mark.parametrize(("make", "message"), BAD_PARAMETERS)
def test_invalid_parameters_name_the_parameter(robot, make, message):
    from dlcc_sym import Base, Link, Motor, Robot

    def build():
        part = make(robot, Link, Base, Motor)
        if isinstance(part, Link):
            return Robot((part, robot.links[1]), robot.base, robot.arm_motors, robot.wheel_motors)
        if isinstance(part, Base):
            return Robot(robot.links, part, robot.arm_motors, robot.wheel_motors)
        return Robot(robot.links, robot.base, (part, robot.arm_motors[1]), robot.wheel_motors)

    with pytest.raises(ParameterError, match=message.replace("[", r"\[").replace("]", r"\]")):
        build()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"durations": (0.0,)}, "durations"),
        ({"durations": (1.0, 1.0)}, "one per segment"),
        ({"grid": 0}, "grid"),
        ({"time_law": "sigmoid"}, "time_law 'sigmoid' is unknown"),
        ({"waypoints": ((0.5, 0.0, 0.0, 0.0),)}, "at least two"),
        ({"waypoints": ((0.5, float("nan"), 0.0, 0.0), (1, 1, 1, 1))}, "finite"),
        ({"elbow": 0}, "elbow"),
    ],
)
def test_invalid_task(cases, changes, message):
    with pytest.raises(ParameterError, match=message):
        dataclasses.replace(cases["case1"].task, **changes)


def test_invalid_options(cases):
    for bad in ("legs", "arm+arm", "arm+", ""):
        with pytest.raises(ParameterError, match="counted"):
            Options(counted=bad)
    c = cases["case1"]  # no support polygon: tip-over and traction cannot be counted
    for needs in ("arm+tipover", "arm+traction"):
        with pytest.raises(ParameterError, match="counted"):
            evaluate(c.robot, c.task, c.redundancy, Options(counted=needs))
    with pytest.raises(ParameterError, match="trial_load"):
        Options(trial_load=0)


def test_linear_time_law_gives_no_load_torque(cases):
    """NOTES.md: at constant speed on a straight line the tip does not accelerate, so tau_l = 0."""
    c = cases["case1"]
    res = evaluate(c.robot, dataclasses.replace(c.task, time_law="linear"), c.redundancy)
    assert np.max(np.abs(res.torques.tau_l[:, : c.robot.n])) < 1e-9 * max(1, np.abs(res.torques.tau_nl).max())
    assert res.m_load == np.inf
    assert res.capacity.status.startswith("unbounded")


def test_task_grid_is_the_papers_and_ends_on_the_models_t():
    """The default grid is the paper's A-7, t_k = (k − 1)·T/m, which leaves out t = T; with include_end the last
    point is T to the bit as the model adds the durations (else it would fall past the last segment)."""
    t = Task(waypoints=((0, 0, 0, 0), (1, 1, 1, 1), (2, 0, 0, 0)), durations=(0.1, 0.2), grid=30)
    np.testing.assert_array_equal(t.times(), np.arange(30) * (t.duration / 30))
    assert t.times()[-1] < t.duration
    end = dataclasses.replace(t, include_end=True).times()
    assert end[0] == 0.0 and end[-1] == t.duration == 0.1 + 0.2


def test_zero_acceleration_point_is_unbounded_not_huge(cases):
    """At mid-path the cubic law's acceleration is exactly zero and the arm joints feel rounding noise only."""
    c = cases["case2"]
    res = evaluate(c.robot, c.task, c.redundancy)
    mid = int(np.argmin(np.abs(res.motion.t - 1.0)))
    finite = res.capacity.allowable[np.isfinite(res.capacity.allowable)]
    assert finite.max() < 1e9
    assert np.isinf(res.capacity.allowable[mid, : c.robot.n]).all()


def test_points_and_joints_count_from_one_everywhere(cases):
    """Limiting, unrealizable, the status text and results.json all count joints and grid points from 1 (the API
    gave joint=1, k=39 for joint 2 at k = 40 while the CLI and JSON counted from 1)."""
    from dlcc_sym.io.report import result_dict

    c = cases["case1"]
    res = evaluate(c.robot, c.task, c.redundancy, c.options)
    lim = res.capacity.limiting
    assert lim.joint_name == c.robot.joint_names()[lim.joint - 1]
    assert lim.t == res.motion.t[lim.k - 1]
    assert res.capacity.allowable[lim.row, lim.column] == res.capacity.allowable[:, res.capacity.counted].min()
    assert result_dict(res)["limiting"]["k"] == lim.k
    # an unrealizable path: the first unrealizable point in the list, the status text and the JSON agree
    fast = evaluate(c.robot, dataclasses.replace(c.task, durations=(0.3,)), c.redundancy, c.options)
    k, joint, reason = fast.capacity.unrealizable[0]
    assert f"first at k={k}, {joint})" in fast.capacity.status
    assert fast.capacity.code[k - 1, c.robot.joint_names().index(joint)] != 0
    assert result_dict(fast)["unrealizable"][0]["k"] == k


# ---------------------------------------------------------------------------------------------- acceleration jumps
def _grid_outputs(case, task, t):
    """The whole-trajectory outputs (the kernels: compiled, or on the VM with the same bits) and the numpy
    pipeline's on an arbitrary grid t, by point."""
    from dlcc_sym.chain.structure import get_model, structure_of
    from dlcc_sym.compiled.backend import trajectory_function
    from dlcc_sym.pipeline.start_pose import start_configuration
    from dlcc_sym.reference import numpy_pipeline

    structure = structure_of(case.robot, task, case.redundancy)
    model = get_model(structure)
    p = case.robot.parameter_vector()
    stall, no_load = case.robot.motor_vectors()
    args = dict(q0=start_configuration(model, p, task), t=np.asarray(t, dtype=float)[None, :], p=p,
                waypoints=task.waypoint_matrix(), durations=np.array(task.durations), trial_load=1.0, stall=stall,
                no_load=no_load)
    out = trajectory_function(model, len(t))(**args)
    ref = numpy_pipeline.trajectory(structure, **args)
    return ({k: np.asarray(v, dtype=float).T for k, v in out.items()},
            {k: np.asarray(v, dtype=float).T for k, v in ref.items()})


def _check_both_sides(case, task, k, eps=1e-9):
    """At grid point k (on a jump) the limits must be the intersection of those just before and just after it:
    points t_k ∓ eps, where each side is the only one there (an independent evaluation, no jump logic involved)."""
    t = task.times()
    at, at_np = _grid_outputs(case, task, t[:k + 1])
    left, _ = _grid_outputs(case, task, np.r_[t[:k], t[k] - eps])
    right, _ = _grid_outputs(case, task, np.r_[t[:k], t[k] + eps])
    assert at["jump"][k, 0] == ON_JUMP and at["jump"][1:k].sum() == 0 and at["jump"][0, 0] == AT_START
    assert left["jump"][k, 0] == 0 and right["jump"][k, 0] == 0
    bad = (left["code"][k] != OK) | (right["code"][k] != OK)
    assert np.array_equal(at["code"][k] != OK, bad)
    hi = np.minimum(left["c_hi"][k], right["c_hi"][k])
    assert np.allclose(at["c_hi"][k][~bad], hi[~bad], rtol=1e-6)
    # the independent numpy pipeline flags the same point and intersects the same way
    assert at_np["jump"][k, 0] == ON_JUMP
    assert np.array_equal(at_np["code"][k], at["code"][k])
    felt = np.isfinite(at["c_hi"][k])  # (numpy has no threshold for a rounding-level load torque)
    assert np.allclose(at_np["c_hi"][k][felt], at["c_hi"][k][felt], rtol=1e-9)
    decided = felt | (at["code"][k] != OK)
    assert np.array_equal(at_np["side"][k][decided], at["side"][k][decided])
    return at, left, right


def test_trapezoid_knee_checks_both_sides(cases):
    """Case 2's constraints, trapezoid law, T = 1.5 s, 15 points. At the knee t = 0.5 s the end
    of the accelerating phase (full acceleration at full speed) admits no load; only the cruise side was checked
    (3.974 kg, "ok"). Now both sides: the knee is unrealizable, decided by the side before it."""
    c = cases["case2"]
    task = dataclasses.replace(c.task, time_law="trapezoid", durations=(1.5,), grid=15)
    at, left, right = _check_both_sides(c, task, 5)
    assert left["code"][5, 0] == NO_FIT and right["code"][5, 0] == OK  # the two sides really differ
    assert at["side"][5, 0] == BEFORE
    res = evaluate(c.robot, task, c.redundancy, c.options)
    assert np.flatnonzero(res.capacity.jump).tolist() == [5, 10]  # the knees t = 0.5 and 1.0, not t = 0
    assert res.m_load == 0 and not res.capacity.realizable
    assert res.capacity.limiting.side == "before" and res.capacity.limiting.t == pytest.approx(0.5)
    assert "before an acceleration jump" in res.capacity.status
    # the fine grid's own verdict: unrealizable just before the knee
    fine = evaluate(c.robot, dataclasses.replace(task, grid=150), c.redundancy, c.options)
    assert fine.m_load == 0


def test_interior_waypoint_checks_both_sides(cases):
    """Two segments under the cubic law: at the waypoint the acceleration jumps from braking to starting. The
    first segment is the shorter, so its braking is the harder and the side before the waypoint binds."""
    c = cases["case2"]
    w0, w1 = np.array(c.task.waypoints[0]), np.array(c.task.waypoints[1])
    mid = (w0 + w1) / 2 + np.r_[0.1, -0.1, 0.0, 0.0]
    task = dataclasses.replace(c.task, waypoints=(tuple(w0), tuple(mid), tuple(w1)), durations=(0.8, 1.6), grid=24)
    at, left, right = _check_both_sides(c, task, 8)
    arm = slice(0, 2)
    assert np.all(left["c_hi"][8, arm] < 0.9 * right["c_hi"][8, arm])  # the side before binds both arm joints
    assert np.all(at["side"][8, arm] == BEFORE)
    res = evaluate(c.robot, task, c.redundancy, c.options)
    assert np.flatnonzero(res.capacity.jump).tolist() == [8]
    assert np.allclose(res.capacity.allowable[8, arm], left["c_hi"][8, arm], rtol=1e-6)


def test_linear_corner_checks_both_sides(cases):
    """Under the linear law the velocity jumps at an interior waypoint: a fast first segment (joint 2 beyond its
    no-load speed) then a slow one. The corner point belongs to the slow segment; its fast side must count too."""
    c = cases["case2"]
    w0 = np.array(c.task.waypoints[0])
    w1 = w0 + np.r_[0.05, 0.02, 0.0, -1.0]  # beta falls by 1 rad in 0.25 s: theta2 at 4 rad/s > 3.5
    w2 = w1 + np.r_[0.05, 0.02, 0.0, 0.0]
    task = dataclasses.replace(c.task, waypoints=(tuple(w0), tuple(w1), tuple(w2)), durations=(0.25, 1.0),
                               time_law="linear", grid=25)
    at, left, right = _check_both_sides(c, task, 5)
    assert left["code"][5, 1] == OVERSPEED and right["code"][5, 1] == OK
    assert at["code"][5, 1] == OVERSPEED and at["side"][5, 1] == BEFORE




def test_a_path_ending_at_a_singular_pose_is_cut_off_by_the_grid(cases):
    """docs/method.md, "A path that ends at a singular pose": Case 1 ends with the arm straight, so J_a's measure
    falls linearly to 0 at T and the paper's grid, which stops at T − T/m, meets the cut-off singular_tol once m is
    large enough: m_load is then 0 with the reason and the point, not a number. The page's 54.662 kg at m = 1000 is
    a regression pin."""
    c = cases["case1"]
    (x_e, y_e, x_f, y_f) = c.task.waypoints[-1]
    assert np.hypot(x_e - x_f, y_e - y_f) == pytest.approx(sum(link.length for link in c.robot.links))  # straight
    fine, finer = (evaluate(c.robot, dataclasses.replace(c.task, grid=m), c.redundancy, c.options)
                   for m in (1000, 2000))
    assert fine.m_load == pytest.approx(54.662, abs=5e-4)
    last = fine.motion.det_ratio[-1], finer.motion.det_ratio[-1]
    assert last[1] == pytest.approx(last[0] / 2, rel=1e-3)  # linear in the distance T − t to the end
    assert last[1] < c.options.singular_tol < last[0]
    assert finer.m_load == 0 and {k for k, _, _ in finer.capacity.unrealizable} == {2000}
    assert "singular" in finer.capacity.status and "k=2000" in finer.capacity.status


def _footprint():
    from pathlib import Path

    from dlcc_sym.io import config

    return config.load(Path(__file__).resolve().parents[2] / "examples" / "footprint.toml")


def _synthetic(fn, m, rng, *, codes, counted):
    """Outputs of the footprint structure's kernel filled with chosen values: every reason code, a singular point,
    a non-finite torque, the path leaving the task, points on a jump with either side deciding."""
    k = fn.kernels
    outs = fn.new_outputs(m)
    o = dict(zip(k.outputs, outs, strict=True))
    for v in outs:
        v[:] = rng.uniform(-1, 1, v.shape)
    nc = k.nc
    o["det_ratio"][:] = rng.uniform(0.01, 1, m)
    o["residual"][:] = 1e-9
    o["code"][:] = codes(rng, (nc, m))
    o["c_lo"][:] = rng.uniform(-2, 0.5, (nc, m))
    o["c_hi"][:] = rng.uniform(0.5, 30, (nc, m))
    o["jump"][:] = 0.0
    o["side"][:] = 0.0  # the kernels' side off the points with a second side
    return o, outs


def _python(o, model, counted, trial_load, t, singular_tol=1e-4, residual_tol=1e-6):
    from dlcc_sym.pipeline.capacity import capacity, point_flags

    a = {key: v.T for key, v in o.items()}
    finite = np.all(np.isfinite(np.hstack([a["q"], a["qdot"], a["qddot"], a["tau_nl"], a["tau_l"]])), axis=1)
    motion = point_flags(a["det_ratio"].ravel(), a["residual"].ravel(), finite, singular_tol=singular_tol,
                         residual_tol=residual_tol)
    cap = capacity(a["c_lo"], a["c_hi"], a["code"].astype(int), motion, counted, trial_load, t, a["tip"],
                   list(model.limits.columns), model.limits.kinds, jump=a["jump"].ravel(), side=a["side"])
    return cap, motion


def _same_answer(fn, o, outs, model, counted, trial_load=1.7, others=()):
    """The C reduction (`dlcc_reduce`) against `capacity.capacity`; and the reduction in lanes (`dlcc_reduce_lanes`,
    what `evaluate_many`'s lane pass runs) on these outputs beside `others` (outputs of the same m) in the other
    lanes, each lane against `dlcc_reduce` of its own outputs."""
    from dlcc_sym.pipeline.capacity import SIDES

    m = outs[0].shape[1]
    t = np.arange(m) * 0.01
    py, motion_py = _python(o, model, counted, trial_load, t)
    c, motion_c = fn.reduce(outs, counted, 1e-4, 1e-6, trial_load)
    assert np.array_equal(motion_c, motion_py)
    assert (c.m_load, c.c_max, c.c_min) == (py.m_load, py.c_max, py.c_min)
    assert c.n_unrealizable == len(py.unrealizable)
    if py.limiting is None:
        assert c.k == -1 or np.isinf(c.c_max)
    else:
        assert (c.k + 1, c.joint + 1, SIDES[c.side]) == (py.limiting.k, py.limiting.joint, py.limiting.side)
    width = fn._lib.dlcc_lane_width()
    if width:
        designs = ([outs, *others] + [outs] * width)[:width]
        loads = [trial_load, 0.9, 2.3, 1.1, 0.7, 1.3, 3.1, 0.4][:width]
        caps, motion = _lanes_reduce(fn, designs, counted, loads)
        for lane, (got, design) in enumerate(zip(caps, designs, strict=True)):
            want, want_motion = fn.reduce(design, counted, 1e-4, 1e-6, loads[lane])
            assert bytes(got) == bytes(want), lane  # every field, to the bit
            assert np.array_equal(motion[lane], want_motion), lane
    return py


def _lanes_reduce(fn, designs, counted, trial_loads, singular_tol=1e-4, residual_tol=1e-6):
    """`dlcc_reduce_lanes` on dlcc_lane_width() designs' outputs at once: their capacities and (width, m) motion
    codes."""
    import ctypes

    from dlcc_sym.compiled.runtime import CapacityStruct, _counted_vector

    f = fn._lib.dlcc_reduce_lanes
    vp = ctypes.c_void_p
    f.argtypes = [ctypes.c_longlong, vp, vp, ctypes.c_double, ctypes.c_double, vp, vp, vp]
    m = designs[0][0].shape[1]
    ptrs = (vp * sum(len(d) for d in designs))(*[o.ctypes.data for d in designs for o in d])
    caps = (CapacityStruct * len(designs))()
    motion = np.empty((len(designs), m), dtype=np.int64)
    loads = np.array(trial_loads, dtype=float)
    mask = _counted_vector(counted, fn.kernels.nc)
    assert f(m, ptrs, mask.ctypes.data, singular_tol, residual_tol, loads.ctypes.data, ctypes.addressof(caps),
             motion.ctypes.data) == 0
    return caps, motion


def test_c_reduction_equals_capacity_on_every_reason_code():
    from dlcc_sym.compiled.runtime import compiled
    from dlcc_sym.pipeline.capacity import NO_FIT, OK, REASONS

    case = _footprint()
    model = get_model(structure_of(case.robot, case.task, case.redundancy))
    fn = compiled(model.structure)
    nc, nj = fn.kernels.nc, case.robot.n + 2
    assert nc > nj  # tip-over edges and traction columns beyond the motors
    rng = np.random.default_rng(12)
    m = 60

    def mixed(rng, shape):  # mostly OK, every reason somewhere
        c = np.where(rng.uniform(size=shape) < 0.7, OK, rng.choice(sorted(REASONS), size=shape))
        return c.astype(float)

    seen_reasons: set[str] = set()
    seen_sides: set[str | None] = set()
    earlier: list = []  # the trials before, in the other lanes
    for trial in range(40):
        counted = rng.uniform(size=nc) < 0.6
        counted[nj + rng.integers(0, nc - nj)] = True  # always a column beyond the motors
        o, outs = _synthetic(fn, m, rng, codes=mixed, counted=counted)
        o["det_ratio"][0, rng.integers(0, m)] = 1e-6  # a singular point
        if trial % 3 == 0:
            o["tau_l"][rng.integers(0, nj), rng.integers(0, m)] = np.nan  # a non-finite point
        if trial % 4 == 0:
            o["residual"][0, rng.integers(m // 2, m)] = 1e-3  # leaves the task: sticky from there
        jumps = rng.choice(np.arange(1, m - 1), 6, replace=False)
        o["jump"][0, jumps] = ON_JUMP
        o["side"][:, jumps] = rng.choice([BEFORE, AFTER], (nc, 6))
        o["jump"][0, [0, -1]] = AT_START, AT_END  # the rests at the ends, deciding some columns
        o["side"][:, 0] = rng.choice([0, REST_BEFORE], nc)
        o["side"][:, -1] = rng.choice([0, REST_AFTER], nc)
        if trial % 2 == 0:  # the first unrealizable point on a jump, decided by either side in turn
            k = jumps[0]
            o["code"][:, :k] = OK
            o["code"][:, k] = NO_FIT
            o["det_ratio"][0, : k + 1] = 0.5
            o["residual"][0, : k + 1] = 1e-9
            o["tau_l"][:, : k + 1] = 0.5
            o["side"][:, k] = BEFORE if trial % 4 == 0 else AFTER
        py = _same_answer(fn, o, outs, model, counted, others=earlier[-7:])
        earlier.append(outs)
        seen_reasons |= {r for _, _, r in py.unrealizable}
        if py.limiting is not None:
            seen_sides.add(py.limiting.side)
    assert seen_reasons == set(REASONS.values()) - {REASONS[OK]}
    assert seen_sides >= {None, "before", "after"}


def test_c_reduction_equals_capacity_in_the_corner_cases():
    from dlcc_sym.compiled.runtime import compiled
    from dlcc_sym.limits.limits import reason_code
    from dlcc_sym.pipeline.capacity import NO_FIT, OK

    TIPOVER = reason_code("TIPOVER")

    case = _footprint()
    model = get_model(structure_of(case.robot, case.task, case.redundancy))
    fn = compiled(model.structure)
    nc = fn.kernels.nc
    rng = np.random.default_rng(5)
    every = np.ones(nc, bool)
    others = [_synthetic(fn, 20, rng, codes=lambda r, s: np.where(r.uniform(size=s) < 0.8, OK, NO_FIT),
                         counted=every)[1] for _ in range(7)]

    # every counted point unrealizable: m_load 0, the limit at the first point
    o, outs = _synthetic(fn, 20, rng, codes=lambda r, s: np.where(r.uniform(size=s) < 0.5, NO_FIT, TIPOVER),
                         counted=every)
    py = _same_answer(fn, o, outs, model, every, others=others)
    assert py.m_load == 0.0 and len(py.unrealizable) == 20 * nc

    # only uncounted columns bad; no column counted at all
    o, outs = _synthetic(fn, 20, rng, codes=lambda r, s: np.full(s, OK), counted=every)
    py = _same_answer(fn, o, outs, model, np.zeros(nc, bool), others=others)
    assert py.limiting is None and np.isinf(py.m_load)

    # a lower bound above the upper one: unrealizable by c_min > c_max
    o["c_lo"][0, 3] = 1e3
    py = _same_answer(fn, o, outs, model, every, others=others)
    assert py.c_min > py.c_max and py.m_load == 0.0

    # nothing feels the load (every c_hi inf): unbounded, no limiting point
    o["c_lo"][:] = -1.0
    o["c_hi"][:] = np.inf
    py = _same_answer(fn, o, outs, model, every, others=others)
    assert np.isinf(py.m_load) and py.limiting is None
