"""Robots by name (`spatial.robots`): ``erd:`` names resolve example-robot-data's URDFs, with a clear message when
the package is missing or the name unknown; `dlcc robots --list`."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import dlcc, write

from dlcc_sym.errors import ConfigError
from dlcc_sym.io import config
from dlcc_sym.io.report import from_result
from dlcc_sym.spatial import robots
from dlcc_sym.spatial.urdf import VENDORED, load_arm

UR5 = """
name = "ur5_on_base"
[arm]
urdf = "erd:ur5"
base_link = "base_link"
tool_link = "tool0"
mount = { xyz = [0.3, 0.0, 0.4] }
[base]
l0 = 0.3
mass = 40.0
inertia = 2.0
wheel_radius = 0.1
half_track = 0.25
[motors]
wheels = { stall_torque = 30.0, no_load_speed = 25.0 }
[trajectory]
file = "swing.csv"
"""
SWING = """t,shoulder_pan_joint,shoulder_lift_joint,elbow_joint,wrist_1_joint,wrist_2_joint,wrist_3_joint
0.0,0.0,-1.0,1.2,-0.5,1.0,0.0
0.5,0.2,-1.1,1.3,-0.5,1.0,0.1
1.0,0.4,-1.2,1.2,-0.4,1.1,0.2
1.5,0.5,-1.2,1.1,-0.4,1.1,0.2
"""

installed = pytest.mark.skipif(robots.robots_dir() is None, reason="example-robot-data is not installed")


@installed
def test_erd_panda_is_the_urdf_dlcc_ships():
    """The shipped panda.urdf is example-robot-data's with its meshes stripped: both give the same arm."""
    path = config.urdf_path("erd:panda", None)
    assert path.name == "panda.urdf" and path.parent != VENDORED
    ours = load_arm(VENDORED / "panda.urdf", "panda_link0", "panda_hand_tcp")
    theirs = load_arm(path, "panda_link0", "panda_hand_tcp")
    assert ours.chain == theirs.chain
    assert np.array_equal(ours.inertia.vector(), theirs.inertia.vector())


@installed
def test_a_config_names_ur5_and_its_results_json_keeps_the_name(tmp_path, capsys):
    cfg = write(tmp_path, UR5)
    write(tmp_path, SWING, "swing.csv")
    case = config.load(cfg)
    assert case.robot.n == 6 and case.robot.urdf.chain.names[0] == "shoulder_pan_joint"
    rc, out, err = dlcc("run", cfg, "--no-plots", "--out", tmp_path / "o", capsys=capsys)
    assert rc == 0, err
    import json

    entry = json.loads((tmp_path / "o" / "results.json").read_text())["cases"][0]
    assert entry["assumptions"]["robot"]["urdf"]["urdf"] == "erd:ur5_robot"
    assert from_result(entry).robot.urdf.chain == case.robot.urdf.chain


def test_a_missing_package_and_an_unknown_name_say_what_to_do(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(robots, "robots_dir", lambda: None)
    write(tmp_path, SWING, "swing.csv")
    with pytest.raises(ConfigError, match=r"not installed; pip install 'dlcc\[robots\]'"):
        config.load(write(tmp_path, UR5))
    rc, out, _ = dlcc("robots", "--list", capsys=capsys)
    assert rc == 0 and "not installed" in out
    fake = tmp_path / "robots"
    for rel in ("ur_description/urdf/ur5_robot.urdf", "a_description/urdf/anymal.urdf",
                "b_description/robots/anymal.urdf"):
        (fake / rel).parent.mkdir(parents=True, exist_ok=True)
        (fake / rel).write_text('<robot name="r"><link name="base"/></robot>')
    assert robots.resolve("erd:ur5", fake).name == "ur5_robot.urdf"
    with pytest.raises(ConfigError, match="did you mean 'erd:ur5_robot'"):
        robots.resolve("erd:ur5_robt", fake)
    with pytest.raises(ConfigError, match="several packages"):
        robots.resolve("erd:anymal", fake)
    assert robots.resolve("erd:b_description/anymal", fake).parent.name == "robots"


@installed
def test_dlcc_robots_lists_the_names(capsys):
    rc, out, _ = dlcc("robots", "--list", capsys=capsys)
    assert rc == 0
    assert "erd:panda " in out and "erd:ur5_robot" in out and "erd:tiago_no_hand" in out
