"""The load NLP's functions for one structure, every number an input (issue 12): built once, compiled, cached.

One set of functions serves every robot and task of an `NlpStructure` (`optim.nlp_layout`): the blocks
(`optim.nlp_blocks`) mapped and assembled (`optim.nlp_assembly`) are generated as C once, compiled (gcc -O1,
`CFLAGS`) and kept in the disk cache. A warm process finds the library by a lookup key (the structure and the hash
of the Python code that generates it) without building any graph; this module holds that cache, the process's
memo, and the builds started ahead of need (`compile_ahead`).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import tempfile
import threading
import time
from collections.abc import Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from dlcc_sym.chain.model import Model
from optim.nlp_assembly import build_functions
from optim.nlp_layout import Layout, NlpStructure

log = logging.getLogger("dlcc")

CFLAGS = ("-O1", "-fira-region=one", "-fira-algorithm=priority", "-fPIC", "-shared", "-fno-math-errno")
"""-O1, not the evaluator's -O3: the NLP's source is 2–6 MB (Hessian blocks), -O3 takes twice as long to compile and
the function evaluations are a few per cent of IPOPT's time. Register allocation is most of -O1's time on these
long straight-line functions: one region and the priority colouring compile paper Case 1's K = 4 NLP (2.4 MB) in
10.7 s instead of 14.1 s with IPOPT's time per run unchanged (0.39–0.49 s against 0.40–0.41 s, measured
alternating); -O0 compiles in 4 s but makes a run 50 % slower."""
OPTIONAL_CFLAGS = ("-fira-region=one", "-fira-algorithm=priority")
"""Flags a compiler may not know (GCC's): compiled again without them if the first build fails."""
COMPILE_ENV = "DLCC_NLP_COMPILE"
"""Set to 0 to run the NLP uncompiled (CasADi's virtual machine) and leave the cache alone (the tests do)."""
LIBRARY = "libdlcc_nlp.so"
SOURCE = "dlcc_nlp.c"
META = "meta.json"


@dataclass
class NlpBuild:
    """Where an NLP's functions came from and what it cost (s)."""

    key: str
    path: Path | None
    cached: bool
    build_s: float = 0.0
    generate_s: float = 0.0
    compile_s: float = 0.0
    load_s: float = 0.0
    compiled: bool = True


@dataclass
class NlpFunctions:
    """The functions of one structure's NLP: a solver per IPOPT option set, the gate bounds, the B-spline values
    and the warm-start integration. `library` is the compiled library (None: uncompiled, `functions` instead)."""

    structure: NlpStructure
    layout: Layout
    bounds: ca.Function
    basis: ca.Function
    guess: ca.Function
    build: NlpBuild
    library: Path | None = None
    functions: dict[str, ca.Function] = field(default_factory=dict)
    _solvers: dict[tuple, ca.Function] = field(default_factory=dict)

    def solver(self, max_iter: int, max_seconds: float, verbose: bool = False) -> ca.Function:
        """IPOPT on this NLP (made once per option set: from the library, a load; uncompiled, a small MX graph)."""
        key = (max_iter, max_seconds, verbose)
        if key not in self._solvers:
            opts = {**IPOPT_OPTIONS, "ipopt.print_level": 5 if verbose else 0, "ipopt.max_iter": max_iter,
                    "ipopt.max_wall_time": max_seconds}
            if self.library is not None:
                self._solvers[key] = ca.nlpsol("dlcc_load", "ipopt", str(self.library), opts)
            else:
                by = self.functions
                x, par = ca.MX.sym("x", self.layout.nvar), ca.MX.sym("p", self.layout.nparam)
                f, g = by["nlp"](x, par)
                opts.update(grad_f=by["nlp_grad_f"], jac_g=by["nlp_jac_g"], hess_lag=by["nlp_hess_l"])
                self._solvers[key] = ca.nlpsol("dlcc_load", "ipopt", {"x": x, "p": par, "f": f, "g": g}, opts)
        return self._solvers[key]


def lookup_key(model: Model, st: NlpStructure, cc: str | None) -> str:
    """The index entry's name: the structure (the task expression itself, `build.structure_identity`), the
    generating code (`dlcc_sym` and `optim`), compiler, flags and CasADi: no graph needed."""
    from dlcc_sym.compiled.build import code_hash, structure_identity

    doc = {"structure": st.description(), "identity": structure_identity(model), "casadi": ca.__version__,
           "code": code_hash("optim"), "compiler": cc,
           "flags": list(CFLAGS)}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def cache_key(st: NlpStructure, source: str, cc: str) -> str:
    """Hash of the generated source, the structure, compiler, flags and CasADi (the library's folder name)."""
    doc = {"structure": st.description(), "casadi": ca.__version__, "compiler": cc, "flags": list(CFLAGS),
           "source": hashlib.sha256(source.encode()).hexdigest()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def _write_atomic(path: Path, data: str | bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


IPOPT_OPTIONS = {"print_time": False, "calc_lam_p": False, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
                 "ipopt.constr_viol_tol": 1e-10, "ipopt.mu_strategy": "adaptive",
                 # AMF ordering without MUMPS scaling: ~35 % less time per iteration on these banded KKT systems
                 "ipopt.mumps_pivot_order": 2, "ipopt.mumps_scaling": 0}

_memo: dict[NlpStructure, NlpFunctions] = {}
_building: dict[NlpStructure, Future] = {}
"""Structures being built now, by the thread that resolves the future (`nlp_functions`)."""
_lock = threading.Lock()
_warned: list[str] = []


def warn_once(message: str) -> None:
    """One warning per process that the NLP runs uncompiled (the evaluator warns for its own kernels)."""
    if not _warned:
        _warned.append(message)
        log.warning(message)


def clear_memo() -> None:
    """Forget the NLPs built or loaded in this process (the disk cache stays)."""
    _memo.clear()


def nlp_functions(model: Model, st: NlpStructure) -> NlpFunctions:
    """The NLP of `st`: from this process's memo, the disk cache, or built (and compiled into the cache); one build
    per structure at a time (another thread's, e.g. `compile_ahead`'s, is waited for)."""
    with _lock:
        if st in _memo:
            return _memo[st]
        pending = _building.get(st)
        if pending is None:
            _building[st] = mine = Future()
    if pending is not None:
        return pending.result()
    try:
        fns = _load_or_build(model, st)
    except BaseException as exc:
        with _lock:
            del _building[st]
        mine.set_exception(exc)
        raise
    with _lock:
        _memo[st] = fns
        del _building[st]
    mine.set_result(fns)
    return fns


def compile_ahead(items: Iterable[tuple[Model, NlpStructure]]) -> list[Future]:
    """Build and compile, in background threads, the NLPs of `items` that are neither in this process nor in the
    disk cache, so that their compilers run side by side, one per core (a cold Case 2 NLP is ~40 s of gcc, a
    study needs four); `nlp_functions` then waits for its structure's. Returns the started builds' futures: a
    caller that stops early cancels them (the queued ones do not run; an exiting interpreter would wait for them
    all). Nothing is started uncompiled (`DLCC_NLP_COMPILE=0`) or without a compiler: a build there is a few
    tenths of a second of CasADi, which runs under its own global lock anyway. A failed build is the caller's own
    `nlp_functions` error again."""
    from dlcc_sym.compiled.build import find_compiler

    cc = find_compiler() if os.environ.get(COMPILE_ENV, "1") != "0" else None
    if cc is None:
        return []
    started = []
    for model, st in items:
        with _lock:
            known = st in _memo or st in _building
        if known or _index_path(model, st, cc).exists():
            continue
        started.append(_ahead().submit(_quietly, model, st))
    return started


def _quietly(model: Model, st: NlpStructure) -> None:
    with contextlib.suppress(Exception):  # raised again where the structure is needed
        nlp_functions(model, st)


@functools.cache
def _ahead() -> ThreadPoolExecutor:
    from dlcc_sym.compiled.build import cores

    return ThreadPoolExecutor(cores(), thread_name_prefix="dlcc-nlp-build")


def _index_path(model: Model, st: NlpStructure, cc: str | None) -> Path:
    """The disk cache's index entry of `st` (`lookup_key`), which names its library."""
    from dlcc_sym.compiled.build import cache_dir

    return cache_dir() / "nlp" / "index" / f"{lookup_key(model, st, cc)}.json"


def _load_or_build(model: Model, st: NlpStructure) -> NlpFunctions:
    from dlcc_sym.compiled.build import _locked, cache_dir, find_compiler

    compile_ = os.environ.get(COMPILE_ENV, "1") != "0"
    cc = find_compiler() if compile_ else None
    root = cache_dir() / "nlp"
    index = _index_path(model, st, cc)
    if cc is None:
        return _build(model, st, compile_, cc, root, index)
    hit = _cached(st, root, index)
    if hit is not None:
        return hit
    with _locked(index):  # another process building the same NLP: wait for it, then take its library
        hit = _cached(st, root, index)
        return hit if hit is not None else _build(model, st, compile_, cc, root, index)


def _cached(st: NlpStructure, root: Path, index: Path) -> NlpFunctions | None:
    """The library the index entry names, loaded; None if there is none (or it is unusable)."""
    if not index.exists():
        return None
    try:
        meta = json.loads(index.read_text())
        lib = root / meta["key"] / LIBRARY
        if lib.exists():
            return _load(st, Layout(**meta["layout"]), lib, NlpBuild(meta["key"], lib, True))
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as exc:
        log.info("NLP cache entry %s unusable (%s): building", index, exc)
    return None


def _build(model: Model, st: NlpStructure, compile_: bool, cc: str | None, root: Path, index: Path
           ) -> NlpFunctions:
    from dlcc_sym.compiled.build import _run_compiler
    from dlcc_sym.errors import CodegenError

    t0 = time.perf_counter()
    fns, lay = build_functions(model, st)
    info = NlpBuild("", None, False, build_s=time.perf_counter() - t0)
    if not compile_:
        return _uncompiled(st, lay, fns, info)
    if cc is None:
        warn_once("no C compiler found (set CC, or install gcc): the optimiser's NLP runs uncompiled (slower)")
        return _uncompiled(st, lay, fns, info)
    try:
        t1 = time.perf_counter()
        cg = ca.CodeGenerator(SOURCE, {"with_header": False, "verbose": False})
        for f in fns:
            cg.add(f)
        source = cg.dump()
        key = cache_key(st, source, cc)
        info.key = key
        info.generate_s = time.perf_counter() - t1
        folder = root / key
        lib = folder / LIBRARY
        if not lib.exists():
            folder.mkdir(parents=True, exist_ok=True)
            # each file replaced whole: parallel workers compiling the same key see an old copy or a new one
            _write_atomic(folder / SOURCE, source)
            fd, tmp = tempfile.mkstemp(suffix=".so", dir=folder)
            os.close(fd)
            try:
                try:
                    _run_compiler(cc, [*CFLAGS, str(folder / SOURCE), "-o", tmp, "-lm"])
                except CodegenError:  # e.g. clang, which has no -fira-*: the plain -O1 build
                    _run_compiler(cc, [*[f for f in CFLAGS if f not in OPTIONAL_CFLAGS], str(folder / SOURCE),
                                       "-o", tmp, "-lm"])
                os.replace(tmp, lib)
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
            info.compile_s = time.perf_counter() - t1 - info.generate_s
        info.path = lib
        meta = {"key": key, "structure": st.description(), "layout": lay.to_json()}
        _write_atomic(folder / META, json.dumps(meta, indent=1) + "\n")
        index.parent.mkdir(parents=True, exist_ok=True)
        _write_atomic(index, json.dumps(meta) + "\n")
        return _load(st, lay, lib, info)
    except (CodegenError, OSError, RuntimeError) as exc:
        warn_once(f"compiling the optimiser's NLP failed ({str(exc).splitlines()[0]}): it runs uncompiled (slower)")
        return _uncompiled(st, lay, fns, info)


def _load(st: NlpStructure, lay: Layout, lib: Path, info: NlpBuild) -> NlpFunctions:
    t0 = time.perf_counter()
    out = NlpFunctions(st, lay, ca.external("gate_bounds", str(lib)), ca.external("basis", str(lib)),
                       ca.external("guess", str(lib)), info, library=lib)
    info.load_s = time.perf_counter() - t0
    return out


def _uncompiled(st: NlpStructure, lay: Layout, fns: list[ca.Function], info: NlpBuild) -> NlpFunctions:
    by = {f.name(): f for f in fns}
    info.compiled = False
    return NlpFunctions(st, lay, by["gate_bounds"], by["basis"], by["guess"], info, functions=by)
