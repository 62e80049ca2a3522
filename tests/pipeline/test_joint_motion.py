"""The capacity along a given joint trajectory (`pipeline.joint_motion`), against the task-path pipeline on the
same motion (a different code path: the compiled kernels integrate and resolve the motion and reduce in C) and
against Pinocchio's torques on the whole robot for a motion no task produced."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import dlcc

from dlcc_sym import evaluate_many
from dlcc_sym.io import config
from dlcc_sym.io.report import from_result
from dlcc_sym.limits.limits import LimitSet
from dlcc_sym.limits.motors import MotorBand, NoLoadSpeed
from dlcc_sym.model.joint_trajectory import from_arrays
from dlcc_sym.pipeline.evaluate import Options
from dlcc_sym.pipeline.joint_motion import evaluate_motion

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def export_csv(path: Path, names: list[str], t, q, qdot, qddot) -> Path:
    """The motion as a trajectory CSV: t, then each joint's position, NAME.vel, NAME.acc (repr: every bit)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", *names, *[n + ".vel" for n in names], *[n + ".acc" for n in names]])
        for k in range(len(t)):
            w.writerow([repr(float(t[k])), *[repr(float(v)) for v in (*q[k], *qdot[k], *qddot[k])]])
    return path


@pytest.mark.parametrize("example", ["paper_case1", "tiago", "footprint"])
def test_an_examples_own_motion_gives_its_m_load(example, tmp_path, capsys):
    """q, qdot, qddot exported from the example's results.json into a CSV give the example's m_load (1e-9) and its
    limiting column and point, through `dlcc run --trajectory`."""
    cfg = EXAMPLES / f"{example}.toml"
    rc, _, err = dlcc("run", cfg, "--out", tmp_path / "path", "--no-plots", capsys=capsys)
    assert rc == 0, err
    import json

    entry = json.loads((tmp_path / "path" / "results.json").read_text())["cases"][0]
    case = config.load(cfg)
    arm = list(case.robot.urdf.chain.names) if case.robot.urdf else [f"theta{i + 1}" for i in range(case.robot.n)]
    traj = export_csv(tmp_path / "motion.csv", ["x_f", "y_f", "theta0", *arm], entry["t"], entry["q"],
                      entry["qdot"], entry["qddot"])
    rc, out, err = dlcc("run", cfg, "--trajectory", traj, "--out", tmp_path / "given", "--no-plots", capsys=capsys)
    assert rc == 0, err
    assert "not used" in out  # the config's own path is replaced, and says so
    given = json.loads((tmp_path / "given" / "results.json").read_text())["cases"][0]
    assert math.isclose(given["m_load_kg"], entry["m_load_kg"], rel_tol=1e-9)
    assert given["limiting"]["joint_name"] == entry["limiting"]["joint_name"]
    assert given["limiting"]["k"] == entry["limiting"]["k"]
    assert given["det_ja"] is None and given["assumptions"]["task"]["kind"] == "joint_trajectory"
    assert np.allclose(given["tau_nl"], entry["tau_nl"], rtol=1e-12, atol=1e-9)
    rebuilt = config.run(from_result(given))  # results.json of a joint trajectory rebuilds it
    assert math.isclose(rebuilt.m_load, given["m_load_kg"], rel_tol=1e-15)


def _panda_motion(robot, m: int = 25):
    """A smooth motion no task produced: the base drives straight ahead (no slip), the arm's joints swing."""
    t = np.linspace(0.0, 1.5, m)
    s = np.sin(np.pi * t / 1.5)
    q = np.zeros((m, 3 + robot.n))
    q[:, 0] = 0.4 + 0.3 * (t - 0.24 * np.sin(2 * np.pi * t / 1.5))
    ready = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    q[:, 3:] = ready + np.outer(s, [0.4, 0.3, -0.2, 0.25, 0.5, -0.3, 0.2])
    return from_arrays(robot, t, q)


def test_torques_and_m_load_match_pinocchio_on_a_motion_no_task_produced():
    pin = pytest.importorskip("pinocchio")
    from dlcc_sym.reference import pinocchio_spatial

    case = config.load(EXAMPLES / "panda_on_base.toml")
    robot = case.robot
    motion = _panda_motion(robot)
    assert motion.interpolation != "given" and motion.slip < 1e-12
    options = Options(counted="arm+wheels")
    result = evaluate_motion(robot, motion, options)
    models = (pinocchio_spatial.build_model(robot, 0.0), pinocchio_spatial.build_model(robot, options.trial_load))
    tau_nl, tau_l = pinocchio_spatial.joint_torques(robot, models, motion.q, motion.qdot, motion.qddot)
    assert np.allclose(result.torques.tau_nl, tau_nl, rtol=0, atol=1e-9)
    assert np.allclose(result.torques.tau_l * options.trial_load, tau_l, rtol=0, atol=1e-9)
    counted = options.counted_mask(LimitSet((MotorBand(), NoLoadSpeed()), robot.n))
    ref = pinocchio_spatial.loop(robot, models, motion.q, motion.qdot, motion.qddot, result.torques.speeds,
                                 counted, options.trial_load)
    assert math.isclose(result.m_load, ref, rel_tol=1e-9)
    assert pin is not None


def test_evaluate_many_over_masses_matches_each_designs_task_path(cases):
    """The kinematics do not depend on the masses: the motion of design 1 is every design's, so each design's
    task-path m_load (evaluate on its own robot) is what evaluate_many gives along the given motion."""
    case = cases["case1"]
    base = config.run(case)
    motion = from_arrays(case.robot, base.motion.t, base.motion.q, base.motion.qdot, base.motion.qddot)
    robots = [dataclasses.replace(case.robot, base=dataclasses.replace(case.robot.base, mass=m),
                                  links=tuple(dataclasses.replace(link, mass=link.mass * f) for link in
                                              case.robot.links))
              for m, f in ((50.0, 1.0), (80.0, 0.7), (30.0, 1.4))]
    batch = evaluate_many(robots, motion, None, Options(counted="arm+wheels"))
    for robot, got in zip(robots, batch, strict=True):
        want = config.evaluate(robot, case.task, case.redundancy, Options(counted="arm+wheels"))
        assert math.isclose(got.m_load, want.m_load, rel_tol=1e-9)
    assert np.allclose(batch.m_load, [r.m_load for r in batch])


def test_a_motion_too_fast_for_the_motors_is_unrealizable_not_an_error(cases):
    """Scaling time down makes the torques leave the motor band: a result with m_load 0 and a reason, as a task
    path would give."""
    case = cases["case1"]
    base = config.run(case)
    fast = 0.1
    motion = from_arrays(case.robot, base.motion.t * fast, base.motion.q, base.motion.qdot / fast,
                         base.motion.qddot / fast**2)
    result = evaluate_motion(case.robot, motion, Options(counted="arm"))
    assert result.m_load == 0.0 and result.capacity.unrealizable
    assert "unrealizable" in result.capacity.status
