"""A URDF arm through the whole pipeline, against independent derivations.

* Pinocchio (a second implementation of rigid-body dynamics) on the whole robot (`reference.pinocchio_spatial`):
  the Panda of examples/panda_on_base.toml on a free-flyer root at the base's ground frame under G, with the base's
  own mass, the arm appended at the mount. Its rnea, given the motion dlcc resolved, is the wrench the ground must
  supply and the arm's joint torques; from that wrench follow the wheels' forces (statics of the axle) and the ZMP.
  dlcc's torques, wheel torques, no-slip force, load torques and ZMP must agree.
* The planar model as a special case: the paper's planar arm written as a URDF (vertical joint axes, in a horizontal
  plane at the mount height) gives the paper preset's numbers, with and without tip-over.
* The generated C against the symbolic Function for a spatial structure.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym.errors import ParameterError
from dlcc_sym.io import config, presets
from dlcc_sym.pipeline.evaluate import evaluate, hold
from dlcc_sym.reference import pinocchio_spatial
from dlcc_sym.spatial.urdf import load_arm

pin = pytest.importorskip("pinocchio")

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def panda():
    """The Panda example run on its compiled library (the one spatial arm whose C the suite compiles: the test of
    the generated C against the symbolic functions reads it)."""
    case = config.load(EXAMPLES / "panda_on_base.toml")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DLCC_COMPILE", "wait")
        mp.delenv("DLCC_BACKEND", raising=False)
        return case, config.run(case)


def _whole_robot(robot, load: float = 0.0):
    return pinocchio_spatial.build_model(robot, load)


def _state(robot, q, qd, qdd):
    return pinocchio_spatial.state(robot, q, qd, qdd)


def _reference(robot, model, q, qd, qdd):
    """(arm torques, wheel torques (right, left), no-slip force, ZMP (world)) from the ground wrench."""
    return pinocchio_spatial.point(robot, model, model.createData(), q, qd, qdd)


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def test_torques_wheels_and_zmp_match_pinocchio_on_the_whole_robot(panda):
    case, res = panda
    robot, n = case.robot, case.robot.n
    assert n == 7 and case.robot.gravity > 0
    model = _whole_robot(robot)
    mot, tq = res.motion, res.torques
    worst = {"arm": 0.0, "wheels": 0.0, "lateral": 0.0, "zmp": 0.0}
    for k in range(0, case.task.grid, 7):
        arm, wheels, lateral, zmp = _reference(robot, model, mot.q[k], mot.qdot[k], mot.qddot[k])
        worst["arm"] = max(worst["arm"], _rel(tq.tau_nl[k, :n], arm))
        worst["wheels"] = max(worst["wheels"], _rel(tq.tau_nl[k, n:], wheels))
        worst["lateral"] = max(worst["lateral"], abs(tq.lateral_nl[k] - lateral) / max(abs(lateral), 1.0))
        worst["zmp"] = max(worst["zmp"], float(np.max(np.abs(res.balance.zmp_nl[k] - zmp))))
    assert max(worst.values()) < 1e-10, worst
    assert np.max(np.abs(tq.tau_nl[:, :n])) > 1.0  # gravity loads the arm: the comparison is not of zeros


def test_load_torques_and_zmp_match_pinocchio_with_the_load_on_board(panda):
    case, res = panda
    robot, load = case.robot, 2.5
    bare, loaded = _whole_robot(robot), _whole_robot(robot, load)
    mot, tq = res.motion, res.torques
    for k in (0, 13, 31):
        args = (mot.q[k], mot.qdot[k], mot.qddot[k])
        arm0, wheels0, _, _ = _reference(robot, bare, *args)
        arm1, wheels1, _, zmp1 = _reference(robot, loaded, *args)
        assert _rel(tq.tau_l[k], np.concatenate([arm1 - arm0, wheels1 - wheels0]) / load) < 1e-10
        assert np.max(np.abs(res.balance.zmp(load)[k] - zmp1)) < 1e-10


def test_static_capacity_is_the_gravity_statics_at_rest(panda):
    """Held at a pose of the path (`hold`: both waypoints the same, zero speed and acceleration), each arm joint's
    allowable load is the statics of its gravity torques (Pinocchio's computeGeneralizedGravity without load, g0, and
    per kg at the tool, g1): g0 + C·g1 reaches the stall torque on the side g1 pushes to, C = (T_s − sign(g1)·g0) /
    |g1|."""
    case, moving = panda
    robot, n = case.robot, case.robot.n
    res = hold(robot, moving.motion.q[20], case.redundancy, case.options, grid=3)  # `hold`: held still at q
    np.testing.assert_array_equal(res.motion.q, np.broadcast_to(moving.motion.q[20], res.motion.q.shape))
    assert np.all(res.motion.qdot == 0) and np.all(res.motion.qddot == 0)
    bare, loaded = _whole_robot(robot), _whole_robot(robot, 1.0)
    qp, *_ = _state(robot, res.motion.q[0], res.motion.qdot[0], res.motion.qddot[0])
    g0 = pin.computeGeneralizedGravity(bare, bare.createData(), qp)[6:]
    g1 = pin.computeGeneralizedGravity(loaded, loaded.createData(), qp)[6:] - g0
    stall = np.array([m.stall_torque for m in robot.arm_motors])
    felt = np.abs(g1) > 1e-9  # the joints whose axis is vertical (1, 3, 5, 7 here) carry no gravity torque
    assert 2 <= felt.sum() < n
    expected = (stall[felt] - np.sign(g1[felt]) * g0[felt]) / np.abs(g1[felt])
    for k in range(3):
        allowable = res.capacity.allowable[k, :n]
        assert _rel(allowable[felt], expected) < 1e-9
        assert np.all(np.isinf(allowable[~felt]))  # no load torque: that joint bounds nothing


def _paper_urdf(robot, path: Path) -> Path:
    """The paper's planar arm as a URDF: vertical joint axes, links along x, each link's centroidal inertia about
    z as given (about x and y the same value: the arm never tilts, so those do not enter)."""
    parts = ['<robot name="paper">', '<link name="mount"/>']
    parent, x0 = "mount", 0.0
    for i, link in enumerate(robot.links):
        parts.append(f'<joint name="joint{i + 1}" type="revolute"><parent link="{parent}"/>'
                     f'<child link="link{i + 1}"/><origin xyz="{x0!r} 0 0"/><axis xyz="0 0 1"/>'
                     '<limit effort="1" velocity="1" lower="-10" upper="10"/></joint>')
        parts.append(f'<link name="link{i + 1}"><inertial><origin xyz="{link.com!r} 0 0"/>'
                     f'<mass value="{link.mass!r}"/><inertia ixx="{link.inertia!r}" ixy="0" ixz="0" '
                     f'iyy="{link.inertia!r}" iyz="0" izz="{link.inertia!r}"/></inertial></link>')
        parent, x0 = f"link{i + 1}", link.length
    parts += [f'<joint name="tool_joint" type="fixed"><parent link="{parent}"/><child link="tool"/>'
              f'<origin xyz="{x0!r} 0 0"/></joint>', '<link name="tool"/>', "</robot>"]
    path.write_text("\n".join(parts))
    return path


@pytest.mark.parametrize("name", ["case1", "case1_tipover"])
def test_the_paper_arm_as_a_urdf_gives_the_paper_preset(name, tmp_path):
    """A spatial arm whose joints are vertical and whose tool moves in a horizontal plane (tool_axes x, y) is the
    planar model: the same motion, torques and load, and with a support the same tip-over load (the links' mass
    centres at the mount height h_arm)."""
    case = {c.name: c for c in presets.paper_cases() + presets.tipover_cases()}[name]
    robot = case.robot
    arm = load_arm(_paper_urdf(robot, tmp_path / "paper.urdf"), "mount", "tool")
    height = robot.support.h_arm if robot.support is not None else 0.3
    mount = np.eye(4)
    mount[:3, 3] = [robot.base.l0, 0.0, height]
    support = None if robot.support is None else dataclasses.replace(robot.support, h_arm=0.0)  # the URDF's heights
    spatial = dataclasses.replace(robot, links=(), urdf=arm, mount=tuple(map(tuple, mount)), tool_axes=(0, 1),
                                  support=support)
    a = evaluate(robot, case.task, case.redundancy, case.options)
    b = evaluate(spatial, case.task, case.redundancy, case.options)
    assert np.max(np.abs(a.motion.q - b.motion.q)) < 1e-12
    assert _rel(b.torques.tau_nl, a.torques.tau_nl) < 1e-12
    assert _rel(b.torques.tau_l, a.torques.tau_l) < 1e-12
    assert b.capacity.m_load == pytest.approx(a.capacity.m_load, rel=1e-12)
    assert b.capacity.limiting.joint_name == a.capacity.limiting.joint_name
    assert b.capacity.limiting.k == a.capacity.limiting.k


def test_a_urdf_arm_with_planar_tool_axes_takes_the_tool_orientation(tmp_path, monkeypatch):
    """A URDF arm is spatial whatever its tool axes. The paper's arm written as a URDF with `tool_axes` x, y: Case 2
    (the tool angle alpha and the elbow beta = π − theta2) as tool_orientation's yaw (the tool frame's yaw is
    theta0 + theta1 + theta2 with vertical joint axes) and joint_angles [2] gives the preset's motion, torques and
    load; tool_angle and elbow_and_tool_angle, which read the planar arm's link angles, are refused in one line
    (before: an AttributeError, and tool_orientation refused as "a planar arm's")."""
    from dlcc_sym.model.redundancy import ElbowAndToolAngle, JointAngles, Redundancy, ToolAngle, ToolOrientation

    case = {c.name: c for c in presets.paper_cases()}["case2"]
    robot = case.robot
    arm = load_arm(_paper_urdf(robot, tmp_path / "paper.urdf"), "mount", "tool")
    mount = np.eye(4)
    mount[:3, 3] = [robot.base.l0, 0.0, 0.3]
    spatial = dataclasses.replace(robot, links=(), urdf=arm, mount=tuple(map(tuple, mount)), tool_axes=(0, 1))
    red = Redundancy(ToolOrientation(angles=("yaw",)), JointAngles((2,)))
    rows = tuple((x, y, alpha, np.pi - beta) for x, y, alpha, beta in case.task.waypoints)
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # the same kernels, uncompiled: one structure fewer to compile in CI
    a = evaluate(robot, case.task, case.redundancy, case.options)
    b = evaluate(spatial, dataclasses.replace(case.task, waypoints=rows), red, case.options)
    assert np.max(np.abs(a.motion.q - b.motion.q)) < 1e-12
    assert _rel(b.torques.tau_nl, a.torques.tau_nl) < 1e-12
    assert _rel(b.torques.tau_l, a.torques.tau_l) < 1e-12
    assert b.capacity.m_load == pytest.approx(a.capacity.m_load, rel=1e-12)
    with pytest.raises(ParameterError, match="but a spatial arm's tool point has 2 coordinates"):
        evaluate(spatial, dataclasses.replace(case.task, waypoints=rows, tool_coordinates=3), red, case.options)
    for planar in (Redundancy(ElbowAndToolAngle()), Redundancy(ToolAngle(), JointAngles((2,)))):
        with pytest.raises(ParameterError, match="planar arm's link angles") as err:
            evaluate(spatial, case.task, planar, case.options)
        assert "\n" not in str(err.value)


def test_box_motor_model_bounds_the_torque_by_the_effort_alone(panda, monkeypatch):
    """motors.model = "box": each arm joint holds |tau_nl + C·tau_l| <= effort whatever its speed, so the allowable
    load per point is (effort − sign(tau_l)·tau_nl) / |tau_l| from the torques themselves, and the reported bounds are
    ±effort; the line model (eq 16) at the same torques differs where the joints move."""
    case, line = panda
    robot, n = case.robot, case.robot.n
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # the same kernels, uncompiled: one structure fewer to compile in CI
    box = evaluate(dataclasses.replace(robot, motor_model="box"), case.task, case.redundancy, case.options)
    np.testing.assert_array_equal(box.torques.tau_nl, line.torques.tau_nl)
    tau, per_kg = box.torques.tau_nl[:, :n], box.torques.tau_l[:, :n]
    stall = np.array([m.stall_torque for m in robot.arm_motors])
    felt = np.abs(per_kg) > 1e-9
    expected = np.where(felt, (stall - np.sign(per_kg) * tau) / np.where(felt, np.abs(per_kg), 1.0), np.inf)
    own = box.capacity.sides[:, :n] == 0  # elsewhere the robot at rest before the start or after the end decided
    assert _rel(box.capacity.allowable[:, :n][felt & own], expected[felt & own]) < 1e-12
    assert np.all(box.capacity.allowable[:, :n][~own] <= expected[~own] * (1 + 1e-12))
    np.testing.assert_array_equal(box.torques.upper[:, :n], np.broadcast_to(stall, (case.task.grid, n)))
    assert not np.allclose(box.capacity.allowable[:, :n], line.capacity.allowable[:, :n])


def test_generated_c_equals_the_symbolic_functions(panda, monkeypatch):
    """The Panda's compiled kernels (the fixture's default path) against the same kernels on CasADi's virtual
    machine, bit for bit, and against `Model.trajectory` (the symbolic reference with its dense solve) to rounding."""
    case, compiled = panda
    monkeypatch.setenv("DLCC_BACKEND", "vm")
    vm = evaluate(case.robot, case.task, case.redundancy, case.options)
    monkeypatch.setenv("DLCC_BACKEND", "model")
    ref = evaluate(case.robot, case.task, case.redundancy, case.options)
    for name in ("q", "qdot", "qddot"):
        np.testing.assert_array_equal(getattr(vm.motion, name), getattr(compiled.motion, name))
        assert _rel(getattr(ref.motion, name), getattr(compiled.motion, name)) < 1e-10
    np.testing.assert_array_equal(vm.torques.tau_nl, compiled.torques.tau_nl)
    np.testing.assert_array_equal(vm.capacity.allowable, compiled.capacity.allowable)
    np.testing.assert_array_equal(vm.balance.zmp_nl, compiled.balance.zmp_nl)
    assert _rel(ref.torques.tau_nl, compiled.torques.tau_nl) < 1e-10
    assert ref.capacity.m_load == pytest.approx(compiled.capacity.m_load, rel=1e-10)
    assert vm.capacity.m_load == compiled.capacity.m_load


def test_tool_orientation_is_held_along_the_path(panda, monkeypatch):
    """The tool_orientation family: F, joint 3 and the tool's roll, pitch and yaw prescribed (held at the start
    pose's) while the tool point moves; the resolved motion keeps the tool frame's rotation, measured by Pinocchio's
    forward kinematics on the URDF, equal to the start's."""
    case, _ = panda
    from dlcc_sym.model.redundancy import BasePosition, JointAngles, Redundancy, ToolOrientation

    robot = case.robot
    full = pin.buildModelFromUrdf(str(robot.urdf.path))
    tool = full.getFrameId(robot.urdf.tool_link)
    q0 = np.array(case.task.q0)
    data = full.createData()

    def rotation(q):
        qp = pin.neutral(full)
        for name, v in zip(robot.urdf.chain.names, q[3:], strict=True):
            qp[full.joints[full.getJointId(name)].idx_q] = v
        pin.framesForwardKinematics(full, data, qp)
        return np.array(data.oMf[tool].rotation)

    r0 = rotation(q0)
    yaw, pitch, roll = np.arctan2(r0[1, 0], r0[0, 0]), np.arctan2(-r0[2, 0], np.hypot(r0[0, 0], r0[1, 0])), \
        np.arctan2(r0[2, 1], r0[2, 2])
    assert abs(abs(roll) - np.pi) < 0.1  # the tool points down: roll sits on the ±180° cut of the plain angles
    red = Redundancy(BasePosition(), JointAngles((3,)), ToolOrientation(reference=(roll, pitch, yaw)))
    rows = [(*w[:5], w[5], 0.0, 0.0, 0.0) for w in case.task.waypoints]  # relative to the reference: held
    task = dataclasses.replace(case.task, waypoints=tuple(rows))
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # the same kernels, uncompiled: one structure fewer to compile in CI
    res = evaluate(robot, task, red, case.options)
    assert res.capacity.status == "ok"
    for k in range(0, task.grid, 9):  # the base turns (theta0 moves): the arm's own rotation compensates
        c, s = np.cos(res.motion.q[k, 2]), np.sin(res.motion.q[k, 2])
        world = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ rotation(res.motion.q[k])
        assert np.max(np.abs(world - r0)) < 1e-8
    assert np.ptp(res.motion.q[:, 2]) > 0.05


def test_a_load_with_inertia_matches_pinocchio(panda, monkeypatch):
    """arm.load_inertia: the load as a rigid body (inertia per kg about the tool point, tool frame). Its torques per
    kg and the ZMP with it on board equal Pinocchio's with that body at the tool; they differ from the point mass's
    where the tool turns. The end effector (`ee_mass`) stays a point mass (docs/config.md): the torques, the no-slip
    force and the ZMP without the load equal Pinocchio's with a point mass there, not a body of the load's
    gyration."""
    case, point = panda
    gyration = (0.02, 0.003, -0.001, 0.015, 0.002, 0.01)  # m², per kg: a box of a few decimetres, tilted
    robot = dataclasses.replace(case.robot, load_gyration=gyration, ee_mass=1.3)
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # the same kernels, uncompiled: one structure fewer to compile in CI
    res = evaluate(robot, case.task, case.redundancy, case.options)
    load = 2.0
    bare, loaded = _whole_robot(robot), _whole_robot(robot, load)
    mot, n = res.motion, robot.n
    for k in (3, 17, 29):
        args = (mot.q[k], mot.qdot[k], mot.qddot[k])
        arm0, wheels0, lateral0, zmp0 = _reference(robot, bare, *args)
        arm1, wheels1, _, zmp1 = _reference(robot, loaded, *args)
        assert _rel(res.torques.tau_nl[k], np.concatenate([arm0, wheels0])) < 1e-10
        assert abs(res.torques.lateral_nl[k] - lateral0) < 1e-10 * max(abs(lateral0), 1.0)
        assert np.max(np.abs(res.balance.zmp_nl[k] - zmp0)) < 1e-10
        assert _rel(res.torques.tau_l[k], np.concatenate([arm1 - arm0, wheels1 - wheels0]) / load) < 1e-10
        assert np.max(np.abs(res.balance.zmp(load)[k] - zmp1)) < 1e-10
    assert _rel(res.torques.tau_l, point.torques.tau_l) > 1e-4  # the inertia matters here
    assert np.max(np.abs(res.torques.tau_nl[:, :n] - point.torques.tau_nl[:, :n])) > 1.0  # so does ee_mass
