"""`dlcc pareto`: the payload–cycle-time front of the fixed law, the free law and the free law with the resolution
optimised, its CSV, JSON, figure and summary."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import dlcc, write

ROOT = Path(__file__).resolve().parents[2]
CASE2 = (ROOT / "examples" / "paper_case2.toml").read_text().replace("grid = 40", "grid = 8")


@pytest.fixture(autouse=True)
def _vm(monkeypatch):
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # a new spline structure: the VM, not a compile per test


def test_the_front_orders_its_curves_and_marks_the_configured_duration(tmp_path, capsys):
    rc, out, err = dlcc("pareto", write(tmp_path, CASE2), "--durations", "1.6:2.4:2", "--load", "30",
                        "--law-coefficients", "8", "-K", "2", "--counted", "arm", "--quiet", "--out", tmp_path / "p",
                        capsys=capsys)
    assert rc == 0, err
    with (tmp_path / "p" / "pareto" / "case2_front.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    durations = [float(r["duration_s"]) for r in rows]
    assert durations == [1.6, 2.0, 2.4]  # the configured T among them
    loads = {c: np.array([float(r[f"{c}_kg"]) for r in rows]) for c in ("fixed", "free", "free_resolution")}
    for v in loads.values():
        assert np.all(np.diff(v) > 0)  # a slower path of the same shape carries more
    assert np.all(loads["free"] > loads["fixed"])  # the free law starts from the configured one and does better
    assert np.all(loads["free_resolution"] >= loads["free"] * (1 - 1e-3))  # its family holds the straight line
    doc = json.loads((tmp_path / "p" / "pareto" / "case2_front.json").read_text())
    assert doc["config_duration_s"] == 2.0 and doc["target_kg"] == 30.0
    fastest = doc["fastest_s"]
    assert fastest["free_resolution"] <= fastest["free"] * (1 + 1e-3) < fastest["fixed"]
    # the fixed law's shortest duration lies between the durations whose loads bracket 30 kg
    assert np.interp(30.0, loads["fixed"], durations) == pytest.approx(fastest["fixed"], rel=0.05)
    assert (tmp_path / "p" / "pareto" / "case2_front.png").stat().st_size > 10_000
    summary = (tmp_path / "p" / "pareto.md").read_text()
    assert "pareto/case2_front.png" in summary and f"{loads['free'][1]:.3f}" in summary


def test_a_load_per_config_must_match_the_configs(tmp_path, capsys):
    config = write(tmp_path, CASE2)
    rc, out, err = dlcc("pareto", config, config, "--load", "30", "20", "10", "--quiet", "--out", tmp_path / "p",
                        capsys=capsys)
    assert rc == 2 and "--load: give one value for all configs or one per config (2), got 3" in err


def test_a_bad_range_of_a_later_config_ends_the_run_before_any_front(tmp_path, capsys, monkeypatch):
    import optim.pareto

    def no_front(*args, **kw):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("a front was computed before every config's options were checked")

    monkeypatch.setattr(optim.pareto, "front", no_front)
    config = write(tmp_path, CASE2)
    rc, out, err = dlcc("pareto", config, config, "--durations", "1.6:2.4:2", "3:1:5", "--quiet", "--out",
                        tmp_path / "p", capsys=capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "--durations 3:1:5" in err, err
    assert not (tmp_path / "p").exists()
    rc, out, err = dlcc("pareto", config, config, "--load", "30", "-1", "--quiet", "--out", tmp_path / "p",
                        capsys=capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "--load -1" in err, err
    assert not (tmp_path / "p").exists()
