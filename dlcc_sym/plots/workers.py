"""Figures drawn in worker processes: `draw(jobs)` writes many figures (several cases', a report's) at once where
there are cores to spare (`DLCC_FIGURE_WORKERS`, docs/design.md "Figures"); `draw_later(jobs)` starts them there
and returns, so the caller computes on while they are drawn; `start_workers` forks a command's workers before it
starts any thread. A `FigureJob` is one PNG: a module-level function that builds the figure, its arguments, its
path."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ParameterError, PlotError
from .style import STYLE, save_png

if TYPE_CHECKING:
    from matplotlib.figure import Figure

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


@dataclass(frozen=True)
class FigureJob:
    """One PNG: `make(*args)` builds the figure (a module-level function, so that a worker process can run it; with
    picklable args, which a command's `Workers` get pickled), written to `path`."""

    make: Callable[..., Figure]
    args: tuple[Any, ...]
    path: Path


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
        save_png(job.make(*job.args), job.path)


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
