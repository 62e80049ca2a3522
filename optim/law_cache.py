"""The free-law NLP's compiled library in the disk cache, as the load NLP's (`nlp_cache`): per `LawStructure`, its
functions (the NLP, the objective's gradient, the constraints' Jacobian, the Lagrangian's Hessian and what else
`nlpsol` reads: `law_blocks.law_functions`) generated as C in one file and compiled into
`<cache>/law/<key>/libdlcc_law.so`.

Every number is an input (the parameter vector p: the robot, the limits, the path, the B-spline tables, the
weights that choose the objective), so one library serves every robot, duration and load of a structure. It is
found through an index entry named by a lookup key (the structure, the generating code, compiler, flags, CasADi:
`library_index`) and kept in a folder named by the hash of its source; a build runs under the entry's lock
(`build._locked`), so concurrent processes compile it once. A missing library is compiled by a background job
(`library_job`, `dlcc_sym.compiled.background`) while the runs go on on CasADi's virtual machine: each IPOPT run
asks `library` again, and the first after the library arrived uses it (runs are short; no run switches midway,
unlike the load NLP's). `DLCC_COMPILE=wait` compiles in the foreground, `DLCC_NLP_COMPILE=0` never (the tests).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import threading
import time
from pathlib import Path

import casadi as ca

from dlcc_sym.compiled import activity
from optim.law_blocks import LawStructure, law_functions
from optim.nlp_cache import BIG_CFLAGS, CFLAGS, META, _compile, _link, write_atomic

LIBRARY, SOURCE, OBJECT = "libdlcc_law.so", "dlcc_law.c", "dlcc_law.o"
NAMES = ("nlp", "nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad")
"""The functions the library exports (`law_blocks.LawFunctions.functions`), the names `nlpsol` reads."""
O0_ABOVE = 3_000_000
"""Bytes of generated C above which the library is compiled at -O0 (`nlp_cache.BIG_CFLAGS`): GCC's -O1 time grows
faster than the source (the load NLP's blocks: TIAGo's 4.6 MB point Hessian, 44 s of -O1 against 13 s of -O0)."""

_submitted: set[Path] = set()
_lock = threading.Lock()


def _root() -> Path:
    from dlcc_sym.compiled.build import cache_dir

    return cache_dir() / "law"


def _digest(doc: object) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def identity(st: LawStructure) -> dict[str, object]:
    """What the library depends on: the model structure (`build.structure_identity`: the task expression, the
    spline law's size, the correction) and every other field of `st`."""
    from dlcc_sym.chain.structure import get_model
    from dlcc_sym.compiled.build import structure_identity

    fields = {f.name: repr(getattr(st, f.name)) for f in dataclasses.fields(st) if f.name != "model"}
    return {"model": structure_identity(get_model(st.model)), **fields}


def library_index(st: LawStructure, cc: str) -> Path:
    """The index entry naming `st`'s library (it exists once the library does)."""
    from dlcc_sym.compiled.build import code_hash

    doc = {"structure": identity(st), "casadi": ca.__version__, "code": code_hash("optim"), "compiler": cc,
           "flags": list(CFLAGS)}
    return _root() / "index" / f"{_digest(doc)}.json"


def cached_library(index: Path) -> Path | None:
    """The library that the index entry names, or None."""
    try:
        lib = _root() / json.loads(index.read_text())["key"] / LIBRARY
        return lib if lib.exists() else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def build_library(st: LawStructure) -> Path:
    """`st`'s library: from the cache, or generated and compiled into it (under the index entry's lock)."""
    from dlcc_sym.chain.structure import get_model
    from dlcc_sym.compiled.build import _locked, find_compiler

    cc = find_compiler()
    assert cc is not None, "build_library needs a compiler"
    index = library_index(st, cc)
    hit = cached_library(index)
    if hit is not None:
        return hit
    with _locked(index):
        hit = cached_library(index)
        if hit is not None:
            return hit
        t0 = time.perf_counter()
        fns = law_functions(get_model(st.model), st).functions
        cg = ca.CodeGenerator(SOURCE, {"with_header": False, "verbose": False})
        for name in NAMES:
            cg.add(fns[name])
        source = cg.dump()
        flags = BIG_CFLAGS if len(source) > O0_ABOVE else CFLAGS
        key = _digest({"casadi": ca.__version__, "compiler": cc, "flags": list(flags),
                       "source": hashlib.sha256(source.encode()).hexdigest()})
        out = _root() / key
        lib = out / LIBRARY
        generate_s = time.perf_counter() - t0
        if not lib.exists():
            out.mkdir(parents=True, exist_ok=True)
            write_atomic(out / SOURCE, source)
            with activity.compiling(f"the free law's NLP ({st.model.n} links, {st.points} points)"):
                _compile(cc, ["-c", str(out / SOURCE)], out / OBJECT, flags)
                _link(cc, [out / OBJECT], lib)
            (out / OBJECT).unlink(missing_ok=True)
        meta = {"key": key, "flags": list(flags), "source_bytes": len(source), "generate_s": generate_s,
                "compile_s": time.perf_counter() - t0 - generate_s}
        write_atomic(out / META, json.dumps(meta, indent=1) + "\n")
        index.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(index, json.dumps(meta) + "\n")
        return lib


def library_job(structure: LawStructure) -> None:
    """A background job: `build_library` of `structure`."""
    build_library(structure)


def library(st: LawStructure) -> Path | None:
    """The compiled library to run `st`'s NLP on now, or None (the virtual machine): from the cache; else built in
    the foreground ("wait"), or queued for the background (once per process; None until it arrives), or never
    ("off", no compiler: `optim.nlp_build.compile_mode`)."""
    from dlcc_sym.compiled import background
    from dlcc_sym.compiled.build import cache_dir, find_compiler
    from optim.nlp_build import compile_mode, warn_once

    how = compile_mode()
    cc = find_compiler() if how != "off" else None
    if cc is None:
        if how != "off":
            warn_once("no C compiler found (set CC, or install gcc): the optimiser's NLP runs uncompiled (slower)")
        return None
    index = library_index(st, cc)
    hit = cached_library(index)
    if hit is not None or how == "background":
        with _lock:
            queue = hit is None and index not in _submitted
            if queue:
                _submitted.add(index)
        if queue and not background.submit(cache_dir(), f"law-{index.stem}", "optim.law_cache:library_job", (st,),
                                            index=index, label=f"the free law's NLP ({st.model.n} links, "
                                                               f"{st.points} points)", priority=2):
            return _foreground(st)
        return hit
    return _foreground(st)


def _foreground(st: LawStructure) -> Path | None:
    from dlcc_sym.errors import CodegenError
    from optim.nlp_build import warn_once

    try:
        return build_library(st)
    except (CodegenError, OSError, RuntimeError) as exc:
        warn_once(f"compiling the free law's NLP failed ({str(exc).splitlines()[0]}): it runs uncompiled (slower)")
        return None
