"""The figures of one paper case: four non-empty PNGs, written with the Agg canvas."""

from __future__ import annotations

import subprocess
import sys

import matplotlib
import pytest

matplotlib.use("Agg")

from dlcc_sym import evaluate  # noqa: E402
from dlcc_sym.plots import case_figures  # noqa: E402
from dlcc_sym.presets import paper_cases  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def case1():
    c = paper_cases()[0]
    return evaluate(c.robot, c.task, c.redundancy, c.options, name=c.name)


def test_case_figures_writes_four_pngs(case1, tmp_path):
    outdir = tmp_path / "figs"  # does not exist yet: case_figures creates it
    paths = case_figures(case1, outdir)
    names = [p.name for p in paths]
    assert names == [f"case1_{s}.png" for s in ("motion", "allowable_load", "joints", "torques")]
    for p in paths:
        assert p.parent == outdir
        data = p.read_bytes()
        assert data.startswith(PNG_SIGNATURE), p
        assert len(data) > 10_000, p


def test_importing_plots_does_not_import_matplotlib():
    # matplotlib is imported inside the figure functions, so importing the package stays fast
    code = "import sys, dlcc_sym, dlcc_sym.plots; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
