"""Compiling in the background: a library the disk cache lacks is built by a detached process while the caller
goes on at once (on CasADi's virtual machine, the same numbers), and is picked up when its index entry appears.

A job is a file `<cache>/jobs/<name>.job` that names a function (`module:function`) and its pickled arguments
(`submit`). A runner (`python -m dlcc_sym.compiled.background <cache>`, started detached, so it outlives a short
command and the next run finds the library) holds one of `slots()` lock files while it runs jobs, lowest priority
number first, then oldest, until none is left; so at most `slots()` compilers run at once besides the command
itself (on 2 cores: one). The job's function is the same foreground build a waiting caller would run, under the
structure's lock (`build._locked`): a library is compiled once however many processes ask for it, and a job whose
library appeared meanwhile costs a lookup. A job that fails leaves `<name>.err` with its message; the caller stays
on the virtual machine and says so once.

This process watches what it submitted (`watch`, `poll`): `poll` is cheap (a stat per pending library, at most
every `POLL_S`), and reports the libraries that arrived; `status` is what the progress line shows.
"""

from __future__ import annotations

import importlib
import json
import logging
import os
import pickle
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger("dlcc")

MODE_ENV = "DLCC_COMPILE"
"""How a missing library is compiled: "background" (the default: a detached runner, the caller goes on on the
virtual machine), "wait" (in the foreground, the caller waits: benchmarks, `DLCC_BACKEND=compiled`) or "off"
(never: the virtual machine)."""
MODES = ("background", "wait", "off")
POLL_S = 0.05
"""The shortest time between two looks at the disk for the libraries this process waits for."""


def mode() -> str:
    """`MODE_ENV`, checked: background (default), wait or off."""
    from ..errors import ParameterError

    name = os.environ.get(MODE_ENV, "background").strip().lower() or "background"
    if name not in MODES:
        raise ParameterError(f"{MODE_ENV} must be one of {', '.join(MODES)}, got {name!r}")
    return name


def slots() -> int:
    """Compilers that may run in the background at once: one core is left to the command itself."""
    from .build import cores

    return max(1, cores() - 1)


def jobs_dir(root: Path) -> Path:
    return root / "jobs"


# ---------------------------------------------------------------------------------------------- submitting
@dataclass
class Pending:
    """A library this process asked for and waits for: its index entry, what it is (for the progress line), and
    what to do once it is there."""

    index: Path
    label: str
    job: Path
    submitted: float
    on_ready: list[Callable[[], None]] = field(default_factory=list)
    started: float | None = None
    failed: str | None = None


@dataclass
class _State:
    pending: dict[Path, Pending] = field(default_factory=dict)
    done: list[tuple[str, float]] = field(default_factory=list)  # (label, seconds from submission to arrival)
    last_poll: float = 0.0
    lock: threading.Lock = field(default_factory=threading.Lock)


_state = _State()


def submit(root: Path, name: str, target: str, args: tuple, *, index: Path, label: str, priority: int = 5,
           on_ready: Callable[[], None] | None = None) -> bool:
    """Queue the job `target(*args)` (`module:function`) under `name` and make sure a runner will run it; watch
    `index`, whose appearance means the job is done. Returns False if jobs cannot run here (no `fcntl`, a cache
    that is not writable): the caller then compiles in the foreground or not at all."""
    try:
        import fcntl  # noqa: F401  (runners need flock)

        folder = jobs_dir(root)
        folder.mkdir(parents=True, exist_ok=True)
        job = folder / f"{priority}-{name}.job"
        if not (job.exists() or any(folder.glob(f"{job.name}.*"))):
            data = pickle.dumps({"target": target, "args": args, "label": label})
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=".new-")
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, job)
    except (ImportError, OSError, pickle.PicklingError) as exc:
        log.info("no background compile (%s): compiling in the foreground", exc)
        return False
    with _state.lock:
        p = _state.pending.get(index)
        if p is None:
            p = _state.pending[index] = Pending(index, label, job, time.monotonic())
        if on_ready is not None:
            p.on_ready.append(on_ready)
    _ensure_runner(root)
    return True


def _ensure_runner(root: Path) -> None:
    """Start a runner if a slot is free (a busy runner takes the new job itself before it exits: `_run`)."""
    if _free_slot(root) is None:
        return
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    env["DLCC_CACHE_DIR"] = str(root)
    env.pop("DLCC_BACKEND", None)
    subprocess.Popen([sys.executable, "-m", "dlcc_sym.compiled.background", str(root)], env=env,
                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                     start_new_session=True, close_fds=True)


def _slot_path(root: Path, i: int) -> Path:
    return jobs_dir(root) / f"slot-{i}.lock"


def _free_slot(root: Path) -> int | None:
    """A slot no runner holds now (tried and let go at once), or None."""
    import fcntl

    for i in range(slots()):
        fd = os.open(_slot_path(root, i), os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue
        finally:
            os.close(fd)  # closing drops the lock
        return i
    return None


# ---------------------------------------------------------------------------------------------- watching
def poll(force: bool = False) -> list[Pending]:
    """The watched libraries that arrived since the last call (their `on_ready` run), at most every `POLL_S`."""
    if not _state.pending:
        return []
    now = time.monotonic()
    if not force and now - _state.last_poll < POLL_S:
        return []
    _state.last_poll = now
    arrived = []
    with _state.lock:
        for index, p in list(_state.pending.items()):
            if index.exists():
                del _state.pending[index]
                _state.done.append((p.label, now - p.submitted))
                arrived.append(p)
            elif p.failed is None:
                err = p.job.with_suffix(".err")
                if err.exists():
                    p.failed = err.read_text().strip().splitlines()[-1][:300] if err.stat().st_size else "failed"
                elif p.started is None and not p.job.exists():
                    p.started = now  # claimed by a runner
    for p in arrived:
        for callback in p.on_ready:
            callback()
    return arrived


def status() -> tuple[list[Pending], list[tuple[str, float]]]:
    """(the libraries still awaited, the ones that arrived with their times): what the progress line shows."""
    poll()
    with _state.lock:
        return list(_state.pending.values()), list(_state.done)


def failure(index: Path) -> str | None:
    """Why the job that should write `index` failed (the last line of its traceback), or None."""
    p = _state.pending.get(index)
    return None if p is None else p.failed


def wait(index: Path, timeout: float | None = None) -> bool:
    """Block until `index` appears (True) or the job failed or `timeout` passed (False)."""
    end = None if timeout is None else time.monotonic() + timeout
    while not index.exists():
        p = _state.pending.get(index)
        if p is not None and p.failed is not None:
            return False
        if end is not None and time.monotonic() > end:
            return False
        time.sleep(POLL_S)
        poll(force=True)
    poll(force=True)
    return True


def forget() -> None:
    """Stop watching (the libraries still compile; `runtime.clear_memo`)."""
    with _state.lock:
        _state.pending.clear()
        _state.done.clear()


# ---------------------------------------------------------------------------------------------- the runner
def _claim(folder: Path) -> Path | None:
    """The next job (lowest priority number, then oldest), renamed to `<job>.<pid>` so no other runner takes it."""
    jobs = []
    for path in folder.glob("*.job"):
        try:
            jobs.append((int(path.name.split("-", 1)[0]), path.stat().st_mtime, path))
        except (OSError, ValueError):
            continue
    for _, _, path in sorted(jobs):
        mine = path.with_name(f"{path.name}.{os.getpid()}")
        try:
            os.rename(path, mine)
        except OSError:  # another runner took it
            continue
        return mine
    return None


def _run_one(claimed: Path) -> None:
    """Run a claimed job; append what it cost to `<jobs>/log.jsonl` (its compiler runs: `dlcc bench --cold`)."""
    from .build import COMPILES

    job = claimed.with_name(claimed.name.rsplit(".", 1)[0])
    err = job.with_suffix(".err")
    first, t0, c0 = len(COMPILES), time.time(), time.process_time()
    record: dict = {"job": job.name}
    try:
        spec = pickle.loads(claimed.read_bytes())
        record["label"] = spec["label"]
        module, function = spec["target"].split(":")
        getattr(importlib.import_module(module), function)(*spec["args"])
        err.unlink(missing_ok=True)
        record["ok"] = True
    except BaseException:  # noqa: BLE001  (reported to the waiting process through the .err file)
        err.write_text(traceback.format_exc())
        record["ok"] = False
    finally:
        claimed.unlink(missing_ok=True)
    record.update(start=t0, seconds=time.time() - t0, python_cpu_s=time.process_time() - c0, compiles=[
        {"source_bytes": _source_size(c.args), "seconds": c.seconds, "cpu_s": c.cpu_s, "memory_mb": c.memory_mb}
        for c in COMPILES[first:]])
    with open(jobs_dir(job.parent.parent) / "log.jsonl", "a") as f:
        f.write(json.dumps(record) + "\n")


def _source_size(args: list[str]) -> int | None:
    sources = [a for a in args if a.endswith(".c")]
    try:
        return sum(os.path.getsize(a) for a in sources) if sources else None
    except OSError:
        return None


FOREGROUND_PRIORITY = 0
"""Jobs of this priority number (the NLP's quick blocks: what the command that asked computes on next, a few
seconds of compiler against seconds per iteration on the virtual machine) run at the command's own priority; the
runner lowers itself (`lower`, nice 5) before its first other job. Niced from the start, on a machine at load 9-12
TIAGo's quick blocks (~7 s of CPU) arrived 38 s into the first solve, which ran on the virtual machine meanwhile."""


def _priority(claimed: Path) -> int:
    return int(claimed.name.split("-", 1)[0])


def _run(root: Path, lower: Callable[[], object] | None = None) -> None:
    """Take a free slot, run jobs until none is left, let the slot go; look once more (a job submitted while this
    runner was letting go saw no free slot, so it is this runner's) and go on if one came. `lower` is called once,
    before the first job past `FOREGROUND_PRIORITY`."""
    import fcntl

    folder = jobs_dir(root)
    while True:
        slot = None
        for i in range(slots()):
            fd = os.open(_slot_path(root, i), os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                slot = fd
                break
            except OSError:
                os.close(fd)
        if slot is None:
            return
        try:
            while (claimed := _claim(folder)) is not None:
                if lower is not None and _priority(claimed) > FOREGROUND_PRIORITY:
                    lower()
                    lower = None
                _run_one(claimed)
        finally:
            os.close(slot)
        if not any(folder.glob("*.job")):
            return


if __name__ == "__main__":
    # below the command that asked (computing on the virtual machine meanwhile), but for the jobs it waits for next
    _run(Path(sys.argv[1]), lower=lambda: os.nice(5))
