"""`dlcc paper`: the guaranteed loads under the stated tolerances beside the nominal ones."""

from __future__ import annotations

import json

import pytest
from conftest import dlcc

from dlcc_sym import evaluate
from dlcc_sym.io.presets import PAPER_TOLERANCES, paper_cases, tipover_cases


def test_paper_gives_each_case_its_guaranteed_load(capsys):
    rc, out, err = dlcc("paper", "--json", "-", capsys=capsys)
    assert rc == 0, err
    entries = {c["name"]: c for c in json.loads(out)["cases"]}
    cases = paper_cases()
    for case in cases + tipover_cases(cases):
        g = entries[case.name]["guaranteed"]
        assert g["tolerances"] == PAPER_TOLERANCES.describe()
        assert 0 < g["m_load_kg"] < g["nominal_kg"] == entries[case.name]["m_load_kg"]
        # the binding robot, rebuilt from results.json's parameters, carries exactly the guaranteed load
        robot = case.robot
        moved = {p["name"]: p["value"] for p in g["vertex"]["parameters"]}
        links = tuple(type(link)(link.length, *(moved.get(f"link{i + 1}.{key}", getattr(link, key))
                                                for key in ("mass", "com", "inertia")))
                      for i, link in enumerate(robot.links))
        motors = tuple(type(m)(moved.get(f"{name}.stall_torque", m.stall_torque),
                               moved.get(f"{name}.no_load_speed", m.no_load_speed))
                       for name, m in zip(robot.joint_names(), robot.motors, strict=True))
        binding = type(robot)(links, robot.base, motors[:robot.n], motors[robot.n:], ee_mass=robot.ee_mass,
                              support=robot.support)
        again = evaluate(binding, case.task, case.redundancy, case.options)
        assert again.m_load == pytest.approx(g["m_load_kg"], rel=1e-9)
