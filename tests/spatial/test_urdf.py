"""Loading a serial arm from a URDF: what is structural and what numeric, the limits, and one clear error per way
a URDF or a request can be wrong."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dlcc_sym.errors import ConfigError, ParameterError
from dlcc_sym.spatial.urdf import ArmInertia, UrdfError, load_arm, vendored

INERTIAL = '<inertial><mass value="{m}"/><inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>' \
           '</inertial>'
LIMIT = '<limit effort="10" velocity="1" lower="-1" upper="1"/>'


def urdf(tmp_path, *, l2_inertial=None, j2_type="revolute", j2_limit=LIMIT, j2_extra="", side_extra=""):
    """base -j1-> l1 -j2-> l2 -fixed-> tool; base -fixed-> other; l1 -side (revolute)-> side."""
    l1 = INERTIAL.format(m=1.0, ixx=0.1, ixy=0, iyy=0.1, izz=0.1)
    l2 = l2_inertial or INERTIAL.format(m=2.0, ixx=0.2, ixy=0, iyy=0.2, izz=0.2)
    text = f"""<?xml version="1.0"?>
<robot name="two">
  <link name="base"/><link name="l1">{l1}</link><link name="l2">{l2}</link><link name="tool"/><link name="other"/>
  <link name="side">{l1}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>{LIMIT}</joint>
  <joint name="j2" type="{j2_type}"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/>
    <axis xyz="0 1 0"/>{j2_limit}{j2_extra}</joint>
  <joint name="tj" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0.2 0 0"/></joint>
  <joint name="oj" type="fixed"><parent link="base"/><child link="other"/></joint>
  <joint name="side_joint" type="revolute"><parent link="l1"/><child link="side"/><origin xyz="0 0.1 0"/>
    <axis xyz="1 0 0"/>{LIMIT}{side_extra}</joint>
</robot>
"""
    path = tmp_path / "two.urdf"
    path.write_text(text)
    return path


def test_structure_is_hashable_and_independent_of_the_masses(tmp_path):
    """Two URDFs that differ only in a link's mass give equal (and equally hashed) chains and different inertia
    vectors: the symbolic model is keyed on the chain, the masses enter as numbers."""
    light = load_arm(urdf(tmp_path), "base", "tool")
    heavy_path = tmp_path / "heavy.urdf"
    heavy_path.write_text(urdf(tmp_path).read_text().replace('<mass value="2.0"/>', '<mass value="5.0"/>'))
    heavy = load_arm(heavy_path, "base", "tool")
    assert light.chain == heavy.chain and hash(light.chain) == hash(heavy.chain)
    assert light.chain.names == ("j1", "j2")
    assert heavy.inertia.bodies[1].mass == 5.0 and light.inertia.bodies[1].mass == 2.0
    assert ArmInertia.from_vector(heavy.inertia.vector()) == heavy.inertia


def test_the_side_branch_and_the_tool_are_folded_into_the_bodies(tmp_path):
    """Body 1 carries l1 and the side link (side_joint folded at 0: 0.1 m along y); the base body is empty;
    the tool frame is 0.2 m along body 2's x."""
    arm = load_arm(urdf(tmp_path), "base", "tool")
    body = arm.inertia.bodies[0]
    assert body.mass == pytest.approx(2.0) and body.com == pytest.approx((0, 0.05, 0))
    assert arm.fixed_inertia.mass == 0.0
    assert np.allclose(arm.chain.tool_matrix()[:3, 3], [0.2, 0, 0])


def test_limits_units_and_continuous_range(tmp_path):
    arm = load_arm(urdf(tmp_path, j2_type="continuous", j2_limit='<limit effort="7" velocity="3"/>'), "base", "tool")
    assert (arm.limits[1].effort, arm.limits[1].velocity) == (7.0, 3.0)
    assert arm.limits[1].lower == -math.inf and arm.limits[1].upper == math.inf
    assert (arm.limits[0].lower, arm.limits[0].upper) == (-1.0, 1.0)


def test_tiago_loads_with_its_antennas_tolerated():
    """TIAGo's two antenna links are 1e-6 kg dummies whose tensors are not positive semidefinite; negligible
    against the 55 kg base they ride on, they are tolerated and said so."""
    arm = load_arm(vendored("tiago_no_hand"), "base_footprint", "arm_tool_link", {"torso_lift_joint": 0.1})
    assert arm.chain.names == tuple(f"arm_{k}_joint" for k in range(1, 8))
    assert [lim.effort for lim in arm.limits] == [39.0, 39.0, 17.86, 17.86, 3.0, 6.6, 6.6]
    assert len(arm.notes) == 2 and all("antenna" in note and "tolerated" in note for note in arm.notes)


def test_mimic_on_the_chain_is_refused_unless_locked(tmp_path):
    path = urdf(tmp_path, j2_extra='<mimic joint="j1" multiplier="2"/>')
    with pytest.raises(UrdfError, match="joint 'j2' on the chain mimics 'j1'.*lock it"):
        load_arm(path, "base", "tool")
    assert load_arm(path, "base", "tool", {"j2": 0.5}).chain.names == ("j1",)


def test_mimic_of_a_chain_joint_off_the_chain_is_refused(tmp_path):
    with pytest.raises(UrdfError, match="'side_joint' mimics the chain joint 'j1'.*lock 'j1'"):
        load_arm(urdf(tmp_path, side_extra='<mimic joint="j1"/>'), "base", "tool")


def test_error_missing_file(tmp_path):
    with pytest.raises(UrdfError, match="no such file .*nope.urdf"):
        load_arm(tmp_path / "nope.urdf", "base", "tool")


def test_error_unknown_base_link_lists_the_links(tmp_path):
    with pytest.raises(UrdfError, match="base_link 'bse' is not a link of the URDF; its links: base, l1, l2"):
        load_arm(urdf(tmp_path), "bse", "tool")


def test_error_unknown_tool_link(tmp_path):
    with pytest.raises(UrdfError, match="tool_link 'tol' is not a link"):
        load_arm(urdf(tmp_path), "base", "tol")


def test_error_tool_not_a_descendant_of_base(tmp_path):
    with pytest.raises(UrdfError, match="tool_link 'other' is not a descendant of base_link 'l1'.*other <- base"):
        load_arm(urdf(tmp_path), "l1", "other")


def test_error_no_moving_joint(tmp_path):
    with pytest.raises(UrdfError, match="no moving joint between base_link 'l2' and tool_link 'tool'"):
        load_arm(urdf(tmp_path), "l2", "tool")


def test_error_locked_joint_not_in_the_arm(tmp_path):
    with pytest.raises(UrdfError, match="locked joint 'torso' is not a joint after base_link; its moving joints: j1"):
        load_arm(urdf(tmp_path), "base", "tool", {"torso": 0.1})


def test_error_locked_value_outside_its_range(tmp_path):
    with pytest.raises(UrdfError, match=r"locked joint 'j1' = 2.0 lies outside its URDF range \[-1.0, 1.0\]"):
        load_arm(urdf(tmp_path), "base", "tool", {"j1": 2.0})


def test_error_negative_mass(tmp_path):
    path = urdf(tmp_path, l2_inertial=INERTIAL.format(m=-1, ixx=0.1, ixy=0, iyy=0.1, izz=0.1))
    with pytest.raises(ParameterError, match="link 'l2' has mass -1.0 kg"):
        load_arm(path, "base", "tool")


def test_error_inertia_not_positive_semidefinite(tmp_path):
    path = urdf(tmp_path, l2_inertial=INERTIAL.format(m=1, ixx=0.1, ixy=0.3, iyy=0.1, izz=0.1))
    with pytest.raises(ParameterError, match="link 'l2': the inertia tensor is not positive semidefinite"):
        load_arm(path, "base", "tool")


def test_error_inertia_violates_the_triangle_inequality(tmp_path):
    path = urdf(tmp_path, l2_inertial=INERTIAL.format(m=1, ixx=0.1, ixy=0, iyy=0.1, izz=0.3))
    with pytest.raises(ParameterError, match="link 'l2': .*violate the triangle inequality"):
        load_arm(path, "base", "tool")


def test_a_joint_without_limit_has_no_motor_from_the_urdf(tmp_path):
    """A joint without <limit> (URDF allows it for a continuous joint) loads with no effort and velocity: its motor
    must come from the config (tests/io/test_config_urdf.py)."""
    arm = load_arm(urdf(tmp_path, j2_type="continuous", j2_limit=""), "base", "tool")
    lim = arm.limits[1]
    assert (lim.effort, lim.velocity, lim.given) == (None, None, False)
    assert (lim.lower, lim.upper) == (-math.inf, math.inf) and arm.limits[0].given
    assert math.isnan(arm.effort()[1]) and arm.effort()[0] == 10.0


def test_error_zero_velocity_limit(tmp_path):
    path = urdf(tmp_path, j2_limit='<limit effort="10" velocity="0" lower="-1" upper="1"/>')
    with pytest.raises(UrdfError, match=r"joint 2 \('j2'\) has <limit velocity=\"0.0\"/>; dlcc needs a positive"):
        load_arm(path, "base", "tool")


def test_error_limit_without_effort_is_a_parse_error_naming_the_joint(tmp_path):
    path = urdf(tmp_path, j2_limit='<limit velocity="1" lower="-1" upper="1"/>')
    with pytest.raises(ConfigError, match="cannot be parsed: .*joint\\[@name='j2'\\]/limit.*effort"):
        load_arm(path, "base", "tool")
