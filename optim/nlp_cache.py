"""The load NLP's compiled libraries in the disk cache, in two pieces:

* a **blocks library** per block structure (`block_identity`): the point, interval and start blocks with their
  Jacobians and Hessians, nearly all of the NLP's generated code. It depends neither on K (the coefficient
  windows are padded to one width, `nlp_layout.PAD_WIDTH`) nor on the number of constraint points, so every K of
  a case, its free-base bound and every refinement share one (paper Case 1: one library instead of six NLPs each
  compiling its own copy); `<cache>/nlp/blocks/<key>/`, an object file to link and a library to load; its
  quick blocks (the same functions at -O0, `QUICK_CFLAGS`) compile first, for a cold run's uncompiled NLP;
* an **NLP library** per `NlpStructure`: the blocks mapped over the points and intervals, their nonzeros summed
  into the NLP's Jacobian and Hessian, and `LoadNLP`'s other functions, compiled and linked with its blocks'
  object into `<cache>/nlp/<key>/libdlcc_nlp.so` (what `nlpsol` loads; a warm process finds it by
  `library_index` without building a graph).

Each is found through an index entry named by a lookup key (the structure, the hash of the generating Python code,
compiler, flags, CasADi: no graph needed) and kept in a folder named by the hash of its source; files are replaced
whole and each build runs under the entry's lock (`build._locked`), so concurrent processes compile it once. The
builds here are the foreground ones; a background job (`blocks_job`, `library_job`) runs the same.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

import casadi as ca

from dlcc_sym.chain.model import Model
from dlcc_sym.compiled import activity
from dlcc_sym.compiled import build as cbuild
from optim.nlp_assembly import build_functions
from optim.nlp_blocks import BlockSet, block_set
from optim.nlp_layout import NLP_VERSION, Layout, NlpStructure, path_entries

CFLAGS = ("-O1", "-fira-region=one", "-fira-algorithm=priority", "-fPIC", "-fno-math-errno")
"""-O1, not the evaluator's -O3: the blocks' source is 0.7–6 MB of Jacobian and Hessian blocks, -O3 takes twice as
long to compile and the function evaluations are a few per cent of IPOPT's time. Register allocation is most of
-O1's time on these long straight-line functions: one region and the priority colouring compile paper Case 1's
K = 4 NLP (2.4 MB) in 10.7 s instead of 14.1 s with IPOPT's time per run unchanged (0.39–0.49 s against
0.40–0.41 s, measured alternating); -O0 compiles in 4 s but makes a run 50 % slower."""
OPTIONAL_CFLAGS = ("-fira-region=one", "-fira-algorithm=priority")
"""Flags a compiler may not know (GCC's): compiled again without them if the first build fails."""
LIBRARY, SOURCE, OBJECT = "libdlcc_nlp.so", "dlcc_nlp.c", "dlcc_nlp.o"
BLOCKS_LIBRARY, BLOCKS_SOURCE, BLOCKS_OBJECT = "libdlcc_blocks.so", "dlcc_blocks.c", "dlcc_blocks.o"
BLOCKS_BIG_SOURCE = "dlcc_blocks_big.c"
O0_ABOVE = 100_000
"""SX instructions of a block function above which it is compiled at -O0 (`BIG_CFLAGS`): GCC's -O1 time grows
faster than the function (TIAGo's point Hessian, 200 k instructions, 4.6 MB of C: 44 s of -O1, 13 s of -O0, ~0.9 GB
either way); the paper's largest (Case 2's interval Hessian, 61 k) stay at -O1."""
BIG_CFLAGS = ("-O0", "-fPIC", "-fno-math-errno")
QUICK_CFLAGS = BIG_CFLAGS
"""The quick blocks (`build_blocks(quick=True)`, `quick_pieces`): block functions at -O0, compiled before the -O1
blocks so a cold run leaves the virtual machine within seconds (GCC: paper Case 1's 0.8 MB of blocks in 2.7 s of CPU
against 11.5 s at -O1, Case 2's 1.5 MB in 4.1 s against 28 s; IPOPT per run at Case 1 K = 4: 1.37 s on the virtual
machine, 0.98 s with the quick blocks, 0.69 s with the -O1 ones, the same iterates). A warm run never uses them: the
NLP's library links the -O1 blocks."""


HOT = '__attribute__((optimize("O1")))'
"""GCC's mark of a function compiled at -O1 in a -O0 file (`hot_callees`); other compilers ignore it (a warning)."""


def hot_callees(source: str) -> str:
    """`source` (generated C) with the functions that its functions call more than once marked `HOT`: the
    interval block's calls of its stage solve and of the solve's derivative functions (`nlp_blocks.CALL_STAGES_ABOVE`),
    short functions called hundreds of times per interval, where the long straight-line bodies that call them cost
    the compile time. The quick blocks at -O0 with these at -O1: TIAGo's interval Hessian 1.22 ms per call, as at
    -O1 throughout (1.23 ms) and against 4.33 ms at -O0, for 5.7 s of GCC against 3.7 s at -O0 and 14 s at -O1;
    the same operations, so the same bits."""
    for name in re.findall(r"^static int (casadi_f\d+)\(", source, re.M):
        if len(re.findall(rf"\b{name}\(", source)) > 2:  # its definition, and more than one call
            source = source.replace(f"static int {name}(", f"static int {HOT} {name}(", 1)
    return source


def quick_pieces(blocks: BlockSet) -> tuple[str, ...] | None:
    """The pieces whose derivatives the quick blocks hold: every piece (None) where the interval block inlines its
    stage solves, the interval's alone where it calls the solve (`nlp_blocks.CALL_STAGES_ABOVE`). There the
    virtual machine spends nearly all of a Hessian's time in the interval's calls of the solve's derivative
    functions (TIAGo: 27.7 ms per interval against 1.6 ms per point, 3.3 s of an evaluation's 3.4 s), and its
    derivatives are 1.5 MB of the blocks' 8.8 MB of C: 4 s of -O0 instead of 18 s, so the quick stage arrives
    seconds after the start rather than half a minute, and the -O1 blocks follow sooner."""
    return ("interval",) if blocks.called else None
META = "meta.json"


def _digest(doc: object) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def _nlp_root() -> Path:
    from dlcc_sym.compiled.build import cache_dir

    return cache_dir() / "nlp"


# ---------------------------------------------------------------------------------------------- blocks
def block_identity(model: Model, st: NlpStructure) -> dict[str, object]:
    """What the blocks depend on: the model structure without its correction's K (only whether the start is
    free: the start block), the (padded) window width, RK4 substeps, the counted columns, lifted stages. Not the
    number of constraint points, the windows' positions or K itself: those are the mapping's (`build_functions`)."""
    from dlcc_sym.compiled.build import structure_identity

    ident = structure_identity(model)
    ident.pop("correction", None)
    return {"identity": ident, "free_start": st.correction.free_start, "width": st.width, "substeps": st.substeps,
            "counted": list(st.counted), "stages": st.stages, "version": NLP_VERSION,
            **path_entries(st.paths)}


def block_prefix(model: Model, st: NlpStructure) -> str:
    """The blocks' C names' prefix: the block structure itself (not the code version, so an unchanged source
    keeps its name and its library), unique among the blocks one process may load."""
    return f"b{_digest(block_identity(model, st))[:12]}_"


def blocks_index(model: Model, st: NlpStructure, cc: str, quick: bool = False) -> Path:
    """The index entry naming the blocks library of `st` (exists once the library does); `quick`: the quick
    blocks' (`QUICK_CFLAGS`)."""
    from dlcc_sym.compiled.build import code_hash

    doc = {**block_identity(model, st), "casadi": ca.__version__, "code": code_hash("optim"), "compiler": cc,
           "flags": list(QUICK_CFLAGS if quick else CFLAGS)}
    if quick:
        doc["quick"] = True
    return _nlp_root() / "blocks" / "index" / f"{_digest(doc)}.json"


def cached_blocks(model: Model, st: NlpStructure, cc: str, quick: bool = False) -> Path | None:
    """The folder of `st`'s compiled blocks (library and object), or None; `quick`: the quick blocks'."""
    try:
        meta = json.loads(blocks_index(model, st, cc, quick).read_text())
        folder = _nlp_root() / "blocks" / meta["key"]
        return folder if (folder / BLOCKS_LIBRARY).exists() and (folder / BLOCKS_OBJECT).exists() else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def build_blocks(model: Model, st: NlpStructure, blocks: BlockSet | None = None, quick: bool = False) -> Path:
    """The folder of `st`'s compiled blocks, compiling them if the cache lacks them (under the entry's lock);
    `quick`: the quick blocks (`quick_pieces`), every file at `QUICK_CFLAGS` (two files still where both are there:
    one compiler's memory stays that of the larger)."""
    from dlcc_sym.compiled.build import _locked, find_compiler

    cc = find_compiler()
    assert cc is not None, "build_blocks needs a compiler"
    index = blocks_index(model, st, cc, quick)
    hit = cached_blocks(model, st, cc, quick)
    if hit is not None:
        return hit
    with _locked(index):
        hit = cached_blocks(model, st, cc, quick)
        if hit is not None:
            return hit
        blocks = blocks or block_set(model, st, block_prefix(model, st))
        names = quick_pieces(blocks) if quick else None
        functions = [f for name, p in blocks.pieces.items()
                     for f in ((p.y, p.jac, p.hess) if names is None else (p.jac, p.hess) if name in names else ())]
        sources = {}  # file -> source; the functions past O0_ABOVE in a file of their own, compiled at -O0
        for name, part in ((BLOCKS_SOURCE, [f for f in functions if f.n_instructions() <= O0_ABOVE]),
                           (BLOCKS_BIG_SOURCE, [f for f in functions if f.n_instructions() > O0_ABOVE])):
            if part:
                cg = ca.CodeGenerator(name, {"with_header": False, "verbose": False})
                for f in part:
                    cg.add(f)
                sources[name] = hot_callees(cg.dump()) if quick else cg.dump()
        key = _digest({**block_identity(model, st), "casadi": ca.__version__, "compiler": cc, "flags": list(CFLAGS),
                       "big_flags": list(BIG_CFLAGS),
                       "sources": {k: hashlib.sha256(v.encode()).hexdigest() for k, v in sources.items()},
                       **({"quick": True} if quick else {})})
        folder = _nlp_root() / "blocks" / key
        if not ((folder / BLOCKS_LIBRARY).exists() and (folder / BLOCKS_OBJECT).exists()):
            folder.mkdir(parents=True, exist_ok=True)
            objects = []
            what = "quick blocks" if quick else "blocks"
            # the quick blocks' -O0 file is this build's -O0 file: its object is taken, not compiled again
            done = None if quick or QUICK_CFLAGS != BIG_CFLAGS else cached_blocks(model, st, cc, quick=True)
            with activity.compiling(f"the NLP's {what} ({describe(st)}, width {st.width})"):
                for name, source in sources.items():
                    write_atomic(folder / name, source)
                    objects.append(folder / name.replace(".c", ".o" if len(sources) == 1 else "_part.o"))
                    same = done / objects[-1].name if done is not None and name == BLOCKS_BIG_SOURCE else None
                    if same is not None and same.exists() and (done / name).read_text() == source:
                        shutil.copyfile(same, objects[-1])
                        continue
                    _compile(cc, ["-c", str(folder / name)], objects[-1], QUICK_CFLAGS if quick else
                             BIG_CFLAGS if name == BLOCKS_BIG_SOURCE else CFLAGS)
                if len(objects) > 1:  # one object to link into every NLP of these blocks
                    cbuild._run_compiler(cc, ["-r", "-nostdlib", *map(str, objects), "-o", str(folder / BLOCKS_OBJECT)])
                _link(cc, [folder / BLOCKS_OBJECT], folder / BLOCKS_LIBRARY)
        meta = {"key": key, "blocks": block_identity(model, st)}
        write_atomic(folder / META, json.dumps(meta, indent=1) + "\n")
        index.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(index, json.dumps(meta) + "\n")
        return folder


def blocks_job(structure: NlpStructure) -> None:
    """A background job (`dlcc_sym.compiled.background`): `build_blocks` of `structure`."""
    from dlcc_sym.chain.structure import get_model

    build_blocks(get_model(structure.model), structure)


def quick_blocks_job(structure: NlpStructure) -> None:
    """A background job: the quick blocks of `structure` (`build_blocks(quick=True)`)."""
    from dlcc_sym.chain.structure import get_model

    build_blocks(get_model(structure.model), structure, quick=True)


# ---------------------------------------------------------------------------------------------- NLP libraries
def library_index(model: Model, st: NlpStructure, cc: str | None) -> Path:
    """The index entry naming the NLP library of `st`: the structure (the task expression itself,
    `build.structure_identity`), the generating code (`dlcc_sym` and `optim`), compiler, flags and CasADi."""
    from dlcc_sym.compiled.build import code_hash, structure_identity

    doc = {"structure": st.description(), "identity": structure_identity(model), "casadi": ca.__version__,
           "code": code_hash("optim"), "compiler": cc, "flags": list(CFLAGS)}
    return _nlp_root() / "index" / f"{_digest(doc)}.json"


def cached_library(index: Path) -> tuple[Layout, Path, str] | None:
    """(layout, library, key) that the index entry names, or None if there is none or it is unusable."""
    try:
        meta = json.loads(index.read_text())
        lib = _nlp_root() / meta["key"] / LIBRARY
        return (Layout(**meta["layout"]), lib, meta["key"]) if lib.exists() else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def build_library(model: Model, st: NlpStructure, blocks: BlockSet | None = None) -> tuple[Layout, Path, str, dict]:
    """(layout, library, key, seconds by phase) of `st`'s NLP library, compiling its blocks and then the NLP
    itself if the cache lacks them (under the entries' locks)."""
    from dlcc_sym.compiled.build import _locked, find_compiler

    cc = find_compiler()
    assert cc is not None, "build_library needs a compiler"
    index = library_index(model, st, cc)
    hit = cached_library(index)
    if hit is not None:
        return (*hit, {})
    blocks = blocks or block_set(model, st, block_prefix(model, st))
    t0 = time.perf_counter()
    folder = build_blocks(model, st, blocks)
    seconds = {"blocks_s": time.perf_counter() - t0}
    with _locked(index):
        hit = cached_library(index)
        if hit is not None:
            return (*hit, seconds)
        t1 = time.perf_counter()
        fns, lay = build_functions(model, st, blocks.with_library(str(folder / BLOCKS_LIBRARY)))
        cg = ca.CodeGenerator(SOURCE, {"with_header": False, "verbose": False})
        for f in fns:
            cg.add(f)
        source = cg.dump()
        key = _digest({"structure": st.description(), "casadi": ca.__version__, "compiler": cc,
                       "flags": list(CFLAGS), "blocks": folder.name,
                       "source": hashlib.sha256(source.encode()).hexdigest()})
        t2 = time.perf_counter()
        seconds["generate_s"] = t2 - t1
        out = _nlp_root() / key
        lib = out / LIBRARY
        if not lib.exists():
            out.mkdir(parents=True, exist_ok=True)
            write_atomic(out / SOURCE, source)
            with activity.compiling(f"the NLP ({describe(st)}, K = {st.correction.count}, {st.points} points)"):
                _compile(cc, ["-c", str(out / SOURCE)], out / OBJECT)
                _link(cc, [out / OBJECT, folder / BLOCKS_OBJECT], lib)
            (out / OBJECT).unlink(missing_ok=True)  # the library holds it; the blocks' object stays for others
            seconds["compile_s"] = time.perf_counter() - t2
        meta = {"key": key, "structure": st.description(), "blocks": folder.name, "layout": lay.to_json()}
        write_atomic(out / META, json.dumps(meta, indent=1) + "\n")
        index.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(index, json.dumps(meta) + "\n")
        return lay, lib, key, seconds


def library_job(structure: NlpStructure) -> None:
    """A background job: `build_library` of `structure` (its blocks first, if another job has not built them)."""
    from dlcc_sym.chain.structure import get_model

    build_library(get_model(structure.model), structure)


# ---------------------------------------------------------------------------------------------- compiling
def describe(st: NlpStructure) -> str:
    """n links and the redundancy family: how the progress line names a structure's pieces."""
    return f"{st.model.n} links, {st.model.redundancy.name}"


def _compile(cc: str, args: list[str], target: Path, flags: tuple[str, ...] = CFLAGS) -> None:
    """`cc flags args -o target`, written whole (a temporary file renamed); without the optional flags if the
    compiler rejects them (e.g. clang, which has no -fira-*)."""
    from dlcc_sym.errors import CodegenError

    fd, tmp = tempfile.mkstemp(suffix=target.suffix, dir=target.parent)
    os.close(fd)
    try:
        try:
            cbuild._run_compiler(cc, [*flags, *args, "-o", tmp])
        except CodegenError:
            if not set(flags) & set(OPTIONAL_CFLAGS):
                raise
            cbuild._run_compiler(cc, [*[f for f in flags if f not in OPTIONAL_CFLAGS], *args, "-o", tmp])
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _link(cc: str, objects: list[Path], target: Path) -> None:
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        cbuild._run_compiler(cc, ["-shared", *map(str, objects), "-o", tmp, "-lm"])
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_atomic(path: Path, data: str | bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
