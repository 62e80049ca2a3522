"""Arms dlcc does not ship, from example-robot-data (UR5, Kinova Jaco 2 j2s6s200, UFactory xArm7), through the whole
pipeline against Pinocchio on the whole robot (`reference.pinocchio_spatial`: a free flyer under G with the base's
mass, the URDF appended at the mount, the end effector and the load at the tool).

Each arm is mounted off F (behind and beside it, tilted), the base point F moves sideways so that the heading turns
by 0.66 rad, and the tool's orientation is prescribed (roll and pitch held, yaw turning by 0.2 rad). That is where
the root's acceleration needs the whole chain rule: with the root above F or a heading that stays put, a wrong
root acceleration goes unseen. Compared at every grid point of the motion dlcc resolved: the arm torques, the
wheel torques, the no-slip force, the ZMP, with and without a load, the tool orientation (Pinocchio's forward
kinematics), and with traction the three friction columns' allowable loads, from the normal loads that the ground
wrench gives on the compliant support (docs/design.md, "Tip-over and traction").

The kernels run as `Model.trajectory` (DLCC_BACKEND=model): no compile, and for these one-off structures faster
than building the VM's kernels (3-5 s per arm against 8-12 s); the compiled kernels and the VM are checked
against it elsewhere (test_kind.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from dlcc_sym import Base, BasePosition, JointAngles, Motor, Options, Redundancy, Robot, Support, Task, evaluate
from dlcc_sym.chain.structure import get_model, structure_of
from dlcc_sym.model.redundancy import ToolOrientation
from dlcc_sym.pipeline.capacity import OK
from dlcc_sym.reference import pinocchio_spatial
from dlcc_sym.reference.support_statics import PointLines, contact_loads, grips
from dlcc_sym.spatial.robots import robots_dir
from dlcc_sym.spatial.urdf import load_arm, rpy_matrix

pin = pytest.importorskip("pinocchio")


def erd_robots() -> Path:
    """example-robot-data's robots/ folder (`dlcc[robots]`, in the test extra)."""
    root = robots_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed (pip install 'dlcc[robots]')")
    return root


# name: URDF under robots/, base_link (the URDF's root: Pinocchio appends the whole tree), tool_link, the start's
# arm joints (generic: far from the arm's singular poses), joints held by joint_angles (a 7-joint arm needs one
# more redundancy variable), path duration (s; the Jaco's joints are slow)
ARMS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "world", "tool0", (0.3, -1.2, 1.5, -1.0, -1.3, 0.4), (), 2.0),
    "jaco": ("kinova_description/robots/kinova.urdf", "base", "j2s6s200_end_effector",
             (0.0, 3.6, 1.2, -1.5, 1.6, 0.7), (), 4.0),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "world", "link_eef", (0.2, 0.3, -0.3, 1.1, 0.4, 0.9, 0.3), (3,),
              2.0),
}
MOUNT_XYZ, MOUNT_RPY = (0.12, -0.07, 0.35), (0.05, -0.08, 0.4)  # m and rad: 0.18 m behind F, 0.07 m to its right
L0, MU, YAW = 0.3, 0.6, 0.2
GRID = 10
LOAD = 2.0  # kg, Pinocchio's load: the per-kg quantities are its differences divided by it
# drive wheels, then three casters (one behind the axle): every normal load moves
POINTS = ((0.0, -0.25), (0.0, 0.25), (0.45, 0.2), (0.45, -0.2), (-0.2, 0.25))


def _rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF's roll, pitch, yaw of a rotation (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    return (math.atan2(r[2, 1], r[2, 2]), math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0])),
            math.atan2(r[1, 0], r[0, 0]))


def erd_case(name: str) -> tuple[Robot, Task, Redundancy, np.ndarray]:
    """The arm on a base with a support and traction, its task and redundancy, and the tool's reference rotation."""
    path, base_link, tool_link, joints, held, duration = ARMS[name]
    arm = load_arm(erd_robots() / path, base_link, tool_link)
    mount = np.eye(4)
    mount[:3, :3], mount[:3, 3] = rpy_matrix(MOUNT_RPY), MOUNT_XYZ
    robot = Robot((), Base(L0, 30.0, 1.5, 0.1, 0.25), [Motor(lim.effort, lim.velocity) for lim in arm.limits],
                  (Motor(30.0, 25.0), Motor(30.0, 25.0)), ee_mass=0.4, urdf=arm, mount=tuple(map(tuple, mount)),
                  support=Support(POINTS, h_base=0.2, h_arm=0.0, mu=MU), name=name)
    q0 = np.array([0.0, 0.0, 0.0, *joints])
    geo = robot.arm_kind.geometry(ca.SX.sym("q", robot.n + 3), robot.arm_kind.parameters())
    rotation = ca.Function("rotation", [geo.q, geo.params.p], [geo.tool_rotation])
    ref = np.array(rotation(q0, robot.parameter_vector()))  # the start's: the prescribed angles start at 0
    constraints = [BasePosition(), *([JointAngles(held)] if held else []), ToolOrientation(reference=_rpy(ref))]
    redundancy = Redundancy(*constraints)
    probe = Task(((0.0,) * (robot.n + 2),) * 2, (duration,), tool_coordinates=3)
    model = get_model(structure_of(robot, probe, redundancy))
    start = np.array(model.kinematics(q0, robot.parameter_vector())[0]).ravel()
    end = start.copy()
    end[:3] += (0.25, 0.2, -0.1)  # the tool point
    end[3:5] += (0.3, 0.35)  # F, mostly sideways: the heading turns
    end[-1] += YAW  # the tool's yaw relative to the reference
    task = Task((tuple(start), tuple(end)), (duration,), grid=GRID, q0=tuple(q0), tool_coordinates=3)
    return robot, task, redundancy, ref


@pytest.fixture(scope="module", params=sorted(ARMS))
def erd(request):
    robot, task, redundancy, ref = erd_case(request.param)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DLCC_BACKEND", "model")
        res = evaluate(robot, task, redundancy, Options(counted="arm+wheels+tipover+traction"))
    assert res.capacity.status == "ok", res.capacity.status
    return robot, task, res, ref, redundancy


def _reference(robot: Robot, res):
    """Per grid point, Pinocchio's (arm torques, wheel torques, no-slip force, ZMP, ground wrench in the base frame)
    without and with LOAD kg at the tool."""
    out = []
    for load in (0.0, LOAD):
        model = pinocchio_spatial.build_model(robot, load)
        data = model.createData()
        rows = []
        for k in range(res.motion.q.shape[0]):
            args = (res.motion.q[k], res.motion.qdot[k], res.motion.qddot[k])
            arm, wheels, lateral, zmp = pinocchio_spatial.point(robot, model, data, *args)
            qp, vp, ap, _, _ = pinocchio_spatial.state(robot, *args, model)
            wrench = pin.rnea(model, data, qp, vp, ap)[:6]
            rows.append((arm, wheels, lateral, zmp, wrench))
        out.append(rows)
    return out


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(float(np.max(np.abs(b))), 1.0))


def test_torques_wheels_no_slip_and_zmp_match_pinocchio_on_a_turning_base(erd):
    robot, task, res, *_ = erd
    n, tq = robot.n, res.torques
    assert np.ptp(res.motion.q[:, 2]) > 0.3  # the heading turns
    bare, loaded = _reference(robot, res)
    for k, ((arm0, wheels0, lat0, zmp0, _), (arm1, wheels1, lat1, zmp1, _)) in enumerate(zip(bare, loaded,
                                                                                              strict=True)):
        assert _rel(tq.tau_nl[k], np.concatenate([arm0, wheels0])) < 1e-10, k
        assert abs(tq.lateral_nl[k] - lat0) < 1e-10 * max(abs(lat0), 1.0), k
        assert np.max(np.abs(res.balance.zmp_nl[k] - zmp0)) < 1e-10, k
        assert _rel(tq.tau_l[k], np.concatenate([arm1 - arm0, wheels1 - wheels0]) / LOAD) < 1e-10, k
        assert abs(tq.lateral_l[k] - (lat1 - lat0) / LOAD) < 1e-10 * max(abs(lat1 - lat0), 1.0), k
        assert np.max(np.abs(res.balance.zmp(LOAD)[k] - zmp1)) < 1e-10, k
    assert np.max(np.abs(tq.tau_nl[:, :n])) > 1.0 and np.max(np.abs(tq.lateral_nl)) > 1.0


def test_the_nlps_point_chain_gives_the_evaluators_torques(erd):
    """The optimiser's NLP builds its rows from `Model.state_expr` on rates that are symbols of their own
    (`optim.nlp_build`), the evaluator from the rates J_a⁻¹[Ẋ; 0] as expressions of q: on the evaluator's motion
    both give the same torques and no-slip force (before the root's acceleration was fixed they differed wherever
    the base turned, the disagreement `dlcc optimize` reported on TIAGo)."""
    robot, task, res, _, redundancy = erd
    model = get_model(structure_of(robot, task, redundancy))
    p = robot.parameter_vector()
    for k in range(res.motion.q.shape[0]):
        tau, lateral, _ = model.dynamics(res.motion.q[k], res.motion.qdot[k], res.motion.qddot[k], p, robot.ee_mass)
        assert _rel(res.torques.tau_nl[k], np.asarray(tau).ravel()) < 1e-12, k
        assert abs(res.torques.lateral_nl[k] - float(lateral)) < 1e-12 * max(abs(float(lateral)), 1.0), k


def test_the_tool_orientation_follows_its_prescription(erd):
    """Pinocchio's forward kinematics of the tool frame: roll and pitch relative to the reference stay 0, the yaw
    follows the cubic law from 0 to YAW; the base's own rotation is compensated by the arm."""
    robot, task, res, ref, _ = erd
    model = pinocchio_spatial.build_model(robot)
    data = model.createData()
    frame = model.getFrameId(robot.urdf.tool_link)
    for k in range(res.motion.q.shape[0]):
        qp, *_ = pinocchio_spatial.state(robot, res.motion.q[k], res.motion.qdot[k], res.motion.qddot[k], model)
        pin.framesForwardKinematics(model, data, qp)
        roll, pitch, yaw = _rpy(ref.T @ np.array(data.oMf[frame].rotation))
        tau = res.motion.t[k] / task.durations[0]
        assert abs(roll) < 1e-9 and abs(pitch) < 1e-9
        assert yaw == pytest.approx(YAW * (3 * tau**2 - 2 * tau**3), abs=1e-9)


def test_traction_matches_the_ground_wrench_pinocchio_needs(erd):
    """The friction pyramid |F| <= mu/√2·N per drive wheel (longitudinal) and for the no-slip force (on either wheel
    alone), with the normal loads of the compliant support (equal springs, lift-off: `reference.support_statics`,
    solved by Newton's method on the programme's dual) under Pinocchio's ground wrench (vertical force and the two
    tilting moments about the ground point under G), the longitudinal forces from its horizontal force and vertical
    moment: dlcc's normal loads are the programme's, and each traction column's allowable load holds by the
    reference's rule throughout and fails just beyond."""
    robot, _, res, *_ = erd
    cap = res.capacity
    b = robot.base.half_track
    pts, springs = np.array(POINTS), np.ones(len(POINTS))  # already in contact order: right, left, the casters
    assert robot.support.contact_order(b) == list(range(len(POINTS)))
    columns = [cap.columns.index(c) for c in ("traction_right", "traction_left", "traction_lateral")]
    checked = 0
    bare, loaded = _reference(robot, res)
    for k, (row0, row1) in enumerate(zip(bare, loaded, strict=True)):
        parts = []
        for *_, wrench in (row0, row1):
            f, m = wrench[:3], wrench[3:]
            # Σ N = f_z, Σ y N = m_x, −Σ x N = m_y: Q_b = Σ N r = (−m_y, m_x)
            parts.append((f[2], (-m[1], m[0]), (f[0] + m[2] / b) / 2, (f[0] - m[2] / b) / 2, f[1]))
        (w0, q0, r0, l0, t0), (w1, q1, r1, l1, t1) = parts
        per_kg = lambda a, c: (a, (c - a) / LOAD)  # noqa: E731
        line = PointLines(per_kg(w0, w1), tuple(q0), tuple((np.array(q1) - q0) / LOAD), per_kg(r0, r1),
                          per_kg(l0, l1), per_kg(t0, t1))
        ref = contact_loads(pts, springs, w0, q0)
        np.testing.assert_allclose(res.balance.normal_nl[k], ref.normal, atol=1e-9 * w0)
        for col, name in zip(columns, ("right", "left", "lateral"), strict=True):
            assert cap.code[k, col] == OK
            got = cap.allowable[k, col]
            holds = lambda m, name=name, line=line: grips(pts, springs, MU, 0, 1, line, m)[name]  # noqa: E731
            top = got if math.isfinite(got) else 200.0
            assert all(holds(float(m)) for m in np.linspace(0.0, top * (1 - 1e-9), 8)), (k, col)
            if math.isfinite(got) and cap.side_at(k, col) not in ("rest_before", "rest_after"):
                assert not holds(got * (1 + 1e-7) + 1e-9), (k, col)  # the moving state decided: its end
                checked += 1
    assert checked > 0  # some friction row binds: the comparison is not of infinities
