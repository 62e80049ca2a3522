"""Figures drawn in worker processes (`plots.workers`): they come back in order, a worker's failure or death is
one clear error, a background drawing returns at once and yields the cores, a closed drawing lets its running figure
finish, a command's workers get each job pickled at the call, and workers end with their parent."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from dlcc_sym.errors import ParameterError, PlotError  # noqa: E402
from dlcc_sym.plots.workers import WORKERS_ENV, FigureJob, draw, draw_later, figure_workers  # noqa: E402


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
