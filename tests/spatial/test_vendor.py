"""The vendoring script (`python -m dlcc_sym.spatial.vendor`): it removes visuals and collisions and nothing the
dynamics reads; the shipped files are its output."""

from __future__ import annotations

from lxml import etree

from dlcc_sym.spatial.urdf import VENDORED, load_arm


def _strip():
    from dlcc_sym.spatial.vendor import strip

    return strip


def test_strip_removes_visuals_and_collisions_only(tmp_path):
    text = b"""<?xml version="1.0"?>
<!-- the maker's notice -->
<robot name="r">
  <link name="a"><visual><geometry><mesh filename="package://a.stl"/></geometry></visual></link>
  <link name="b">
    <inertial><origin xyz="0.1 0 0"/><mass value="2"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>
    </inertial>
    <collision><geometry><box size="1 1 1"/></geometry></collision>
  </link>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit effort="1" velocity="1" lower="-1" upper="1"/></joint>
</robot>
"""
    out = _strip()(text)
    assert b"<visual" not in out and b"<collision" not in out and b"the maker's notice" in out
    before, after = tmp_path / "before.urdf", tmp_path / "after.urdf"
    before.write_bytes(text)
    after.write_bytes(out)
    assert load_arm(before, "a", "b") == load_arm(after, "a", "b")


def test_shipped_urdfs_have_no_visuals_or_collisions():
    """Dropped by the script; no test may need the meshes of example-robot-data."""
    files = sorted(VENDORED.glob("*.urdf"))
    assert [f.name for f in files] == ["panda.urdf", "tiago.urdf", "tiago_no_hand.urdf"]
    for path in files:  # elements, not the commented-out ones TIAGo's files keep
        root = etree.fromstring(path.read_bytes())
        assert not root.findall("link/visual") and not root.findall("link/collision"), path.name
        assert root.findall("link/inertial"), path.name
