"""URDF arms in config files: the examples load, run and come back from results.json; each malformed key gets one
clear line naming it."""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

import pytest

from dlcc_sym.errors import ConfigError
from dlcc_sym.io import config
from dlcc_sym.io.report import from_result, write_json

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _data(name: str) -> dict:
    return tomllib.loads((EXAMPLES / name).read_text())


def test_panda_example_reads_the_urdf_and_its_limits():
    case = config.load(EXAMPLES / "panda_on_base.toml")
    robot = case.robot
    assert robot.n == 7 and robot.urdf.chain.names[0] == "panda_joint1"
    assert [m.stall_torque for m in robot.arm_motors] == [lim.effort for lim in robot.urdf.limits]
    assert [m.no_load_speed for m in robot.arm_motors] == [lim.velocity for lim in robot.urdf.limits]
    assert case.task.tool_coordinates == 3 and len(case.task.waypoints[0]) == 9
    assert robot.mount[0][3] == 0.40 and robot.mount[2][3] == 0.30


def test_a_urdf_case_comes_back_from_results_json(tmp_path):
    """results.json records the URDF, the chain, the mount and the motors: `from_result` rebuilds the case and it
    recomputes the same answer."""
    case = config.load(EXAMPLES / "tiago.toml")
    first = config.run(case)
    write_json(tmp_path / "results.json", [first])
    entry = json.loads((tmp_path / "results.json").read_text())["cases"][0]
    assert entry["assumptions"]["robot"]["urdf"]["urdf"] == "dlcc:tiago_no_hand.urdf"  # valid on any machine
    again = config.run(from_result(entry))
    assert again.capacity.m_load == first.capacity.m_load
    assert again.robot.urdf.chain == case.robot.urdf.chain and again.robot.mount == case.robot.mount


def _with(data: dict, path: str, value) -> dict:
    out = copy.deepcopy(data)
    keys = path.split(".")
    table = out
    for k in keys[:-1]:
        table = table[k]
    if value is None:
        del table[keys[-1]]
    else:
        table[keys[-1]] = value
    return out


@pytest.mark.parametrize(("path", "value", "message"), [
    ("arm.urdf", "nowhere.urdf", "no such file"),
    ("arm.urdf", "dlcc:nothing.urdf", "nothing.urdf"),
    ("arm.tool_link", "panda_hand_tcpx", "panda_hand_tcp"),
    ("arm.locked", {"panda_joint9": 0.0}, "panda_joint9"),
    ("arm.locked", 3, "arm.locked"),
    ("arm.tool_axes", ["x", "w"], "arm.tool_axes[1]"),
    ("arm.mount", {"xyz": [0.4, 0.0]}, "arm.mount.xyz"),
    ("arm.mount", {"rpy": [0, 0, 0], "rpy_deg": [0, 0, 0]}, "arm.mount.rpy_deg"),
    ("arm.gravity", -9.81, "arm.gravity"),
    ("motors.model", "cube", "motors.model"),
    ("redundancy", ["base_position", "tool_angle"], "planar arm's link angles"),
    ("redundancy", ["base_position"], "needs exactly 6"),
    ("base.support.h_arm", 0.6, "base.support.h_arm"),  # unused by a URDF arm: refused, not silently ignored
])
def test_bad_urdf_keys_are_one_clear_line(path, value, message):
    data = _with(_data("panda_on_base.toml"), path, value)
    with pytest.raises(ConfigError, match=None) as err:
        config.from_dict(data, name="bad", base_dir=EXAMPLES)
    text = str(err.value)
    assert message in text and "\n" not in text, text


@pytest.mark.parametrize("family", ["tool_angle", "elbow_and_tool_angle", "tool_orientation"])
def test_a_urdf_arm_with_planar_tool_axes_is_still_spatial(family):
    """tool_axes = ["x", "y"] leaves a URDF arm spatial: the planar families (the planar arm's link angles) are one
    clear line, tool_orientation is accepted (before: an AttributeError traceback, and "a planar arm takes
    tool_angle")."""
    data = _data("panda_on_base.toml")
    data["arm"]["tool_axes"] = ["x", "y"]
    extra = {"family": "tool_orientation", "angles": ["yaw"]} if family == "tool_orientation" else family
    data["redundancy"] = ["base_position", {"family": "joint_angles", "joints": [3, 5, 6, 7]}, extra]
    for row in data["trajectory"]["waypoints"]:
        del row["z_e"]
        row["alpha" if family != "tool_orientation" else "yaw_e"] = 0.0
    if family != "tool_orientation":
        with pytest.raises(ConfigError) as err:
            config.from_dict(data, name="bad", base_dir=EXAMPLES)
        text = str(err.value)
        assert "redundancy" in text and "planar arm's link angles" in text and "\n" not in text, text
        return
    case = config.from_dict(data, name="planar_axes", base_dir=EXAMPLES)
    assert case.robot.tool_labels == ("x_e", "y_e") and case.redundancy.labels(7)[-1] == "yaw_e"


def test_a_chain_joint_without_limit_takes_its_motor_from_the_config(tmp_path):
    """A chain joint whose URDF has no <limit> (allowed for a continuous joint) is accepted when the config gives its
    motor; without one, one clear line names the joint and the key to give (before: refused by the URDF loader
    whatever the config said)."""
    link = '<link name="{0}"><inertial><mass value="1"/><origin xyz="0.1 0 0"/><inertia ixx="0.01" ixy="0" ' \
           'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
    (tmp_path / "arm.urdf").write_text(
        '<robot name="two">' + '<link name="base"/>' + link.format("l1") + link.format("l2") + '<link name="tool"/>'
        '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>'
        '<limit effort="10" velocity="2" lower="-3" upper="3"/></joint>'
        '<joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/>'
        '<axis xyz="0 0 1"/></joint>'
        '<joint name="t" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0.2 0 0"/></joint></robot>')
    data = {"arm": {"urdf": "arm.urdf", "base_link": "base", "tool_link": "tool", "tool_axes": ["x", "y"],
                    "mount": {"xyz": [0.3, 0.0, 0.5]}},
            "base": {"l0": 0.3, "mass": 20.0, "inertia": 1.0, "wheel_radius": 0.1, "half_track": 0.25},
            "motors": {"wheels": {"stall_torque": 30.0, "no_load_speed": 20.0}}, "redundancy": "base_position",
            "trajectory": {"duration": 2.0, "waypoints": [{"x_e": 0.8, "y_e": 0.0, "x_f": 0.0, "y_f": 0.0},
                                                          {"x_e": 1.0, "y_e": 0.2, "x_f": 0.2, "y_f": 0.1}]}}
    with pytest.raises(ConfigError) as err:
        config.from_dict(data, name="limitless", base_dir=tmp_path)
    text = str(err.value)
    assert "motors.joint2" in text and "'j2'" in text and "<limit>" in text and "\n" not in text, text
    data["motors"]["joint2"] = {"stall_torque": 5.0, "no_load_speed": 3.0}
    case = config.from_dict(data, name="limitless", base_dir=tmp_path)
    motors = [(m.stall_torque, m.no_load_speed) for m in case.robot.arm_motors]
    assert motors == [(10.0, 2.0), (5.0, 3.0)]  # joint 1 from its URDF limits, joint 2 from the config


def test_h_arm_with_a_urdf_arm_is_refused_in_the_python_api_too():
    """Robot(urdf=..., support=Support(h_arm != 0)): h_arm places the planar arm's bodies, a URDF arm's sit where
    its URDF puts them; a value there would be ignored, so it is refused naming the field."""
    import dataclasses

    from dlcc_sym.errors import ParameterError

    robot = config.load(EXAMPLES / "panda_on_base.toml").robot
    with pytest.raises(ParameterError, match="support.h_arm"):
        dataclasses.replace(robot, support=dataclasses.replace(robot.support, h_arm=0.6))


def test_motors_from_the_urdf_need_a_urdf_arm():
    data = _data("paper_case1.toml")
    data["motors"]["arm"] = "urdf"
    with pytest.raises(ConfigError, match="motors.arm"):
        config.from_dict(data, name="bad")


def test_a_misspelt_motor_source_names_the_one_it_takes():
    """motors.arm = "urdff" on the Panda said "must be a table, got a string", where a string is allowed: it names
    the string it takes ("urdf") and the table, for a URDF arm and a planar one alike."""
    for name, base in (("panda_on_base.toml", EXAMPLES), ("paper_case1.toml", None)):
        data = _data(name)
        data["motors"]["arm"] = "urdff"
        with pytest.raises(ConfigError) as err:
            config.from_dict(data, name="bad", base_dir=base)
        assert str(err.value).startswith("motors.arm: 'urdff' is not a motor; give \"urdf\"") and "stall_torque" in str(
            err.value)


def test_a_support_g_other_than_the_arms_gravity_is_refused():
    data = _data("panda_on_base.toml")
    data["base"]["support"]["g"] = 9.7
    with pytest.raises(ConfigError, match="gravity"):
        config.from_dict(data, name="bad", base_dir=EXAMPLES)


def _urdf_error(tmp_path: Path, **arm) -> str:
    data = _data("panda_on_base.toml")
    data["arm"].update(arm)
    with pytest.raises(ConfigError) as err:
        config.from_dict(data, name="bad", base_dir=tmp_path)
    return str(err.value)


def test_urdf_errors_start_with_the_key_and_show_the_path_as_written(tmp_path):
    """The URDF's messages began three ways ("urdf: no such file", "urdf 'panda.urdf': ...", "arm.urdf: urdf
    'arm.urdf': ..."), printed absolute paths for relative ones, and a mistyped shipped name did not list the
    shipped files. Each starts with the config key at fault now."""
    (tmp_path / "garbage.urdf").write_text("garbage")
    (tmp_path / "other.urdf").write_text('<robot name="x"><link name="a"/></robot>')
    cases = [
        ({"urdf": "dlcc:pand.urdf"}, "arm.urdf: 'dlcc:pand.urdf' does not ship with dlcc; did you mean "
                                     "'dlcc:panda.urdf'? shipped: dlcc:panda.urdf, dlcc:tiago.urdf"),
        ({"urdf": "panda.urdf"}, "arm.urdf: no such file 'panda.urdf' (relative to the config's folder)"),
        ({"urdf": "garbage.urdf"}, "arm.urdf: cannot be parsed: "),
        ({"urdf": "other.urdf"}, "arm.base_link: base_link 'panda_link0' is not a link of the URDF; its links: a"),
        ({"tool_link": "panda_handx"}, "arm.tool_link: tool_link 'panda_handx' is not a link"),
        ({"locked": {"panda_fingerjoint1": 0.0}}, "arm.locked.panda_fingerjoint1: locked joint 'panda_fingerjoint1'"),
        ({"locked": {"panda_joint1": 9.0}}, "arm.locked.panda_joint1: locked joint 'panda_joint1' = 9.0 lies outside"),
    ]
    for arm, start in cases:
        text = _urdf_error(tmp_path, **arm)
        assert text.startswith(start), text
        assert str(tmp_path) not in text and "urdf '" not in text, text
    assert "dlcc:panda.urdf" in _urdf_error(tmp_path, urdf="panda.urdf")  # the shipped one it may have meant


def test_a_locked_chain_joint_is_named_when_the_redundancy_counts_past_it(tmp_path):
    """Locking panda_joint7 leaves a 6-joint chain; the redundancy's joint 7 was reported as "joint 7 does not
    exist on a 6-link arm", naming neither the locked entry nor how joints and array keys count."""
    text = _urdf_error(tmp_path, locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0,
                                         "panda_joint7": 0.5}, urdf="dlcc:panda.urdf")
    assert text.startswith("redundancy[1].joints[3]: joint 7 does not exist on this 6-joint arm (use 1..6)"), text
    assert "joint numbers count from 1" in text and "array keys from 0" in text
    assert "the chain's joints: 1 panda_joint1" in text and "6 panda_joint6;" in text
    assert "arm.locked.panda_joint7 holds that joint of the chain still" in text
    assert "finger" not in text  # locked, but off the chain


def test_a_planar_joint_number_says_how_joints_and_array_keys_count(tmp_path):
    data = _data("three_link.toml")
    data["redundancy"] = ["base_position", {"family": "joint_angles", "joints": [4]}]
    with pytest.raises(ConfigError) as err:
        config.from_dict(data, name="bad", base_dir=EXAMPLES)
    assert str(err.value).startswith("redundancy[1].joints[0]: joint 4 does not exist on a 3-link arm (use 1..3): "
                                     "joint numbers count from 1 (joint 1 is motors.joint1), array keys from 0 "
                                     "(arm.links[0] is the first)")
