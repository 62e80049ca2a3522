"""`dlcc optimize --time-law free`: the largest load at a duration with the time law optimised, on the
straight-line resolution and with a correction."""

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


def test_the_free_law_carries_more_than_the_cubic_and_its_law_runs(tmp_path, capsys):
    path = write(tmp_path, CASE2)
    rc, out, err = dlcc("optimize", path, "--time-law", "free", "--law-coefficients", "8", "-K", "2",
                        "--duration", "1.5", "--counted", "arm", "--quiet", "--out", tmp_path / "o",
                        capsys=capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "o" / "free_law.json").read_text())
    assert doc["duration_s"] == 1.5 and [m["coefficients"] for m in doc["members"]] == [0, 2]
    straight = doc["members"][0]
    # the cubic at 1.5 s on the task's grid; the free law on the optimiser's 10x grid, t = T included
    assert straight["m_load_10x_kg"] > 1.2 * doc["fixed_m_load_kg"]
    assert straight["m_load_10x_kg"] >= straight["m_load_nlp_kg"] * (1 - 1e-3)
    lines = tomllib.loads((tmp_path / "o" / "case2_law.toml").read_text())["trajectory"]
    best = max(doc["members"], key=lambda m: min(m["m_load_kg"], m["m_load_10x_kg"]))
    assert lines["law"] == best["law"] and lines["duration"] == 1.5


def test_duration_without_the_free_law_is_one_line(tmp_path, capsys):
    rc, _, err = dlcc("optimize", write(tmp_path, CASE2), "--duration", "1.5", "--out", tmp_path / "o",
                      capsys=capsys)
    assert rc == 2 and "--duration: with --time-law free" in err and len(err.strip().splitlines()) == 1
