"""The figures of one case (`plots.figures`, `plots.motion`): four non-empty PNGs per case, written with the Agg
canvas; their artists (legend texts, colours, axis limits, titles) checked against the data they show."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
from dlcc_sym import BasePosition, Options, Redundancy, Support, Task, evaluate  # noqa: E402
from dlcc_sym.io.presets import paper_cases  # noqa: E402
from dlcc_sym.plots.figures import case_figures  # noqa: E402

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
    code = "import sys, dlcc_sym, dlcc_sym.plots.figures; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _ten_link_result():
    """A random 10-link arm (12 motors) on a short 6-point path, evaluated on CasADi's VM (no 15 s compile)."""
    from conftest import random_robot

    from dlcc_sym import JointAngles
    from dlcc_sym.chain.structure import get_model, structure_of

    n = 10
    robot = random_robot(n, np.random.default_rng(3))
    red = Redundancy(BasePosition(), JointAngles(tuple(range(3, n + 1))))
    probe = Task(waypoints=((0.0,) * (n + 2), (1.0,) * (n + 2)), durations=(2.0,), grid=6)
    model = get_model(structure_of(robot, probe, red))

    def task_vector(q: np.ndarray) -> tuple[float, ...]:
        return tuple(np.asarray(model.kinematics(q, robot.parameter_vector())[0]).ravel())

    start = np.r_[0.0, 0.0, 0.0, 0.3, 0.5, np.full(n - 2, 0.2)]
    end = np.r_[0.3, 0.2, 0.0, 0.5, 0.4, np.full(n - 2, 0.25)]
    task = Task(waypoints=(task_vector(start), task_vector(end)), durations=(2.0,), grid=6)
    return evaluate(robot, task, red, name="ten")


def _typeset(label: str) -> list[tuple[str, float, float]]:
    """(character, font size, vertical offset) of every glyph mathtext lays out for `label`."""
    from matplotlib.mathtext import MathTextParser

    glyphs = MathTextParser("path").parse(label, dpi=100).glyphs
    return [(chr(g[2]), g[1], g[-1]) for g in glyphs]  # (font, size, char code, ..., x offset, y offset)


def test_ten_links_get_whole_subscripts_and_distinct_colours(monkeypatch):
    """With 10+ links θ₁₀ must be typeset with both digits in the subscript (not θ₁ followed by a 0), and every
    motor line must have its own colour (the 8-colour palette used to repeat from joint 9 on)."""
    from matplotlib.colors import to_hex

    from dlcc_sym.plots.figures import allowable_load_figure, joints_figure

    monkeypatch.setenv("DLCC_BACKEND", "vm")
    res = _ten_link_result()
    ang = joints_figure(res).axes[0]
    theta_lines = [ln for ln in ang.get_lines() if ln.get_label().startswith(r"$\theta")][1:]  # θ1..θ10
    assert len(theta_lines) == 10
    for i, line in enumerate(theta_lines, start=1):
        digits = [(size, oy) for ch, size, oy in _typeset(line.get_label()) if ch.isdigit()]
        assert "".join(ch for ch, *_ in _typeset(line.get_label()) if ch.isdigit()) == str(i)
        assert len(set(digits)) == 1, f"θ{i}: its digits are set at different sizes or heights: {digits}"
    assert len({to_hex(ln.get_color()) for ln in theta_lines}) == 10
    top = allowable_load_figure(res).axes[0]
    motor_lines = [ln for ln in top.get_lines() if ln.get_label().startswith(("joint ", "wheel "))]
    assert len(motor_lines) == 12
    colours = {to_hex(ln.get_color()) for ln in motor_lines}
    assert len(colours) == 12 and "#d62728" not in colours  # red stays the limit's colour


def test_one_point_grid_shows_the_motion_time_and_the_whole_annotation(cases, monkeypatch):
    """grid = 1: one point at t = 0. The time axis used to be matplotlib's default ±0.05 s around it, with the
    m_load annotation placed outside; it must span the motion's duration and hold the whole annotation box."""
    from dlcc_sym.plots.figures import allowable_load_figure, joints_figure, torques_figure

    monkeypatch.setenv("DLCC_BACKEND", "vm")
    c = cases["case2"]
    res = evaluate(c.robot, dataclasses.replace(c.task, grid=1), c.redundancy, c.options, name="one")
    duration = c.task.duration
    fig = allowable_load_figure(res)
    for f in (fig, joints_figure(res), torques_figure(res)):
        lo, hi = f.axes[0].get_xlim()
        assert lo <= 0.0 and hi >= duration and hi - lo <= 1.2 * duration
    fig.canvas.draw()
    ax = fig.axes[0]
    (note,) = [a for a in ax.texts if a.get_text().startswith(("m_load", "unrealizable"))]
    box = note.get_bbox_patch().get_window_extent()
    frame = ax.get_window_extent()
    assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1


def test_titles_list_the_arm_motors_in_joint_order(monkeypatch):
    """three_link: joint 1 has the 80 N·m / 3 rad/s motor, joints 2–3 the 40 N·m / 4 rad/s one. The title used to
    list the motors sorted as text (40 before 80), i.e. out of joint order and without saying which is which."""

    from dlcc_sym.io import config
    from dlcc_sym.plots.figures import torques_figure

    monkeypatch.setenv("DLCC_BACKEND", "vm")
    case = config.load(Path(__file__).parents[2] / "examples" / "three_link.toml")
    res = evaluate(case.robot, dataclasses.replace(case.task, grid=6), case.redundancy, case.options)
    title = torques_figure(res)._suptitle.get_text().replace("\n", " ")
    listed = {}
    for first, last, torque, speed in re.findall(r"joints? (\d+)(?:–(\d+))?: ([\d.]+) N·m / ([\d.]+) rad/s", title):
        for j in range(int(first), int(last or first) + 1):
            listed[j] = (float(torque), float(speed))
    motors = case.robot.arm_motors
    assert listed == {j: (m.stall_torque, m.no_load_speed) for j, m in enumerate(motors, start=1)}
    assert motors[0].stall_torque == 80.0


def test_figures_show_the_support_the_zmp_and_each_limit(cases):
    """The motion figure draws the ZMP at m_load and the support polygon; the allowable-load figure has one curve per
    support limit, equal to that limit's allowable load (read back from the artists)."""
    import matplotlib

    matplotlib.use("Agg")
    from dlcc_sym.plots.figures import allowable_load_figure
    from dlcc_sym.plots.motion import motion_figure

    c = cases["case1"]
    footprint = ((0.0, -0.25), (0.0, 0.25), (0.5, 0.2), (0.5, -0.2))
    robot = dataclasses.replace(c.robot, support=Support(footprint, h_base=0.25, h_arm=0.6, mu=0.8))
    res = evaluate(robot, c.task, c.redundancy, Options(counted="arm+tipover"))
    fig = motion_figure(res)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    zmp = next(ln for label, ln in lines.items() if label.startswith("ZMP with m_load"))
    np.testing.assert_allclose(np.column_stack(zmp.get_data()), res.balance.zmp(res.m_load))
    polygons = [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == ":" and len(ln.get_xdata()) == 5]
    assert polygons  # a closed quadrilateral per snapshot
    fig = allowable_load_figure(res)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    tip = lines["tip-over (min over the support edges)"]
    np.testing.assert_allclose(tip.get_ydata(), res.capacity.allowable_of("tipover"))
    assert "traction (min over the drive wheels) (not counted)" in lines


def test_the_allowable_load_figure_shows_the_guaranteed_band(case1, tmp_path):
    """With tolerances the allowable-load figure fills the band from the nominal per-point minimum down to the
    guaranteed one (read back from the artists) and marks the guaranteed load where it is decided."""
    from matplotlib.collections import PolyCollection

    from dlcc_sym.io.presets import PAPER_TOLERANCES
    from dlcc_sym.pipeline.guaranteed import guaranteed
    from dlcc_sym.plots.figures import allowable_load_figure

    g = guaranteed(case1, PAPER_TOLERANCES)
    ax = allowable_load_figure(case1, g).axes[0]
    band = next(c for c in ax.collections if isinstance(c, PolyCollection)
                and c.get_label().startswith("guaranteed band"))
    vertices = band.get_paths()[0].vertices
    t, nominal, robust = case1.motion.t, case1.capacity.allowable_min, g.capacity.allowable_min
    finite = np.flatnonzero(np.isfinite(nominal) & np.isfinite(robust))
    for k in finite[[0, finite.size // 2, -1]]:  # the band spans [guaranteed, nominal] at each point
        ys = vertices[np.isclose(vertices[:, 0], t[k]), 1]
        assert ys.min() == pytest.approx(robust[k]) and ys.max() == pytest.approx(nominal[k])
    assert np.all(robust <= nominal + 1e-12) and np.any(robust < nominal)
    star = next(ln for ln in ax.get_lines() if ln.get_label().startswith("guaranteed = "))
    assert (star.get_xdata()[0], star.get_ydata()[0]) == (g.limiting.t, g.m_load)
    assert not any(c.get_label().startswith("guaranteed") for c in allowable_load_figure(case1).axes[0].collections)
    paths = case_figures(case1, tmp_path, g)
    assert paths[1].name == "case1_allowable_load.png" and paths[1].read_bytes().startswith(PNG_SIGNATURE)
