"""URDF robots beside their makers' payloads (`io.robots_report`, `dlcc robots`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dlcc_sym.io import config

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_dlcc_robots_writes_the_comparison_and_refuses_a_planar_arm(tmp_path, capsys):
    """`dlcc robots`: robots.md and robots.json for URDF configs, the held-still capacity at the arm-stretched pose
    equal to Pinocchio's gravity statics there (an independent check of the number beside the maker's); a planar
    config is one clear line."""
    pin = pytest.importorskip("pinocchio")
    import numpy as np

    from dlcc_sym.cli import main
    from dlcc_sym.io.robots_report import MAKERS
    from dlcc_sym.reference import pinocchio_spatial

    assert main(["robots", str(EXAMPLES / "panda_on_base.toml"), "--out", str(tmp_path)]) == 0
    row = json.loads((tmp_path / "robots.json").read_text())["robots"][0]
    assert (tmp_path / "robots.md").read_text().count("panda_on_base") >= 1
    case = config.load(EXAMPLES / "panda_on_base.toml")
    robot = case.robot
    maker = MAKERS["panda.urdf"]
    q = np.concatenate([case.task.q0[:3], maker.stretched])
    qp, *_ = pinocchio_spatial.state(robot, q, np.zeros_like(q), np.zeros_like(q))
    bare, loaded = pinocchio_spatial.build_model(robot), pinocchio_spatial.build_model(robot, 1.0)
    g0 = pin.computeGeneralizedGravity(bare, bare.createData(), qp)[6:]
    g1 = pin.computeGeneralizedGravity(loaded, loaded.createData(), qp)[6:] - g0
    stall = np.array([m.stall_torque for m in robot.arm_motors])
    felt = np.abs(g1) > 1e-9
    expected = np.min((stall[felt] - np.sign(g1[felt]) * g0[felt]) / np.abs(g1[felt]))
    assert row["stretched_kg"] == pytest.approx(expected, rel=1e-9)
    assert row["maker_payload_kg"] == 3.0
    capsys.readouterr()
    assert main(["robots", str(EXAMPLES / "paper_case1.toml"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "not a URDF arm" in err and err.count("\n") == 1
