"""How the whole-trajectory Function is evaluated.

Today: CasADi's SX/MX virtual machine. The compiled path (generated C, cached on disk) plugs in here, with the same
signature as `Model.trajectory(m)`.
"""

from __future__ import annotations

import casadi as ca

from .model import Model


def trajectory_function(model: Model, m: int) -> ca.Function:
    """The callable that evaluates a whole m-point trajectory (inputs and outputs as `Model.trajectory`)."""
    return model.trajectory(m)
