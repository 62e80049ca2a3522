"""Evaluating the designs of a study: one process, a process pool or a Dask cluster, into a resumable CSV.

A design is the config's parsed TOML with some keys replaced (`keys.replace`), checked and evaluated as `dlcc run`
would (`config.from_dict`, `config.run`). Designs travel to the workers in batches (`run_batch`), so the per-task
cost of a pool or a cluster (pickling, scheduling) is paid once per batch. Inside a batch, the checked designs of
one model structure, grid and options are evaluated by `batch.evaluate_many` in one compiled call (`run_batch`).

Rows are appended to ``results.csv`` as batches finish; ``study.json`` holds the sweep definition. Running the same
sweep into the same directory again skips the designs already in the CSV (identified by their varied values) and
refuses when the definition differs. When every design is done the CSV is rewritten in design order, so a resumed
sweep ends with the same file as an uninterrupted one.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from ..chain.structure import motion_structure, structure_of
from ..compiled.build import cores
from ..errors import StudyError
from ..io import config
from ..io.uncertainty import tolerances_with_flag
from ..pipeline.batch import evaluate_many, evaluate_one
from ..pipeline.guaranteed import Guaranteed, guaranteed
from . import keys
from .cluster import CONNECT_TIMEOUT, WorkerWatch, connect
from .designs import Design, Vary

RESULTS = "results.csv"
DEFINITION = "study.json"
SUMMARY = "summary.json"
FIXED = ("m_load_kg", "status", "limit", "k", "t_s", "detail")
"""CSV columns after the varied keys (and the leading `design` number)."""
SMALL_SWEEP = 200
"""Below this many designs (without --optimize) one process is the default: a pool's start-up (~1 s a worker)
would cost more than it saves."""
MAX_BATCH = 64


@dataclass(frozen=True)
class Study:
    """A sweep: the config (as parsed TOML), the varied keys, the designs and how each is evaluated."""

    config_path: str
    data: dict[str, Any]
    varies: tuple[Vary, ...]
    designs: tuple[Design, ...]
    samples: int | None = None
    seed: int = 0
    optimize: bool = False
    coefficients: int = 4
    config_sha256: str = ""

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(v.key for v in self.varies)

    def definition(self) -> dict[str, Any]:
        """What identifies the sweep; a resumed run must have the same."""
        return {"config": self.config_path, "config_sha256": self.config_sha256, "vary": [v.spec for v in self.varies],
                "samples": self.samples, "seed": self.seed if self.samples else None, "optimize": self.optimize,
                "coefficients": self.coefficients if self.optimize else None}


@dataclass(frozen=True)
class Row:
    """One design's outcome. status: ok, unrealizable, unbounded, min_load (needs a load on board) or failed."""

    number: int
    values: tuple[float, ...]
    m_load: float
    status: str
    limit: str = ""
    k: int | None = None
    t: float | None = None
    detail: str = ""


# ---------------------------------------------------------------- one design
def limiting_columns(result: Any) -> tuple[str, int | None, float | None]:
    """(binding limit, its 1-based point k, its time t) for the CSV; ("", None, None) when nothing binds.

    The one place that reads `capacity.Limiting`."""
    lim = result.capacity.limiting
    if lim is None:  # a whole-path limit binds with no point (its own name, "joint1 RMS"); "-": nothing binds
        return ("" if (name := result.capacity.limiting_name) == "-" else name), None, None
    return lim.joint_name, lim.k, lim.t


def _status(text: str) -> str:
    for prefix, status in (("ok", "ok"), ("unrealizable", "unrealizable"), ("unbounded", "unbounded"),
                           ("realizable only", "min_load")):
        if text.startswith(prefix):
            return status
    return "other"


def _failed(design: Design, exc: Exception) -> Row:
    text = str(exc) or type(exc).__name__
    if not isinstance(exc, ValueError | ArithmeticError):
        text = f"{type(exc).__name__}: {text}"
    return Row(design.number, design.values, math.nan, "failed", detail=" ".join(text.split()))


def _row(design: Design, result: Any, robust: Guaranteed | None = None) -> Row:
    """A design's row from its Result, or its guaranteed load's (`robust`), the nominal load in the detail."""
    of = result if robust is None else robust
    limit, k, t = limiting_columns(of)
    status = of.capacity.status
    detail = status if robust is None else f"{status}; nominal {result.m_load:.6g} kg"
    return Row(design.number, design.values, float(of.m_load), _status(status), limit, k, t, detail)


def _robust(case: Any, result: Any) -> Guaranteed | None:  # tolerances: only with --guaranteed (`read_config`)
    return None if case.uncertainty is None else guaranteed(result, case.uncertainty)


def check_design(data: dict[str, Any], names: tuple[str, ...], design: Design) -> Any:
    """The design's Case after the checks `dlcc run` makes (`config.validate`), or a `failed` Row saying why."""
    try:
        case = config.from_dict(keys.replace(data, dict(zip(names, design.values, strict=True))),
                                name=str(data.get("name", "case")))
        config.validate(case)
        return case
    except Exception as exc:  # noqa: BLE001  (a failing design is recorded, not fatal: its message says why)
        return _failed(design, exc)


def evaluate_design(data: dict[str, Any], names: tuple[str, ...], design: Design, *, optimize: bool = False,
                    coefficients: int = 4) -> Row:
    """Evaluate one design as `dlcc run` would (or with the optimiser); any error becomes a `failed` row."""
    case = check_design(data, names, design)
    if isinstance(case, Row):
        return case
    try:
        if optimize:  # never with tolerances (`make_study`)
            from optim.nlp import OptimSettings
            from optim.nlp import optimize as run_optimizer

            result = run_optimizer(case.robot, case.task, case.redundancy, case.options,
                                   OptimSettings(coefficients=coefficients)).optimised
        else:
            result = evaluate_one(case.robot, case.task, case.redundancy, case.options, name=case.name)
        robust = _robust(case, result)
    except Exception as exc:  # noqa: BLE001
        return _failed(design, exc)
    return _row(design, result, robust)


def run_batch(data: dict[str, Any], names: tuple[str, ...], designs: list[Design], optimize: bool = False,
              coefficients: int = 4) -> list[Row]:
    """Evaluate a batch of designs (the unit of work sent to a worker).

    Each design is checked as `dlcc run` checks it (`check_design`); the checked designs of one model structure,
    grid and options are then evaluated by `evaluate_many` in one compiled call, equal to the bit to single
    `evaluate` calls. A group that `evaluate_many` refuses falls back to single evaluations; the optimiser runs per
    design."""
    warm(data)
    if optimize:
        return [evaluate_design(data, names, d, optimize=True, coefficients=coefficients) for d in designs]
    rows: dict[int, Row] = {}
    groups: dict[tuple, list[tuple[Design, Any]]] = {}
    for d in designs:
        case = check_design(data, names, d)
        if isinstance(case, Row):
            rows[d.number] = case
            continue
        key = (motion_structure(case.robot) if case.redundancy is None else
               structure_of(case.robot, case.task, case.redundancy), case.task.grid, case.options)
        groups.setdefault(key, []).append((d, case))
    for group in groups.values():
        cases = [c for _, c in group]
        tolerances = None if cases[0].uncertainty is None else [c.uncertainty for c in cases]
        try:
            results = evaluate_many([c.robot for c in cases], [c.task for c in cases], cases[0].redundancy,
                                    [c.options for c in cases], names=[c.name for c in cases],
                                    uncertainty=tolerances)
        except Exception:  # noqa: BLE001  (one design breaks the batch: evaluate them one by one)
            results = None
        for i, (d, case) in enumerate(group):
            if results is not None:
                rows[d.number] = _row(d, results[i], None if results.guaranteed is None else results.guaranteed[i])
                continue
            try:
                result = evaluate_one(case.robot, case.task, case.redundancy, case.options, name=case.name)
                rows[d.number] = _row(d, result, _robust(case, result))
            except Exception as exc:  # noqa: BLE001
                rows[d.number] = _failed(d, exc)
    return [rows[d.number] for d in designs]


_warmed: set[str] = set()


def warm(data: dict[str, Any]) -> None:
    """Build or load the compiled kernels of the config's model structure once per process (workers that share a
    cache wait for one another's compile: `build.build_library` locks the structure)."""
    token = json.dumps(data, sort_keys=True, default=str)
    if token in _warmed:
        return
    _warmed.add(token)
    from ..chain.structure import get_model, structure_of
    from ..compiled.backend import trajectory_function

    try:
        case = config.from_dict(data, name=str(data.get("name", "case")))
        model = get_model(structure_of(case.robot, case.task, case.redundancy))
    except Exception:  # noqa: BLE001  (a config that does not build fails per design, with its message)
        return
    trajectory_function(model, case.task.grid)


# ---------------------------------------------------------------- execution backends
Batch = list[Design]
Runner = Callable[[list[Batch]], Iterator[list[Row]]]


def default_jobs(designs: int, optimize: bool) -> int:
    """The number of cores, but one process for a small sweep (see SMALL_SWEEP)."""
    if designs < (2 if optimize else SMALL_SWEEP):
        return 1
    return max(1, min(cores(), designs))


def batch_size(designs: int, workers: int, optimize: bool) -> int:
    """Designs per task: about 8 tasks per worker (for balance and a lively progress bar), at most MAX_BATCH
    (results reach the CSV at least that often); one with the optimiser (seconds each)."""
    if optimize:
        return 1
    return max(1, min(MAX_BATCH, math.ceil(designs / (8 * max(workers, 1)))))


def serial(study: Study) -> Runner:
    def run(batches: list[Batch]) -> Iterator[list[Row]]:
        for b in batches:
            yield run_batch(study.data, study.keys, b, study.optimize, study.coefficients)
    return run


def processes(study: Study, jobs: int) -> Runner:
    """A pool of `jobs` fresh interpreters ("spawn": the same on every OS, no state inherited from the parent)."""
    def run(batches: list[Batch]) -> Iterator[list[Row]]:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            pending: set[Future] = {pool.submit(run_batch, study.data, study.keys, b, study.optimize,
                                                study.coefficients) for b in batches}
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        yield f.result()
            except BrokenProcessPool as exc:
                raise StudyError(f"jobs={jobs}: a worker process died ({exc}); the rows so far are in "
                                 "results.csv, and the same sweep again resumes. From a script, start the sweep under "
                                 "`if __name__ == \"__main__\":` (each worker is a fresh interpreter that imports the "
                                 "script first)") from None
            finally:
                for f in pending:
                    f.cancel()
    return run


def dask(study: Study, client: Any, watch: WorkerWatch | None = None) -> Runner:
    """A Dask cluster through a connected `client` (see `connect`); the client is closed when the run ends. While
    it waits, `watch` (default: one on `client`) follows the scheduler's workers: it says when there are none and
    records the ones lost (Dask runs their tasks again elsewhere)."""
    watch = watch if watch is not None else WorkerWatch(client)

    def run(batches: list[Batch]) -> Iterator[list[Row]]:
        from distributed import wait as dask_wait

        try:
            pending = {client.submit(run_batch, study.data, study.keys, b, study.optimize, study.coefficients,
                                     pure=False) for b in batches}
            while pending:
                try:
                    with client.as_current():  # wait() asks for the current client; ours is not the default
                        done, pending = dask_wait(pending, timeout=watch.poll, return_when="FIRST_COMPLETED")
                except TimeoutError:  # nothing finished in this poll: look at the workers
                    done = set()
                watch.check()
                for f in done:
                    yield _dask_rows(f)
        finally:
            client.close()
    return run


def _dask_rows(future: Any) -> list[Row]:
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001  (a design's own errors are rows: this is the cluster's)
        text = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise StudyError(f"--scheduler: a Dask task failed ({type(exc).__name__}: {text}); is dlcc installed on "
                         "every worker? The rows so far are in the CSV: run again to resume") from None


# ---------------------------------------------------------------- the results file
def _cell(value: float | int | None) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return repr(value) if isinstance(value, float) else str(value)


def header(names: tuple[str, ...]) -> list[str]:
    return ["design", *names, *FIXED]


def row_cells(row: Row) -> list[str]:
    return [str(row.number), *(repr(v) for v in row.values), _cell(row.m_load), row.status, row.limit, _cell(row.k),
            _cell(row.t), row.detail]


def _parse_row(cells: list[str], n: int) -> Row:
    def num(s: str) -> float:
        return float(s) if s else math.nan

    values = tuple(float(c) for c in cells[1:1 + n])
    m, status, limit, k, t, detail = cells[1 + n:]
    return Row(int(cells[0]), values, num(m), status, limit, int(k) if k else None, float(t) if t else None, detail)


def read_rows(path: Path, names: tuple[str, ...]) -> list[Row]:
    """The complete rows of a results CSV. A last line cut off by a killed run is dropped from the file."""
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        raw = raw[: raw.rfind(b"\n") + 1]
        path.write_bytes(raw)
    reader = csv.reader(io.StringIO(raw.decode("utf-8")))
    head = next(reader, None)
    if head is None:
        return []
    if head != header(names):
        raise StudyError(f"{path}: its columns ({', '.join(head)}) are not this sweep's; use another --out")
    width = len(header(names))
    return [_parse_row(cells, len(names)) for cells in reader if len(cells) == width]


class ResultsFile:
    """results.csv in `out`, appended to as results come, and the study definition beside it."""

    def __init__(self, out: Path, study: Study) -> None:
        self.out = out
        self.path = out / RESULTS
        self.names = study.keys
        self.definition = study.definition()

    def open(self) -> list[Row]:
        """Create the files, or check that they hold this sweep; returns the rows already done."""
        self.out.mkdir(parents=True, exist_ok=True)
        defn = self.out / DEFINITION
        if defn.exists():
            old = json.loads(defn.read_text())
            if old != self.definition:
                diff = [k for k in self.definition if old.get(k) != self.definition[k]] or ["its format"]
                raise StudyError(f"--out {self.out}: holds a different sweep (its {', '.join(diff)} differ); "
                                 "resume only the same sweep, or give another --out")
        elif self.path.exists():
            raise StudyError(f"--out {self.out}: has a {RESULTS} but no {DEFINITION}; give another --out")
        else:
            defn.write_text(json.dumps(self.definition, indent=1) + "\n")
        if not self.path.exists() or self.path.stat().st_size == 0:
            self._write([header(self.names)], "w")
            return []
        return read_rows(self.path, self.names)

    def append(self, rows: Iterable[Row]) -> None:
        self._write([row_cells(r) for r in rows], "a")

    def _write(self, lines: list[list[str]], mode: str) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(lines)
        with open(self.path, mode, encoding="utf-8") as f:  # one write per batch: a kill cuts at most one line
            f.write(buf.getvalue())
            f.flush()

    def finish(self, rows: list[Row]) -> None:
        """Rewrite the CSV in design order (atomically)."""
        tmp = self.path.with_suffix(".csv.tmp")
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header(self.names))
        w.writerows(row_cells(r) for r in sorted(rows, key=lambda r: r.number))
        tmp.write_text(buf.getvalue(), encoding="utf-8")
        os.replace(tmp, self.path)


# ---------------------------------------------------------------- progress
class Progress:
    """A one-line progress bar on stderr when it is a terminal; silent otherwise."""

    def __init__(self, total: int, done: int, enabled: bool | None = None) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()

    def update(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        rate = (self.done - self.start_done) / max(time.perf_counter() - self.t0, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 30
        fill = round(width * self.done / max(self.total, 1))
        eta = f"{left:.0f} s left" if math.isfinite(left) else ""
        sys.stderr.write(f"\r  [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} designs, "
                         f"{rate:.1f}/s, {eta}   ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


# ---------------------------------------------------------------- the sweep
@dataclass
class Outcome:
    """What `sweep` did: every row (resumed ones included), how many it evaluated now, on what, how fast."""

    rows: list[Row]
    evaluated: int
    resumed: int
    backend: str
    workers: int
    seconds: float
    failed: list[Row] = field(default_factory=list)
    first: tuple[float, int] = (math.nan, 0)
    """(s, designs): when the first batch came back, and its size (the workers' start-up is in that time)."""
    lost: list[str] = field(default_factory=list)
    """On a Dask cluster, the workers lost during the run (their tasks ran again on the others)."""

    @property
    def rate(self) -> float:
        """Designs per second in this run (start-up of the workers included)."""
        return self.evaluated / self.seconds if self.seconds > 0 else math.nan

    @property
    def steady_rate(self) -> float:
        """Designs per second after the first batch came back (start-up excluded)."""
        span, rest = self.seconds - self.first[0], self.evaluated - self.first[1]
        return rest / span if rest > 0 and span > 0 else math.nan


def sweep(study: Study, out: Path, *, jobs: int | None = None, scheduler: Any = None, progress: bool | None = None,
          limit: int | None = None, connect_timeout: float = CONNECT_TIMEOUT,
          watch: Callable[[Any], WorkerWatch] | None = None) -> Outcome:
    """Evaluate every design of `study` not yet in out/results.csv, appending rows as they come.

    jobs : worker processes on this machine (default `default_jobs`); scheduler : a Dask scheduler address or
    cluster (then jobs is ignored; connect_timeout s to reach it). limit : stop after this many new designs
    (for tests and partial runs). watch : makes the `WorkerWatch` of a Dask client (default `WorkerWatch(client)`).
    """
    # an unreachable scheduler fails before anything is written
    client = connect(scheduler, connect_timeout) if scheduler is not None else None
    results = ResultsFile(out, study)
    done_rows = results.open()
    done = {tuple(repr(v) for v in r.values) for r in done_rows}
    todo = [d for d in study.designs if tuple(repr(v) for v in d.values) not in done]
    bar = Progress(len(study.designs), len(study.designs) - len(todo), progress)
    if limit is not None:
        todo = todo[:limit]
    watcher = None
    if client is not None:
        watcher = watch(client) if watch is not None else WorkerWatch(client)
        runner, backend = dask(study, client, watcher), "dask"
        workers = watcher.workers
    else:
        workers = jobs if jobs is not None else default_jobs(len(todo), study.optimize)
        if workers < 1:
            raise StudyError(f"--jobs: must be at least 1, got {workers}")
        runner = serial(study) if workers == 1 else processes(study, workers)
        backend = "serial" if workers == 1 else "processes"
    size = batch_size(len(todo), workers, study.optimize)
    batches = [todo[i:i + size] for i in range(0, len(todo), size)]
    t0 = time.perf_counter()
    if todo:
        warm(study.data)  # compile once here, before the workers load the library from the disk cache
    new: list[Row] = []
    first = (math.nan, 0)
    try:
        for rows in runner(batches):
            results.append(rows)
            if not new:
                first = (time.perf_counter() - t0, len(rows))
            new += rows
            bar.update(len(rows))
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    if watcher is not None:
        workers = watcher.workers
    rows = done_rows + new
    if len(rows) >= len(study.designs):
        results.finish(rows)
    rows.sort(key=lambda r: r.number)
    return Outcome(rows, len(new), len(done_rows), backend, workers, seconds,
                   [r for r in rows if r.status == "failed"], first, [] if watcher is None else list(watcher.lost))


def config_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_config(path: Path, guaranteed: bool = False) -> dict[str, Any]:
    """The parsed TOML of a config file, checked against the schema (the same errors as `dlcc check`); its
    [uncertainty] table only with `guaranteed` (--guaranteed), and `guaranteed` only with the table."""
    import tomllib

    tolerances_with_flag(config.load(path), guaranteed, "sweep/solve/fastest")
    data = tomllib.loads(path.read_bytes().decode("utf-8"))
    traj = data.get("trajectory")
    if isinstance(traj, dict) and isinstance(traj.get("file"), str):  # the designs read it from any folder
        traj["file"] = str((path.parent / Path(traj["file"]).expanduser()).resolve())
    return data


def make_study(path: Path, vary: list[str], *, samples: int | None = None, seed: int = 0, optimize: bool = False,
               coefficients: int = 4, guaranteed: bool = False) -> Study:
    """The study of `dlcc sweep`: the config at `path`, the --vary specs, a grid or (with samples) a Latin
    hypercube; `guaranteed`: every design's guaranteed load over the config's [uncertainty] tolerances."""
    from .designs import grid, latin_hypercube, parse_vary

    data = read_config(path, guaranteed)
    if not vary:
        raise StudyError("--vary: give at least one KEY=START:STOP:N or KEY=a,b,c (e.g. "
                         "--vary trajectory.duration=1.5:3:7)")
    varies = [parse_vary(s, data, sample=samples is not None) for s in vary]
    designs = latin_hypercube(varies, samples, seed) if samples is not None else grid(varies)
    if optimize and coefficients < 1:
        raise StudyError(f"coefficients = {coefficients}: must be at least 1 (coefficients per redundancy "
                         "variable)")
    return Study(str(path), data, tuple(varies), tuple(designs), samples, seed, optimize, coefficients,
                 config_hash(path))


BATCH_NOTE = ("designs are evaluated in batches per worker task; each design is checked as dlcc run checks it "
              "(config.from_dict), then the designs of one structure, grid and options in one evaluate_many call")


def summary(study: Study, outcome: Outcome) -> dict[str, Any]:
    """summary.json: the definition, the counts per status, the best and worst designs, how it ran."""
    rows = outcome.rows
    counts: dict[str, int] = {}
    for r in rows:
        counts[r.status] = counts.get(r.status, 0) + 1
    finite = [r for r in rows if r.status != "failed" and math.isfinite(r.m_load)]

    def design(r: Row | None) -> dict[str, Any] | None:
        if r is None:
            return None
        return {"design": r.number, "values": dict(zip(study.keys, r.values, strict=True)), "m_load_kg": r.m_load,
                "limit": r.limit, "k": r.k, "t_s": r.t}

    return {
        "definition": study.definition(),
        "designs": len(study.designs),
        "done": len(rows),
        "complete": len(rows) >= len(study.designs),
        "status_counts": counts,
        "best": design(max(finite, key=lambda r: r.m_load, default=None)),
        "worst": design(min(finite, key=lambda r: r.m_load, default=None)),
        "failed": [{"design": r.number, "values": dict(zip(study.keys, r.values, strict=True)), "error": r.detail}
                   for r in outcome.failed[:20]],
        "run": {"backend": outcome.backend, "workers": outcome.workers, "lost_workers": outcome.lost,
                "evaluated": outcome.evaluated,
                "resumed": outcome.resumed, "seconds": outcome.seconds, "designs_per_second": outcome.rate,
                "designs_per_second_after_start_up": outcome.steady_rate,
                "note": BATCH_NOTE},
    }


def json_safe(value: Any) -> Any:
    """NaN -> None and ±inf -> "inf"/"-inf" (as results.json writes them), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def write_summary(out: Path, study: Study, outcome: Outcome) -> Path:
    path = out / SUMMARY
    path.write_text(json.dumps(json_safe(summary(study, outcome)), indent=1) + "\n")
    return path
