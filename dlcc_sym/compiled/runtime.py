"""The compiled library called through ctypes (`CompiledTrajectory`, called like `Model.trajectory(m)`), and the
kernels and libraries loaded in this process, one per model structure.
"""

from __future__ import annotations

import ctypes
import logging
import time

import numpy as np

from ..chain.model import Structure
from ..errors import CodegenError, ParameterError
from .build import BuildInfo, build_library
from .kernels import INPUTS, Kernels

log = logging.getLogger("dlcc")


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
        info.load_s = time.perf_counter() - t0

    def name_in(self) -> list[str]:
        return list(self._inputs)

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

    def evaluate_reduce(self, counted: np.ndarray, singular_tol: float, residual_tol: float, **named: object
                        ) -> tuple[list[np.ndarray], CapacityStruct, np.ndarray]:
        """Evaluate into fresh outputs and reduce them in C (`dlcc_reduce`, the answer of `capacity.capacity`):
        the outputs (`Kernels.outputs` order, (rows, m) views of one block), the capacity and the per-point motion
        codes. `counted`: per capacity column, whether it counts."""
        vec, trial_load = self._inputs_of(named)
        m = vec["t"].size
        outs = self.new_outputs(m)
        ptrs = self._pointers(outs)
        self._call(outs, vec, trial_load, ptrs)
        cap = CapacityStruct()
        motion = np.empty(m, dtype=np.int64)
        rc = self._reduce(m, ptrs, _counted_vector(counted, self.kernels.nc).ctypes.data, float(singular_tol),
                          float(residual_tol), trial_load, ctypes.byref(cap), motion.ctypes.data)
        if rc != 0:
            raise CodegenError(f"dlcc_reduce returned {rc}")
        return outs, cap, motion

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

    def evaluate_many(self, inputs: dict[str, np.ndarray], counted: np.ndarray, singular_tol: float,
                      residual_tol: float) -> tuple[list[list[np.ndarray]], list[CapacityStruct], np.ndarray]:
        """`evaluate_reduce` for D designs in one C call (`dlcc_many`): `inputs` by name, each (D, size) (t: (D, m),
        trial_load: (D,)). Returns per design its outputs, its capacity, and the (D, m) motion codes."""
        missing = [k for k in self._inputs if k not in inputs]
        if missing:
            raise TypeError(f"inputs: missing {missing}; expected {list(self._inputs)}")
        t = np.ascontiguousarray(inputs["t"], dtype=float)
        designs, m = t.shape
        if m < 1 or designs < 1:
            raise ParameterError("evaluate_many: give at least one design and one grid point")
        vec = {"t": t, "trial_load": np.ascontiguousarray(inputs["trial_load"], dtype=float).reshape(designs)}
        for k in self._inputs:
            if k not in vec:
                a = np.ascontiguousarray(np.asarray(inputs[k], dtype=float).reshape(designs, -1))
                if a.shape[1] != self._sizes[k]:
                    raise ParameterError(f"{k}: expected {self._sizes[k]} values per design, got {a.shape[1]}")
                vec[k] = a
        outs = self.new_outputs(m, designs)
        caps = (CapacityStruct * designs)()
        motion = np.empty((designs, m), dtype=np.int64)
        extra = [vec[k] for k in self._inputs[len(INPUTS):]]
        extra_ptrs = (ctypes.c_void_p * max(1, len(extra)))(*[a.ctypes.data for a in extra])
        rc = self._many(designs, m, *[vec[k].ctypes.data for k in INPUTS], extra_ptrs, self._pointers(outs),
                        _counted_vector(counted, self.kernels.nc).ctypes.data, float(singular_tol),
                        float(residual_tol), ctypes.addressof(caps), motion.ctypes.data)
        if rc != 0:
            raise CodegenError(f"dlcc_many returned {rc}")
        n = len(self._rows)
        return [outs[d * n:(d + 1) * n] for d in range(designs)], list(caps), motion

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


# ---------------------------------------------------------------------------------------------- process-wide state
_kernels: dict[Structure, Kernels] = {}
_compiled: dict[Structure, CompiledTrajectory] = {}
_warned = False


def kernels_for(structure: Structure) -> Kernels:
    if structure not in _kernels:
        _kernels[structure] = Kernels(structure)
    return _kernels[structure]


def compiled(structure: Structure) -> CompiledTrajectory:
    """The compiled trajectory of `structure` (built or taken from the disk cache once per process)."""
    if structure not in _compiled:
        k = kernels_for(structure)
        _compiled[structure] = CompiledTrajectory(k, build_library(k))
    return _compiled[structure]


def clear_memo() -> None:
    """Forget the libraries loaded in this process (the disk cache stays)."""
    global _warned
    _kernels.clear()
    _compiled.clear()
    _warned = False


def warn_once(message: str) -> None:
    global _warned
    if not _warned:
        _warned = True
        log.warning(message)
