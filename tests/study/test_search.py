"""One-key searches (`study.search`): `fastest` against a bisection on the evaluator, `solve` for a key that
gives a load, and a key the load does not depend on."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym import cli, evaluate
from dlcc_sym.errors import StudyError
from dlcc_sym.io import config
from dlcc_sym.model.robot import Link, Motor
from dlcc_sym.study import keys, run, search

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _data(path: Path) -> dict:
    return run.read_config(path)


def _bisect(f, lo: float, hi: float, load: float, tol: float) -> float:
    """The smallest x in [lo, hi] with f(x) >= load, for f increasing (a plain bisection)."""
    assert f(lo) < load <= f(hi)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if f(mid) >= load else (mid, hi)
    return hi


def test_fastest_matches_a_bisection_on_the_evaluator(case1_file):
    case = config.load(case1_file)

    def m(duration: float) -> float:
        return evaluate(case.robot, dataclasses.replace(case.task, durations=(duration,)), case.redundancy,
                        case.options).m_load

    ref = _bisect(m, 0.5, 4.0, 30.0, 1e-5)
    found = search.solve(_data(case1_file), keys.DURATION, 30.0)
    assert abs(found.value - ref) <= 1e-3 and found.row.m_load >= 30.0 and found.monotone
    assert found.row.m_load == pytest.approx(m(found.value), rel=1e-12)


def test_solve_finds_the_stall_torque_for_a_load_and_a_falling_key(case1_file):
    case = config.load(case1_file)

    def m(stall: float) -> float:
        motors = (Motor(stall, 3.5),) * 2
        return evaluate(dataclasses.replace(case.robot, arm_motors=motors), case.task, case.redundancy,
                        case.options).m_load

    ref = _bisect(m, 20.0, 400.0, 100.0, 1e-7)
    found = search.solve(_data(case1_file), "motors.arm.stall_torque", 100.0)
    assert found.direction == 1 and abs(found.value - ref) <= 2 * found.tol + 1e-7 and found.row.m_load >= 100
    # a key the load falls with: the first link's mass; the answer is the largest mass that carries the load
    heavy = search.solve(_data(case1_file), "arm.links[0].mass", 40.0)
    assert heavy.direction == -1 and heavy.row.m_load >= 40.0

    def m_mass(mass: float) -> float:
        links = (Link.uniform(0.5, mass), case.robot.links[1])
        return evaluate(dataclasses.replace(case.robot, links=links), case.task, case.redundancy, case.options).m_load

    assert m_mass(heavy.value) >= 40.0 > m_mass(heavy.value + 2 * heavy.tol)


def _curve(monkeypatch, m) -> None:  # noqa: ANN001
    """m_load(x) = m(x) in place of the evaluator: the search's logic against a curve known exactly."""
    def design(data, names, d, **kwargs):  # noqa: ANN001, ANN202
        (x,) = d.values
        return run.Row(d.number, d.values, float(m(x)), "ok", "joint1", 1, 0.0)

    monkeypatch.setattr(search, "evaluate_design", design)


def test_a_dip_inside_a_range_whose_ends_carry_is_not_called_monotone(case1_file, monkeypatch):
    """Case 1's m_load(l2) on 0.5:0.6 falls from 62.1 kg, dips to 52.66 near 0.51 and rises to 52.85: for 52.82 kg
    the search said "all of --range carries" and monotone_on_bracket true, from its three evaluations."""
    def m(x: float) -> float:
        return 62.0 - 9.34 * (x - 0.5) / 0.0125 if x < 0.5125 else 52.66 + 0.19 * (x - 0.5125) / 0.0875

    _curve(monkeypatch, m)
    found = search.solve(_data(case1_file), "arm.links[1].length", 52.82, bracket=(0.5, 0.6))
    assert found.direction == -1 and found.value == 0.6 and m(found.value) >= 52.82
    assert not found.monotone and not found.monotone_overall
    assert not any("carries 52.82 kg; the answer is its end" in n for n in found.notes)
    (note,) = [n for n in found.notes if "over the values evaluated" in n]
    x = float(re.search(r"not every smaller value carries it \(arm.links\[1\].length = ([0-9.]+)", note).group(1))
    assert x < found.value and m(x) < 52.82
    doc = found.as_dict()
    assert doc["monotone_on_bracket"] is False and doc["monotone"] is False


def test_a_hump_between_the_probes_is_not_called_increasing_without_a_note(case1_file, monkeypatch):
    """m_load 0 at both probes (x/2, 2x) and 62 kg between: the answer is the rising side's crossing, and the
    search must say that larger values do not all carry the load."""
    def m(x: float) -> float:
        return max(0.0, 62.0 * (1 - ((x - 0.5) / 0.2) ** 2))

    _curve(monkeypatch, m)
    found = search.solve(_data(case1_file), "arm.links[1].length", 55.0)
    assert found.value == pytest.approx(0.5 - 0.2 * math.sqrt(1 - 55 / 62), abs=2 * found.tol)
    assert m(found.value) >= 55.0 and found.monotone and not found.monotone_overall
    (note,) = [n for n in found.notes if "over the values evaluated" in n]
    x = float(re.search(r"not every larger value carries it \(arm.links\[1\].length = ([0-9.]+)", note).group(1))
    assert x > found.value and m(x) < 55.0


def test_a_monotone_curve_gets_no_note(case1_file, monkeypatch):
    _curve(monkeypatch, lambda x: 100.0 * x)
    found = search.solve(_data(case1_file), "arm.links[1].length", 55.0, bracket=(0.3, 0.9))
    assert found.monotone and found.monotone_overall and found.notes == []
    assert found.value == pytest.approx(0.55, abs=2 * found.tol)
    every = search.solve(_data(case1_file), "arm.links[1].length", 20.0, bracket=(0.3, 0.9))
    assert every.value == 0.3 and every.notes == ["every sampled value of the range 0.3:0.9 carries 20 kg; the "
                                                  "answer is its end"]
    with pytest.raises(StudyError, match="^range 0.3:0.9: no sampled arm.links.1..length carries 95 kg; the most "
                                         "is 90 kg at arm.links.1..length = 0.9: widen the range"):
        search.solve(_data(case1_file), "arm.links[1].length", 95.0, bracket=(0.3, 0.9))


def test_solving_case1s_link_length_over_a_range_says_it_is_not_monotone(capsys, tmp_path):
    """`dlcc solve examples/paper_case1.toml --for 'arm.links[1].length' --load 52.82 --range 0.5:0.6`: its own
    0.55 does not carry 52.82 kg (config.run says so here), so the output must not claim the range does."""
    path = EXAMPLES / "paper_case1.toml"
    data = _data(path)
    at = config.run(config.from_dict(keys.replace(data, {"arm.links[1].length": 0.55}), name="x")).m_load
    assert at < 52.82
    assert cli.main(["solve", str(path), "--for", "arm.links[1].length", "--load", "52.82", "--range", "0.5:0.6",
                     "--out", str(tmp_path), "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "all of --range" not in out and "every sampled value" not in out
    assert "note: m_load is not monotone in arm.links[1].length" in out
    assert json.loads((tmp_path / "solve.json").read_text())["monotone_on_bracket"] is False


def test_a_key_the_load_does_not_depend_on_is_one_line(case1_file):
    with pytest.raises(StudyError, match="^base.mass: m_load does not change"):
        search.solve(_data(case1_file), "base.mass", 10.0)  # only the arm is counted


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"load": 0.0}, "load = 0: must be a positive mass in kg"),
    ({"load": 5.0, "tol": -1.0}, "tol = -1: must be positive (in the key's unit)"),
    ({"load": 5.0, "bracket": (0.9, 0.3)}, "bracket = (0.9, 0.3): its low end must be below its high end"),
    ({"load": 5.0, "key": "arm.ee_mass"}, "arm.ee_mass: the search halves and doubles the config value, and "
                                          "arm.ee_mass = 0 is not positive; give the range to search (bracket=(LO, HI) "
                                          "in Python, --range LO:HI on the command line)"),
])
def test_the_search_apis_errors_name_its_arguments(case1_file, kwargs, message):
    """solve(data, key, load=0) said "--load: must be ...", an option the Python caller never gave."""
    key = kwargs.pop("key", "arm.links[1].length")
    with pytest.raises(StudyError) as err:
        search.solve(_data(case1_file), key, **kwargs)
    assert str(err.value) == message


def test_a_key_whose_config_value_is_0_searches_a_range_to_a_tolerance_of_its_own(case1_file, monkeypatch):
    """The default tolerance was 1e-6 of the config value: for a key at 0 (arm.ee_mass) with a range to search
    that was 0, refused as "--tol: must be positive, got 0" though no tolerance had been given."""
    _curve(monkeypatch, lambda x: 40.0 - 10.0 * x)
    found = search.solve(_data(case1_file), "arm.ee_mass", 25.0, bracket=(0.0, 2.0))
    assert found.tol == pytest.approx(2e-6) and found.value == pytest.approx(1.5, abs=2e-6)


def test_the_sweep_apis_coefficients_error_names_its_argument(case1_file):
    with pytest.raises(StudyError, match=r"^coefficients = 0: must be at least 1 \(coefficients per redundancy"):
        run.make_study(case1_file, ["base.mass=1:2:3"], optimize=True, coefficients=0)


def test_fastest_scales_every_segment_of_a_multi_segment_path(tmp_path):
    text = re.sub(r"(?m)^grid = 90", "grid = 30", (EXAMPLES / "multi_waypoint.toml").read_text())
    path = tmp_path / "multi.toml"
    path.write_text(text)
    case = config.load(path)
    base = np.array(case.task.durations)  # 1.5, 1.5, 1.0 s

    def m(total: float) -> float:
        task = dataclasses.replace(case.task, durations=tuple(base * (total / base.sum())))
        return evaluate(case.robot, task, case.redundancy, case.options).m_load

    ref = _bisect(m, 1.0, 8.0, 10.0, 1e-5)
    found = search.solve(_data(path), keys.DURATION, 10.0)
    assert abs(found.value - ref) <= 1e-3 and found.row.m_load >= 10.0
    assert found.row.m_load == pytest.approx(m(found.value), rel=1e-12)
