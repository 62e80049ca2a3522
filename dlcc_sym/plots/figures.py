"""Figures of one evaluated case: the paper's Figs 3–8 and the joint torques at capacity.

`case_figures(result, outdir)` writes four PNGs:

- ``{name}_motion.png``: the end-effector path, the path of F (and G) and snapshots of the robot (Figs 3/6);
- ``{name}_allowable_load.png``: the allowable load per joint along the trajectory, its minimum, m_load (Figs 4/7);
- ``{name}_joints.png``: base heading and arm joint angles and rates, and the mount point F (Figs 5/8);
- ``{name}_torques.png``: each joint's torque at capacity, tau_nl + m_load·tau_l, inside its motor band.

`draw(jobs)` writes many figures (several cases', a report's) at once, in worker processes where there are cores
to spare (`DLCC_FIGURE_WORKERS`, docs/design.md "Figures"); `draw_later(jobs)` starts them there and returns, so
the caller computes on while they are drawn.

matplotlib is imported inside the functions (importing dlcc_sym stays fast) and used through its object-oriented
API with the Agg canvas, so no global backend is switched and no pyplot state is touched.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ParameterError, PlotError
from ..pipeline.capacity import NONFINITE, NOT_FOLLOWED, OK, OVERSPEED, REASONS
from ..pipeline.evaluate import Positions, Result

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

DPI = 120
PNG_COMPRESSION = 1
"""zlib level of the PNGs: level 1 writes them in a third of the time of PIL's default 6, files ~8 % larger."""
ALLOWABLE_CLIP = 5.0
"""The allowable-load plot's y-axis ends at this multiple of m_load (the load is unbounded where tau_l ≈ 0)."""
SNAPSHOTS = 7
"""Robot snapshots drawn in the motion figure (plus the limiting configuration)."""
WORKERS_ENV = "DLCC_FIGURE_WORKERS"
"""Worker processes drawing figures: unset = one per core (at most one per figure), 0 or 1 = in this process."""
BACKGROUND_NICE = 10
"""Niceness of the workers of a background drawing (`draw_later(background=True)`): the caller's own computation
(the optimiser's next solve) keeps its core, the figures take what is left (on 2 cores they had slowed the solves
by a third and delayed the result table)."""
CLOSE_SECONDS = 30.0
"""Closing a drawing nobody waits for lets its running figures finish for this long, then terminates them."""
STALL_SECONDS = 300.0
"""A worker pool in which no figure has finished for this long is taken as hung: stopped, and reported."""

STYLE = {
    "font.size": 10,
    "axes.titlesize": 10.5,
    "axes.labelsize": 10,
    "legend.fontsize": 8.5,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "figure.titlesize": 12,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.6,
    "savefig.facecolor": "white",
}
UNREALIZABLE_COLOR = "#d62728"
LIMIT_COLOR = "#d62728"
ZMP_COLOR = "#6a3d9a"
"""The zero-moment point and the tip-over limit."""
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#17becf", "#bcbd22", "#e377c2", "#7f7f7f")
"""Joint colours, without the red kept for the limit and unrealizable points."""
WIDE_PALETTE = ("#1f77b4", "#aec7e8", "#ff7f0e", "#ffbb78", "#2ca02c", "#98df8a", "#9467bd", "#c5b0d5", "#8c564b",
                "#c49c94", "#e377c2", "#f7b6d2", "#7f7f7f", "#c7c7c7", "#bcbd22", "#dbdb8d", "#17becf", "#9edae5")
"""matplotlib's tab20 without its two reds: the joint colours of robots with more motors than PALETTE has."""


@dataclass(frozen=True)
class FigureJob:
    """One PNG: `make(*args)` builds the figure (a module-level function, so that a worker process can run it; with
    picklable args, which a command's `Workers` get pickled), written to `path`."""

    make: Callable[..., Figure]
    args: tuple[Any, ...]
    path: Path


# ---------------------------------------------------------------------------------------------------- public API
def case_jobs(result: Result, outdir: Path) -> list[FigureJob]:
    """The figures of `result` in `outdir`: motion (the top view), a URDF arm's side view, allowable load, joints,
    torques."""
    makers = (("motion", motion_figure), ("allowable_load", allowable_load_figure), ("joints", joints_figure),
              ("torques", torques_figure))
    if result.robot.urdf is not None:  # a spatial arm: the top view above, and the side view
        makers = (*makers[:1], ("side", side_figure), *makers[1:])
    result.positions  # noqa: B018 (computed here, in the caller: a worker must not build CasADi Functions, `_Pool`)
    return [FigureJob(make, (result,), Path(outdir) / f"{result.name}_{suffix}.png") for suffix, make in makers]


def case_figures(result: Result, outdir: Path) -> list[Path]:
    """Write the figures of `result` into `outdir` (created if missing) and return their paths: motion (the top
    view), allowable load, joints, torques; a URDF arm's side view too."""
    return draw(case_jobs(result, outdir))


def draw(jobs: Sequence[FigureJob], workers: int | None = None) -> list[Path]:
    """Draw and write every job's PNG (folders created if missing); return the paths in the jobs' order.

    `workers` (default: `figure_workers(len(jobs))`) > 1 draws them in that many worker processes. An exception in
    a worker is raised here, with a note naming the figure; a worker that dies or hangs raises PlotError.
    """
    return draw_later(jobs, workers).wait()


def draw_later(jobs: Sequence[FigureJob], workers: int | None = None, *, background: bool = False,
               pool: Workers | None = None) -> Drawing:
    """Start drawing `jobs` and return at once where they go to worker processes (`workers` as in `draw`), so the
    caller can compute the next figures' data meanwhile; with one worker they are drawn here, before returning.
    `background`: a single job goes to a worker process too, where there is more than one core (the caller has
    work of its own to do meanwhile). `pool`: the command's workers started early (`start_workers`), which get
    the jobs pickled. `Drawing.wait()` gives the paths, or raises what `draw` raises."""
    jobs = list(jobs)
    for folder in dict.fromkeys(job.path.parent for job in jobs):
        folder.mkdir(parents=True, exist_ok=True)
    if pool is not None:
        return Drawing(jobs, pool.submit(jobs))
    count = figure_workers(len(jobs)) if workers is None else min(workers, len(jobs))
    elsewhere = count > 1 or (background and bool(jobs) and workers is None and figure_workers(2) > 1)
    if not elsewhere:
        for job in jobs:
            _draw_job(job)
        return Drawing(jobs)
    return Drawing(jobs, _Pool(jobs, count, BACKGROUND_NICE if background else 0))


class Drawing:
    """Figures being drawn (`draw_later`). `wait()` returns their paths once all are written; `close()` stops the
    workers of a drawing nobody will wait for (after an error elsewhere). A context manager that closes."""

    def __init__(self, jobs: list[FigureJob], pool: _Pool | _Batch | None = None) -> None:
        self.jobs, self._pool = jobs, pool

    def wait(self) -> list[Path]:
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.finish()
        return [job.path for job in self.jobs]

    def close(self) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.stop()

    def __enter__(self) -> Drawing:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def figure_workers(jobs: int) -> int:
    """Worker processes for `jobs` figures: $DLCC_FIGURE_WORKERS if set, else one per core where processes can be
    forked (Linux), at most one per figure; 1 means in this process."""
    text = os.environ.get(WORKERS_ENV, "").strip()
    if text:
        try:
            wanted = int(text)
        except ValueError:
            wanted = -1
        if wanted < 0:
            raise ParameterError(f"{WORKERS_ENV}={text!r}: not a whole number >= 0 (0 or 1 draws the figures in "
                                 "this process, N in N worker processes)")
    elif sys.platform.startswith("linux"):
        from ..compiled.build import cores

        wanted = cores()
    else:  # spawned workers would each import matplotlib again: not worth it for a few figures
        wanted = 1
    return max(1, min(wanted, jobs))


# ---------------------------------------------------------------------------------------------------- workers
_WORKER_JOBS: list[FigureJob] = []
"""The jobs of the pool this worker process belongs to (set by _init_worker; inherited, not pickled, when forked)."""


def _init_worker(jobs: list[FigureJob], parent: int, nice: int = 0) -> None:
    global _WORKER_JOBS
    _WORKER_JOBS = jobs
    _exit_with(parent)
    if nice and hasattr(os, "nice"):
        with contextlib.suppress(OSError):
            os.nice(nice)


def _exit_with(parent: int) -> None:
    """End this worker when process `parent` ends: a worker whose parent is killed would otherwise wait for work
    forever (it holds the work queue's pipe open itself)."""
    import signal

    if sys.platform.startswith("linux"):
        import ctypes
        from contextlib import suppress

        with suppress(OSError, AttributeError):  # the kernel sends SIGTERM when the parent ends
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG
        if os.getppid() != parent:  # it ended before that
            os._exit(1)
        return
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="dlcc-parent-watch", daemon=True).start()


def _draw_indexed(i: int) -> None:
    _draw_job(_WORKER_JOBS[i])


def _draw_pickled(data: bytes) -> None:
    import pickle

    _draw_job(pickle.loads(data))


def _draw_job(job: FigureJob) -> None:
    import matplotlib

    with matplotlib.rc_context(STYLE):
        _save(job.make(*job.args), job.path)


_IMPORTING: list[Any] = []
"""The thread started by `import_soon`, joined before a pool forks."""


def import_soon() -> None:
    """Import matplotlib (what the workers draw with) in a background thread now, while the caller computes: the
    forked workers inherit it, and the ~0.8 s of imports no longer delay the fork (`dlcc optimize` calls this at
    its start when it has no `Workers`, i.e. draws in this process: the thread's Python slows the caller's own, a
    convoy on the GIL with its many short CasADi calls)."""
    import threading

    if not _IMPORTING and "matplotlib.backends.backend_agg" not in sys.modules:
        thread = threading.Thread(target=_import_quietly, name="dlcc-import-matplotlib", daemon=True)
        _IMPORTING.append(thread)
        thread.start()


def _import_quietly() -> None:
    with contextlib.suppress(Exception):  # a failing import is raised again, clearly, where the figures start
        _import_matplotlib()


def _import_matplotlib() -> None:
    import matplotlib.figure  # noqa: F401
    from matplotlib.backends import backend_agg  # noqa: F401


def _executor(count: int, initializer: Callable[..., None], initargs: tuple[Any, ...]) -> Any:
    """A process pool of `count` figure workers, forked on Linux (elsewhere the platform's default start)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else None)
    return ProcessPoolExecutor(count, mp_context=context, initializer=initializer, initargs=initargs)


class _Pool:
    """`jobs` drawn in `count` processes (forked on Linux: the jobs and the imported modules are inherited, so the
    jobs are taken as they are when the pool starts).

    A job must not build a CasADi Function in the worker: CasADi releases the GIL and builds under its own global
    lock, so a fork while another thread of the parent builds one (`nlp_build.compile_ahead`) leaves that lock held
    in the child for good. The jobs' data is computed before they are handed over (`case_jobs` reads
    `Result.positions`, whose mapped Functions are built on first read)."""

    def __init__(self, jobs: list[FigureJob], count: int, nice: int = 0) -> None:
        for thread in _IMPORTING:  # never fork in the middle of an import (its locks would stay held in the child)
            thread.join()
        _import_matplotlib()  # imported once here, inherited by the forked workers

        count = min(count, len(jobs))
        self.jobs, self.count = jobs, count
        self.pool = _executor(count, _init_worker, (jobs, os.getpid(), nice))
        self.futures = [self.pool.submit(_draw_indexed, i) for i in range(len(jobs))]

    def finish(self) -> None:
        """Wait for every figure; raise the first error (a worker's exception, a dead or hung worker)."""
        try:
            _finish(self.jobs, self.futures, self.pool, self.count)
            self.pool.shutdown(wait=True, cancel_futures=True)
        finally:
            self.pool.shutdown(wait=False, cancel_futures=True)

    def stop(self) -> None:
        """Cancel the figures not started; let the running ones finish (a figure is never left half-written), for
        at most CLOSE_SECONDS, then terminate the workers."""
        _shutdown(self.pool)


class Workers:
    """A command's figure workers, forked when the command starts, before it starts any thread (the NLP builds of
    `nlp_build.compile_ahead`): each imports matplotlib itself while the command computes, on another core and
    without the parent's GIL (imported in a thread of the parent, ~0.6 s of Python, it had slowed the optimiser's
    CasADi calls by as much), and the jobs are pickled to them as they come (`draw_later(jobs, pool=...)`: a
    figure's data is ~50 kB). `close()` ends them (in a `with` block, at its end)."""

    def __init__(self, count: int, nice: int = 0) -> None:
        self.count = count
        self.pool = _executor(count, _init_early, (os.getpid(), nice))
        self.pool.submit(int)  # forked now (a fork context starts every worker at the first submit)

    def submit(self, jobs: list[FigureJob]) -> _Batch:
        import pickle
        from concurrent.futures.process import BrokenProcessPool

        try:
            # pickled here, in the caller's thread, at the call: the pool's feeder thread would pickle them later,
            # while the caller goes on reading (and so filling) the same lazy Results (`pipeline.lazy`), and an
            # object caught half-filled arrived without the field (a compare figure failed that way)
            futures = [self.pool.submit(_draw_pickled, pickle.dumps(job)) for job in jobs]
        except (BrokenProcessPool, RuntimeError) as exc:  # a worker died before (reported by that drawing)
            raise PlotError(f"drawing {jobs[0].path.name if jobs else 'figures'}: the figure workers are gone "
                            f"({exc}); {WORKERS_ENV}=1 draws the figures in this process") from None
        return _Batch(jobs, futures, self)

    def close(self) -> None:
        """Cancel the figures not started; let the running ones finish, for at most CLOSE_SECONDS, then terminate
        the workers."""
        _shutdown(self.pool)

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_workers(*, background: bool = True) -> Workers | None:
    """The command's figure workers (`Workers`), one per core (`figure_workers`), niced when `background`; None
    where the figures are drawn in this process (one core, `DLCC_FIGURE_WORKERS=1`, or no fork)."""
    count = figure_workers(FIGURES_PER_POOL)
    if count <= 1 or not sys.platform.startswith("linux"):
        return None
    return Workers(count, BACKGROUND_NICE if background else 0)


FIGURES_PER_POOL = 64
"""`start_workers` asks `figure_workers` for this many figures: as many workers as it allows."""


def _init_early(parent: int, nice: int) -> None:
    _init_worker([], parent, nice)
    with contextlib.suppress(Exception):  # a failing import is raised again, clearly, by the first job
        _import_matplotlib()


class _Batch:
    """The futures of one drawing handed to a command's `Workers`."""

    def __init__(self, jobs: list[FigureJob], futures: list, workers: Workers) -> None:
        self.jobs, self.futures, self.workers = jobs, futures, workers

    def finish(self) -> None:
        _finish(self.jobs, self.futures, self.workers.pool, self.workers.count)

    def stop(self) -> None:
        for future in self.futures:
            future.cancel()


def _finish(jobs: list[FigureJob], futures: list, pool: Any, count: int) -> None:
    """Wait for every future of `jobs`; raise the first error (a worker's exception, a dead or hung worker)."""
    from concurrent.futures import FIRST_EXCEPTION, wait
    from concurrent.futures.process import BrokenProcessPool

    pending = set(futures)
    while pending:
        done, pending = wait(pending, timeout=STALL_SECONDS, return_when=FIRST_EXCEPTION)
        if not done:
            _stop(pool)
            raise PlotError(f"drawing the figures: none finished in {STALL_SECONDS:g} s in {count} worker "
                            f"processes (hung?); {WORKERS_ENV}=1 draws them in this process")
        if any(f.exception() is not None for f in done):
            break
    for future in futures:  # after an error: the figures not started are cancelled, the running ones finish
        future.cancel()
    wait(futures)
    for job, future in zip(jobs, futures, strict=True):
        exc = None if future.cancelled() else future.exception()
        if isinstance(exc, BrokenProcessPool):
            raise PlotError(f"drawing {job.path.name}: the worker process died ({exc}); {WORKERS_ENV}=1 "
                            "draws the figures in this process") from None
        if exc is not None:
            exc.add_note(f"(while drawing {job.path} in a worker process; {WORKERS_ENV}=1 draws the "
                         "figures in this process)")
            raise exc


def _shutdown(pool: Any) -> None:
    """Shut `pool` down: the figures not started cancelled, the running ones finished (a figure is never left
    half-written) for at most CLOSE_SECONDS, then the workers terminated."""
    import threading

    done = threading.Event()

    def shutdown() -> None:
        pool.shutdown(wait=True, cancel_futures=True)
        done.set()

    threading.Thread(target=shutdown, name="dlcc-figures-close", daemon=True).start()
    if not done.wait(CLOSE_SECONDS):
        _stop(pool)


def _stop(pool: Any) -> None:
    """Terminate a hung pool's processes (ProcessPoolExecutor has no public way to)."""
    for process in list(getattr(pool, "_processes", {}).values()):
        process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


# ---------------------------------------------------------------------------------------------------- helpers
def _figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> None:
    """Write `fig` as a PNG, drawn once: the layout done first, then one draw (savefig draws the whole figure twice,
    the first time only to run the layout); the pixels are savefig's. Written to a temporary name, then renamed."""
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
        fig.set_layout_engine("none")
    fig.patch.set_facecolor(STYLE["savefig.facecolor"])
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:  # written whole or not at all: a worker stopped mid-draw leaves no truncated PNG behind
        fig.canvas.print_png(tmp, pil_kwargs={"compress_level": PNG_COMPRESSION})
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _fmt_kg(x: float) -> str:
    if math.isinf(x):
        return "unbounded"
    return f"{x:.3f} kg" if abs(x) < 1e5 else f"{x:.3g} kg"


def _title(result: Result, what: str) -> str:
    return f"{result.name}: {what}  —  m_load = {_fmt_kg(result.capacity.m_load)}"


def _assumptions(result: Result) -> list[str]:
    """Short lines of the key assumptions behind the numbers."""
    robot, task, opts = result.robot, result.task, result.options
    links = ", ".join(f"{link.mass:g}" for link in robot.links)
    lengths = ", ".join(f"{link.length:g}" for link in robot.links)
    end = "incl. t = T" if task.include_end else "t_k = (k−1)T/m"
    arm = f"links {lengths} m, {links} kg" if robot.urdf is None else \
        f"URDF {Path(robot.urdf.path).name} ({robot.n} joints, {robot.urdf.inertia.total_mass:.3g} kg moving)"
    motion = (f"redundancy: {result.redundancy.name}; {task.time_law} time law" if result.redundancy is not None
              else f"joint trajectory {Path(task.source).name}")
    return [f"{motion}, T = {task.duration:g} s, m = {task.grid} points ({end}); counted limits: {opts.counted}",
            f"{arm}; l0 = {robot.base.l0:g} m; end-effector mass {robot.ee_mass:g} kg; "
            f"arm motors {_arm_motors(robot)}"]


def _arm_motors(robot: Any) -> str:
    """The arm motors in joint order: one entry if all are equal, else runs of equal motors by joint number."""
    specs = [f"{m.stall_torque:g} N·m / {m.no_load_speed:g} rad/s" for m in robot.arm_motors]
    if len(set(specs)) == 1:
        return specs[0]
    runs: list[tuple[int, int, str]] = []  # (first joint, last joint, motor), 1-based
    for j, spec in enumerate(specs, start=1):
        if runs and runs[-1][2] == spec:
            runs[-1] = (runs[-1][0], j, spec)
        else:
            runs.append((j, j, spec))
    return ", ".join(f"joint {a}: {spec}" if a == b else f"joints {a}–{b}: {spec}" for a, b, spec in runs)


def _suptitle(fig: Figure, result: Result, what: str) -> None:
    """Title, status (if not ok) and assumptions, wrapped to the figure's width."""
    import textwrap

    width = max(60, int(fig.get_figwidth() * 12.5))
    lines = textwrap.wrap(_title(result, what), width)
    status = result.capacity.status
    if status != "ok":
        lines += textwrap.wrap(status, width, max_lines=2, placeholder=" …")
    for line in _assumptions(result):
        lines += textwrap.wrap(line, width)
    fig.suptitle("\n".join(lines), fontsize=10, linespacing=1.35)


def _bad_points(result: Result) -> np.ndarray:
    """(m,) bool: grid points where some counted joint (or the motion itself) is unrealizable."""
    cap = result.capacity
    code = cap.code[:, cap.counted] if cap.counted.any() else cap.code
    return np.any(code != OK, axis=1) | (result.motion.code != OK)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Contiguous runs [i, j] (inclusive) where mask is True."""
    runs = []
    k = 0
    while k < mask.size:
        if mask[k]:
            j = k
            while j + 1 < mask.size and mask[j + 1]:
                j += 1
            runs.append((k, j))
            k = j + 1
        else:
            k += 1
    return runs


def _grid_step(result: Result) -> float:
    """s between grid points; a one-point grid's point owns the whole duration T (t_k = (k−1)·T/m, m = 1)."""
    t = result.motion.t
    return float(t[1] - t[0]) if t.size > 1 else result.task.duration / max(result.task.grid, 1)


def _time_span(result: Result) -> tuple[float, float]:
    """The time axis: half a grid step either side of the grid; for one point, the motion's [0, T] padded."""
    t, dt = result.motion.t, _grid_step(result)
    if t.size > 1:
        return float(t[0]) - dt / 2, float(t[-1]) + dt / 2
    return float(t[0]) - 0.05 * dt, float(t[0]) + 1.05 * dt


def _shade_bad(ax: Axes, t: np.ndarray, bad: np.ndarray, dt: float, *, label: bool = False) -> None:
    """Shade the time spans of unrealizable points (half a grid step dt either side)."""
    for i, (a, b) in enumerate(_runs(bad)):
        ax.axvspan(t[a] - dt / 2, t[b] + dt / 2, color=UNREALIZABLE_COLOR, alpha=0.10, lw=0,
                   label="unrealizable points" if label and i == 0 else None)


def _mark_limit_time(ax: Axes, result: Result) -> None:
    lim = result.capacity.limiting
    if lim is not None and math.isfinite(result.capacity.m_load):
        ax.axvline(lim.t, color=LIMIT_COLOR, ls=":", lw=1.0, alpha=0.8)


def _k_axis(ax: Axes, t: np.ndarray) -> None:
    """A secondary x-axis on top with the 1-based grid index k (the grid is uniform)."""
    if t.size < 2:
        return
    dt = float(t[1] - t[0])
    t0 = float(t[0])
    sec = ax.secondary_xaxis("top", functions=(lambda x: (x - t0) / dt + 1, lambda k: (k - 1) * dt + t0))
    sec.set_xlabel("grid point k", fontsize=9)
    sec.tick_params(labelsize=8)


def _time_limits(ax: Axes, result: Result) -> None:
    ax.set_xlim(*_time_span(result))


def joint_colors(count: int) -> list[Any]:
    """`count` distinct colours for the motors (arm joints 1..n, then the wheels), none of them the limit's red.

    PALETTE up to 8 motors, WIDE_PALETTE up to 18; beyond that evenly spaced hues outside the red band,
    alternately dark and light so that neighbours differ in two ways.
    """
    if count <= len(PALETTE):
        return list(PALETTE[:count])
    if count <= len(WIDE_PALETTE):
        return list(WIDE_PALETTE[:count])
    from matplotlib.colors import hsv_to_rgb

    hues = np.linspace(0.06, 0.94, count)
    return [tuple(hsv_to_rgb((h, 0.85, 0.6 if i % 2 else 0.95))) for i, h in enumerate(hues)]


def _theta(i: int, *, rate: bool = False) -> str:
    """mathtext for θ_i (or its rate): the subscript braced, so θ_10 is not typeset as θ₁0."""
    return rf"$\dot\theta_{{{i}}}$" if rate else rf"$\theta_{{{i}}}$"


def _joint_label(name: str) -> str:
    return name.replace("joint", "joint ").replace("wheel_", "wheel ")


# ---------------------------------------------------------------------------------------------------- 1. motion
def _base_outline(result: Result) -> dict[str, np.ndarray]:
    """The base drawn in its own frame (x forward from G along the heading, y to the left), metres."""
    b = result.robot.base
    r, w = b.wheel_radius, b.half_track
    tw = max(0.25 * r, 0.03 * w)  # wheel tyre width as drawn
    half = max(w - tw, 0.5 * w)  # body half-width, inside the wheels
    rear = max(1.4 * r, 0.3 * b.l0)
    front = b.l0 + max(0.25 * b.l0, 0.5 * r)
    body = np.array([[-rear, -half], [front, -half], [front, half], [-rear, half], [-rear, -half]])
    wheel = np.array([[-r, -tw / 2], [r, -tw / 2], [r, tw / 2], [-r, tw / 2], [-r, -tw / 2]])
    out = {
        "body": body,
        "wheel_right": wheel + [0.0, -w],
        "wheel_left": wheel + [0.0, w],
        "axle": np.array([[0.0, -w], [0.0, w]]),
    }
    sup = result.robot.support
    if sup is not None:  # the support polygon, closed, counter-clockwise
        corners = [e.a for e in sup.edges]
        out["support"] = np.array([*corners, corners[0]])
    return out


def _place(points: np.ndarray, centre: np.ndarray, heading: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    rot = np.array([[c, -s], [s, c]])
    return points @ rot.T + centre


def _draw_robot(ax: Axes, outline: dict[str, np.ndarray], joints: np.ndarray, centre: np.ndarray, heading: float,
                color: Any, *, lw: float = 1.4, alpha: float = 1.0, zorder: float = 2.0, fill: float = 0.06) -> None:
    body = _place(outline["body"], centre, heading)
    ax.fill(body[:, 0], body[:, 1], color=color, alpha=fill * alpha, lw=0, zorder=zorder)
    ax.plot(body[:, 0], body[:, 1], color=color, lw=0.9 * lw, alpha=0.8 * alpha, zorder=zorder)
    for side in ("wheel_right", "wheel_left"):
        wheel = _place(outline[side], centre, heading)
        ax.fill(wheel[:, 0], wheel[:, 1], color=color, alpha=0.85 * alpha, lw=0, zorder=zorder + 0.1)
    if "support" in outline:
        poly = _place(outline["support"], centre, heading)
        ax.plot(poly[:, 0], poly[:, 1], color=color, lw=0.8 * lw, ls=":", alpha=0.9 * alpha, zorder=zorder)
    axle = _place(outline["axle"], centre, heading)
    ax.plot(axle[:, 0], axle[:, 1], color=color, lw=0.7 * lw, ls="--", alpha=0.7 * alpha, zorder=zorder)
    ax.plot(*centre, marker="+", ms=6, color=color, alpha=alpha, zorder=zorder + 0.2)
    ax.plot(joints[:, 0], joints[:, 1], color=color, lw=2.0 * lw, alpha=alpha, solid_capstyle="round",
            zorder=zorder + 0.3)
    ax.plot(joints[:-1, 0], joints[:-1, 1], "o", ms=4.5, mfc="white", mec=color, mew=1.2, alpha=alpha,
            zorder=zorder + 0.4)
    ax.plot(joints[-1, 0], joints[-1, 1], "s", ms=3.5, color=color, alpha=alpha, zorder=zorder + 0.4)


def _snapshot_indices(pos: Positions, drawable: np.ndarray, limit_k: int | None) -> list[int]:
    """About SNAPSHOTS grid points spread evenly along the path travelled (tip and F), first and last included.

    Spacing by distance rather than time keeps snapshots apart where a smooth time law starts and ends slowly.
    An interior snapshot that would sit on the limiting configuration (drawn separately) is dropped.
    """
    good = np.flatnonzero(drawable)
    if good.size == 0:
        return []
    tip = pos.joints[good, -1, :]
    mount = pos.mount[good]
    step = np.linalg.norm(np.diff(tip, axis=0), axis=1) + np.linalg.norm(np.diff(mount, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    if s[-1] <= 0:
        picks = [0]
    else:
        targets = np.linspace(0.0, s[-1], min(SNAPSHOTS, good.size))
        picks = sorted({int(np.argmin(np.abs(s - x))) for x in targets})
    ks = [int(good[i]) for i in picks]
    if limit_k is not None and ks:
        sl = s[np.searchsorted(good, limit_k)] if limit_k in good else None
        gap = 0.3 * s[-1] / max(SNAPSHOTS - 1, 1)
        ks = [k for k, i in zip(ks, picks, strict=True)
              if sl is None or abs(s[i] - sl) > gap or k in (ks[0], ks[-1])]
    return ks


def motion_figure(result: Result) -> Figure:
    """Snapshots of the robot with the end-effector path and the path of F (paper Figs 3/6)."""
    import matplotlib as mpl

    pos = result.positions
    mot = result.motion
    t = mot.t
    m = t.size
    tip = pos.joints[:, -1, :]
    finite = np.all(np.isfinite(pos.joints.reshape(m, -1)), axis=1) & np.isfinite(pos.theta0)
    drawable = finite & ~np.isin(mot.code, (NOT_FOLLOWED, NONFINITE))
    bad = _bad_points(result)
    outline = _base_outline(result)

    fig = _figure(10.0, 7.4)
    ax = fig.add_subplot()
    cmap = mpl.colormaps["viridis"]
    norm = mpl.colors.Normalize(vmin=float(t[0]), vmax=float(t[-1]) if m > 1 else float(t[0]) + result.task.duration)

    lim = result.capacity.limiting
    show_limit = lim is not None and math.isfinite(result.capacity.m_load) and bool(drawable[lim.row])
    for k in _snapshot_indices(pos, drawable, lim.row if show_limit and lim is not None else None):
        _draw_robot(ax, outline, pos.joints[k], pos.centre[k], pos.theta0[k], cmap(norm(t[k]) * 0.9),
                    alpha=0.85, zorder=2)
        ax.annotate(f"t = {t[k]:.3g} s", pos.joints[k, -1], xytext=(5, -12), textcoords="offset points",
                    fontsize=7.5, color=cmap(norm(t[k]) * 0.9))

    # the desired straight task path through the waypoints, then the realised paths
    if result.redundancy is not None:  # a joint trajectory commands no end-effector path
        wp = np.asarray(result.task.waypoints, dtype=float)
        ax.plot(wp[:, 0], wp[:, 1], color="0.55", lw=1.0, ls=(0, (4, 3)), zorder=3,
                label="commanded end-effector path")
    f = np.where(drawable[:, None], pos.mount, np.nan)
    g = np.where(drawable[:, None], pos.centre, np.nan)
    e = np.where(drawable[:, None], tip, np.nan)
    ax.plot(g[:, 0], g[:, 1], color="#8c564b", lw=1.0, ls="-.", zorder=4, label="path of G (axle centre)")
    ax.plot(f[:, 0], f[:, 1], color="#1f77b4", lw=1.6, marker=".", ms=4, zorder=4, label="path of F (arm mount)")
    ax.plot(e[:, 0], e[:, 1], color="black", lw=1.6, marker=".", ms=4, zorder=4, label="end-effector path")
    bal = result.balance
    if bal is not None:  # the ZMP without load and at m_load; the dotted polygons are the support at each snapshot
        z0 = np.where(drawable[:, None], bal.zmp_nl, np.nan)
        ax.plot(z0[:, 0], z0[:, 1], color=ZMP_COLOR, lw=1.0, ls=":", zorder=4, label="ZMP without load")
        load = result.capacity.m_load
        if math.isfinite(load) and load > 0:
            z = np.where(drawable[:, None], bal.zmp(load), np.nan)
            ax.plot(z[:, 0], z[:, 1], color=ZMP_COLOR, lw=1.6, zorder=4,
                    label=f"ZMP with m_load = {_fmt_kg(load)} (support polygon dotted)")
    if bad.any():
        shown = bad & drawable
        pts = tip[shown]
        ax.plot(pts[:, 0], pts[:, 1], "x", color=UNREALIZABLE_COLOR, ms=7, mew=1.6, zorder=6,
                label=f"unrealizable points ({int(bad.sum())} of {m})")
        lost = bad & ~drawable  # the motion left the task there: mark the commanded positions instead
        if lost.any():
            ref = pos.commanded_tip[lost]
            ax.plot(ref[:, 0], ref[:, 1], "o", mfc="none", mec=UNREALIZABLE_COLOR, ms=6, mew=1.2, zorder=6,
                    label=f"task not followed ({int(lost.sum())} points, at the commanded position)")

    if show_limit and lim is not None:
        k = lim.row
        what = "limiting point" if result.capacity.realizable else "first unrealizable point"
        _draw_robot(ax, outline, pos.joints[k], pos.centre[k], pos.theta0[k], LIMIT_COLOR, lw=1.2,
                    alpha=0.9, zorder=5, fill=0.03)
        ax.plot(*lim.ee_xy, "*", ms=16, color=LIMIT_COLOR, mec="black", mew=0.6, zorder=7,
                label=f"{what} ({_joint_label(lim.joint_name)}, k = {k + 1})")
        ax.annotate(f"{what}: ({lim.ee_xy[0]:.3f}, {lim.ee_xy[1]:.3f}) m\nt = {lim.t:.3g} s, "
                    f"{_joint_label(lim.joint_name)} (red: the robot there)", lim.ee_xy, xytext=(0.985, 0.025),
                    textcoords="axes fraction", ha="right", va="bottom", fontsize=8.5, color=LIMIT_COLOR,
                    bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": LIMIT_COLOR, "alpha": 0.85},
                    arrowprops={"arrowstyle": "-", "color": LIMIT_COLOR, "lw": 0.8}, zorder=8)

    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=3, framealpha=0.9)
    sm = mpl.cm.ScalarMappable(norm=norm, cmap=mpl.colors.ListedColormap(cmap(np.linspace(0, 0.9, 256))))
    fig.colorbar(sm, ax=ax, label="snapshot time t [s]", shrink=0.7, pad=0.02)
    _suptitle(fig, result, "motion along the trajectory")
    return fig


def side_figure(result: Result) -> Figure:
    """A URDF arm seen from the side: snapshots of the chain in the plane of the base's start heading (horizontal
    distance along it, height), the tool's path, with the ground line."""
    import matplotlib as mpl

    pos = result.positions
    mot = result.motion
    t, m = mot.t, mot.t.size
    joints = pos.joints3
    heading = float(mot.q[0, 2])
    along = np.array([math.cos(heading), math.sin(heading)])
    finite = np.all(np.isfinite(joints.reshape(m, -1)), axis=1)
    drawable = finite & ~np.isin(mot.code, (NOT_FOLLOWED, NONFINITE))
    fig = _figure(10.0, 5.6)
    ax = fig.add_subplot()
    cmap = mpl.colormaps["viridis"]
    norm = mpl.colors.Normalize(vmin=float(t[0]), vmax=float(t[-1]) if m > 1 else float(t[0]) + result.task.duration)
    x = joints[..., :2] @ along  # (m, count): distance along the start heading
    z = joints[..., 2]
    for k in _snapshot_indices(pos, drawable, None):
        color = cmap(norm(t[k]) * 0.9)
        ax.plot(x[k], z[k], color=color, lw=2.4, alpha=0.85, solid_capstyle="round", zorder=2)
        ax.plot(x[k, :-1], z[k, :-1], "o", ms=4, mfc="white", mec=color, mew=1.1, zorder=3)
        ax.annotate(f"t = {t[k]:.3g} s", (x[k, -1], z[k, -1]), xytext=(5, 6), textcoords="offset points",
                    fontsize=7.5, color=color)
    tool = np.where(drawable, x[:, -1], np.nan), np.where(drawable, z[:, -1], np.nan)
    ax.plot(*tool, color="black", lw=1.6, marker=".", ms=4, zorder=4, label="tool path")
    lim = result.capacity.limiting
    if lim is not None and math.isfinite(result.capacity.m_load) and drawable[lim.row]:
        k = lim.row
        ax.plot(x[k], z[k], color=LIMIT_COLOR, lw=1.8, zorder=5,
                label=f"limiting point ({_joint_label(lim.joint_name)}, k = {k + 1})")
    ax.axhline(0.0, color="0.4", lw=1.0, zorder=1)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("distance along the start heading [m]")
    ax.set_ylabel("height z [m]")
    ax.legend(loc="upper left", framealpha=0.9)
    _suptitle(fig, result, "side view")
    return fig


# ---------------------------------------------------------------------------------------------------- 2. allowable
def _allowable_top(result: Result) -> float:
    """A sensible y-axis top for the allowable load: a few times m_load, or the curve's own range if smaller."""
    cap = result.capacity
    cols = cap.counted if cap.counted.any() else np.ones_like(cap.counted)
    vals = cap.allowable[:, cols]
    low = vals.min(axis=1)
    fin = low[np.isfinite(low) & (low > 0)]
    if math.isfinite(cap.m_load) and cap.m_load > 0:
        top = ALLOWABLE_CLIP * cap.m_load
        if fin.size:
            top = min(top, 1.08 * float(fin.max()))
        return max(top, 1.25 * cap.m_load)
    if fin.size:
        return 1.5 * float(np.percentile(fin, 50))
    pos = vals[np.isfinite(vals) & (vals > 0)]
    return 1.5 * float(np.percentile(pos, 50)) if pos.size else 1.0


def allowable_load_figure(result: Result) -> Figure:
    """Allowable load per joint along the trajectory, its per-point minimum and m_load (paper Figs 4/7).

    Top panel: linear, clipped a few times above m_load. Bottom panel: log scale over the whole range; points where
    a joint's load torque vanishes (allowable load unbounded) are marked by triangles at the top edge.
    """
    cap, mot = result.capacity, result.motion
    t = mot.t
    names = result.robot.joint_names()
    bad = _bad_points(result)
    top = _allowable_top(result)
    lim = cap.limiting
    any_counted = bool(cap.counted.any())
    finite_load = math.isfinite(cap.m_load)
    colors = joint_colors(len(names))

    fig = _figure(9.0, 7.2)
    ax, axl = fig.subplots(2, 1, sharex=True, height_ratios=[2.2, 1.0])
    pos = cap.allowable[np.isfinite(cap.allowable) & (cap.allowable > 0)]
    log_lo = min(float(pos.min()) if pos.size else top, cap.m_load if finite_load and cap.m_load > 0 else top)
    log_hi = min(max(float(pos.max()) if pos.size else top, 10 * log_lo) * 3, 1e4 * top)
    far = 1e3 * max(top, log_hi)  # stand-in for inf/huge values: the lines leave the plot at the top

    def series(y: np.ndarray) -> np.ndarray:
        return np.minimum(np.where(np.isnan(y), far, y), far)

    if any_counted:  # the envelope first, underneath the joint lines
        low = series(cap.allowable_min)
        ax.plot(t, low, color="0.15", lw=6.0, alpha=0.22, solid_capstyle="round", zorder=1,
                label="allowable load (min over everything counted)")
        axl.plot(t, np.where(low > 0, low, np.nan), color="0.15", lw=5.0, alpha=0.22, zorder=1)
    for j, name in enumerate(names):
        y = series(cap.allowable[:, j])
        style = ({"marker": "o", "ms": 2.8, "lw": 1.4, "label": _joint_label(name)} if cap.counted[j] else
                 {"lw": 1.0, "ls": "--", "alpha": 0.6, "label": f"{_joint_label(name)} (not counted)"})
        ax.plot(t, y, color=colors[j], zorder=3, **style)
        style.pop("label")
        style.pop("marker", None)
        axl.plot(t, np.where(y > 0, y, np.nan), color=colors[j], zorder=3, **style)
    for kind, label, color in (("tipover", "tip-over (min over the support edges)", ZMP_COLOR),
                               ("traction", "traction (min over the drive wheels)", "#b15928")):
        if kind not in cap.kinds:
            continue
        counted = bool(cap.counted[[k == kind for k in cap.kinds]].any())
        y = series(cap.allowable_of(kind))
        style = {"lw": 2.0, "label": label} if counted else {"lw": 1.2, "ls": "--", "alpha": 0.7,
                                                            "label": f"{label} (not counted)"}
        ax.plot(t, y, color=color, zorder=3, **style)
        style.pop("label")
        axl.plot(t, np.where(y > 0, y, np.nan), color=color, zorder=3, **style)
    cols = cap.counted if any_counted else np.ones_like(cap.counted)
    motors = cols & (np.asarray(cap.kinds or ("motor",) * cols.size) == "motor")  # the support's drawn above
    off = np.any(cap.allowable[:, motors] > log_hi, axis=1)
    if off.any():
        axl.plot(t[off], np.full(off.sum(), log_hi), "^", color="0.25", ms=6, clip_on=False, zorder=5,
                 label="a counted joint's load is unbounded (load torque ≈ 0) or off scale")

    if finite_load:
        ax.axhline(cap.m_load, color=LIMIT_COLOR, ls="--", lw=1.1, zorder=2)
        if cap.m_load > 0:
            axl.axhline(cap.m_load, color=LIMIT_COLOR, ls="--", lw=1.0, zorder=2)
    if lim is not None and finite_load:
        ax.plot(lim.t, cap.m_load, "*", ms=16, color=LIMIT_COLOR, mec="black", mew=0.6, zorder=6,
                label=f"m_load = {_fmt_kg(cap.m_load)}", clip_on=False)
        x0, x1 = _time_span(result)  # place the box by the axis, which a one-point grid widens to [0, T]
        span = x1 - x0
        right = lim.t > x0 + 0.6 * span
        x_text = lim.t - 0.06 * span if right else lim.t + 0.06 * span
        y_text = cap.m_load + 0.3 * top if cap.m_load < 0.55 * top else cap.m_load - 0.3 * top
        head = f"m_load = {_fmt_kg(cap.m_load)}" if cap.realizable else "unrealizable: m_load = 0, first at"
        ax.annotate(f"{head}\n{_joint_label(lim.joint_name)}, k = {lim.k}, "
                    f"t = {lim.t:.3g} s\nend effector ({lim.ee_xy[0]:.3f}, {lim.ee_xy[1]:.3f}) m",
                    (lim.t, cap.m_load), xytext=(x_text, y_text), fontsize=9, ha="right" if right else "left",
                    va="center", color=LIMIT_COLOR,
                    bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": LIMIT_COLOR, "alpha": 0.9},
                    arrowprops={"arrowstyle": "->", "color": LIMIT_COLOR, "lw": 0.9}, zorder=7)
        if cap.m_load > 0:
            axl.plot(lim.t, cap.m_load, "*", ms=12, color=LIMIT_COLOR, mec="black", mew=0.5, zorder=6,
                     clip_on=False)
    if cap.c_min > 0 and math.isfinite(cap.c_min):
        m_min = cap.c_min * cap.trial_load
        ax.axhline(m_min, color="0.3", ls="-.", lw=1.0, label=f"least load needed = {m_min:.3g} kg")

    if bad.any():
        _shade_bad(ax, t, bad, _grid_step(result), label=True)
        _shade_bad(axl, t, bad, _grid_step(result))
        cols = np.flatnonzero(cap.counted) if any_counted else np.arange(len(names))
        kk, jj = np.nonzero(cap.code[:, cols] != OK)
        ax.plot(t[kk], np.zeros(kk.size), "x", color=UNREALIZABLE_COLOR, ms=7, mew=1.5, zorder=6, clip_on=False,
                label="unrealizable (allowable load 0)")
        reasons = sorted({int(c) for c in cap.code[:, cols][kk, jj]})
        ax.text(0.01, 0.98, "unrealizable: " + ";\n".join(REASONS[c] for c in reasons), transform=ax.transAxes,
                va="top", fontsize=8, color=UNREALIZABLE_COLOR, bbox={"fc": "white", "ec": "none", "alpha": 0.85},
                zorder=8)

    ax.set_ylim(0, top)
    ax.set_ylabel(f"allowable load [kg]\n(axis clipped at {top:.4g} kg)")
    ax.legend(loc="best", framealpha=0.9, ncols=2 if len(names) > 4 else 1)
    _time_limits(ax, result)
    _k_axis(ax, t)
    _mark_limit_time(ax, result)

    axl.set_yscale("log")
    axl.set_ylim(log_lo / 2, log_hi)
    axl.set_ylabel("allowable load [kg]\n(log scale)")
    axl.set_xlabel("time t [s]")
    if off.any():
        axl.legend(loc="upper left", framealpha=0.9, fontsize=8)
    _mark_limit_time(axl, result)
    _suptitle(fig, result, "allowable load along the trajectory")
    return fig


# ---------------------------------------------------------------------------------------------------- 3. joints
def joints_figure(result: Result) -> Figure:
    """Base heading, arm joint angles and their rates; the mount point F (paper Figs 5/8)."""
    mot = result.motion
    t = mot.t
    n = result.robot.n
    bad = _bad_points(result)
    ok = ~np.isin(mot.code, (NOT_FOLLOWED, NONFINITE))  # where the motion itself is meaningful
    q = np.where(ok[:, None], mot.q, np.nan)
    qd = np.where(ok[:, None], mot.qdot, np.nan)

    fig = _figure(11.0, 7.6)
    gs = fig.add_gridspec(2, 2, height_ratios=[2.0, 1.0])
    a_ang = fig.add_subplot(gs[0, 0])
    a_rate = fig.add_subplot(gs[0, 1], sharex=a_ang)
    a_pos = fig.add_subplot(gs[1, 0], sharex=a_ang)
    a_vel = fig.add_subplot(gs[1, 1], sharex=a_ang)
    labels = [r"$\theta_0$ (base heading)"] + [_theta(i) for i in range(1, n + 1)]
    colors = joint_colors(n + 2)
    for i, label in enumerate(labels):
        style = {"color": "0.2", "ls": "-", "lw": 2.0} if i == 0 else {"color": colors[i - 1]}
        a_ang.plot(t, np.degrees(q[:, 2 + i]), marker=".", ms=3.5, label=label, **style)
        rate_label = _theta(i, rate=True)
        a_rate.plot(t, np.degrees(qd[:, 2 + i]), marker=".", ms=3.5, label=rate_label, **style)
    a_ang.set_ylabel("angle [deg]")
    a_ang.set_title("base heading and relative arm joint angles")
    a_rate.set_ylabel("rate [deg/s]")
    a_rate.set_title("angular rates")

    # the arm motors' no-load speeds, when the rates come near them
    wnl = np.array([mtr.no_load_speed for mtr in result.robot.arm_motors])
    peak = np.nanmax(np.abs(mot.qdot[ok][:, 3:])) if ok.any() else 0.0
    if peak > 0.5 * wnl.min():
        for i, w in enumerate(sorted(set(wnl.tolist()))):
            for sgn in (1, -1):
                a_rate.axhline(sgn * math.degrees(w), color="0.4", ls=":", lw=1.2,
                               label=f"arm motor no-load speed ±{math.degrees(w):.0f} deg/s"
                               if sgn > 0 and i == 0 else None)
        over = np.any(result.capacity.code == OVERSPEED, axis=1)
        if over.any():
            a_rate.plot(t[over], np.zeros(over.sum()), "x", color=UNREALIZABLE_COLOR, ms=6, label="overspeed")

    for i, (label, rate) in enumerate(((r"$x_f$", r"$\dot x_f$"), (r"$y_f$", r"$\dot y_f$"))):
        color = ("#8c564b", "#e377c2")[i]
        a_pos.plot(t, q[:, i], color=color, marker=".", ms=3, label=label)
        a_vel.plot(t, qd[:, i], color=color, marker=".", ms=3, label=rate)
    a_pos.set_ylabel("F position [m]")
    a_pos.set_title("arm mount F", fontsize=9.5)
    a_vel.set_ylabel("F velocity [m/s]")
    a_vel.set_title("velocity of F", fontsize=9.5)

    for ax in (a_ang, a_rate, a_pos, a_vel):
        if bad.any():
            _shade_bad(ax, t, bad, _grid_step(result), label=ax is a_ang)
        _mark_limit_time(ax, result)
        _time_limits(ax, result)
        ax.legend(loc="best", framealpha=0.9, ncols=2 if ax in (a_ang, a_rate) and n > 2 else 1)
    for ax in (a_pos, a_vel):
        ax.set_xlabel("time t [s]")
    lim = result.capacity.limiting
    extra = f" (dotted red line: limiting point t = {lim.t:.3g} s)" if lim is not None else ""
    _suptitle(fig, result, "joint angles and rates" + extra)
    return fig


# ---------------------------------------------------------------------------------------------------- 4. torques
def torques_figure(result: Result) -> Figure:
    """Each joint's torque at capacity, tau_nl + m_load·tau_l, inside its motor band [T−, T+] at that speed."""
    from matplotlib.lines import Line2D

    cap, tor, mot = result.capacity, result.torques, result.motion
    t = mot.t
    names = result.robot.joint_names()
    nj = len(names)
    colors = joint_colors(nj)
    bad = _bad_points(result)
    lim = cap.limiting
    load = cap.m_load if math.isfinite(cap.m_load) else 0.0
    # where the motion has left the task its torques mean nothing: leave them out (the shading shows those points)
    ok = ~np.isin(mot.code, (NOT_FOLLOWED, NONFINITE))[:, None]
    tau_nl = np.where(ok, tor.tau_nl, np.nan)
    tau = np.where(ok, tor.tau_nl + load * tor.tau_l, np.nan)
    lower = np.where(ok, tor.lower, np.nan)
    upper = np.where(ok, tor.upper, np.nan)

    ncols = 2 if nj <= 4 else 3
    nrows = math.ceil(nj / ncols)
    fig = _figure(5.0 * ncols, 3.1 * nrows + 1.0)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharex=True, squeeze=False)).ravel()
    for j, name in enumerate(names):
        ax = axes[j]
        counted = bool(cap.counted[j])
        color = colors[j]
        ax.fill_between(t, lower[:, j], upper[:, j], color="0.5", alpha=0.12, lw=0,
                        label="motor band T−…T+ at the joint speed")
        ax.plot(t, upper[:, j], color="0.35", lw=1.0, label="T+ / T−")
        ax.plot(t, lower[:, j], color="0.35", lw=1.0)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.plot(t, tau_nl[:, j], color=color, lw=1.0, ls="--", alpha=0.8, label="without load, tau_nl")
        ax.plot(t, tau[:, j], color=color, lw=2.0, marker=".", ms=3.5,
                label=f"at capacity, tau_nl + {load:.4g} kg·tau_l" if load > 0 else "at capacity (m_load = 0)")
        with np.errstate(invalid="ignore"):
            margin = np.minimum(upper[:, j] - tau[:, j], tau[:, j] - lower[:, j])
        if np.isfinite(margin).any():
            k = int(np.nanargmin(margin))
            ax.text(0.02, 0.04, f"least margin {margin[k]:.3g} N·m at k = {k + 1}", transform=ax.transAxes,
                    fontsize=8, color="0.25", bbox={"fc": "white", "ec": "none", "alpha": 0.75})
        if lim is not None and lim.column == j and math.isfinite(cap.m_load):
            what = "limiting point" if cap.realizable else "first unrealizable point"
            ax.plot(lim.t, tau[lim.row, j], "*", ms=15, color=LIMIT_COLOR, mec="black", mew=0.6, zorder=6,
                    label=f"{what} (k = {lim.k})")
        if bad.any():
            _shade_bad(ax, t, bad, _grid_step(result), label=True)
            badj = (cap.code[:, j] != OK) & ok[:, 0]
            ax.plot(t[badj], tau[badj, j], "x", color=UNREALIZABLE_COLOR, ms=6, mew=1.4, zorder=5,
                    label="unrealizable here")
        _mark_limit_time(ax, result)
        kind = "" if counted else " (not counted)"
        ax.set_title(_joint_label(name) + kind, color="black" if counted else "0.4")
        ax.set_ylabel("torque [N·m]")
        _time_limits(ax, result)
        if j >= nj - ncols:  # the lowest panel of its column
            ax.set_xlabel("time t [s]")
            ax.tick_params(labelbottom=True)
    # one legend for all panels, in a spare panel if there is one
    handles, labels = {}, {}
    for ax in axes[:nj]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            key = lab.split(" (k =")[0]
            if key not in handles:
                handles[key], labels[key] = h, lab
    for key, h in handles.items():  # the joint lines differ only in colour: show them in neutral grey
        if key.startswith(("without load", "at capacity")):
            handles[key] = Line2D([], [], color="0.25", ls=h.get_linestyle(), lw=h.get_linewidth(),
                                  marker=h.get_marker(), ms=h.get_markersize())
    if nj < axes.size:
        for ax in axes[nj:]:
            ax.set_axis_off()
        axes[nj].legend(list(handles.values()), list(labels.values()), loc="center", framealpha=0.9)
    else:
        fig.legend(list(handles.values()), list(labels.values()), loc="outside lower center",
                   ncols=min(4, len(handles)), framealpha=0.9)
    note = "" if math.isfinite(cap.m_load) else " (no counted joints: torques without load)"
    _suptitle(fig, result, "joint torques at capacity" + note)
    return fig
