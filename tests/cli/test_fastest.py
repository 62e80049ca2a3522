"""`dlcc fastest --time-law free`: the shortest duration with the time law optimised, its law a config's spline law
that `dlcc run` carries the load with."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from conftest import dlcc, write

ROOT = Path(__file__).resolve().parents[2]
CASE2 = (ROOT / "examples" / "paper_case2.toml").read_text().replace("grid = 40", "grid = 8")


@pytest.fixture(autouse=True)
def _vm(monkeypatch):
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # a new spline structure: the VM, not a compile per test


def test_the_free_law_is_faster_and_its_law_runs_with_dlcc_run(tmp_path, capsys):
    path = write(tmp_path, CASE2)
    rc, out, err = dlcc("fastest", path, "--load", "30", "--time-law", "free", "--law-coefficients", "8",
                        "--quiet", "--out", tmp_path / "f", capsys=capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "f" / "fastest.json").read_text())
    assert doc["nlp_duration_s"] <= doc["value"] <= doc["nlp_duration_s"] * (1 + 1e-3)
    assert doc["value"] < 0.9 * doc["fixed_law_value"]  # the cubic's own shortest duration, bisected
    # law.toml's lines in the example config, on the check's grid (the optimiser's 10x grid, t = T included)
    lines = tomllib.loads((tmp_path / "f" / "law.toml").read_text())["trajectory"]
    assert lines["duration"] == doc["value"] and lines["time_law"] == "spline"
    text = CASE2.replace("duration = 2.0", f"duration = {lines['duration']!r}").replace(
        'time_law = "cubic"', f'time_law = "spline"\nlaw = {lines["law"]!r}\ninclude_end = true').replace(
        "grid = 8", f"grid = {doc['check_grid']}")
    rc, out, err = dlcc("run", write(tmp_path, text, "law.toml"), "--json", "-", capsys=capsys)
    assert rc == 0, err
    assert json.loads(out)["cases"][0]["m_load_kg"] >= 30.0


@pytest.mark.parametrize(("argv", "message"), [
    (("-K", "2"), "--coefficients: with --time-law free"),
    (("--time-law", "free", "--law-coefficients", "3"), "a spline time law needs at least 4 coefficients"),
])
def test_free_law_options_are_checked_in_one_line(argv, message, tmp_path, capsys):
    rc, _, err = dlcc("fastest", write(tmp_path, CASE2), "--load", "30", *argv, "--out", tmp_path / "f",
                      capsys=capsys)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1, err
