"""A few CasADi Functions of one structure compiled to C on their own and kept in the disk cache beside the
evaluator's libraries (the guaranteed load's sensitivities, `pipeline.guaranteed_library`).

A library is found through an index entry, `<cache>/functions/index/<lookup key>.json`, the key a hash of what the
caller says the Functions depend on (its `identity`: the structure), the code that generates them (`build.code_hash`),
compiler, flags and CasADi: no Function is built for a lookup. It is compiled under the entry's lock
(`build._locked`, so once however many processes ask), into `<cache>/functions/<source hash>/`, by default in the
background (`background.submit`) while the caller goes on with the same Functions on CasADi's virtual machine, in
the foreground in the "wait" mode, never in the "off" mode (`background.MODE_ENV`). The Functions' C names carry
the lookup key, so two such libraries in one process never share a symbol.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca

from ..errors import CodegenError
from . import activity, background, build

log = logging.getLogger("dlcc")

FLAGS = ("-O1", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=off")
"""-O1: these are long straight-line functions (TIAGo's sensitivity, 28 k instructions, compiles in ~9 s at -O1 and
~32 s at -O2); -ffp-contract=off keeps the bits of CasADi's virtual machine, as the evaluator's flags do."""
SOURCE, LIBRARY = "dlcc_functions.c", "libdlcc_functions.so"

Make = Callable[[str], list[ca.Function]]
"""prefix -> the Functions, each named prefix + its own name (the names `load` is asked for)."""

_loaded: dict[Path, dict[str, ca.Function]] = {}
_submitted: set[Path] = set()


def _digest(doc: object) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def root() -> Path:
    return build.cache_dir() / "functions"


def index_path(kind: str, identity: dict[str, object], cc: str) -> Path:
    """The index entry naming the library of (`kind`, `identity`); it exists once the library does."""
    doc = {"kind": kind, "identity": identity, "code": build.code_hash(), "casadi": ca.__version__, "compiler": cc,
           "flags": list(FLAGS)}
    return root() / "index" / f"{_digest(doc)}.json"


def prefix(index: Path) -> str:
    """The Functions' C name prefix of the library `index` names."""
    return f"f{index.stem[:12]}_"


def _from_index(index: Path, names: tuple[str, ...]) -> dict[str, ca.Function] | None:
    hit = _loaded.get(index)
    if hit is not None:
        return hit
    try:
        meta = json.loads(index.read_text())
        lib = root() / meta["key"] / LIBRARY
        if not lib.exists():
            return None
    except (OSError, ValueError, KeyError, TypeError):
        return None
    pre = prefix(index)
    _loaded[index] = hit = {name: ca.external(pre + name, str(lib)) for name in names}
    return hit


def compile_library(kind: str, identity: dict[str, object], make: Make, names: tuple[str, ...]
                    ) -> dict[str, ca.Function]:
    """The compiled Functions of (`kind`, `identity`) by name, compiling them if the cache lacks them (under the
    index entry's lock); a `CodegenError` without a compiler or if it fails."""
    cc = build.find_compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set CC, or install gcc)")
    index = index_path(kind, identity, cc)
    hit = _from_index(index, names)
    if hit is not None:
        return hit
    with build._locked(index):
        hit = _from_index(index, names)
        if hit is not None:
            return hit
        cg = ca.CodeGenerator(SOURCE, {"with_header": False, "verbose": False})
        for f in make(prefix(index)):
            cg.add(f)
        source = cg.dump()
        key = _digest({"kind": kind, "identity": identity, "casadi": ca.__version__, "compiler": cc,
                       "flags": list(FLAGS), "source": hashlib.sha256(source.encode()).hexdigest()})
        folder = root() / key
        folder.mkdir(parents=True, exist_ok=True)
        lib = folder / LIBRARY
        if not lib.exists():
            build._write_atomic(folder / SOURCE, source)
            fd, tmp = tempfile.mkstemp(suffix=".so", dir=folder)
            os.close(fd)
            try:
                with activity.compiling(f"the {kind}"):
                    build._run_compiler(cc, [*FLAGS, str(folder / SOURCE), "-o", tmp, "-lm"])
                os.replace(tmp, lib)
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
        index.parent.mkdir(parents=True, exist_ok=True)
        build._write_atomic(index, json.dumps({"key": key, "kind": kind}) + "\n")
    hit = _from_index(index, names)
    assert hit is not None
    return hit


def ready(kind: str, identity: dict[str, object], make: Make, names: tuple[str, ...], job: tuple[str, tuple],
          label: str) -> dict[str, ca.Function] | None:
    """The compiled Functions if the cache has them; else None, with the library compiling in the background
    (`job`: the background runner's `module:function` and its arguments, which compile the same library with
    `compile_library`; submitted once per process), or in the foreground in the "wait" mode, or never ("off").
    None as well without a compiler or where compiling failed (said once in the log): the caller then stays on
    CasADi's virtual machine with the same Functions."""
    cc = build.find_compiler()
    if cc is None:
        return None
    index = index_path(kind, identity, cc)
    hit = _from_index(index, names)
    if hit is not None:
        return hit
    how = background.mode()
    try:
        if how == "wait":
            return compile_library(kind, identity, make, names)
        if how == "off":
            return None
        if index in _submitted:
            why = background.failure(index)
            if why is not None:
                log.info("compiling the %s failed (%s): staying on the virtual machine", kind, why)
            return None
        _submitted.add(index)
        if not background.submit(build.cache_dir(), f"functions-{index.stem}", job[0], job[1], index=index,
                                 label=label, priority=4):
            return compile_library(kind, identity, make, names)
    except CodegenError as exc:
        log.info("compiling the %s failed (%s): staying on the virtual machine", kind, str(exc).splitlines()[0])
    return None
