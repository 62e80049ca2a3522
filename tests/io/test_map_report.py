"""The payload map's summary (`io.map_report`: `dlcc map`'s line and JSON summary; the figure's title) against the
cells of its own CSV: the unbounded cells (inf) are counted and the largest is the largest finite cell, never a
finite cell called the largest beside unbounded ones."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import dlcc, replaced, write

from dlcc_sym.io.presets import tipover_cases
from dlcc_sym.pipeline.map import MapSpec, payload_map

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

CASE1 = (EXAMPLES / "paper_case1.toml").read_text()

LINK2 = "{ length = 0.5, mass = 5.0 },     # m, kg\n    { length = 0.5, mass = 5.0 }"


def _cells(path: Path) -> tuple[int, list[float]]:
    """The CSV's unbounded cells and its finite values, read from the file alone."""
    with open(path, newline="") as f:
        loads = [row["m_load_kg"] for row in csv.DictReader(f)]
    return loads.count("inf"), [float(v) for v in loads if v not in ("inf", "unreachable")]


@pytest.mark.parametrize("config", ["paper", "range", "norange"])
def test_the_summary_counts_the_unbounded_cells_and_gives_the_largest_finite_one(config, tmp_path, capsys):
    name = "case1_tipover" if config == "paper" else "case1"
    if config != "paper":  # the paper's arm held still: no gravity in its plane, no counted limit feels the load
        text = CASE1 if config == "norange" else replaced(CASE1, (LINK2, LINK2[:-2] + ", range_deg = [-90, 30] }"))
        config = str(write(tmp_path, text))
    rc, out, err = dlcc("map", config, "--cell", 0.25, "--samples", 500, "--no-plots", "--out", tmp_path,
                        capsys=capsys)
    assert rc == 0, err
    unbounded, finite = _cells(tmp_path / f"{name}_map.csv")
    assert unbounded > 0  # each of the three maps has unbounded cells
    line = out.splitlines()[0]
    best = f"{max(finite):.3f} kg at (" if finite else "-;"
    assert f", {unbounded} unbounded (no counted limit feels the load), largest finite {best}" in line
    assert " largest " not in line.replace("largest finite", "")
    s = json.loads((tmp_path / f"{name}_map.json").read_text())
    assert s["unbounded"] == unbounded
    assert s["largest_finite_kg"] == (max(finite) if finite else None)
    assert "largest_kg" not in s


def test_the_figure_title_counts_the_unbounded_cells():
    case = tipover_cases()[0]
    pm = payload_map(case.robot, case.redundancy, case.options, MapSpec(cell=0.25, samples=500), name=case.name)
    from dlcc_sym.plots.map import map_figure

    values = pm.m_load[~np.isnan(pm.m_load)]  # NaN: unreachable
    unbounded, finite = int(np.isinf(values).sum()), values[np.isfinite(values)]
    assert unbounded > 0 and finite.size > 0
    title = map_figure(pm)._suptitle.get_text()
    assert f"{unbounded} cells unbounded, largest finite {finite.max():.3f} kg" in title
