"""The top and side views of the motion (plots/motion.py): their snapshots' time labels as drawn, the legend and the
colour bar that say what the snapshots are."""

from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

from dlcc_sym.io import config  # noqa: E402
from dlcc_sym.plots.motion import motion_figure, side_figure  # noqa: E402
from dlcc_sym.plots.style import keep_apart, new_figure, save_png  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def tiago():
    """TIAGo's example: its tool moves slowly at the ends and its snapshots bunch near the tool's path."""
    return config.run(config.load(EXAMPLES / "tiago.toml"))


def _time_labels(fig) -> list:
    return [t for t in fig.axes[0].texts if t.get_text().startswith("t = ")]


def _overlapping(fig, labels: list) -> list[tuple[str, str]]:
    renderer = fig.canvas.get_renderer()
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in labels]
    return [(a, b) for (a, ba), (b, bb) in itertools.combinations(boxes, 2) if ba.overlaps(bb)]


@pytest.mark.parametrize("figure", [motion_figure, side_figure])
def test_the_snapshots_time_labels_do_not_run_into_each_other(tiago, figure, tmp_path):
    """TIAGo's views printed "t = 1.15 s1.5 st = 1.85 s": the labels of close snapshots overlapped. As saved, no
    two overlap, and the first and the last snapshot keep theirs."""
    fig = figure(tiago)
    save_png(fig, tmp_path / "view.png")  # the layout as written to the PNG
    labels = _time_labels(fig)
    assert _overlapping(fig, labels) == []
    t = tiago.motion.t
    assert labels[0].get_text() == f"t = {t[0]:.3g} s" and len(labels) >= 2
    assert float(labels[-1].get_text().split()[2]) == pytest.approx(t[-1], abs=0.01)


def test_the_legend_and_colour_bar_say_what_the_snapshots_are(tiago):
    """The motion view's time-coloured wheel bars and bodies were in no legend entry; the side view had no colour
    bar for its snapshots' colours."""
    top = motion_figure(tiago)
    assert "snapshots: base, wheels (bars), arm" in [t.get_text() for t in top.legends[0].get_texts()]
    assert [ax.get_ylabel() for ax in top.axes[1:]] == ["snapshot time t [s]"]
    side = side_figure(tiago)
    assert [ax.get_ylabel() for ax in side.axes[1:]] == ["snapshot time t [s]"]


def test_keep_apart_drops_only_what_overlaps():
    """Labels on a line: the ones that would overlap a kept one go, the first and the last are kept first."""
    fig = new_figure(4, 3)
    ax = fig.add_subplot()
    ax.set_xlim(0, 10)
    xs = [0.0, 0.3, 3.0, 6.0, 9.0, 9.2]
    labels = [ax.text(x, 0.5, "label") for x in xs]
    kept = keep_apart(fig, labels)
    assert [t.get_position()[0] for t in kept] == [0.0, 3.0, 6.0, 9.2]
    assert _overlapping(fig, kept) == [] and list(ax.texts) == kept
