"""The load NLP's functions for one structure, every number an input: built once, compiled, cached.

One set of functions serves every robot and task of an `NlpStructure` (`optim.nlp_layout`): the blocks
(`optim.nlp_blocks`) mapped and assembled (`optim.nlp_assembly`), compiled into the disk cache in two pieces
(`optim.nlp_cache`: the blocks, shared by every K of a structure, and the NLP linked with them). A warm
process loads the NLP's library by a lookup key without building any graph. A cold one never waits for the
compiler: it solves at once on CasADi's virtual machine while both pieces compile in the background
(`dlcc_sym.compiled.background`), takes the compiled blocks' derivatives as soon as they arrive and the whole
library once it is there (`NlpFunctions.refresh`, before each IPOPT run); every stage gives the same numbers, bit
for bit (tested). This module holds the process's memo and that switching.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Iterable
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from dlcc_sym.chain.model import Model
from optim import nlp_cache
from optim.nlp_assembly import build_functions
from optim.nlp_blocks import BlockSet, block_set
from optim.nlp_layout import Layout, NlpStructure

log = logging.getLogger("dlcc")

COMPILE_ENV = "DLCC_NLP_COMPILE"
"""Set to 0 to run the NLP uncompiled (CasADi's virtual machine) and leave the cache alone (the tests do)."""
CFLAGS = nlp_cache.CFLAGS
UNCOMPILED_TIME_FACTOR = 4.0
"""IPOPT's wall-time limit is this much longer for an NLP not (yet) compiled: a cold run on the virtual machine
takes ~2.3x the compiled run's time (paper Case 1, K = 4), and a limit that stops a run the compiled library would
have finished gives another answer (seen: Case 2's K = 8 refinement stopped at 120 s on a loaded machine)."""


@dataclass
class NlpBuild:
    """Where an NLP's functions came from and what it cost (s). `stage`: "library" (compiled and loaded),
    "blocks" (the compiled blocks' derivatives, the assembly on the virtual machine), "quick" (the same with the
    quick blocks, `nlp_cache.QUICK_CFLAGS`) or "vm"."""

    key: str
    path: Path | None
    cached: bool
    build_s: float = 0.0
    generate_s: float = 0.0
    compile_s: float = 0.0
    load_s: float = 0.0
    compiled: bool = True
    stage: str = "library"


@dataclass
class NlpFunctions:
    """The functions of one structure's NLP: a solver per IPOPT option set, the gate bounds, the B-spline values
    and the warm-start integration. `library` is the compiled library (None: uncompiled, `functions` instead);
    `refresh` moves to a compiled piece that arrived from the background."""

    structure: NlpStructure
    layout: Layout
    bounds: ca.Function
    basis: ca.Function
    guess: ca.Function
    build: NlpBuild
    library: Path | None = None
    functions: dict[str, ca.Function] = field(default_factory=dict)
    _solvers: dict[tuple, ca.Function] = field(default_factory=dict)
    _upgrade: _Upgrade | None = None
    _switch: dict[str, _Switch] = field(default_factory=dict)
    _externals: dict[str, ca.Function] = field(default_factory=dict)

    def solver(self, max_iter: int, max_seconds: float, verbose: bool = False) -> ca.Function:
        """IPOPT on this NLP (made once per option set: from the library, a load; uncompiled, a small MX graph)."""
        self.refresh()
        key = (max_iter, max_seconds, verbose, self.build.stage)
        if key not in self._solvers:
            wall = max_seconds if self.library is not None else UNCOMPILED_TIME_FACTOR * max_seconds
            opts = {**IPOPT_OPTIONS, "ipopt.print_level": 5 if verbose else 0, "ipopt.max_iter": max_iter,
                    "ipopt.max_wall_time": wall}
            if self.library is not None:
                self._solvers[key] = ca.nlpsol("dlcc_load", "ipopt", str(self.library), opts)
            else:
                by = self.functions
                x, par = ca.MX.sym("x", self.layout.nvar), ca.MX.sym("p", self.layout.nparam)
                f, g = by["nlp"](x, par)
                jac, hess = by["nlp_jac_g"], by["nlp_hess_l"]
                if self._upgrade is not None:  # a compiled piece may arrive during the run: take it then
                    jac, hess = (self._switch.setdefault(n, _Switch(self, n)) for n in ("nlp_jac_g", "nlp_hess_l"))
                opts.update(grad_f=by["nlp_grad_f"], jac_g=jac, hess_lag=hess)
                self._solvers[key] = ca.nlpsol("dlcc_load", "ipopt", {"x": x, "p": par, "f": f, "g": g}, opts)
        return self._solvers[key]

    def current(self, name: str) -> ca.Function:
        """The function `name` (nlp_jac_g, nlp_hess_l) of the most compiled stage there is now (`refresh`): what
        the switching callbacks of a running uncompiled solve call (`_Switch`)."""
        self.refresh(clear=False)
        if self.library is not None:
            if name not in self._externals:
                self._externals[name] = ca.external(name, str(self.library))
            return self._externals[name]
        return self.functions[name]

    def refresh(self, clear: bool = True) -> None:
        """Take the compiled pieces that arrived from the background since the last call: the whole library, or
        the blocks' derivatives (the same numbers, bit for bit: only the time per IPOPT run changes). The solvers
        made before are dropped (`clear`), so the next run is made from the new stage; a running one keeps its
        own and switches by its callbacks (`current`)."""
        up = self._upgrade
        if up is None:
            return
        from dlcc_sym.compiled import background

        background.poll()  # runs the callbacks that set up.*_ready (or another thread's poll did)
        stage = self.build.stage
        if not (up.library_ready or (up.blocks_ready and stage in ("vm", "quick"))
                or (up.quick_ready and stage == "vm")):
            return
        hit = nlp_cache.cached_library(up.library_index) if up.library_ready else None
        if hit is not None:
            lay, lib, key = hit
            loaded = _load(self.structure, lay, lib, NlpBuild(key, lib, True))
            self.bounds, self.basis, self.guess = loaded.bounds, loaded.basis, loaded.guess
            self.library, self.functions, self._upgrade = lib, {}, None
            self.build.stage, self.build.path, self.build.key = "library", lib, key
            if clear:
                self._solvers.clear()
            return
        for quick, ready, below in ((False, up.blocks_ready, ("vm", "quick")), (True, up.quick_ready, ("vm",))):
            folder = nlp_cache.cached_blocks(up.model, self.structure, up.cc, quick) if ready and stage in below \
                else None
            if folder is not None:
                library = str(folder / nlp_cache.BLOCKS_LIBRARY)
                names = nlp_cache.quick_pieces(up.blocks) if quick else None
                fns, _ = build_functions(up.model, self.structure, up.blocks.with_library(library, names))
                self.functions = {f.name(): f for f in fns}
                self.build.stage = "quick" if quick else "blocks"
                if clear:
                    self._solvers.clear()
                return


class _Switch(ca.Callback):
    """One of an uncompiled NLP's derivative functions as IPOPT calls it: each call goes to the most compiled stage
    there is (`NlpFunctions.current`), so a compile that finishes during a long run (TIAGo's: tens of seconds on
    the virtual machine) speeds up the rest of it. The stages give the same numbers, so the iterates are those
    of a run on any one of them."""

    def __init__(self, owner: NlpFunctions, name: str):
        ca.Callback.__init__(self)
        self.owner, self.fname, self.template = owner, name, owner.functions[name]
        self.construct(f"switch_{name}", {"enable_fd": False})

    def get_n_in(self) -> int:
        return self.template.n_in()

    def get_n_out(self) -> int:
        return self.template.n_out()

    def get_name_in(self, i: int) -> str:
        return self.template.name_in(i)

    def get_name_out(self, i: int) -> str:
        return self.template.name_out(i)

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return self.template.sparsity_in(i)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self.template.sparsity_out(i)

    def eval(self, arg: list) -> list:
        return self.owner.current(self.fname).call(arg)


@dataclass
class _Upgrade:
    """What an uncompiled NLP waits for from the background, and what it needs to take it."""

    model: Model
    cc: str
    blocks: BlockSet
    blocks_index: Path
    library_index: Path
    blocks_ready: bool = False
    library_ready: bool = False
    quick_ready: bool = False


IPOPT_OPTIONS = {"print_time": False, "calc_lam_p": False, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
                 "ipopt.constr_viol_tol": 1e-10, "ipopt.mu_strategy": "adaptive",
                 # AMF ordering without MUMPS scaling: ~35 % less time per iteration on these banded KKT systems
                 "ipopt.mumps_pivot_order": 2, "ipopt.mumps_scaling": 0}

_memo: dict[NlpStructure, NlpFunctions] = {}
_building: dict[NlpStructure, Future] = {}
"""Structures being built now, by the thread that resolves the future (`nlp_functions`)."""
_blocks: dict[str, BlockSet] = {}
"""The blocks built in this process, by `nlp_cache.block_prefix`: every NLP of a structure shares them."""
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
    _blocks.clear()


def compile_mode() -> str:
    """"off" with `COMPILE_ENV` = 0, else `background.mode()` (background, wait or off)."""
    from dlcc_sym.compiled import background

    return "off" if os.environ.get(COMPILE_ENV, "1") == "0" else background.mode()


def nlp_functions(model: Model, st: NlpStructure) -> NlpFunctions:
    """The NLP of `st`: from this process's memo, the disk cache, or built (compiled into the cache in the
    background, or in the foreground in the "wait" mode); one build per structure at a time (another thread's is
    waited for)."""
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
    """Queue the background compiles of the NLPs of `items` that are neither in this process nor in the disk
    cache (their blocks first, then the NLPs), so they compile while the caller solves the first one on the
    virtual machine. Nothing is queued uncompiled, in the "wait" mode (each compiles when needed) or without a
    compiler. Returns no futures (the jobs run in a detached process, `dlcc_sym.compiled.background`)."""
    from dlcc_sym.compiled.build import find_compiler

    cc = find_compiler() if compile_mode() == "background" else None
    if cc is None:
        return []
    for model, st in items:
        with _lock:
            known = st in _memo or st in _building
        if not known and not nlp_cache.library_index(model, st, cc).exists():
            _submit(model, st, cc)
    return []


def _submit(model: Model, st: NlpStructure, cc: str, up: _Upgrade | None = None) -> bool:
    """Queue `st`'s quick blocks and blocks (if missing) and NLP library as background jobs, in that order; `up` is
    told when each arrives."""
    from dlcc_sym.compiled import background
    from dlcc_sym.compiled.build import cache_dir

    blocks_index, index = nlp_cache.blocks_index(model, st, cc), nlp_cache.library_index(model, st, cc)
    quick_index = nlp_cache.blocks_index(model, st, cc, quick=True)
    what = nlp_cache.describe(st)
    ok = True
    if not blocks_index.exists() and not quick_index.exists():
        ok = background.submit(cache_dir(), f"quick-{quick_index.stem}", "optim.nlp_cache:quick_blocks_job", (st,),
                               index=quick_index, label=f"the NLP's quick blocks ({what}, width {st.width})",
                               priority=0, on_ready=None if up is None else lambda: setattr(up, "quick_ready", True))
    elif up is not None and quick_index.exists():
        up.quick_ready = True
    if not blocks_index.exists():
        ok = ok and background.submit(
            cache_dir(), f"blocks-{blocks_index.stem}", "optim.nlp_cache:blocks_job", (st,), index=blocks_index,
            label=f"the NLP's blocks ({what}, width {st.width})", priority=1,
            on_ready=None if up is None else lambda: setattr(up, "blocks_ready", True))
    elif up is not None:
        up.blocks_ready = True
    return ok and background.submit(
        cache_dir(), f"nlp-{index.stem}", "optim.nlp_cache:library_job", (st,), index=index,
        label=f"the NLP ({what}, K = {st.correction.count}, {st.points} points)", priority=2,
        on_ready=None if up is None else lambda: setattr(up, "library_ready", True))


def _load_or_build(model: Model, st: NlpStructure) -> NlpFunctions:
    from dlcc_sym.compiled.build import find_compiler
    from dlcc_sym.errors import CodegenError

    how = compile_mode()
    cc = find_compiler() if how != "off" else None
    if how != "off" and cc is None:
        warn_once("no C compiler found (set CC, or install gcc): the optimiser's NLP runs uncompiled (slower)")
    if cc is not None:
        hit = nlp_cache.cached_library(nlp_cache.library_index(model, st, cc))
        if hit is not None:
            lay, lib, key = hit
            return _load(st, lay, lib, NlpBuild(key, lib, True))
    t0 = time.perf_counter()
    blocks = _block_set(model, st)
    if how == "wait" and cc is not None:
        try:
            lay, lib, key, seconds = nlp_cache.build_library(model, st, blocks)
            info = NlpBuild(key, lib, False, build_s=time.perf_counter() - t0 - sum(seconds.values()),
                            generate_s=seconds.get("generate_s", 0.0),
                            compile_s=seconds.get("compile_s", 0.0) + seconds.get("blocks_s", 0.0))
            return _load(st, lay, lib, info)
        except (CodegenError, OSError, RuntimeError) as exc:
            warn_once(f"compiling the optimiser's NLP failed ({str(exc).splitlines()[0]}): it runs uncompiled "
                      "(slower)")
    folder, stage = None, "vm"
    for quick in (False, True) if cc is not None else ():
        folder = nlp_cache.cached_blocks(model, st, cc, quick)
        if folder is not None:
            stage = "quick" if quick else "blocks"
            break
    names = nlp_cache.quick_pieces(blocks) if stage == "quick" else None
    with_blocks = blocks.with_library(str(folder / nlp_cache.BLOCKS_LIBRARY), names) if folder is not None else blocks
    fns, lay = build_functions(model, st, with_blocks)
    info = NlpBuild("", None, False, build_s=time.perf_counter() - t0, compiled=False, stage=stage)
    out = _uncompiled(st, lay, fns, info)
    if how == "background" and cc is not None:
        up = _Upgrade(model, cc, blocks, nlp_cache.blocks_index(model, st, cc), nlp_cache.library_index(model, st, cc))
        if _submit(model, st, cc, up):
            out._upgrade = up
    return out


def _block_set(model: Model, st: NlpStructure) -> BlockSet:
    """The blocks of `st`, built once per process and block structure (`nlp_cache.block_prefix`)."""
    prefix = nlp_cache.block_prefix(model, st)
    with _lock:
        hit = _blocks.get(prefix)
    if hit is None:
        hit = block_set(model, st, prefix)
        with _lock:
            _blocks.setdefault(prefix, hit)
    return hit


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
