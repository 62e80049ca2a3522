"""How the whole-trajectory Function is evaluated.

By default the compiled path: the pipeline generated to C (`kernels`, `csource`), compiled once with the system C
compiler and kept in the disk cache (`build`: DLCC_CACHE_DIR, else $XDG_CACHE_HOME/dlcc, else ~/.cache/dlcc), one
library per model structure serving every grid size. Without a C compiler, or if compiling fails, the same kernels
run on CasADi's virtual machine (same numbers, bit for bit) and the package logger says so once.

DLCC_BACKEND selects the path: "auto" (default: compiled if the library is in the cache, else the virtual machine
while it compiles in the background, `runtime.ready`), "compiled" (wait for the compiler; fail if it cannot
compile), "vm" (the same kernels on CasADi's virtual machine) or "model" (`Model.trajectory(m)` itself, the
dense-QR reference).
"""

from __future__ import annotations

import os
from typing import Any

from ..chain.model import Model
from ..errors import CodegenError, ParameterError
from . import runtime

BACKENDS = ("auto", "compiled", "vm", "model")


def backend_name() -> str:
    name = os.environ.get("DLCC_BACKEND", "auto").strip().lower() or "auto"
    if name not in BACKENDS:
        raise ParameterError(f"DLCC_BACKEND must be one of {', '.join(BACKENDS)}, got {name!r}")
    return name


def trajectory_function(model: Model, m: int, backend: str | None = None) -> Any:
    """The callable that evaluates a whole m-point trajectory (inputs and outputs as `Model.trajectory`)."""
    name = backend or backend_name()
    if name == "model":
        return model.trajectory(m)
    if name in ("auto", "compiled"):
        try:
            fn = runtime.compiled(model.structure) if name == "compiled" else runtime.ready(model.structure)
            if fn is not None:
                return fn
        except CodegenError as exc:
            if name == "compiled":
                raise
            runtime.warn_once(f"dlcc: compiled path unavailable ({str(exc).splitlines()[0]}); evaluating with "
                              "CasADi's virtual machine instead (same results, slower)")
    return runtime.kernels_for(model.structure).vm_trajectory(m)
