"""The figures: four non-empty PNGs per case, written with the Agg canvas; their artists (legend texts, colours,
axis limits, titles) checked against the data they show; figures drawn in worker processes come back in order, and a
worker's failure is reported."""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from dlcc_sym import BasePosition, Options, Redundancy, Support, Task, evaluate  # noqa: E402
from dlcc_sym.errors import ParameterError, PlotError  # noqa: E402
from dlcc_sym.io.presets import paper_cases  # noqa: E402
from dlcc_sym.plots.figures import case_figures  # noqa: E402
from dlcc_sym.plots.workers import WORKERS_ENV, FigureJob, draw, draw_later, figure_workers  # noqa: E402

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


# ---------------------------------------------------------------------------------------------------- artists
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
    from pathlib import Path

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


# ---------------------------------------------------------------------------------------------------- workers
def _dot(color: str):  # noqa: ANN202 (a small figure, drawn in a worker process)
    from dlcc_sym.plots.style import new_figure

    fig = new_figure(1.0, 1.0)
    fig.add_subplot().plot([0, 1], [0, 1], color=color)
    return fig


def _broken():  # noqa: ANN202
    raise ValueError("no data to draw")


def _dies():  # noqa: ANN202
    os._exit(3)


def test_workers_draw_in_order_and_report_a_failing_figure(tmp_path):
    """Each worker's PNG is the one its job asked for, the paths come back in the jobs' order; an exception in a worker
    reaches the caller as itself, with a note naming the figure, and the pool does not hang."""
    from PIL import Image

    colours = ("#ff0000", "#00aa00", "#0000ff")
    jobs = [FigureJob(_dot, (c,), tmp_path / f"dot{i}.png") for i, c in enumerate(colours)]
    assert draw(jobs, workers=2) == [job.path for job in jobs]
    for job, colour in zip(jobs, colours, strict=True):
        pixels = np.asarray(Image.open(job.path).convert("RGB")).reshape(-1, 3)
        assert (pixels == [int(colour[k:k + 2], 16) for k in (1, 3, 5)]).all(axis=1).any(), job.path.name
    with pytest.raises(ValueError, match="no data to draw") as info:
        draw([jobs[0], FigureJob(_broken, (), tmp_path / "broken.png")], workers=2)
    assert any("broken.png" in note and WORKERS_ENV in note for note in info.value.__notes__)


def test_a_worker_that_dies_is_one_clear_error(tmp_path):
    jobs = [FigureJob(_dies, (), tmp_path / "dies.png"), FigureJob(_dot, ("k",), tmp_path / "dot.png")]
    with pytest.raises(PlotError, match=f"drawing dies.png: the worker process died.*{WORKERS_ENV}=1"):
        draw(jobs, workers=2)


def _after(go: Path, color: str):  # noqa: ANN202 (waits for the caller's go, then draws a dot)
    import time

    (go.parent / f"{go.name}.{os.getpid()}.pid").write_text("")
    deadline = time.monotonic() + 30
    while not go.exists():
        if time.monotonic() > deadline:
            raise TimeoutError("the caller never said go")
        time.sleep(0.01)
    return _dot(color)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers")
def test_a_background_drawing_returns_before_its_figure_is_drawn(tmp_path, monkeypatch):
    """`draw_later(background=True)` hands even a single figure to another process and returns at once (the figure
    waits for a file the caller writes only afterwards: drawn here, it would time out); `wait()` gives the path once
    written, and a worker's error is raised by `wait()`."""
    monkeypatch.setenv(WORKERS_ENV, "2")
    go = tmp_path / "go"
    drawing = draw_later([FigureJob(_after, (go, "#ff0000"), tmp_path / "late.png")], background=True)
    assert not (tmp_path / "late.png").exists()
    go.write_text("")
    assert drawing.wait() == [tmp_path / "late.png"] and (tmp_path / "late.png").stat().st_size > 0
    pids = {int(f.name.split(".")[1]) for f in tmp_path.glob("go.*.pid")}
    assert pids and os.getpid() not in pids
    with pytest.raises(ValueError, match="no data to draw"):
        draw_later([FigureJob(_broken, (), tmp_path / "broken.png")], background=True).wait()


def _wait_for(pattern: str, folder: Path) -> int:
    """The pid in the first `pattern` file of `folder` (a job's worker writes it when it starts)."""
    import time

    deadline = time.monotonic() + 30
    while not list(folder.glob(pattern)):
        assert time.monotonic() < deadline, f"no worker started ({pattern})"
        time.sleep(0.01)
    return int(next(folder.glob(pattern)).name.split(".")[1])


def _gone(pid: int) -> bool:
    stat = Path(f"/proc/{pid}/stat")
    return not stat.exists() or stat.read_text().split()[2] == "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_closing_a_drawing_lets_its_running_figure_finish(tmp_path, monkeypatch):
    """After an error elsewhere `dlcc optimize` closes the drawings it started: a figure being drawn is finished (a
    worker killed mid-write left a truncated PNG), whole; one that does not finish in CLOSE_SECONDS is stopped."""
    import threading
    import time

    from PIL import Image

    import dlcc_sym.plots.workers as workers

    monkeypatch.setenv(WORKERS_ENV, "2")
    go = tmp_path / "go"
    drawing = draw_later([FigureJob(_after, (go, "#00aa00"), tmp_path / "a.png")], background=True)
    _wait_for("go.*.pid", tmp_path)
    closer = threading.Thread(target=drawing.close)
    closer.start()
    time.sleep(0.2)
    assert closer.is_alive()  # waiting for the running figure
    go.write_text("")
    closer.join(30)
    assert not closer.is_alive() and Image.open(tmp_path / "a.png").size == (120, 120)
    monkeypatch.setattr(workers, "CLOSE_SECONDS", 0.5)
    never = tmp_path / "never"
    with draw_later([FigureJob(_after, (never, "k"), tmp_path / "b.png")], background=True):
        pid = _wait_for("never.*.pid", tmp_path)
    deadline = time.monotonic() + 10
    while not _gone(pid) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert _gone(pid) and not (tmp_path / "b.png").exists() and not list(tmp_path.glob(".*.tmp"))


def _niceness(record: Path):  # noqa: ANN202 (writes its process's niceness, then draws a dot)
    record.write_text(str(os.nice(0)))
    return _dot("k")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers")
def test_background_workers_yield_the_cores_to_the_caller(tmp_path, monkeypatch):
    """A background drawing's workers run niced (the optimiser's next solve keeps its core: on 2 cores the figures
    had delayed `dlcc optimize`'s result table); a drawing that is waited for at once is not niced."""
    from dlcc_sym.plots.workers import BACKGROUND_NICE

    monkeypatch.setenv(WORKERS_ENV, "2")
    mine = os.nice(0)
    draw_later([FigureJob(_niceness, (tmp_path / "bg",), tmp_path / "bg.png")], background=True).wait()
    draw([FigureJob(_niceness, (tmp_path / f"fg{i}",), tmp_path / f"fg{i}.png") for i in range(2)])
    assert int((tmp_path / "bg").read_text()) == min(mine + BACKGROUND_NICE, 19)
    assert int((tmp_path / "fg0").read_text()) == int((tmp_path / "fg1").read_text()) == mine


def _pid_dot(record: Path, color: str):  # noqa: ANN202 (writes its process id, then draws a dot)
    record.write_text(str(os.getpid()))
    return _dot(color)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers")
def test_a_commands_workers_draw_every_drawing_it_hands_them(tmp_path, monkeypatch):
    """`start_workers` forks the command's workers once, niced, before the data exists: each drawing's jobs go to
    them pickled (a job made after the fork is drawn, by one of the same processes, not by this one), the paths
    come back in order, a failing figure is raised by its own drawing's `wait()` with its note, and the next
    drawing is still drawn; with one worker there are none (the figures are drawn here)."""
    from dlcc_sym.plots.workers import BACKGROUND_NICE, start_workers

    monkeypatch.setenv(WORKERS_ENV, "2")
    with start_workers(background=True) as workers:
        first = draw_later([FigureJob(_pid_dot, (tmp_path / f"a{i}", "k"), tmp_path / f"a{i}.png") for i in range(3)],
                           pool=workers)
        broken = draw_later([FigureJob(_broken, (), tmp_path / "broken.png")], pool=workers)
        last = draw_later([FigureJob(_niceness, (tmp_path / "nice",), tmp_path / "b.png")], pool=workers)
        assert first.wait() == [tmp_path / f"a{i}.png" for i in range(3)]
        with pytest.raises(ValueError, match="no data to draw") as info:
            broken.wait()
        assert any("broken.png" in note for note in info.value.__notes__)
        assert last.wait() == [tmp_path / "b.png"] and (tmp_path / "b.png").stat().st_size > 0
        pids = {int((tmp_path / f"a{i}").read_text()) for i in range(3)}
        assert os.getpid() not in pids and pids <= {p.pid for p in workers.pool._processes.values()}
    assert int((tmp_path / "nice").read_text()) == min(os.nice(0) + BACKGROUND_NICE, 19)
    monkeypatch.setenv(WORKERS_ENV, "1")
    assert start_workers() is None


class _PickledWhere:
    """Records the thread that pickles it (a lazy Result is filled as it is read: pickled by another thread while the
    caller reads it, it can be caught half-filled)."""

    threads: list[str] = []

    def __getstate__(self) -> dict:
        import threading

        _PickledWhere.threads.append(threading.current_thread().name)
        return {}


def _dot_of(_obj: object):  # noqa: ANN202
    return _dot("k")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers")
def test_a_commands_workers_get_each_job_pickled_at_the_call(tmp_path, monkeypatch):
    """The jobs handed to a command's workers are pickled in the caller's thread when `draw_later` is called, not
    later by the pool's feeder thread (which raced the caller's own reads of the same lazy Results: a compare figure
    failed with "'Capacity' object has no attribute 'allowable'")."""
    import threading

    from dlcc_sym.plots.workers import start_workers

    monkeypatch.setenv(WORKERS_ENV, "2")
    _PickledWhere.threads.clear()
    with start_workers() as workers:
        drawing = draw_later([FigureJob(_dot_of, (_PickledWhere(),), tmp_path / "a.png")], pool=workers)
        assert _PickledWhere.threads == [threading.current_thread().name]  # already, and here
        assert drawing.wait() == [tmp_path / "a.png"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers")
def test_a_dead_command_worker_is_one_clear_error_then_and_later(tmp_path, monkeypatch):
    from dlcc_sym.plots.workers import start_workers

    monkeypatch.setenv(WORKERS_ENV, "2")
    with start_workers() as workers:
        with pytest.raises(PlotError, match=f"drawing dies.png: the worker process died.*{WORKERS_ENV}=1"):
            draw_later([FigureJob(_dies, (), tmp_path / "dies.png")], pool=workers).wait()
        with pytest.raises(PlotError, match=f"drawing dot.png: the figure workers are gone.*{WORKERS_ENV}=1"):
            draw_later([FigureJob(_dot, ("k",), tmp_path / "dot.png")], pool=workers)


def test_background_drawing_with_one_worker_draws_here(tmp_path, monkeypatch):
    """DLCC_FIGURE_WORKERS=1 means in this process, background or not."""
    monkeypatch.setenv(WORKERS_ENV, "1")
    drawing = draw_later([FigureJob(_dot, ("k",), tmp_path / "here.png")], background=True)
    assert (tmp_path / "here.png").exists() and drawing.wait() == [tmp_path / "here.png"]


def test_worker_count_from_the_environment(monkeypatch):
    monkeypatch.setenv(WORKERS_ENV, "3")
    assert figure_workers(5) == 3 and figure_workers(2) == 2  # never more workers than figures
    monkeypatch.setenv(WORKERS_ENV, "0")
    assert figure_workers(5) == 1  # in this process
    for bad in ("two", "-1"):
        monkeypatch.setenv(WORKERS_ENV, bad)
        with pytest.raises(ParameterError, match=WORKERS_ENV):
            figure_workers(5)


KILLED_PARENT = """
import os, sys, time
from pathlib import Path
from dlcc_sym.plots.workers import FigureJob, draw

def slow(folder):
    (folder / f"{os.getpid()}.pid").write_text("")
    time.sleep(60)

folder = Path(sys.argv[1])
draw([FigureJob(slow, (folder,), folder / "a.png"), FigureJob(slow, (folder,), folder / "b.png")], workers=2)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_end_when_their_parent_is_killed(tmp_path):
    """`kill` of a dlcc drawing figures used to leave its worker processes asleep forever."""
    import signal
    import time

    parent = subprocess.Popen([sys.executable, "-c", KILLED_PARENT, str(tmp_path)])
    try:
        deadline = time.monotonic() + 30
        while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline and parent.poll() is None:
            time.sleep(0.05)
        workers = [int(p.stem) for p in tmp_path.glob("*.pid")]
        assert len(workers) == 2
    finally:
        parent.send_signal(signal.SIGTERM)
        parent.wait(10)
    deadline = time.monotonic() + 10

    def alive(pid: int) -> bool:  # a zombie (ended, not yet reaped by init) counts as ended
        try:
            return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
        except FileNotFoundError:
            return False

    while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [pid for pid in workers if alive(pid)]
    for pid in left:  # do not leave them behind when the test fails
        os.kill(pid, signal.SIGKILL)
    assert not left
