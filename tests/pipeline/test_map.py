"""Payload maps (`pipeline.map`, `dlcc map`): cells whose value is known by hand — the lever rule on the paper's
robot on its assumed footprint, both elbow branches of its two-link arm found in closed form; a single binding
joint at rest on TIAGo from Pinocchio's gravity torques — and the same value as `evaluate.hold` at the cell's pose."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import dlcc

from dlcc_sym.chain.structure import get_model, motion_structure
from dlcc_sym.compiled.vectorized import Vectorized, supports
from dlcc_sym.io import config
from dlcc_sym.io.presets import PAPER_SUPPORT, tipover_cases
from dlcc_sym.pipeline.evaluate import Options, hold
from dlcc_sym.pipeline.joint_motion import state_function
from dlcc_sym.pipeline.map import MapSpec, payload_map

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def paper_map():
    case = tipover_cases()[0]
    spec = MapSpec(cell=0.1, samples=3000, candidates=8, extent=((-0.4, 1.4), (-0.9, 0.9)))
    return case, payload_map(case.robot, case.redundancy, case.options, spec, name=case.name)


def _half_planes(points):
    """The support polygon's edges as (outward normal, offset) with n·x <= offset inside, from its corners."""
    pts = np.asarray(points, dtype=float)
    centre = pts.mean(axis=0)
    pts = pts[np.argsort(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]))]  # counter-clockwise
    out = []
    for a, b in zip(pts, np.roll(pts, -1, axis=0), strict=True):
        n = np.array([b[1] - a[1], a[0] - b[0]])
        n /= np.linalg.norm(n)
        out.append((n, float(n @ a)))
    return out


def _lever_rule(robot, q):
    """At rest the ZMP is the mass centre's projection: the largest load at the tip keeping it inside every edge,
    n·(M c + m p) <= offset·(M + m), over the base (at G, the origin), the links' mass centres and the tip."""
    l1, l2 = (link.length for link in robot.links)
    f = np.array([q[0], q[1]])
    a1, a2 = q[2] + q[3], q[2] + q[3] + q[4]
    e1, e2 = np.array([math.cos(a1), math.sin(a1)]), np.array([math.cos(a2), math.sin(a2)])
    elbow = f + l1 * e1
    tip = elbow + l2 * e2
    masses = [robot.base.mass, robot.links[0].mass, robot.links[1].mass]
    centres = [np.zeros(2), f + robot.links[0].com * e1, elbow + robot.links[1].com * e2]
    big = sum(masses)
    com = sum(m * c for m, c in zip(masses, centres, strict=True)) / big
    best = math.inf
    for n, off in _half_planes(PAPER_SUPPORT.points):
        if n @ tip > off:
            best = min(best, big * (off - n @ com) / (n @ tip - off))
    return max(best, 0.0), tip  # 0: the robot alone tips over


def _branches(robot, target):
    """Both elbow branches of the two-link arm reaching `target` from F = (l0, 0), heading 0 (closed form)."""
    l1, l2 = (link.length for link in robot.links)
    d = np.asarray(target[:2]) - [robot.base.l0, 0.0]
    c2 = (d @ d - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    out = []
    for sign in (1, -1):
        t2 = sign * math.acos(max(-1.0, min(1.0, c2)))
        t1 = math.atan2(d[1], d[0]) - math.atan2(l2 * math.sin(t2), l1 + l2 * math.cos(t2))
        out.append(np.array([robot.base.l0, 0.0, 0.0, t1, t2]))
    return out


def test_paper_cells_are_the_lever_rule_at_the_better_elbow_branch(paper_map):
    case, pm = paper_map
    checked = 0
    for i, j in np.argwhere(np.isfinite(pm.m_load)):
        point = pm.points[i, j]
        if not 0.75 < np.linalg.norm(point[:2] - [case.robot.base.l0, 0]) < 0.95:
            continue  # cells well outside the footprint, reached in two ways
        value, tip = _lever_rule(case.robot, pm.q[i, j])
        assert np.allclose(tip, point[:2], atol=1e-9)
        assert math.isclose(pm.m_load[i, j], value, rel_tol=1e-9, abs_tol=1e-9)
        best = max(_lever_rule(case.robot, q)[0] for q in _branches(case.robot, point))
        assert math.isclose(pm.m_load[i, j], best, rel_tol=1e-9, abs_tol=1e-9)  # the better branch was found
        assert pm.binding[i, j].startswith("tipover_e")
        checked += 1
    assert checked >= 20
    assert np.isnan(pm.m_load[np.linalg.norm(pm.points[..., :2] - [case.robot.base.l0, 0], axis=2) > 1.05]).all()
    assert (pm.reason[np.isnan(pm.m_load)] == "unreachable").all()


def test_a_cell_is_what_hold_gives_at_its_pose(paper_map):
    case, pm = paper_map
    i, j = np.argwhere(np.isfinite(pm.m_load))[7]
    assert math.isclose(hold(case.robot, pm.q[i, j], case.redundancy, case.options).m_load, pm.m_load[i, j],
                        rel_tol=1e-9)


def test_tiago_cells_are_a_single_binding_joint_of_pinocchios_gravity_torques():
    pytest.importorskip("pinocchio")
    from dlcc_sym.reference import pinocchio_spatial

    case = config.load(EXAMPLES / "tiago.toml")
    robot = case.robot
    options = Options(counted="arm")
    spec = MapSpec(cell=0.1, samples=3000, height=0.8, extent=((0.2, 0.8), (-0.6, 0.0)))
    pm = payload_map(robot, case.redundancy, options, spec, name="tiago")
    models = (pinocchio_spatial.build_model(robot, 0.0), pinocchio_spatial.build_model(robot, 1.0))
    stall = np.array([m.stall_torque for m in robot.arm_motors])
    cells = np.argwhere(np.isfinite(pm.m_load))
    assert len(cells) >= 15
    for i, j in cells:
        q = pm.q[i, j]
        zero = np.zeros((1, q.size))
        tau_nl, tau_l = pinocchio_spatial.joint_torques(robot, models, q[None, :], zero, zero)
        tau_nl, tau_l = tau_nl[0, :robot.n], tau_l[0, :robot.n]
        feels = np.abs(tau_l) > 1e-12 * stall  # a joint whose axis is vertical carries no gravity torque
        c_hi = np.where(feels, np.where(tau_l > 0, stall - tau_nl, -stall - tau_nl) / np.where(feels, tau_l, 1.0),
                        np.inf)
        k = int(np.argmin(c_hi))
        assert math.isclose(pm.m_load[i, j], c_hi[k], rel_tol=1e-9)
        assert pm.binding[i, j] == f"joint{k + 1}"


def test_a_dynamic_map_lowers_the_motor_capacity_as_the_tool_accelerates():
    """The paper's arm has no gravity in its plane: held still every motor cell is unbounded; with a tool
    acceleration from rest the motors bind, and doubling it more than halves the load (c = (T_s − tau_nl)/tau_l
    with both torques proportional to the acceleration)."""
    case = config.load(EXAMPLES / "paper_case1.toml")
    spec = MapSpec(cell=0.2, samples=1500, extent=((0.8, 1.2), (-0.2, 0.2)))
    still = payload_map(case.robot, case.redundancy, Options(counted="arm"), spec)
    assert np.isinf(still.m_load[np.isfinite(still.m_load) | np.isinf(still.m_load)]).all()
    one = payload_map(case.robot, case.redundancy, Options(counted="arm"), MapSpec(**{**spec.__dict__,
                                                                                      "accel": (2.0, 0.0)}))
    two = payload_map(case.robot, case.redundancy, Options(counted="arm"), MapSpec(**{**spec.__dict__,
                                                                                      "accel": (4.0, 0.0)}))
    ok = np.isfinite(one.m_load) & np.isfinite(two.m_load)
    assert ok.sum() >= 4
    assert (two.m_load[ok] < 0.5 * one.m_load[ok] + 1e-9).all()


def test_the_numpy_evaluation_equals_casadis_on_the_state_function():
    case = config.load(EXAMPLES / "tiago.toml")
    model = get_model(motion_structure(case.robot))
    fn = state_function(model)
    assert supports(fn)
    rng = np.random.default_rng(3)
    m = 7
    q, qd, qdd = (rng.normal(size=(model.nq, m)) for _ in range(3))
    ins = [q, qd, qdd, case.robot.parameter_vector(), np.array([1.0]), *model.limits.values(case.robot).values()]
    ours = Vectorized(fn)(*ins)
    ref = fn.map(m)(q, qd, qdd, *[np.repeat(np.atleast_1d(v)[:, None], m, axis=1) for v in ins[3:]])
    for a, b in zip(ours, ref, strict=True):
        assert np.allclose(a[:, 0, :], np.asarray(b), rtol=1e-12, atol=1e-12, equal_nan=True)


def test_dlcc_map_writes_its_figure_csv_and_summary(tmp_path, capsys):
    rc, out, err = dlcc("map", "paper", "--cell", 0.25, "--samples", 800, "--out", tmp_path, capsys=capsys)
    assert rc == 0, err
    assert "cells reachable" in out
    for suffix in ("csv", "json", "png"):
        assert (tmp_path / f"case1_tipover_map.{suffix}").stat().st_size > 0
    s = json.loads((tmp_path / "case1_tipover_map.json").read_text())
    rows = (tmp_path / "case1_tipover_map.csv").read_text().splitlines()
    assert len(rows) == s["cells"] + 1 and "unreachable" in "".join(rows)
    rc, _, err = dlcc("map", EXAMPLES / "paper_case1.toml", "--accel", "1,2,3", "--out", tmp_path, capsys=capsys)
    assert rc == 2 and "accel" in err
    rc, out, err = dlcc("map", EXAMPLES / "tiago.toml", "--cell", 0.2, "--samples", 1000, "--height", 0.8,
                        "--out", tmp_path / "tiago", capsys=capsys)
    assert rc == 0, err
    assert (tmp_path / "tiago" / "tiago_map.png").stat().st_size > 0
    rows = (tmp_path / "tiago" / "tiago_map.csv").read_text().splitlines()
    assert rows[0].startswith("x,y,x,y,z,m_load_kg,binding,reason,x_f,y_f,theta0,arm_1_joint")


def test_a_plane_option_the_map_cannot_use_is_one_line(tmp_path, capsys):
    """A planar arm maps its own plane, and the vertical plane has no height: `--height 0.8` on Case 1 was ignored
    (1245 cells, the same map as without it) and `--height` with `--plane vertical` on TIAGo too; each is one line
    naming the option, exit code 2, before any work."""
    for args in ((EXAMPLES / "paper_case1.toml", "--height", 0.8), (EXAMPLES / "paper_case1.toml", "--plane",
                                                                    "vertical"),
                 (EXAMPLES / "tiago.toml", "--plane", "vertical", "--height", 0.8)):
        rc, _, err = dlcc("map", *args, "--out", tmp_path, capsys=capsys)
        assert rc == 2 and err.startswith("dlcc: error: ") and err.count("\n") == 1, err
        assert ("--height" if "--height" in args else "--plane") in err
    assert not any(tmp_path.iterdir())


def test_the_poses_stay_inside_the_configs_joint_ranges(tmp_path):
    """Case 1 with link 2's range_deg = [-90, 30]: the tool reaches only the annulus around F where
    |p - F| = 2·0.5·cos(theta2/2) for theta2 in the range, [√2/2, 1] m by hand; every reachable cell lies in it at a
    pose inside the range, and no cell is 0 kg for a joint outside its range (the map sampled ±π before, and 26 of
    its 50 cells were 0 kg, 'a joint outside its range')."""
    link2 = "{ length = 0.5, mass = 5.0 },     # m, kg\n    { length = 0.5, mass = 5.0 }"
    text = (EXAMPLES / "paper_case1.toml").read_text()
    assert link2 in text
    path = tmp_path / "case.toml"
    path.write_text(text.replace(link2, link2[:-2] + ", range_deg = [-90, 30] }"))
    case = config.load(path)
    pm = payload_map(case.robot, case.redundancy, case.options, MapSpec(cell=0.25, samples=500), name=case.name)
    lo, hi = math.radians(-90), math.radians(30)
    reach = ~np.isnan(pm.m_load)
    assert reach.sum() > 10
    f = np.array([case.robot.base.l0, 0.0])
    dist = np.linalg.norm(pm.points[reach][:, :2] - f, axis=1)
    assert np.all(dist >= math.sqrt(2) / 2 - 1e-9) and np.all(dist <= 1 + 1e-9)
    theta2 = pm.q[reach][:, 4]
    assert np.all((theta2 >= lo) & (theta2 <= hi))
    assert "range_joint2" not in set(pm.binding[reach].ravel())
    assert np.all(np.isinf(pm.m_load[reach]))  # held still in its horizontal plane: nothing counted feels the load
