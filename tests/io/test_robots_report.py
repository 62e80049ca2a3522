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
    # the guaranteed column: below the nominal, and carried exactly by the binding robot of the stated box
    from dlcc_sym import evaluate
    from dlcc_sym.io.robots_report import TOLERANCES
    from dlcc_sym.pipeline.guaranteed import guaranteed

    g = guaranteed(evaluate(robot, case.task, case.redundancy, case.options), TOLERANCES)
    assert row["guaranteed_kg"] == g.m_load and 0 < g.m_load < row["along_path_kg"]
    assert evaluate(g.vertex.robot, case.task, case.redundancy, case.options).m_load == pytest.approx(g.m_load,
                                                                                                     rel=1e-9)
    assert row["guaranteed_tolerances"]["links"]["mass"] == {"rel": 0.1, "abs": 0.0}
    capsys.readouterr()
    assert main(["robots", str(EXAMPLES / "paper_case1.toml"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "not a URDF arm" in err and err.count("\n") == 1


def test_robots_report_gives_each_joint_its_range_and_a_stated_continuous_torque(tmp_path):
    """Per joint of TIAGo and the Panda: the range is the URDF's <limit lower upper> (read here with ElementTree),
    the peak its effort, the continuous torque labelled where it comes from (assumed ASSUMED_CONTINUOUS_SHARE ×
    peak, or the config's), and each joint's RMS the one recomputed by numpy from the continuous evaluation's own
    torques at its load (trapezoid over [0, T], no dwell)."""
    import dataclasses
    import xml.etree.ElementTree as ET

    import numpy as np

    from dlcc_sym.io.robots_report import ASSUMED_CONTINUOUS_SHARE, robot_row

    for example in ("tiago.toml", "panda_on_base.toml"):
        case = config.load(EXAMPLES / example)
        if example == "tiago.toml":  # one joint's continuous torque from the config
            given = (None, 30.0, *(None,) * 7)
            case = dataclasses.replace(case, robot=dataclasses.replace(case.robot, continuous_torque=given))
        row = robot_row(case)
        urdf = {j.get("name"): j.find("limit") for j in ET.parse(case.robot.urdf.path).getroot().findall("joint")}
        for i, j in enumerate(row.joints):
            lim = urdf[j.name]
            assert (j.lower, j.upper, j.peak) == (float(lim.get("lower")), float(lim.get("upper")),
                                                  float(lim.get("effort")))
            if example == "tiago.toml" and i == 1:
                assert (j.continuous, j.continuous_from) == (30.0, "config")
            else:
                assert j.continuous == ASSUMED_CONTINUOUS_SHARE * j.peak and j.continuous_from.startswith("assumed")
        res = row.continuous
        t, tau = res.motion.t, res.torques.tau_nl + res.m_load * res.torques.tau_l
        ts = np.append(t, case.task.duration)
        sq = np.vstack([tau, tau[-1:]]) ** 2
        rms = np.sqrt(np.trapezoid(sq, ts, axis=0) / case.task.duration)
        assert [j.rms for j in row.joints] == pytest.approx(list(rms[:case.robot.n]), rel=1e-9, abs=1e-12)


def test_robots_report_with_a_config_continuous_torque_keeps_the_peaks_alone_and_names_each_limit(tmp_path):
    """The Panda with the config's continuous torques (`motors.arm.continuous_torque`): the load "with the peaks
    alone" is the shipped example's (the same robot without them, evaluated on its own), the one "with the
    continuous torques counted" the config's, and the summary row's limiting columns name what limits: along the
    path the motor whose RMS admits the least (read from the evaluation's own continuous capacity, no point),
    held still and stretched out a column each, never "-" beside a finite load nor "-, k = ..."."""
    import dataclasses

    import numpy as np

    from dlcc_sym.io.robots_report import write_robots_report

    peaks = config.run(config.load(EXAMPLES / "panda_on_base.toml"))
    case = config.load(EXAMPLES / "panda_on_base.toml")
    case = dataclasses.replace(case, robot=dataclasses.replace(
        case.robot, continuous_torque=(40.0, 40.0, 40.0, 40.0, 6.0, 6.0, 6.0, None, None)))
    cont = config.run(case)
    rms = cont.capacity.path("continuous_torque")
    assert cont.capacity.limiting is None and cont.m_load == rms.m_hi < peaks.m_load  # the RMS decides
    name = f"{cont.capacity.columns[int(np.argmin(np.where(rms.counted, rms.hi, np.inf)))]} RMS"
    md = write_robots_report([case], tmp_path)[0].read_text()
    assert (f"along the path {peaks.m_load:.3f} kg with the peaks alone, {cont.m_load:.3f} kg with the continuous "
            "torques counted") in md
    row = next(line for line in md.splitlines() if line.startswith(f"| {case.name} |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    along, held, stretched = cells[2:4], cells[6:8], cells[8:10]
    assert along == [f"{cont.m_load:.3f}", name]
    for kg, limiting in (held, stretched):
        assert float(kg) < peaks.m_load and limiting not in ("", "-") and not limiting.startswith("-")
    assert held[1].split(",")[0].endswith(" RMS")  # held still, the RMS of the holding torque decides


def test_robots_report_says_why_a_stretched_pose_carries_nothing(tmp_path):
    """The Panda with joint 4 kept within [-3, -0.1] rad (`arm.ranges`): the path stays inside (joint 4 runs from
    -2.47 to -2.36 rad), the maker's stretched pose puts joint 4 at -0.07 rad, 0.03 rad outside, so that pose carries
    0 kg. robots.md's row said "0.000 | range_joint4" and nothing else; its limiting cell now gives the status as
    `dlcc run` words it, with the excess of the maker's pose (computed here), and robots.json the same verdict."""
    from conftest import write

    from dlcc_sym.io.robots_report import MAKERS, write_robots_report

    text = (EXAMPLES / "panda_on_base.toml").read_text().replace(
        "locked = {", "ranges = { panda_joint4 = [-3.0, -0.1] }\nlocked = {")
    case = config.load(write(tmp_path, text))
    excess = MAKERS["panda.urdf"].stretched[3] - (-0.1)
    md_path, js_path = write_robots_report([case], tmp_path / "out")
    row = next(line for line in md_path.read_text().splitlines() if line.startswith(f"| {case.name} |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    why = f"unrealizable: joint 4 outside its range [-3, -0.1] by {excess:.4g} rad"
    assert cells[8:10] == ["0.000", f"range_joint4; {why}"]
    assert cells[2] != "0.000" and ";" not in cells[3]  # the path itself is inside: no status beside its load
    robot = json.loads(js_path.read_text())["robots"][0]
    assert robot["stretched_status"] == why and robot["along_path_status"] == "ok"
