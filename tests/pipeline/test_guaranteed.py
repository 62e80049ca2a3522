"""The guaranteed load over parameter tolerances, checked from outside: the ordinary evaluator on the binding robot
(tightness), on random robots of the box (none carries less), and hand statics of a one-link arm."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from conftest import YPP

from dlcc_sym import Base, BasePosition, Custom, Motor, Options, ParameterError, Redundancy, Robot, Task, evaluate
from dlcc_sym.chain.structure import get_model, structure_of
from dlcc_sym.io.config import load
from dlcc_sym.io.presets import paper_cases, paper_robot
from dlcc_sym.model.uncertainty import LinkTolerance, Tolerance, Uncertainty
from dlcc_sym.pipeline.batch import evaluate_many
from dlcc_sym.pipeline.evaluate import hold
from dlcc_sym.pipeline.guaranteed import functions, guaranteed
from dlcc_sym.pipeline.parameter_box import arm_layout, box, quadratic_extremes, robot_at
from dlcc_sym.spatial.urdf import load_arm

WIDE = Uncertainty(links=LinkTolerance(mass=Tolerance(0.1), com=Tolerance(0, 0.01), inertia=Tolerance(0.1)),
                   per_link=((2, LinkTolerance(mass=Tolerance(0.2))),), ee_mass=Tolerance(0.1),
                   base_mass=Tolerance(0.1), base_inertia=Tolerance(0.1), stall_torque=Tolerance(0.05),
                   no_load_speed=Tolerance(0.05))

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
ONE_LINK = """<robot name="one">
<link name="mount"/>
<joint name="shoulder" type="revolute"><parent link="mount"/><child link="l1"/><origin xyz="0 0 0"/>
 <axis xyz="0 1 0"/><limit effort="40" velocity="3" lower="-3" upper="3"/></joint>
<link name="l1"><inertial><origin xyz="0.2 0.01 0.05"/><mass value="2"/>
 <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial></link>
<joint name="tool_joint" type="fixed"><parent link="l1"/><child link="tool"/><origin xyz="0.5 0 0"/></joint>
<link name="tool"/>
</robot>"""

@pytest.fixture(scope="module")
def urdf_dir(tmp_path_factory) -> Path:
    path = Path(tmp_path_factory.mktemp("urdf"))
    (path / "one.urdf").write_text(ONE_LINK)
    (path / "ypp.urdf").write_text(YPP)
    return path


def _ypp_case(urdf_dir: Path):
    """A three-joint URDF arm under gravity on the paper's base, F and the tool moving (the rests at both ends)."""
    arm = load_arm(urdf_dir / "ypp.urdf", "mount", "tool")
    base = paper_robot()
    mount = np.eye(4)
    mount[:3, 3] = [base.base.l0, 0.0, 0.3]
    robot = dataclasses.replace(base, links=(), urdf=arm, mount=tuple(map(tuple, mount)), ee_mass=0.3,
                                arm_motors=tuple(Motor(lim.effort, lim.velocity) for lim in arm.limits))
    red = Redundancy(BasePosition())
    q0 = np.array([0.0, 0.0, 0.0, 0.3, -0.6, 1.2])
    probe = Task(((0.0,) * 5,) * 2, (1.0,), tool_coordinates=3)
    x0 = np.asarray(get_model(structure_of(robot, probe, red)).kinematics(q0, robot.parameter_vector())[0]).ravel()
    x1 = x0 + np.array([0.5, 0.25, 0.1, 0.5, 0.25])
    task = Task((tuple(x0), tuple(x1)), (2.0,), grid=16, q0=tuple(q0), tool_coordinates=3)
    return robot, task, red


def _same_limiting(a, b) -> None:
    assert (a.k, a.joint, a.side) == (b.k, b.joint, b.side)


@pytest.mark.parametrize("counted", ["arm", "arm+wheels"])
def test_no_tolerance_gives_the_nominal_load(counted):
    for case in paper_cases():
        res = evaluate(case.robot, case.task, case.redundancy, Options(counted=counted))
        g = guaranteed(res, Uncertainty())
        assert g.m_load == pytest.approx(res.m_load, rel=1e-12) and g.nominal == res.m_load
        _same_limiting(g.limiting, res.capacity.limiting)
        assert np.allclose(g.capacity.allowable[:, g.capacity.counted], res.capacity.allowable[:, res.capacity.counted],
                           rtol=1e-10, atol=1e-9)


def test_no_tolerance_gives_the_nominal_load_decided_before_a_jump(monkeypatch):
    """The three-segment example under the trapezoid law is decided on the side before a knee (the VM)."""
    monkeypatch.setenv("DLCC_BACKEND", "vm")
    case = load(EXAMPLES / "multi_waypoint.toml")
    task = dataclasses.replace(case.task, time_law="trapezoid")
    res = evaluate(case.robot, task, case.redundancy, Options(counted="arm+wheels"))
    assert res.capacity.limiting.side == "before"
    g = guaranteed(res, Uncertainty())
    assert g.m_load == pytest.approx(res.m_load, rel=1e-12)
    _same_limiting(g.limiting, res.capacity.limiting)


def test_no_tolerance_gives_the_nominal_load_of_a_urdf_arm_decided_at_rest(urdf_dir):
    """Under gravity the rests at the ends and the points' own states all count; the end pose q(T) is integrated
    again where the grid stops short of T."""
    robot, task, red = _ypp_case(urdf_dir)
    res = evaluate(robot, task, red, Options(counted="arm+wheels"))
    g = guaranteed(res, Uncertainty())
    assert g.m_load == pytest.approx(res.m_load, rel=1e-10)
    _same_limiting(g.limiting, res.capacity.limiting)
    assert np.allclose(g.capacity.allowable, res.capacity.allowable, rtol=1e-9)  # the joints' ranges the nominal's


@pytest.mark.parametrize("counted", ["arm", "arm+wheels"])
def test_the_binding_robot_carries_exactly_the_guaranteed_load(counted):
    for case in paper_cases():
        options = Options(counted=counted)
        g = guaranteed(evaluate(case.robot, case.task, case.redundancy, options), WIDE)
        assert 0 < g.m_load < g.nominal
        again = evaluate(g.vertex.robot, case.task, case.redundancy, options)
        assert again.m_load == pytest.approx(g.m_load, rel=1e-9)
        _same_limiting(again.capacity.limiting, g.limiting)
        names = [name for name, _, _ in g.vertex.moved]
        assert any(name.endswith(".stall_torque") for name in names)


def test_the_binding_urdf_robot_carries_exactly_the_guaranteed_load(urdf_dir):
    """A URDF body's mass centre moves in 3-D: the quadratic's extreme over its box by enumeration."""
    robot, task, red = _ypp_case(urdf_dir)
    options = Options(counted="arm")
    u = dataclasses.replace(WIDE, links=LinkTolerance(mass=Tolerance(0.1), com=Tolerance(0, 0.02),
                                                       inertia=Tolerance(0.2)))
    g = guaranteed(evaluate(robot, task, red, options), u)
    assert 0 < g.m_load < g.nominal
    assert any(".com_" in name for name, _, _ in g.vertex.moved)
    again = evaluate(g.vertex.robot, task, red, options)
    assert again.m_load == pytest.approx(g.m_load, rel=1e-9)


def _draw(robot: Robot, u: Uncertainty, rng: np.random.Generator, corner: bool) -> Robot:
    """A robot of the box: every uncertain parameter uniform in its interval, or (corner) at one of its ends."""
    lay = arm_layout(robot.n, robot.urdf is None)
    bx = box(robot, u, lay)

    def pick(nominal, radius):
        unit = rng.choice([-1.0, 1.0], size=np.shape(nominal)) if corner else rng.uniform(-1, 1, np.shape(nominal))
        return nominal + unit * radius

    p = pick(bx.p, bx.radius)
    stall = pick(bx.stall[0], bx.stall[0] - bx.stall[1])
    no_load = pick(bx.no_load[0], bx.no_load[0] - bx.no_load[1])
    support = {}
    for key in ("h_base", "h_arm", "margin"):  # the support's numbers, where a tolerance moves them
        tol = getattr(u, key)
        if not tol.zero:
            value = getattr(robot.support, key)
            support[key] = float(pick(value, tol.radius(value)))
    return robot_at(robot, p, stall, no_load, support)


def test_no_random_robot_of_the_box_carries_less():
    """300 robots of the box (150 per paper case), half uniform inside, half on its corners, each evaluated by the
    ordinary evaluator with the arm and wheel motors counted."""
    rng = np.random.default_rng(7)
    options = Options(counted="arm+wheels")
    for case in paper_cases():
        g = guaranteed(evaluate(case.robot, case.task, case.redundancy, options), WIDE)
        robots = [_draw(case.robot, WIDE, rng, corner=i % 2 == 1) for i in range(150)]
        loads = np.asarray(evaluate_many(robots, case.task, case.redundancy, options).m_load)
        assert loads.min() >= g.m_load * (1 - 1e-12)
        assert loads.min() < g.m_load * 1.2  # the box's corners come near it: the bound is not loose


def test_hand_statics_of_a_one_link_arm(urdf_dir, monkeypatch):
    """A link rotating about a horizontal axis, held still at θ: |m·g·x_c + M·g·x_L| <= T_s with x_c = c_x cos θ +
    c_z sin θ (the mass centre's reach), x_L = L cos θ (the load's). Over the box the worst robot has the largest
    mass, the mass centre furthest out (c_x + r, c_z + r) and the smallest stall torque:
    M = ((1 − r_s)·T_s/g − (1 + r_m)·m·(x_c + r(|cos θ| + |sin θ|)))/x_L."""
    monkeypatch.setenv("DLCC_BACKEND", "vm")
    arm = load_arm(urdf_dir / "one.urdf", "mount", "tool")
    mount = np.eye(4)
    mount[:3, 3] = [0.4, 0.0, 0.3]
    robot = Robot((), Base(0.4, 30.0, 1.5, 0.1, 0.25), [Motor(40.0, 3.0)], (Motor(30.0, 25.0),) * 2, urdf=arm,
                  mount=tuple(map(tuple, mount)), tool_axes=(0, 2))
    theta, grav, ts, m, c_x, c_z, length = 0.3, 9.81, 40.0, 2.0, 0.2, 0.05, 0.5
    res = hold(robot, np.array([0.0, 0.0, 0.0, theta]), Redundancy(Custom(lambda g: g.theta[0], ("heading",))),
               Options(counted="arm"))
    x_l = length * math.cos(theta)
    assert res.m_load == pytest.approx((ts / grav - m * (c_x * math.cos(theta) + c_z * math.sin(theta))) / x_l,
                                       rel=1e-12)
    r_m, r_c, r_s = 0.1, 0.02, 0.05
    u = Uncertainty(links=LinkTolerance(mass=Tolerance(r_m), com=Tolerance(0, r_c), inertia=Tolerance(0.2)),
                    stall_torque=Tolerance(r_s))
    x_c = (c_x + r_c) * math.cos(theta) + (c_z + r_c) * math.sin(theta)
    hand = ((1 - r_s) * ts / grav - (1 + r_m) * m * x_c) / x_l
    g = guaranteed(res, u)
    assert g.m_load == pytest.approx(hand, rel=1e-12)
    assert {name for name, _, _ in g.vertex.moved} == {"body1.mass", "body1.com_x", "body1.com_z",
                                                       "joint1.stall_torque"}


def test_what_is_not_covered_is_refused():
    case = paper_cases()[0]
    res = evaluate(case.robot, case.task, case.redundancy, Options(counted="arm"))
    with pytest.raises(ParameterError, match="mass centre .* leaves the link"):
        guaranteed(res, Uncertainty(links=LinkTolerance(com=Tolerance(0, 0.3))))
    with pytest.raises(ParameterError, match="link2.mass's interval .* below 0"):
        guaranteed(res, Uncertainty(per_link=((2, LinkTolerance(mass=Tolerance(1.5))),)))
    with pytest.raises(ParameterError, match="stall_torque: joint1's interval"):
        guaranteed(res, Uncertainty(stall_torque=Tolerance(0, 100.0)))
    with pytest.raises(ParameterError, match="uncertainty.link5: the arm has bodies 1..2"):
        guaranteed(res, Uncertainty(per_link=((5, LinkTolerance(mass=Tolerance(0.1))),)))


def test_no_tolerance_gives_the_nominal_load_on_a_support():
    case = load(EXAMPLES / "footprint.toml")
    res = evaluate(case.robot, case.task, case.redundancy, Options(counted="arm+wheels+tipover"))
    g = guaranteed(res, Uncertainty())
    assert g.m_load == pytest.approx(res.m_load, rel=1e-12) and g.capacity.columns == res.capacity.columns
    _same_limiting(g.limiting, res.capacity.limiting)
    finite = np.isfinite(res.capacity.allowable) & (np.array(res.capacity.kinds) != "traction")
    assert np.allclose(g.capacity.allowable[finite], res.capacity.allowable[finite], rtol=1e-9)


@pytest.mark.parametrize("counted", ["tipover", "arm+wheels+tipover"])
def test_the_binding_robot_of_the_support_limits_carries_exactly_the_guaranteed_load(counted):
    """The footprint example's tip-over edges: their bands are affine in the masses and first moments (W, Q about
    G), so the bound is exact there too."""
    case = load(EXAMPLES / "footprint.toml")
    options = Options(counted=counted)
    g = guaranteed(evaluate(case.robot, case.task, case.redundancy, options), WIDE)
    assert 0 < g.m_load < g.nominal and g.limiting.limit == counted.split("+")[-1]
    again = evaluate(g.vertex.robot, case.task, case.redundancy, options)
    assert again.m_load == pytest.approx(g.m_load, rel=1e-9)
    _same_limiting(again.capacity.limiting, g.limiting)


def test_no_random_robot_carries_less_on_its_support():
    """100 robots of the box on the footprint example (half on corners), the motors and tip-over counted."""
    rng = np.random.default_rng(11)
    case = load(EXAMPLES / "footprint.toml")
    options = Options(counted="arm+wheels+tipover")
    res = evaluate(case.robot, case.task, case.redundancy, options)
    g = guaranteed(res, WIDE)
    robots = [_draw(case.robot, WIDE, rng, corner=i % 2 == 1) for i in range(100)]
    loads = np.asarray(evaluate_many(robots, case.task, case.redundancy, options).m_load)
    assert loads.min() >= g.m_load * (1 - 1e-12) and loads.min() < g.m_load * 1.2


ON_SUPPORT = dataclasses.replace(WIDE, h_base=Tolerance(0, 0.05), h_arm=Tolerance(0.1), margin=Tolerance(0.5))
"""WIDE and the footprint's support numbers: h_base 0.20 ± 0.05 m, h_arm 0.55 ± 0.055 m, margin 0.02 ± 0.01 m."""


@pytest.mark.parametrize("counted", ["tipover", "arm+wheels+tipover"])
def test_the_binding_robot_with_a_box_on_the_support_carries_exactly_the_guaranteed_load(counted):
    """Tolerances on the support's heights and margin: each band is affine in them for a fixed robot, so the
    extremes lie at the corners of their box, and the binding robot's corner carries exactly the guaranteed load."""
    case = load(EXAMPLES / "footprint.toml")
    options = Options(counted=counted)
    res = evaluate(case.robot, case.task, case.redundancy, options)
    g, masses_only = guaranteed(res, ON_SUPPORT), guaranteed(res, WIDE)
    assert 0 < g.m_load < masses_only.m_load and g.limiting.limit == "tipover"
    moved = {name: value for name, _, value in g.vertex.moved}
    assert {"support.h_base", "support.h_arm", "support.margin"} <= set(moved)
    assert moved["support.margin"] == pytest.approx(0.03)  # a wider margin is worse for every edge
    again = evaluate(g.vertex.robot, case.task, case.redundancy, options)
    assert again.m_load == pytest.approx(g.m_load, rel=1e-9)
    _same_limiting(again.capacity.limiting, g.limiting)


def test_no_random_robot_carries_less_with_a_box_on_the_support():
    """100 robots of the box with the support's heights and margin drawn too (half on corners)."""
    rng = np.random.default_rng(13)
    case = load(EXAMPLES / "footprint.toml")
    options = Options(counted="arm+wheels+tipover")
    g = guaranteed(evaluate(case.robot, case.task, case.redundancy, options), ON_SUPPORT)
    robots = [_draw(case.robot, ON_SUPPORT, rng, corner=i % 2 == 1) for i in range(100)]
    loads = np.asarray(evaluate_many(robots, case.task, case.redundancy, options).m_load)
    assert loads.min() >= g.m_load * (1 - 1e-12) and loads.min() < g.m_load * 1.2


def test_a_box_on_the_support_is_refused_where_it_leaves_its_range_or_there_is_none():
    case = load(EXAMPLES / "footprint.toml")
    res = evaluate(case.robot, case.task, case.redundancy, Options(counted="tipover"))
    with pytest.raises(ParameterError, match="uncertainty.margin: the support's margin 0.02 ± 0.04 m reaches below"):
        guaranteed(res, Uncertainty(margin=Tolerance(2.0)))
    paper = paper_cases()[0]
    with pytest.raises(ParameterError, match="uncertainty.h_arm: this robot has no support polygon"):
        guaranteed(evaluate(paper.robot, paper.task, paper.redundancy, paper.options),
                   Uncertainty(h_arm=Tolerance(0.1)))


def test_traction_is_refused_not_ignored():
    """The compliant support's traction columns have no affine bands: refused, never left admitting every load."""
    case = load(EXAMPLES / "footprint.toml")
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    assert "traction" in res.options.counted
    with pytest.raises(ParameterError, match="does not cover the traction limit yet"):
        guaranteed(res, WIDE)


def test_a_motion_that_reads_a_mass_is_refused():
    case = paper_cases()[0]
    reads = Redundancy(Custom(lambda g: ca.vertcat(g.mount[0] + 1e-9 * g.params.mass[0], g.mount[1]), ("x_f", "y_f")))
    with pytest.raises(ParameterError, match="the motion reads link1.mass"):
        functions(structure_of(case.robot, case.task, reads))


@pytest.mark.parametrize("d", [1, 2, 3])
def test_a_quadratics_extremes_over_a_box_against_a_dense_grid(d):
    """Indefinite, definite and degenerate quadratics: the enumeration's max and min lie in the box, are attained
    (g at the returned point), and no point of a dense grid of the box beats them."""
    rng = np.random.default_rng(d)
    count = 40
    g0, g1 = rng.normal(size=count), rng.normal(size=(count, d))
    a = rng.normal(size=(count, d, d))
    g2 = a + np.swapaxes(a, 1, 2)
    g2[:5] = 0.0  # linear ones
    g2[5:10, 0, :] = g2[5:10, :, 0] = 0.0  # singular ones
    r = rng.uniform(0.1, 2.0, size=(count, d))
    hi, arg_hi, lo, arg_lo = quadratic_extremes(g0, g1, g2, r)
    axes = np.meshgrid(*[np.linspace(-1, 1, {1: 2001, 2: 201, 3: 41}[d])] * d, indexing="ij")
    unit = np.stack([x.ravel() for x in axes], axis=1)

    def g(i, delta):
        return g0[i] + delta @ g1[i] + 0.5 * np.einsum("...i,ij,...j->...", delta, g2[i], delta)

    for i in range(count):
        grid = g(i, unit * r[i])
        assert np.all(np.abs(arg_hi[i]) <= r[i] + 1e-15) and np.all(np.abs(arg_lo[i]) <= r[i] + 1e-15)
        assert g(i, arg_hi[i]) == pytest.approx(hi[i], abs=1e-12) and g(i, arg_lo[i]) == pytest.approx(lo[i], abs=1e-12)
        assert hi[i] >= grid.max() - 1e-12 and lo[i] <= grid.min() + 1e-12


def test_no_random_urdf_robot_of_the_box_carries_less(urdf_dir):
    """60 robots of a URDF arm's box (3-D mass-centre, mass and inertia-entry tolerances), half on its corners."""
    rng = np.random.default_rng(5)
    robot, task, red = _ypp_case(urdf_dir)
    options = Options(counted="arm+wheels")
    u = dataclasses.replace(WIDE, links=LinkTolerance(mass=Tolerance(0.1), com=Tolerance(0, 0.02),
                                                       inertia=Tolerance(0.2)), per_link=())
    g = guaranteed(evaluate(robot, task, red, options), u)
    robots = [_draw(robot, u, rng, corner=i % 2 == 1) for i in range(60)]
    loads = np.asarray(evaluate_many(robots, task, red, options).m_load)
    assert loads.min() >= g.m_load * (1 - 1e-12) and loads.min() < g.m_load * 1.2


def test_a_counted_continuous_torque_is_refused_by_name(cases):
    """The guaranteed load covers the per-point limits only: with a counted continuous torque (a whole-path limit)
    it is one clear refusal, never a load that ignores it."""
    c = cases["case1"]
    robot = dataclasses.replace(c.robot, continuous_torque=(20.0, None, None, None))
    res = evaluate(robot, c.task, c.redundancy, c.options)
    with pytest.raises(ParameterError, match=r"^uncertainty: the guaranteed load does not cover the continuous"):
        guaranteed(res, WIDE)


FRICTION = ((2.0, 3.0), (1.5, 6.0))
"""(damping N·m·s/rad, Coulomb N·m) per arm joint of the paper's cases (stall 63.22 N·m, no-load 3.5 rad/s)."""


def _with_friction(robot: Robot, friction=FRICTION) -> Robot:  # noqa: ANN001
    return dataclasses.replace(robot, joint_friction=friction)


def test_no_tolerance_with_friction_gives_the_evaluators_frictional_load(urdf_dir):
    """With joint friction and no tolerance the guaranteed load's motor lines are the evaluator's shifted ones at
    every point and at the rests (the first and last points' loads include the rests before and after the path,
    where the joints stand still and the worse sign counts; the three-joint URDF arm stands under gravity there): the
    per-point loads and the limiting point agree with the ordinary evaluation, which friction lowers."""
    robot, task, red = _ypp_case(urdf_dir)
    cases = [(_with_friction(c.robot), c.task, c.redundancy, "arm+wheels") for c in paper_cases()]
    cases.append((_with_friction(robot, ((0.5, 1.0), (0.3, 2.0), (0.2, 1.5))), task, red, "arm"))
    for rob, tsk, rd, counted in cases:
        options = Options(counted=counted)
        res = evaluate(rob, tsk, rd, options)
        assert res.m_load < evaluate(dataclasses.replace(rob, joint_friction=None), tsk, rd, options).m_load
        g = guaranteed(res, Uncertainty())
        assert g.m_load == pytest.approx(res.m_load, rel=1e-10)
        _same_limiting(g.limiting, res.capacity.limiting)
        assert np.allclose(g.capacity.allowable[:, g.capacity.counted],
                           res.capacity.allowable[:, res.capacity.counted], rtol=1e-9, atol=1e-9)


def test_the_binding_robot_with_friction_carries_exactly_the_guaranteed_load():
    """Friction is kinematic (no tolerance on d or f): the binding robot, with the same friction, gives the
    guaranteed load in its ordinary evaluation, and that load lies below the frictionless one's."""
    options = Options(counted="arm+wheels")
    for case in paper_cases():
        robot = _with_friction(case.robot)
        g = guaranteed(evaluate(robot, case.task, case.redundancy, options), WIDE)
        assert 0 < g.m_load < g.nominal
        assert g.vertex.robot.joint_friction == robot.joint_friction
        again = evaluate(g.vertex.robot, case.task, case.redundancy, options)
        assert again.m_load == pytest.approx(g.m_load, rel=1e-9)
        _same_limiting(again.capacity.limiting, g.limiting)
        plain = guaranteed(evaluate(case.robot, case.task, case.redundancy, options), WIDE)
        assert g.m_load < plain.m_load


def test_no_random_robot_of_the_box_with_friction_carries_less():
    """48 robots of the box with friction (24 per paper case, half inside, half on its corners), each evaluated by
    the ordinary evaluator with the same friction."""
    rng = np.random.default_rng(11)
    options = Options(counted="arm+wheels")
    for case in paper_cases():
        robot = _with_friction(case.robot)
        g = guaranteed(evaluate(robot, case.task, case.redundancy, options), WIDE)
        robots = [_draw(robot, WIDE, rng, corner=i % 2 == 1) for i in range(24)]
        assert all(r.joint_friction == FRICTION for r in robots)
        loads = np.asarray(evaluate_many(robots, case.task, case.redundancy, options).m_load)
        assert loads.min() >= g.m_load * (1 - 1e-12)
        assert loads.min() < g.m_load * 1.2


def test_zero_friction_gives_the_frictionless_guaranteed_load():
    """Friction given as zeros (its own structure, the shift computed and zero) gives exactly the frictionless
    guaranteed load and the same binding robot's parameters."""
    options = Options(counted="arm+wheels")
    for case in paper_cases():
        zero = _with_friction(case.robot, ((0.0, 0.0), (0.0, 0.0)))
        g = guaranteed(evaluate(zero, case.task, case.redundancy, options), WIDE)
        plain = guaranteed(evaluate(case.robot, case.task, case.redundancy, options), WIDE)
        assert g.m_load == plain.m_load
        assert g.vertex.moved == plain.vertex.moved
def test_a_range_decided_at_rest_after_the_end_is_the_guaranteed_loads_too():
    """A joint's range reads the motion alone, so the guaranteed capacity takes the nominal's verdict there: it
    also took its side, but not where it was decided (the nominal said k = 40 at rest after the end, t = T; the
    guaranteed k = 40, t = 1.95 s, the moving robot), and results.json wrote its column as a number (5) where the
    nominal's `limiting.joint` names it."""
    from dlcc_sym.io.uncertainty import guaranteed_dict

    case = paper_cases()[0]
    robot = dataclasses.replace(case.robot, joint_ranges=((-math.pi, math.pi), (0.05, 2.2)))
    res = evaluate(robot, case.task, case.redundancy, Options())
    g = guaranteed(res, WIDE)
    lim = res.capacity.limiting
    assert res.m_load == 0 and (lim.joint_name, lim.side, lim.t) == ("range_joint2", "rest_after", case.task.duration)
    _same_limiting(g.limiting, lim)
    assert g.limiting.t == lim.t
    assert guaranteed_dict(g, robot.n)["limiting"]["joint"] == "range_joint2"


def test_a_range_is_worded_as_the_nominal_words_it():
    """Where a joint leaves its range the guaranteed capacity gives the nominal's reason, which joint, its range
    and by how much (it said the generic "a joint outside its range"): Case 1 with joint 2 kept within [0.05, 2.2]
    rad, outside only at rest after the end, where the arm is stretched out (θ2(T) = 0: by 0.05 rad, the closed
    form's excess)."""
    case = paper_cases()[0]
    robot = dataclasses.replace(case.robot, joint_ranges=((-math.pi, math.pi), (0.05, 2.2)))
    res = evaluate(robot, case.task, case.redundancy, Options())
    excess = max(np.max(res.motion.q[:, 4] - 2.2), 0.05)
    text = f"joint 2 outside its range [0.05, 2.2] by {excess:.4g} rad"
    g = guaranteed(res, WIDE)
    ranges = [(k, col, why) for k, col, why in g.capacity.unrealizable if col == "range_joint2"]
    assert ranges and all(why == text for _, _, why in ranges)
    assert ranges == [(k, col, why) for k, col, why in res.capacity.unrealizable if col == "range_joint2"]
