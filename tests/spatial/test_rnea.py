"""The spatial Newton–Euler against Pinocchio (a second implementation) on the vendored TIAGo (torso locked) and
Panda, and on a random 4-joint URDF: joint torques with a planar root, the root wrench with a free-flyer root, the
tool load, the tool's and the mass centres' poses and accelerations, forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest
from pin_models import GRAVITY, arm_functions, arm_q, free_flyer_state, planar_state, random_urdf, reduced_model, rz

from dlcc_sym.spatial.urdf import load_arm, vendored

pin = pytest.importorskip("pinocchio")

TOL = 1e-12  # relative to the largest entry compared
CASES = {
    "tiago": (vendored("tiago_no_hand"), "base_footprint", "arm_tool_link", {"torso_lift_joint": 0.21}, (0, 0, 0)),
    # a locked finger: its mimic twin follows it (Pinocchio gets both values by hand)
    "panda": (vendored("panda"), "panda_link0", "panda_hand_tcp", {"panda_finger_joint1": 0.03}, (0.01, -0.02, 0.05)),
    "random": (None, "base", "tool", {"side_joint": 0.7}, (0.05, 0.0, 0.1)),
}
PIN_EXTRA = {"panda": {"panda_finger_joint2": 0.03}}


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request, tmp_path_factory):
    name = request.param
    path, base, tool, locked, offset = CASES[name]
    if path is None:
        path = random_urdf(tmp_path_factory.mktemp("urdf") / "random.urdf", 4, np.random.default_rng(7))
    arm = load_arm(path, base, tool, locked, tool_offset=offset)
    folded = {**locked, **PIN_EXTRA.get(name, {})}
    planar = reduced_model(pin, path, pin.JointModelPlanar(), arm, folded)
    flyer = reduced_model(pin, path, pin.JointModelFreeFlyer(), arm, folded)
    flyer.inertias[1] = pin.Inertia.Zero()  # the root body (fixed_inertia) is not part of the arm's wrench
    tool_frame = planar.addFrame(pin.Frame("dlcc_tool", planar.njoints - 1, pin.SE3(arm.chain.tool_matrix()),
                                           pin.FrameType.OP_FRAME))
    return dict(name=name, arm=arm, f=arm_functions(arm), planar=planar, flyer=flyer, tool_frame=tool_frame,
                rng=np.random.default_rng(sum(map(ord, name))))


def _joint_state(rng, n):
    return rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-5, 5, n)


def _planar_root(rng):
    base, rate, accel = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-3, 3, 3)
    R, p = rz(base[2]), np.array([base[0], base[1], 0.0])
    root = (R, p, [0, 0, rate[2]], [0, 0, accel[2]], [accel[0], accel[1], 0])
    return planar_state(base, rate, accel), root


def _rel(ours, theirs):
    ours, theirs = np.asarray(ours, dtype=float).ravel(), np.asarray(theirs, dtype=float).ravel()
    return float(np.max(np.abs(ours - theirs)) / max(np.max(np.abs(theirs)), 1e-300))


def test_torques_match_pinocchio_planar_root(case):
    """tau on a root moving in the plane, with gravity: Pinocchio's rnea with a planar root joint."""
    arm, model, rng = case["arm"], case["planar"], case["rng"]
    data = model.createData()
    worst = 0.0
    for _ in range(8):
        q, qd, qdd = _joint_state(rng, arm.n)
        (qb, vb, ab), root = _planar_root(rng)
        tau = case["f"].dynamics(q, qd, qdd, *root, arm.inertia.vector(), GRAVITY, 0.0)[0]
        ref = pin.rnea(model, data, np.concatenate([qb, arm_q(model, arm, q)]), np.concatenate([vb, qd]),
                       np.concatenate([ab, qdd]))
        worst = max(worst, _rel(tau, ref[3:]))
    assert worst < TOL


def test_root_wrench_matches_pinocchio_free_flyer(case):
    """The wrench the root exerts on the arm (force, moment about the root origin, world frame): the free-flyer
    joint's generalized force in the root's local frame, for a root moving in the plane and for a general 3-D
    root motion (a tilting base); the joint torques agree there too."""
    arm, model, rng = case["arm"], case["flyer"], case["rng"]
    data = model.createData()
    worst = 0.0
    for k in range(8):
        q, qd, qdd = _joint_state(rng, arm.n)
        if k % 2:
            R, p = rz(rng.uniform(-3, 3)), np.array([*rng.uniform(-1, 1, 2), 0.0])
            pd, w, dw, a = ([*rng.uniform(-1, 1, 2), 0.0], [0, 0, rng.uniform(-1, 1)], [0, 0, rng.uniform(-3, 3)],
                            [*rng.uniform(-3, 3, 2), 0.0])
        else:
            R, p = pin.Quaternion(*rng.normal(size=4)).normalized().matrix(), rng.uniform(-1, 1, 3)
            pd, w, dw, a = (rng.uniform(-1, 1, 3) for _ in range(4))
        out = case["f"].dynamics(q, qd, qdd, R, p, w, dw, a, arm.inertia.vector(), GRAVITY, 0.0)
        tau, force, moment = (np.asarray(x).ravel() for x in out[:3])
        qf, vf, af = free_flyer_state(pin, R, p, np.asarray(w, float), np.asarray(dw, float), np.asarray(a, float),
                                      np.asarray(pd, float))
        ref = pin.rnea(model, data, np.concatenate([qf, arm_q(model, arm, q)]), np.concatenate([vf, qd]),
                       np.concatenate([af, qdd]))
        worst = max(worst, _rel(np.concatenate([R.T @ force, R.T @ moment]), ref[:6]), _rel(tau, ref[6:]))
    assert worst < TOL


def test_tool_load_is_a_point_mass_at_the_tool_frame(case):
    """rnea(m) − rnea(0): Pinocchio's torques with and without m kg added to the last body at the tool frame."""
    arm, model, rng = case["arm"], case["planar"], case["rng"]
    loaded = model.copy()
    last = loaded.njoints - 1
    loaded.inertias[last] = loaded.inertias[last] + pin.Inertia(2.5, arm.chain.tool_matrix()[:3, 3], np.zeros((3, 3)))
    data, data_loaded = model.createData(), loaded.createData()
    worst = 0.0
    for _ in range(6):
        q, qd, qdd = _joint_state(rng, arm.n)
        (qb, vb, ab), root = _planar_root(rng)
        inputs = (q, qd, qdd, *root, arm.inertia.vector(), GRAVITY)
        ours = np.asarray(case["f"].dynamics(*inputs, 2.5)[0]) - np.asarray(case["f"].dynamics(*inputs, 0.0)[0])
        state = (np.concatenate([qb, arm_q(model, arm, q)]), np.concatenate([vb, qd]), np.concatenate([ab, qdd]))
        ref = pin.rnea(loaded, data_loaded, *state) - pin.rnea(model, data, *state)
        worst = max(worst, _rel(ours, ref[3:]))
    assert worst < TOL


def test_tool_and_mass_centre_motion_match_pinocchio(case):
    """The tool frame's pose and acceleration and every body's mass-centre position and acceleration (world,
    gravity not included): Pinocchio's placements and classical accelerations of the same points."""
    arm, model, rng = case["arm"], case["planar"], case["rng"]
    data = model.createData()
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    q, qd, qdd = _joint_state(rng, arm.n)
    (qb, vb, ab), root = _planar_root(rng)
    out = case["f"].dynamics(q, qd, qdd, *root, arm.inertia.vector(), GRAVITY, 0.0)
    tool_p, tool_R, tool_a, com_p, com_a = (np.asarray(x) for x in out[3:])
    pin.forwardKinematics(model, data, np.concatenate([qb, arm_q(model, arm, q)]), np.concatenate([vb, qd]),
                          np.concatenate([ab, qdd]))
    pin.updateFramePlacements(model, data)
    tool = data.oMf[case["tool_frame"]]
    assert _rel(tool_p, tool.translation) < TOL and _rel(tool_R, tool.rotation) < TOL
    ref_a = pin.getFrameClassicalAcceleration(model, data, case["tool_frame"], world).linear
    assert _rel(tool_a, ref_a) < TOL
    for k in range(arm.n):
        jid = k + 2
        lever = pin.SE3(np.eye(3), model.inertias[jid].lever)
        assert _rel(com_p[:, k], (data.oMi[jid] * lever).translation) < TOL
        ref = pin.getFrameClassicalAcceleration(model, data, jid, lever, world).linear
        assert _rel(com_a[:, k], ref) < TOL


def test_forward_kinematics_matches_pinocchio(case):
    """`forward`: every joint frame's world origin and the tool pose, against forwardKinematics +
    updateFramePlacements, on a moving root's pose."""
    arm, model, rng = case["arm"], case["planar"], case["rng"]
    data = model.createData()
    for _ in range(4):
        q = rng.uniform(-2, 2, arm.n)
        (qb, _, _), (R, p, *_) = _planar_root(rng)
        joints, tool_p, tool_R = (np.asarray(x) for x in case["f"].kinematics(q, R, p))
        pin.forwardKinematics(model, data, np.concatenate([qb, arm_q(model, arm, q)]))
        pin.updateFramePlacements(model, data)
        ref = np.column_stack([data.oMi[k + 2].translation for k in range(arm.n)])
        assert _rel(joints, ref) < TOL
        assert _rel(tool_p, data.oMf[case["tool_frame"]].translation) < TOL
        assert _rel(tool_R, data.oMf[case["tool_frame"]].rotation) < TOL


def test_composite_inertias_match_pinocchio(case):
    """Each body's composite (fixed and locked links merged by the parallel-axis theorem) and the base's fixed part:
    Pinocchio's merged inertias of the reduced model, in the same joint frames."""
    arm, model = case["arm"], case["planar"]
    for k, body in enumerate((arm.fixed_inertia, *arm.inertia.bodies)):
        ref = model.inertias[k + 1]
        assert abs(body.mass - ref.mass) <= 1e-12 * max(ref.mass, 1.0)
        assert np.allclose(body.com, ref.lever, rtol=0, atol=1e-12)
        assert np.allclose(body.matrix(), ref.inertia, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(ref.inertia))))


def test_panda_tool_frame_is_the_tcp_with_the_offset():
    """The tool frame is tool_link's frame moved by tool_offset in that frame: for Panda's TCP, 0.1034 m along
    the flange's z from panda_link8 (the URDF's hand_tcp joint), so the offset adds up along the same axis."""
    plain = load_arm(vendored("panda"), "panda_link0", "panda_link8")
    moved = load_arm(vendored("panda"), "panda_link0", "panda_link8", tool_offset=(0, 0, 0.1034))
    tcp = load_arm(vendored("panda"), "panda_link0", "panda_hand_tcp")
    assert np.allclose(moved.chain.tool_matrix()[:3, 3], tcp.chain.tool_matrix()[:3, 3], atol=1e-12)
    assert np.allclose(plain.chain.tool_matrix()[:3, 3], [0, 0, 0.107], atol=1e-12)
