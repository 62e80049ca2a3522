"""A config's joint friction (`io.joint_friction`, `motors.friction`): a URDF arm's <dynamics damping friction>
(read here by ElementTree, not by our parser) where the config asks for them, a table's values per joint replacing
them, a planar arm's from its table; off where absent (every shipped example); one clear line for a bad value."""

from __future__ import annotations

import tomllib
import xml.etree.ElementTree as ET

import pytest
from conftest import EXAMPLES, replaced

from dlcc_sym.errors import ConfigError
from dlcc_sym.io import config


def _element_tree_dynamics(case) -> list[tuple[float, float]]:  # noqa: ANN001
    """Per chain joint (damping, friction) of its <dynamics>, 0 where absent, as ElementTree reads the URDF."""
    data = tomllib.loads((EXAMPLES / f"{case.name}.toml").read_text())
    root = ET.parse(config.urdf_path(data["arm"]["urdf"], EXAMPLES)).getroot()
    by_name = {j.get("name"): j.find("dynamics") for j in root.findall("joint")}  # not a transmission's
    out = []
    for joint in case.robot.urdf.chain.joints:
        dyn = by_name[joint.name]
        out.append(tuple(0.0 if dyn is None or dyn.get(k) is None else float(dyn.get(k))
                         for k in ("damping", "friction")))
    return out


def _with_motors_line(path, tmp_path, line: str):  # noqa: ANN001, ANN202
    text = replaced(path.read_text(), ("\n[motors]\n", f"\n[motors]\n{line}\n"))
    out = tmp_path / path.name
    out.write_text(text)
    return config.load(out)


@pytest.mark.parametrize("name", ["tiago", "panda_on_base"])
def test_a_urdf_arms_friction_is_its_dynamics_where_asked(name, tmp_path):
    """friction = "urdf": each chain joint's <dynamics damping friction> as ElementTree reads them (TIAGo's arm has
    damping and friction on its joints); a table's key replaces the URDF's for every joint, the other key kept."""
    case = _with_motors_line(EXAMPLES / f"{name}.toml", tmp_path, 'friction = "urdf"')
    want = _element_tree_dynamics(case)
    assert case.robot.joint_friction == tuple(want)
    assert any(d > 0 for d, _ in want)
    over = _with_motors_line(EXAMPLES / f"{name}.toml", tmp_path, "friction = { coulomb = 0.25 }")
    assert over.robot.joint_friction == tuple((d, 0.25) for d, _ in want)


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.stem)
def test_the_shipped_examples_have_no_friction(path):
    """Off where absent: no shipped example counts friction (their URDFs' <dynamics> are a simulator's), so their
    structures and loads are the ones they always were."""
    assert config.load(path).robot.joint_friction is None


def test_a_planar_arms_friction_per_joint_or_for_all(tmp_path):
    """A number for every joint or an array of one per joint, in the arm joints' order; the key absent is 0."""
    case = _with_motors_line(EXAMPLES / "paper_case1.toml", tmp_path,
                             "friction = { damping = [0.5, 1.25], coulomb = 2 }")
    assert case.robot.joint_friction == ((0.5, 2.0), (1.25, 2.0))
    case = _with_motors_line(EXAMPLES / "paper_case1.toml", tmp_path, "friction = { coulomb = [1, 0] }")
    assert case.robot.joint_friction == ((0.0, 1.0), (0.0, 0.0))


@pytest.mark.parametrize(("line", "message"), [
    ("friction = { damping = [1, 2, 3] }", "motors.friction.damping: 3 values for 2 arm joints"),
    ("friction = { coulomb = -1 }", "motors.friction.coulomb"),
    ("friction = { viscous = 1 }", "motors.friction.viscous: unknown key"),
    ('friction = "urdf"', "motors.friction: \"urdf\" takes each chain joint's <dynamics"),
    ("friction = {}", "motors.friction: empty"),
    ("friction = { coulomb = 1 }\narm.continuous_torque = 30",
     "motors.friction: the continuous torque's RMS does not count joint friction"),
])
def test_a_bad_friction_is_one_clear_line(line, message, tmp_path):
    text = (EXAMPLES / "paper_case1.toml").read_text()
    text = replaced(text, ("arm = { stall_torque = 63.22, no_load_speed = 3.5 }",
                           "arm = { stall_torque = 63.22, no_load_speed = 3.5"
                           + (", continuous_torque = 30 }" if "continuous" in line else " }")))
    path = tmp_path / "case.toml"
    path.write_text(replaced(text, ("\n[motors]\n", f"\n[motors]\n{line.splitlines()[0]}\n")))
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        config.load(path)


def test_a_bad_urdf_dynamics_counts_only_where_asked(tmp_path):
    """A URDF joint with <dynamics damping="-1"> loads as before without motors.friction; asked for, it is one line
    naming the joint and the key that replaces it."""
    urdf = (config.urdf_path("dlcc:tiago_no_hand.urdf", EXAMPLES)).read_text()
    at = urdf.index('<joint name="arm_1_joint"')
    bad = urdf[:at] + urdf[at:].replace('<dynamics damping="1.0"', '<dynamics damping="-1"', 1)
    (tmp_path / "bad.urdf").write_text(bad)
    text = replaced((EXAMPLES / "tiago.toml").read_text(), ('"dlcc:tiago_no_hand.urdf"', f'"{tmp_path / "bad.urdf"}"'))
    path = tmp_path / "tiago.toml"
    path.write_text(text)
    assert config.load(path).robot.joint_friction is None
    path.write_text(replaced(text, ("\n[motors]\n", '\n[motors]\nfriction = "urdf"\n')))
    with pytest.raises(ConfigError, match="motors.friction: the URDF's joint 'arm_1_joint' has <dynamics "
                                          "damping=\"-1\"/>.*give motors.friction.damping instead"):
        config.load(path)
