"""The compiled library called through ctypes (`CompiledTrajectory`, called like `Model.trajectory(m)`), and the
kernels and libraries loaded in this process, one per model structure.
"""

from __future__ import annotations

import ctypes
import logging
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..chain.model import Structure
from ..errors import CodegenError, ParameterError
from . import background
from .build import BuildInfo, build_library, cache_dir, cached_library, find_compiler, index_path
from .kernels import INPUTS, Kernels

log = logging.getLogger("dlcc")


@dataclass(frozen=True)
class _Layout:
    """Where the outputs of `designs` trajectories of m points lie in one float64 block: design d's outputs from
    d·per_design (doubles), each output (rows, m) in Fortran order (one column per point); then every design's
    motion codes, (designs, m) int64 from `motion`."""

    m: int
    per_design: int
    views: dict[str, tuple[int, int]]  # output name -> (start within a design, rows)
    offsets: np.ndarray  # bytes from the block's start, per (design, output)
    motion: int
    size: int


class OutputViews(dict):
    """One trajectory's outputs by name, each (m, rows) with one row per grid point (the transpose of the C
    layout): a view of the output block, made when first read."""

    def __init__(self, block: np.ndarray, start: int, layout: _Layout) -> None:
        super().__init__()
        self._block, self._start, self._layout = block, start, layout

    def __missing__(self, key: str) -> np.ndarray:
        at, rows = self._layout.views[key]
        at += self._start
        view = self._block[at:at + rows * self._layout.m].reshape(self._layout.m, rows)
        self[key] = view
        return view

    def __contains__(self, key: object) -> bool:
        return key in self._layout.views


@dataclass(frozen=True)
class Packed:
    """One trajectory's inputs as `dlcc_many` takes them (`CompiledTrajectory.pack`): the checked contiguous
    arrays, kept alive here, and their addresses."""

    m: int
    arrays: dict[str, np.ndarray]
    addresses: tuple[int, ...]  # INPUTS order, trial_load as a one-element array
    extra: ctypes.Array
    extra_address: int


class CompiledTrajectory:
    """The compiled whole-trajectory evaluation, called like `Model.trajectory(m)`'s Function.

    ``f(q0=..., t=..., p=..., ...)`` returns a dict of (rows, m) arrays, ``f(q0, t, ...)`` a tuple in
    `Kernels.outputs` order; one library serves every m (the grid size is read from t).
    """

    def __init__(self, kernels: Kernels, info: BuildInfo) -> None:
        self.kernels = kernels
        self.info = info
        t0 = time.perf_counter()
        self._lib = ctypes.CDLL(str(info.path))
        fn = self._lib.dlcc_trajectory
        vp = ctypes.c_void_p
        self._inputs = kernels.inputs
        extra = [vp] * (len(self._inputs) - len(INPUTS))
        fn.argtypes = [ctypes.c_longlong, vp, vp, vp, vp, vp, ctypes.c_double, vp, vp, *extra, ctypes.POINTER(vp)]
        fn.restype = ctypes.c_int
        self._fn = fn
        self._rows = kernels.rows()
        self._sizes = kernels.input_sizes()
        self._offsets = np.concatenate([[0], np.cumsum(self._rows)[:-1]]).tolist()
        self._per_point = sum(self._rows)
        reduce = self._lib.dlcc_reduce
        reduce.argtypes = [ctypes.c_longlong, ctypes.POINTER(vp), vp, ctypes.c_double, ctypes.c_double,
                           ctypes.c_double, ctypes.POINTER(CapacityStruct), vp]
        reduce.restype = ctypes.c_int
        self._reduce = reduce
        many = self._lib.dlcc_many
        many.argtypes = [ctypes.c_longlong, ctypes.c_longlong, *[vp] * 8, ctypes.POINTER(vp), ctypes.POINTER(vp), vp,
                         ctypes.c_double, ctypes.c_double, vp, vp]
        many.restype = ctypes.c_int
        self._many = many
        fast = self._lib["dlcc_many"]  # the same function, every pointer passed as an address
        fast.argtypes = [ctypes.c_longlong, ctypes.c_longlong, *[vp] * 11, ctypes.c_double, ctypes.c_double, vp, vp]
        fast.restype = ctypes.c_int
        self._many_fast = fast
        self._layouts: dict[tuple[int, int], _Layout] = {}
        self._tls = threading.local()
        info.load_s = time.perf_counter() - t0

    def name_in(self) -> list[str]:
        return list(self._inputs)

    @property
    def output_rows(self) -> tuple[int, ...]:
        """Per output (`Kernels.outputs` order), its rows per grid point."""
        return tuple(self._rows)

    def name_out(self) -> list[str]:
        return list(self.kernels.outputs)

    def _vec(self, name: str, value: object) -> np.ndarray:
        a = np.ascontiguousarray(np.asarray(value, dtype=float).reshape(-1, order="F"))
        want = self._sizes.get(name)
        if want is not None and a.size != want:
            raise ParameterError(f"{name}: expected {want} values, got {a.size}")
        return a

    def __call__(self, *args: object, **kwargs: object) -> dict[str, np.ndarray] | tuple[np.ndarray, ...]:
        if args and kwargs:
            raise TypeError("give the inputs either by position or by name")
        named = dict(zip(self._inputs, args, strict=False)) if args else kwargs
        m = np.asarray(named.get("t", ()), dtype=float).size
        outs = self.new_outputs(m)
        self.evaluate_into(outs, **named)
        return dict(zip(self.kernels.outputs, outs, strict=True)) if kwargs else tuple(outs)

    def new_outputs(self, m: int, designs: int = 1) -> list[np.ndarray]:
        """Fresh outputs for `designs` trajectories of m points: `Kernels.outputs` order, design after design.

        One block for all outputs, each a Fortran-ordered view of its own slice: large enough for the kernel's
        transparent huge pages (numpy advises them from 4 MiB), so fresh outputs cost ~512x fewer page faults
        (at m = 1e5, ~230 -> ~170 ns per point) than one array per output. Any output kept alive keeps the
        whole block (46 doubles per grid point for Case 1); copy one out if only it is kept at a very large m.
        """
        block = np.empty(self._per_point * m * designs)
        outs = []
        for d in range(designs):
            at = d * self._per_point * m
            for r, off in zip(self._rows, self._offsets, strict=True):
                outs.append(block[at + off * m:at + (off + r) * m].reshape((r, m), order="F"))
        self._last = (block, outs, m, designs)  # `_pointers` of these outputs: from the block's address
        return outs

    def _inputs_of(self, named: dict[str, object]) -> tuple[dict[str, np.ndarray], float]:
        missing = [k for k in self._inputs if k not in named]
        unknown = [k for k in named if k not in self._inputs]
        if missing or unknown:
            raise TypeError(f"inputs: missing {missing}, unknown {unknown}; expected {list(self._inputs)}")
        vec = {k: self._vec(k, named[k]) for k in self._inputs if k != "trial_load"}
        return vec, float(np.asarray(named["trial_load"], dtype=float))

    def reduce(self, outs: list[np.ndarray], counted: np.ndarray, singular_tol: float, residual_tol: float,
               trial_load: float) -> tuple[CapacityStruct, np.ndarray]:
        """`dlcc_reduce` on outputs (`Kernels.outputs` order, (rows, m) Fortran-ordered float64): the capacity and
        the per-point motion codes."""
        m = outs[0].shape[1]
        for o, r in zip(outs, self._rows, strict=True):
            if o.shape != (r, m) or o.dtype != np.float64 or not o.flags.f_contiguous:
                raise ParameterError(f"outputs: need ({r}, {m}) float64 arrays in Fortran order")
        cap = CapacityStruct()
        motion = np.empty(m, dtype=np.int64)
        rc = self._reduce(m, self._pointers(outs), _counted_vector(counted, self.kernels.nc).ctypes.data,
                          float(singular_tol), float(residual_tol), float(trial_load), ctypes.byref(cap),
                          motion.ctypes.data)
        if rc != 0:
            raise CodegenError(f"dlcc_reduce returned {rc}")
        return cap, motion

    # ------------------------------------------------------------------ the evaluator's calls
    def _layout(self, m: int, designs: int = 1) -> _Layout:
        key = (m, designs)
        lay = self._layouts.get(key)
        if lay is None:
            per = self._per_point * m
            views = {name: (off * m, r) for name, off, r in zip(self.kernels.outputs, self._offsets, self._rows,
                                                               strict=True)}
            offsets = np.array([8 * (d * per + off * m) for d in range(designs) for off in self._offsets],
                               dtype=np.uintp)
            lay = _Layout(m, per, views, offsets, per * designs, per * designs + m * designs)
            if len(self._layouts) < 64:
                self._layouts[key] = lay
        return lay

    def pack(self, named: dict[str, object]) -> Packed:
        """One trajectory's inputs (by name, as `Model.trajectory`'s) checked and laid out for the C call."""
        vec, trial_load = self._inputs_of(named)
        vec["trial_load"] = np.array([trial_load])
        extra = [vec[k] for k in self._inputs[len(INPUTS):]]
        extra_ptrs = (ctypes.c_void_p * max(1, len(extra)))(*[a.ctypes.data for a in extra])
        return Packed(vec["t"].size, vec, tuple(vec[k].ctypes.data for k in INPUTS), extra_ptrs,
                      ctypes.addressof(extra_ptrs))

    def _run(self, designs: int, m: int, addresses: tuple[int, ...], extra: int, counted: np.ndarray,
             singular_tol: float, residual_tol: float, outputs: bool = True
             ) -> tuple[np.ndarray | None, _Layout, ctypes.Array]:
        """`dlcc_many` into a fresh block: the block, its layout, the capacities. Without `outputs`, no block
        (None): the C call computes the capacities alone and writes no per-point output."""
        if m < 1:
            raise ParameterError("grid: the trajectory needs at least one grid point")
        lay = self._layout(m, designs)
        block = out = motion = None  # without outputs: NULL output and motion-code pointers
        if outputs:
            block = np.empty(lay.size)
            base = ctypes.addressof(ctypes.c_char.from_buffer(block))
            n = lay.offsets.size
            tls = self._tls
            ptrs = getattr(tls, "ptrs", None)
            if ptrs is None or ptrs.size < n:  # per thread: the C call releases the GIL
                ptrs = tls.ptrs = np.empty(max(n, 64), dtype=np.uintp)
                tls.address = ptrs.ctypes.data
            np.add(lay.offsets, base, out=ptrs[:n])
            out, motion = tls.address, base + 8 * lay.motion
        caps = (CapacityStruct * designs)()
        mask, mask_address = _counted_address(counted, self.kernels.nc)
        rc = self._many_fast(designs, m, *addresses, extra, out, mask_address, float(singular_tol),
                             float(residual_tol), ctypes.addressof(caps), motion)
        del mask  # kept alive until here
        if rc != 0:
            raise CodegenError(f"dlcc_many returned {rc}")
        return block, lay, caps

    def evaluate_packed(self, packed: Packed, counted: np.ndarray, singular_tol: float, residual_tol: float
                        ) -> tuple[OutputViews, CapacityStruct, np.ndarray]:
        """Evaluate and reduce in C (`dlcc_many` for one design: `dlcc_trajectory`, then `dlcc_reduce`, the answer
        of `capacity.capacity`) on packed inputs (`pack`): the outputs as (m, rows) views by name of one fresh
        block, the capacity, the (m,) motion codes. `counted`: per capacity column, whether it counts."""
        block, lay, caps = self._run(1, packed.m, packed.addresses, packed.extra_address, counted, singular_tol,
                                     residual_tol)
        return OutputViews(block, 0, lay), caps[0], block[lay.motion:].view(np.int64)

    def evaluate_stacked(self, stacked: dict[str, np.ndarray], counted: np.ndarray, singular_tol: float,
                         residual_tol: float, outputs: bool = True) -> tuple[np.ndarray | None, _Layout, ctypes.Array]:
        """`dlcc_many` on D designs' inputs stacked by name, each a C-contiguous (D, size) float64 array (one row
        per design, a matrix input in column-major order; `t` (D, m), `trial_load` (D, 1)): the output block, its
        layout (`OutputViews(block, d·layout.per_design, layout)` is design d's outputs, `block[layout.motion:]`
        the (D, m) int64 motion codes) and the D capacities. Without `outputs`: the capacities alone (no block,
        None; no per-point output is written, ~0.4x the time at m = 1e3)."""
        designs, m = stacked["t"].shape
        for k in self._inputs:
            a = stacked[k]
            want = self._sizes.get(k, 1 if k == "trial_load" else m)
            if a.shape != (designs, want):
                raise ParameterError(f"{k}: expected {want} values per design, got {a.shape[1:] or a.shape}")
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ParameterError(f"{k}: the stacked inputs must be C-contiguous float64 arrays")
        extra = [stacked[k] for k in self._inputs[len(INPUTS):]]
        extra_ptrs = (ctypes.c_void_p * max(1, len(extra)))(*[a.ctypes.data for a in extra])
        return self._run(designs, m, tuple(stacked[k].ctypes.data for k in INPUTS), ctypes.addressof(extra_ptrs),
                         counted, singular_tol, residual_tol, outputs)

    def _pointers(self, outs: list[np.ndarray]) -> ctypes.Array:
        last = getattr(self, "_last", None)
        if last is not None and last[1] is outs:
            block, _, m, designs = last
            base, step = block.ctypes.data, self._per_point * m
            return (ctypes.c_void_p * len(outs))(*[base + 8 * (d * step + off * m) for d in range(designs)
                                                   for off in self._offsets])
        return (ctypes.c_void_p * len(outs))(*[o.ctypes.data for o in outs])

    def evaluate_into(self, outs: list[np.ndarray], **named: object) -> None:
        """Evaluate into preallocated outputs (`Kernels.outputs` order, each (rows, m) float64 in Fortran order).

        Reusing the buffers avoids the page faults of fresh output memory (~100 ns per grid point at m = 1e5).
        """
        vec, trial_load = self._inputs_of(named)
        m = vec["t"].size
        for o, r in zip(outs, self._rows, strict=True):
            if o.shape != (r, m) or o.dtype != np.float64 or not o.flags.f_contiguous:
                raise ParameterError(f"outputs: need ({r}, {m}) float64 arrays in Fortran order")
        self._call(outs, vec, trial_load)

    def _call(self, outs: list[np.ndarray], vec: dict[str, np.ndarray], trial_load: float,
              ptrs: ctypes.Array | None = None) -> None:
        m = vec["t"].size
        if m < 1:
            raise ParameterError("grid: the trajectory needs at least one grid point")
        rc = self._fn(m, *[vec[k].ctypes.data if k != "trial_load" else trial_load for k in self._inputs],
                      ptrs if ptrs is not None else self._pointers(outs))
        if rc != 0:
            raise CodegenError(f"dlcc_trajectory returned {rc}")


class CapacityStruct(ctypes.Structure):
    """The C `dlcc_capacity_t` (0-based k and joint; side −1 before, +1 after a jump, 0 elsewhere)."""

    _fields_ = [("m_load", ctypes.c_double), ("c_max", ctypes.c_double), ("c_min", ctypes.c_double),
                ("k", ctypes.c_longlong), ("joint", ctypes.c_int), ("side", ctypes.c_int),
                ("n_unrealizable", ctypes.c_longlong)]


_counted_vectors: dict[bytes, np.ndarray] = {}


def _counted_vector(counted: np.ndarray, nc: int) -> np.ndarray:
    """The C `counted` (int per column), built once per mask."""
    key = np.asarray(counted).tobytes()
    if key in _counted_vectors:
        c = _counted_vectors[key]
        if c.size == nc:
            return c
    c = np.ascontiguousarray(np.asarray(counted).ravel() != 0, dtype=np.intc)
    if c.size != nc:
        raise ParameterError(f"counted: expected {nc} columns, got {c.size}")
    if len(_counted_vectors) < 1024:
        _counted_vectors[key] = c
    return c


_counted_addresses: dict[bytes, tuple[np.ndarray, int]] = {}


def _counted_address(counted: np.ndarray, nc: int) -> tuple[np.ndarray, int]:
    """`_counted_vector` for this mask and its address (keep the array while the address is used)."""
    key = np.asarray(counted).tobytes()
    hit = _counted_addresses.get(key)
    if hit is None or hit[0].size != nc:
        vector = _counted_vector(counted, nc)
        hit = (vector, vector.ctypes.data)
        if len(_counted_addresses) < 1024:
            _counted_addresses[key] = hit
    return hit


# ---------------------------------------------------------------------------------------------- process-wide state
_kernels: dict[Structure, Kernels] = {}
_compiled: dict[Structure, CompiledTrajectory] = {}
_warned = False


def kernels_for(structure: Structure) -> Kernels:
    if structure not in _kernels:
        _kernels[structure] = Kernels(structure)
    return _kernels[structure]


def compiled(structure: Structure) -> CompiledTrajectory:
    """The compiled trajectory of `structure` (built or taken from the disk cache once per process): waits for
    the compiler if the cache has no library yet (`ready` does not)."""
    if structure not in _compiled:
        k = kernels_for(structure)
        _compiled[structure] = CompiledTrajectory(k, build_library(k))
    return _compiled[structure]


def loaded(structure: Structure) -> CompiledTrajectory | None:
    """The compiled trajectory of `structure` if this process has it loaded already (nothing built, read or
    compiled): e.g. for the C reduction of another stage's intervals on the same columns (`dlcc_reduce`)."""
    return _compiled.get(structure)


def ready(structure: Structure) -> CompiledTrajectory | None:
    """The compiled trajectory of `structure` if its library is in the disk cache; else None, with the library
    compiling in the background (`background.submit`; once per process and structure), so the caller goes on on
    the virtual machine and finds it here once it arrived (`memo_generation` changes then). In the "wait" mode
    (`background.MODE_ENV`), or where jobs cannot run, this is `compiled`; "off" never compiles. Raises
    CodegenError without a compiler."""
    hit = _compiled.get(structure)
    if hit is not None:
        return hit
    k = kernels_for(structure)
    info = cached_library(k)
    if info is not None:
        _compiled[structure] = hit = CompiledTrajectory(k, info)
        return hit
    how = background.mode()
    if how == "wait":
        return compiled(structure)
    cc = find_compiler()
    assert cc is not None  # cached_library raised otherwise
    index = index_path(k, cc)
    if how == "off" or structure in _submitted:
        why = background.failure(index)
        if why is not None:
            raise CodegenError(f"compiling in the background failed: {why}")
        return None
    if not background.submit(cache_dir(), index.stem, "dlcc_sym.compiled.build:build_structure", (structure,),
                             index=index, label=_label(structure), priority=3, on_ready=_arrived):
        return compiled(structure)
    _submitted.add(structure)
    return None


def _label(structure: Structure) -> str:
    corr = "" if structure.correction is None else f", K = {structure.correction.count}"
    return f"the evaluator ({structure.n} links, {structure.redundancy.name}{corr})"


def _arrived() -> None:
    _generation[0] += 1


_generation = [0]
_submitted: set[Structure] = set()


def memo_generation() -> int:
    """A number that changes whenever the loaded libraries are forgotten (`clear_memo`) or one compiling in the
    background arrived (`ready`): a caller that keeps a trajectory function of its own (`evaluate`'s prepared
    arguments) fetches it again then."""
    background.poll()
    return _generation[0]


def clear_memo() -> None:
    """Forget the libraries loaded in this process (the disk cache stays; compiles in the background go on)."""
    global _warned
    _kernels.clear()
    _compiled.clear()
    _submitted.clear()
    background.forget()
    _warned = False
    _generation[0] += 1


def warn_once(message: str) -> None:
    global _warned
    if not _warned:
        _warned = True
        log.warning(message)
