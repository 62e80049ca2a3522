"""Joint trajectory files (`io.trajectory`) and their checks (`model.joint_trajectory`): ROS YAML as MoveIt writes
it, CSV and JSON, the joint names against the URDF, the base's no-slip constraint (refused, or projected), the
config key and a sweep over config keys."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import dlcc, write

from dlcc_sym.errors import ConfigError, ParameterError
from dlcc_sym.io import config, trajectory
from dlcc_sym.model.joint_trajectory import Samples, from_arrays, from_samples, no_slip_velocity

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def panda_entry(tmp_path_factory):
    out = tmp_path_factory.mktemp("panda")
    case = config.load(EXAMPLES / "panda_on_base.toml")
    from dlcc_sym.io.report import write_json

    write_json(out / "results.json", [config.run(case)])
    return case, json.loads((out / "results.json").read_text())["cases"][0]


def _duration(t: float) -> dict:
    sec = math.floor(t)
    return {"sec": sec, "nanosec": round((t - sec) * 1e9)}


def _moveit_yaml(case, entry) -> str:
    """entry's motion as MoveIt's RobotTrajectory: the Panda joints in joint_trajectory, the base as a planar joint
    in multi_dof_joint_trajectory whose transform is the pose of the Panda's base link (mount 0.40 m ahead of G),
    time_from_start as ROS 2's {sec, nanosec}."""
    q, qd, qdd = (np.asarray(entry[k]) for k in ("q", "qdot", "qddot"))
    names = list(case.robot.urdf.chain.names)
    mount_x = np.asarray(case.robot.mount)[0][3]
    l0 = case.robot.base.l0
    points, mdof = [], []
    for k, t in enumerate(entry["t"]):
        th, w, wd = q[k, 2], qd[k, 2], qdd[k, 2]
        e, nrm = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
        d = mount_x - l0  # the link's origin from F, along the heading
        p = q[k, :2] + d * e
        v = qd[k, :2] + d * w * nrm
        a = qdd[k, :2] + d * (wd * nrm - w * w * e)
        points.append({"positions": q[k, 3:].tolist(), "velocities": qd[k, 3:].tolist(),
                       "accelerations": qdd[k, 3:].tolist(), "effort": [], "time_from_start": _duration(t)})
        mdof.append({"transforms": [{"translation": {"x": float(p[0]), "y": float(p[1]), "z": 0.3},
                                     "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(th / 2), "w": math.cos(th / 2)}}],
                     "velocities": [{"linear": {"x": float(v[0]), "y": float(v[1]), "z": 0.0},
                                     "angular": {"x": 0.0, "y": 0.0, "z": float(w)}}],
                     "accelerations": [{"linear": {"x": float(a[0]), "y": float(a[1]), "z": 0.0},
                                        "angular": {"x": 0.0, "y": 0.0, "z": float(wd)}}],
                     "time_from_start": _duration(t)})
    header = {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "odom"}
    msg = {"joint_trajectory": {"header": header, "joint_names": names, "points": points},
           "multi_dof_joint_trajectory": {"header": header, "joint_names": ["virtual_joint"], "points": mdof}}
    return yaml.safe_dump(msg)


def test_a_moveit_yaml_of_the_panda_on_its_base_gives_the_results_json_capacity(panda_entry, tmp_path, capsys):
    case, entry = panda_entry
    path = write(tmp_path, _moveit_yaml(case, entry), "panda.yaml")
    rc, _, err = dlcc("run", EXAMPLES / "panda_on_base.toml", "--trajectory", path, "--out", tmp_path / "o",
                      "--no-plots", capsys=capsys)
    assert rc == 0, err
    got = json.loads((tmp_path / "o" / "results.json").read_text())["cases"][0]
    assert math.isclose(got["m_load_kg"], entry["m_load_kg"], rel_tol=1e-9)
    assert got["limiting"]["joint_name"] == entry["limiting"]["joint_name"]
    assert np.allclose(got["q"], entry["q"], rtol=0, atol=1e-12)  # the planar joint's pose back to F


def test_positions_alone_are_splined_and_converge_to_the_exact_capacity(panda_entry, tmp_path):
    """Without velocities and accelerations the not-a-knot spline gives them: on the Panda example's 40 samples the
    capacity lands near the exact one, and a trajectory the spline reproduces exactly (a cubic in time) gives the
    exact rates."""
    case, entry = panda_entry
    t = np.asarray(entry["t"])
    samples = Samples(t, {n: np.asarray(entry["q"])[:, i]
                          for i, n in enumerate(["x_f", "y_f", "theta0", *case.robot.urdf.chain.names])})
    motion = from_samples(samples, case.robot, slip_tol=1e-2)
    assert motion.interpolation.startswith("not-a-knot")
    assert np.allclose(motion.qdot[5:-5], np.asarray(entry["qdot"])[5:-5], rtol=0, atol=2e-3)
    cubic = Samples(t, {"x_f": 0.1 + t**3, "y_f": 0 * t, "theta0": 0 * t,
                        **{n: 0.2 * t**2 - t**3 for n in case.robot.urdf.chain.names}})
    exact = from_samples(cubic, case.robot)
    assert np.allclose(exact.qdot[:, 0], 3 * t**2, atol=1e-10)
    assert np.allclose(exact.qddot[:, 3], 0.4 - 6 * t, atol=1e-10)


def test_ros1_durations_and_a_bare_joint_trajectory_with_the_base_at_rest(panda_entry, tmp_path):
    case, entry = panda_entry
    names = list(case.robot.urdf.chain.names)
    msg = {"joint_names": names,
           "points": [{"positions": [0.1 * k, -0.7, 0, -2.3, 0, 1.6, 0.8], "time_from_start": {"secs": k, "nsecs": 5}}
                      for k in range(4)]}
    path = write(tmp_path, json.dumps({"trajectory": msg}), "goal.json")
    motion = trajectory.load(path, case.robot)
    assert np.allclose(motion.t, np.arange(4) + 5e-9)
    assert np.allclose(motion.q[:, :3], [case.robot.base.l0, 0, 0])  # base still: G at the origin, heading 0
    assert np.allclose(motion.qdot[:, 3], 0.1) and np.allclose(motion.qddot[:, 3], 0.0, atol=1e-12)


def test_joint_names_are_checked_against_the_urdf(panda_entry):
    case, _ = panda_entry
    t = np.linspace(0, 1, 5)
    good = {n: 0 * t for n in case.robot.urdf.chain.names}
    typo = {**good, "panda_joitn3": 0 * t}
    typo.pop("panda_joint3")
    with pytest.raises(ParameterError, match="did you mean 'panda_joint3'"):
        from_samples(Samples(t, typo), case.robot)
    with pytest.raises(ParameterError, match="no column for the arm joint panda_joint4"):
        from_samples(Samples(t, {k: v for k, v in good.items() if k != "panda_joint4"}), case.robot)
    locked = {**good, "panda_finger_joint1": 0 * t}  # locked at 0 in the config: accepted at that value
    assert from_samples(Samples(t, locked), case.robot).q.shape == (5, 10)
    with pytest.raises(ParameterError, match="locked at 0"):
        from_samples(Samples(t, {**good, "panda_finger_joint1": 0.01 + 0 * t}), case.robot)


def test_an_off_chain_joint_is_refused_unless_ignored():
    case = config.load(EXAMPLES / "tiago.toml")
    t = np.linspace(0, 1, 4)
    cols = {n: 0.1 + 0 * t for n in case.robot.urdf.chain.names}
    cols["head_1_joint"] = 0.2 * t
    with pytest.raises(ParameterError, match="not on the arm's chain"):
        from_samples(Samples(t, cols), case.robot)
    assert from_samples(Samples(t, cols), case.robot, ignore=("head_1_joint",)).grid == 4


def _slipping(cases):
    case = cases["case1"]
    base = config.run(case)
    q, qd, qdd = base.motion.q.copy(), base.motion.qdot.copy(), base.motion.qddot.copy()
    t = base.motion.t
    # F pushed sideways (across the heading) by 2 cm·sin: G then slides
    bump, rate, acc = 0.02 * np.sin(np.pi * t), 0.02 * np.pi * np.cos(np.pi * t), -0.02 * np.pi**2 * np.sin(np.pi * t)
    nrm = np.stack([-np.sin(q[:, 2]), np.cos(q[:, 2])], axis=1)
    q[:, :2] += bump[:, None] * nrm
    qd[:, :2] += rate[:, None] * nrm
    qdd[:, :2] += acc[:, None] * nrm
    return case, t, q, qd, qdd


def test_a_slipping_base_is_refused_naming_the_time_and_the_value(cases, tmp_path, capsys):
    case, t, q, qd, qdd = _slipping(cases)
    lateral = -np.sin(q[:, 2]) * qd[:, 0] + np.cos(q[:, 2]) * qd[:, 1] - case.robot.base.l0 * qd[:, 2]
    k = int(np.argmax(np.abs(lateral)))
    with pytest.raises(ParameterError) as err:
        from_arrays(case.robot, t, q, qd, qdd)
    text = str(err.value)
    assert "\n" not in text and f"{abs(lateral[k]):.4g} m/s" in text and f"t = {t[k]:g} s" in text
    rows = [["t", "x_f", "y_f", "theta0", "theta1", "theta2"]]
    rows += [[repr(float(v)) for v in (t[i], *q[i])] for i in range(t.size)]
    path = write(tmp_path, "\n".join(",".join(r) for r in rows), "slip.csv")
    rc, _, err_text = dlcc("run", EXAMPLES / "paper_case1.toml", "--trajectory", path, "--no-plots", "--out",
                           tmp_path / "o", capsys=capsys)
    assert rc == 2 and "slips sideways" in err_text and err_text.count("\n") == 1


def test_the_projection_meets_the_no_slip_constraint_and_says_how_far_f_moved(cases):
    case, t, q, qd, qdd = _slipping(cases)
    motion = from_arrays(case.robot, t, q, qd, qdd, project=True)
    after = no_slip_velocity(motion.q, motion.qdot, case.robot.base.l0)
    assert np.max(np.abs(after)) < 1e-12 and motion.slip > 1e-3
    moved = np.max(np.linalg.norm(motion.q[:, :2] - q[:, :2], axis=1))
    assert math.isclose(motion.moved, moved, rel_tol=1e-12) and 1e-3 < moved < 0.05
    # a motion that does not slip is left where it is (to the integration rule's error)
    clean = config.run(case).motion
    same = from_arrays(case.robot, clean.t, clean.q, clean.qdot, clean.qddot, project=True, slip_tol=1e-18)
    assert same.moved < 1e-6  # 1.6e-7 m at h = 0.05 s


def test_a_config_with_a_trajectory_file_and_a_sweep_over_its_keys(cases, tmp_path, capsys):
    case = cases["case1"]
    base = config.run(case)
    m = base.motion
    doc = {"t": m.t.tolist(), "positions": {n: m.q[:, i].tolist() for i, n in
                                            enumerate(["x_f", "y_f", "theta0", "theta1", "theta2"])},
           "velocities": {n: m.qdot[:, i].tolist() for i, n in enumerate(["x_f", "y_f", "theta0", "theta1",
                                                                        "theta2"])},
           "accelerations": {n: m.qddot[:, i].tolist() for i, n in enumerate(["x_f", "y_f", "theta0", "theta1",
                                                                            "theta2"])}}
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "motion.json").write_text(json.dumps(doc))
    text = (EXAMPLES / "paper_case1.toml").read_text()
    head = text[:text.index("[redundancy]")]
    cfg = write(tmp_path / "sub", head + '[trajectory]\nfile = "motion.json"\n\n[options]\ncounted = "arm"\n')
    got = config.run(config.load(cfg))
    assert math.isclose(got.m_load, base.m_load, rel_tol=1e-9)
    bad = write(tmp_path / "sub", head + '[trajectory]\nfile = "motion.json"\nslip_tl = 1\n', "bad.toml")
    with pytest.raises(ConfigError, match="did you mean 'slip_tol'"):
        config.load(bad)
    rc, out, err = dlcc("sweep", cfg, "--vary", "arm.links[1].mass=2.5,5", "--out", tmp_path / "sweep", "--jobs", 1,
                        capsys=capsys)
    assert rc == 0, err
    rows = (tmp_path / "sweep" / "results.csv").read_text().splitlines()
    header = rows[0].split(",")
    loads = [float(r.split(",")[header.index("m_load_kg")]) for r in rows[1:]]
    assert math.isclose(loads[1], base.m_load, rel_tol=1e-9)
    import dataclasses

    light = dataclasses.replace(case.robot, links=(case.robot.links[0], dataclasses.replace(
        case.robot.links[1], mass=2.5, inertia=2.5 * 0.25 / 12)))
    from dlcc_sym import evaluate

    assert math.isclose(loads[0], evaluate(light, case.task, case.redundancy, case.options).m_load, rel_tol=1e-9)
