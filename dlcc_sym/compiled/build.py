"""Compiling the generated C with the system compiler, and the on-disk cache of libraries keyed by a hash of the
model structure, the source, the flags, the compiler and CasADi.

A warm process finds a library without building the SX kernels: `<cache>/index/<lookup key>.json` maps a hash of
the structure and of the Python code that generates the kernels (`code_hash`) to the library's key and the sizes
the runtime needs (building them took ~0.7 s per structure and process).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import os
import shutil
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from ..chain.model import Model, Structure
from ..chain.steps import STEPS_PER_SEGMENT
from ..errors import CodegenError
from . import activity, csource
from .csource import SOURCE
from .kernels import Kernels

log = logging.getLogger("dlcc")
log.addHandler(logging.NullHandler())

CODEGEN_VERSION = "1"
"""Bump when the generated code changes in a way the source hash would not see (it sees everything today)."""


def cores() -> int:
    """The CPUs this process may run on (its affinity on Linux, else the machine's count): the one count the figure
    workers, the design studies and the NLP builds in the background size themselves by."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def cpu_flags() -> frozenset[str]:
    """The instruction-set flags of this machine's CPU (/proc/cpuinfo; empty elsewhere)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def simd_flags() -> tuple[str, ...]:
    """-mavx2 where the CPU has AVX2: the lanes (`lanes`, 4 designs per vector) then use 256-bit registers; without
    it gcc lowers the same vector type to SSE2 pairs, with the same bits. No FMA (-mfma), and -ffp-contract=off
    anyway, so no multiply-add is fused: the bits stay those of CasADi's scalar C and its virtual machine."""
    return ("-mavx2",) if "avx2" in cpu_flags() else ()


CACHE_FLAGS = ("-O3", "-fPIC", "-shared", "-fno-math-errno", "-fno-semantic-interposition", "-ffp-contract=off",
               *simd_flags())
"""Flags of the cached library. -fno-math-errno only lets sqrt compile to one instruction (values unchanged);
-fno-semantic-interposition lets the compiler inline CasADi's small helpers (casadi_sq, casadi_fmax...) inside the
shared library, which it must otherwise call through the PLT (about 15 ns per grid point). No -march=native and no
-ffast-math, so the compiled path gives the same bits as CasADi's virtual machine; the SIMD flag (`simd_flags`)
depends on this machine's CPU and is part of the cache key like every flag."""
OPTIONAL_FLAGS = ("-fno-semantic-interposition", "-mavx2")
"""Flags that only make the library faster: if the compiler rejects them, it is built without them."""
LIBRARY = "libdlcc_model.so"


def cache_dir() -> Path:
    """DLCC_CACHE_DIR, else $XDG_CACHE_HOME/dlcc, else ~/.cache/dlcc."""
    if os.environ.get("DLCC_CACHE_DIR"):
        return Path(os.environ["DLCC_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "dlcc"


def find_compiler() -> str | None:
    """The C compiler: $CC if set, else cc, gcc or clang on PATH; None if there is none."""
    names = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for name in names:
        path = shutil.which(name.split()[0])
        if path:
            return path
    return None


def _run_compiler(cc: str, args: list[str]) -> None:
    """One compiler invocation (tests watch this function to check the cache).

    Its output goes to a temporary file, not a pipe: a process forked while the compiler runs (a figure worker,
    `plots.workers`) would inherit the pipe's write end, and reading the pipe to its end would wait for that
    process too (`optim.nlp_build.compile_ahead` compiles in a thread while figures are forked)."""
    with tempfile.TemporaryFile(mode="w+") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen([cc, *args], stdout=out, stderr=subprocess.STDOUT, text=True)
        if hasattr(os, "wait4"):  # the compiler's own CPU time and peak memory (cc1's: the driver waits for it)
            _, status, usage = os.wait4(proc.pid, 0)
            proc.returncode = os.waitstatus_to_exitcode(status)
            COMPILES.append(Compile(args, time.perf_counter() - t0, usage.ru_utime + usage.ru_stime,
                                    usage.ru_maxrss / 1024))
        else:
            proc.wait()
        if proc.returncode != 0:
            out.seek(0)
            raise CodegenError(f"the C compiler failed ({cc} {' '.join(args)}):\n{out.read().strip()[:4000]}")


@dataclass(frozen=True)
class Compile:
    """One compiler run of this process: its arguments, wall and CPU seconds, peak memory (MB)."""

    args: list[str]
    seconds: float
    cpu_s: float
    memory_mb: float


COMPILES: list[Compile] = []
"""Every compiler run of this process (`dlcc bench --cold` and the background runner report them)."""


@dataclass
class BuildInfo:
    """Where a library came from and what building it cost (s); zeros for the phases that were skipped."""

    key: str
    path: Path
    cached: bool
    kernels_s: float = 0.0
    generate_s: float = 0.0
    compile_s: float = 0.0
    load_s: float = 0.0


GENERATING = ("*.py", "*.c", "*.h")
"""The files of the code that generates the libraries: the Python and the hand-written C it copies in (compiled/c)."""


@functools.cache
def code_hash(*folders: str) -> str:
    """Hash of the sources of `dlcc_sym` (`GENERATING`: its Python and hand-written C; and of the given sibling
    folders, e.g. "optim"): the code that generates the kernels; any change of it gives new lookup keys (the
    libraries' own keys hash their sources)."""
    pkg = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for folder in (pkg, *(pkg.parent / f for f in folders)):
        for path in sorted(p for pattern in GENERATING for p in folder.rglob(pattern)):
            h.update(str(path.relative_to(pkg.parent)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def lookup_key(kernels: Kernels, cc: str, flags: tuple[str, ...]) -> str:
    """The index entry's name: the structure, the generating code, flags, compiler and CasADi (no kernels built)."""
    doc = {"structure": structure_identity(kernels.model), "solve": kernels.solve, "casadi": ca.__version__,
           "codegen": CODEGEN_VERSION, "compiler": cc, "flags": list(flags), "code": code_hash()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def structure_identity(model: Model) -> dict[str, object]:
    """Everything of a structure the generated code depends on, as text: the task expression h(q) itself (a
    user's Custom constraint is known by its expression, not its name), labels, angular flags, and every other
    field of the `Structure` (segments, time law, path correction, support layout, the arm kind with a URDF chain's
    geometry and the load's inertia, the motor model: a field added later is covered without a change here)."""
    s = model.structure
    fields = {f.name: repr(getattr(s, f.name)) for f in dataclasses.fields(s) if f.name != "redundancy"}
    return {**fields, "h": str(model.h), "labels": list(model.task_labels), "angular": list(model.task_angular),
            "steps_per_segment": STEPS_PER_SEGMENT}


def _from_index(index: Path, root: Path, kernels: Kernels) -> BuildInfo | None:
    """The cached library an index entry points to, with the sizes it records; None if there is none."""
    try:
        meta = json.loads(index.read_text())
        lib = root / meta["key"] / LIBRARY
        if not lib.exists():
            return None
        kernels.known.update(rows=list(meta["rows"]), outputs=list(meta["outputs"]))
        return BuildInfo(meta["key"], lib, True)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def cache_key(kernels: Kernels, sources: dict[str, str], cc: str, flags: tuple[str, ...]) -> str:
    """Hash of the model structure, the generated source (hence the model code), flags, compiler and CasADi."""
    doc = {"structure": kernels.description(), "casadi": ca.__version__, "codegen": CODEGEN_VERSION,
           "compiler": cc, "flags": list(flags),
           "sources": {k: hashlib.sha256(v.encode()).hexdigest() for k, v in sorted(sources.items())}}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


_build_lock = threading.Lock()


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def index_path(kernels: Kernels, cc: str, flags: tuple[str, ...] = CACHE_FLAGS, directory: Path | None = None
               ) -> Path:
    """The index entry that names `kernels`' library in the cache (it exists once the library does)."""
    return (directory or cache_dir()) / "index" / f"{lookup_key(kernels, cc, flags)}.json"


def cached_library(kernels: Kernels, *, cc: str | None = None, flags: tuple[str, ...] = CACHE_FLAGS,
                   directory: Path | None = None) -> BuildInfo | None:
    """The cached library of `kernels` if the cache has it (an index lookup: no kernels built), else None."""
    cc = cc or find_compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set CC, or install gcc)")
    root = directory or cache_dir()
    return _from_index(index_path(kernels, cc, flags, root), root, kernels)


def build_structure(structure: Structure) -> None:
    """Compile the library of `structure`'s kernels into the cache (a background job, `background.submit`)."""
    build_library(Kernels(structure))


def build_library(kernels: Kernels, *, cc: str | None = None, flags: tuple[str, ...] = CACHE_FLAGS,
                  directory: Path | None = None) -> BuildInfo:
    """The compiled library of `kernels` in the cache, compiling it only if it is not there yet."""
    cc = cc or find_compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set CC, or install gcc)")
    root = directory or cache_dir()
    index = index_path(kernels, cc, flags, root)
    hit = _from_index(index, root, kernels)
    if hit is not None:
        return hit
    with _locked(index):  # another process building the same structure: wait for it, then take its library
        hit = _from_index(index, root, kernels)
        if hit is not None:
            return hit
        return _build(kernels, cc, flags, root, index)


@contextmanager
def _locked(index: Path) -> Iterator[None]:
    """An exclusive lock on `index`'s structure between processes and threads (`flock` on a file beside it), so a
    structure is compiled once however many processes need it at once (pytest-xdist's workers, a study's pool, two
    commands). Without `fcntl` or a writable cache, none: concurrent builds then compile the same library twice,
    which the atomic writes keep safe."""
    try:
        import fcntl

        index.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(index.with_suffix(".lock"), os.O_RDWR | os.O_CREAT, 0o644)
    except (ImportError, OSError):  # not POSIX, or a read-only cache (whose libraries are served before the lock)
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)  # explicit: a process forked meanwhile holds a copy of fd
    finally:
        os.close(fd)


def _build(kernels: Kernels, cc: str, flags: tuple[str, ...], root: Path, index: Path) -> BuildInfo:
    t0 = time.perf_counter()
    kernels.functions  # noqa: B018  (build the SX kernels, timed apart from the code generation)
    t1 = time.perf_counter()
    sources = csource.sources(kernels)
    key = cache_key(kernels, sources, cc, flags)
    t2 = time.perf_counter()
    folder = root / key
    lib = folder / LIBRARY
    info = BuildInfo(key, lib, lib.exists(), kernels_s=t1 - t0, generate_s=t2 - t1)
    if info.cached:
        _write_index(index, key, kernels)
        return info
    with _build_lock, activity.compiling(f"the evaluator ({kernels.structure.n} links, "
                                           f"{kernels.structure.redundancy.name})"):
        folder.mkdir(parents=True, exist_ok=True)
        # each file replaced whole: another process compiling the same key (a study's workers) reads the old copy
        # or the new one, which are the same text, never a half-written one
        for name, text in sources.items():
            _write_atomic(folder / name, text)
        _write_atomic(folder / "meta.json", json.dumps({"structure": kernels.description(), "casadi": ca.__version__,
                                                        "compiler": cc, "flags": list(flags)}, indent=1) + "\n")
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=folder)
        os.close(fd)
        try:
            try:
                _run_compiler(cc, [*flags, str(folder / SOURCE), "-o", tmp, "-lm"])
            except CodegenError:
                optional = [f for f in flags if f in OPTIONAL_FLAGS]
                if not optional:
                    raise
                # an older compiler that lacks a speed-only flag: the same library without it
                log.info("compiling again without %s", " ".join(optional))
                _run_compiler(cc, [*[f for f in flags if f not in OPTIONAL_FLAGS], str(folder / SOURCE), "-o", tmp,
                                   "-lm"])
            os.replace(tmp, lib)  # atomic: a concurrent process sees no library or a whole one
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    info.compile_s = time.perf_counter() - t2
    _write_index(index, key, kernels)
    return info


def _write_index(index: Path, key: str, kernels: Kernels) -> None:
    """Record the library's key and the runtime's sizes under the lookup key (replaced whole: parallel workers)."""
    index.parent.mkdir(parents=True, exist_ok=True)
    _write_atomic(index, json.dumps({"key": key, "structure": kernels.description(), "rows": kernels.rows(),
                                     "outputs": list(kernels.outputs)}) + "\n")

