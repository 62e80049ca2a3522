"""The guaranteed load's worst case per state as one CasADi Function per structure (`worst_function`): each limit's
bands at their worst over the box (`Limit.worst`), reduced per column as the evaluator reduces its own
(`limits.worst.worst_intervals`), every number an input (the box's radii, the limit inputs' lowest and highest values),
so the compiled library serves every box and robot of the structure (`guaranteed_library`).

A row's extremes over the inertial box (`SymbolicBox.extremes`) are `guaranteed.bands`' in symbols: the nominal
plus, per body, max over its mass interval and its mass centre of m·g(c) less m0·g(c0), plus Σ|∂row/∂π|·r over the
linear entries (the inertia entries, the end-effector mass, the base's mass and inertia). Where the structure's
mass centres move (`com`) the planar link's quadratic g (one coordinate) is maximised over its 3 candidates (the
clipped stationary point, either bound) as `parameter_box.quadratic_extremes` does; a URDF body's three coordinates
(27 patterns with linear solves) stay with the numpy path (`guaranteed`).

Against the numpy path the sums are taken in another order (numpy's matrix product, its solve's reciprocal), so
the loads agree to rounding, not to the bit (tests/pipeline/test_worst_case.py: 1e-12 relative)."""

from __future__ import annotations

import itertools
from functools import lru_cache

import casadi as ca
import numpy as np

from ..chain.model import Model, Structure
from ..chain.structure import get_model
from ..errors import ParameterError
from ..limits.limits import Limit, LimitSet
from ..limits.worst import worst_intervals as limit_worst_intervals
from ..model.uncertainty import Uncertainty
from . import guaranteed_library
from .parameter_box import SUPPORT_AT, Box, Layout, layout, linear_entries


class SymbolicBox:
    """The box of robots in symbols (a `limits.WorstBox`): p's nominal values `p` and radii `radius`, each limit
    input's lowest and highest values, the support's corners over the entries `support_moved` moves."""

    def __init__(self, model: Model, lay: Layout, com: bool, support_moved: tuple[int, ...]) -> None:
        self.p = model.params.p
        self.radius = ca.SX.sym("radius", self.p.numel())
        self.lay, self.com = lay, com
        self.support_moved = support_moved
        self.nominal = model.limit_inputs
        self.lows = {k: ca.SX.sym(f"{k}_lo", v.numel()) for k, v in model.limit_inputs.items()}
        self.highs = {k: ca.SX.sym(f"{k}_hi", v.numel()) for k, v in model.limit_inputs.items()}

    def low(self, name: str) -> ca.SX:
        return self.lows[name]

    def high(self, name: str) -> ca.SX:
        return self.highs[name]

    def corners(self, name: str) -> list[ca.SX]:
        """Every corner over the moved entries (each low or high, in `parameter_box.support_corners`' order), the
        other entries at their nominal values; the nominal alone where nothing moves."""
        nominal = self.nominal[name]
        moved = self.support_moved if name == "support" else ()
        out = []
        for ends in itertools.product((0, 1), repeat=len(moved)):
            vec = ca.SX(nominal)
            for at, end in zip(moved, ends, strict=True):
                vec[at] = (self.lows if end == 0 else self.highs)[name][at]
            out.append(vec)
        return out

    def extremes(self, expr: ca.SX) -> tuple[ca.SX, ca.SX]:
        lay, p, r = self.lay, self.p, self.radius
        jac = ca.jacobian(expr, p)
        up, down = ca.SX(0), ca.SX(0)
        for i, mi in enumerate(lay.mass):
            g0 = jac[mi]
            if self.com and lay.dc == 1:
                c = p[lay.com[i][0]]
                g1 = ca.jacobian(g0, c)
                g2 = ca.jacobian(g1, c)
                g_max, g_min = _quadratic_1d(g0, g1, g2, r[lay.com[i][0]])
            else:
                g_max = g_min = g0
            m0, rm = p[mi], r[mi]
            nominal = m0 * g0
            up = up + (ca.fmax((m0 + rm) * g_max, (m0 - rm) * g_max) - nominal)
            down = down + (nominal - ca.fmin((m0 + rm) * g_min, (m0 - rm) * g_min))
        lin = ca.SX(0)
        for k in linear_entries(lay):
            lin = lin + ca.fabs(jac[k]) * r[k]
        return expr - down - lin, expr + up + lin


def _quadratic_1d(g0: ca.SX, g1: ca.SX, g2: ca.SX, r: ca.SX) -> tuple[ca.SX, ca.SX]:
    """max and min of g0 + g1·δ + ½ g2 δ² over |δ| <= r: the stationary point clipped into the box (where g2 is
    not 0), then either bound (`parameter_box.quadratic_extremes` with one coordinate)."""
    ok = ca.fabs(g2) > 1e-300
    free = ca.if_else(ok, ca.fmin(ca.fmax(-g1 / ca.if_else(ok, g2, 1), -r), r), 0)
    values = [g0 + g1 * d + 0.5 * (d * g2 * d) for d in (free, -r, r)]
    hi = ca.fmax(ca.fmax(values[0], values[1]), values[2])
    lo = ca.fmin(ca.fmin(values[0], values[1]), values[2])
    return hi, lo


def without_worst_case(limits: LimitSet) -> tuple[str, ...]:
    """The names of the limits of `limits` that give no worst-case bound (`Limit.worst` not their own)."""
    return tuple(lim.name for lim in limits.limits if type(lim).worst is Limit.worst)


@lru_cache(maxsize=16)
def worst_function(structure: Structure, com: bool, support_moved: tuple[str, ...]) -> tuple[ca.Function,
                                                                                             tuple[str, ...]]:
    """The per-state worst case of `structure` (`com`: the mass centres move, planar arms only; `support_moved`:
    the support's numbers a tolerance moves, `parameter_box.SUPPORT_AT`'s keys), and the names of the limits
    without a worst-case bound.

    (q, qd, qdd, p, radius, trial_load, then per limit input <name>, <name>_lo, <name>_hi) -> c_lo, c_hi, code
    (per capacity column, in trial loads: the loads every robot of the box admits, `limits.worst.worst_intervals`),
    drift and size (per nominal load band: Σ|∂per_load/∂π|·r over the moved parameters, and |per_load| + |value|:
    the load's own torques and forces must not move with the box)."""
    model = get_model(structure)
    lay = layout(structure)
    assert not (com and lay.dc != 1), "a URDF body's mass centre: the numpy path"
    box = SymbolicBox(model, lay, com, tuple(SUPPORT_AT[k] for k in support_moved))
    trial = ca.SX.sym("trial_load")
    state = model.state_expr(model.qd, model.qdd, trial)
    c_lo, c_hi, code, uncovered = limit_worst_intervals(model.limits, state, box)
    loaded = [b for _, b in model.limits.bands(state) if b.per_load is not None]
    moved = [i for i, name in enumerate(lay.names) if name]
    per_load = ca.vertcat(*[b.per_load for b in loaded])
    value = ca.vertcat(*[b.value for b in loaded])
    d = ca.jacobian(per_load, ca.vertcat(*[box.p[i] for i in moved]))
    r_moved = ca.vertcat(*[box.radius[i] for i in moved])
    drift = ca.mtimes(ca.fabs(d), r_moved)
    size = ca.fabs(per_load) + ca.fabs(value)
    names = list(model.limit_inputs)
    ins = [model.q, model.qd, model.qdd, box.p, box.radius, trial]
    in_names = ["q", "qd", "qdd", "p", "radius", "trial_load"]
    for k in names:
        ins += [model.limit_inputs[k], box.lows[k], box.highs[k]]
        in_names += [k, f"{k}_lo", f"{k}_hi"]
    outs = [ca.densify(v) for v in (c_lo, c_hi, code, drift, size)]
    f = ca.Function("worst", ins, ca.cse(outs), in_names, ["c_lo", "c_hi", "code", "drift", "size"])
    return f, uncovered


def compile_job(structure: Structure, variant: tuple) -> None:
    """A background job (`compiled.background`): the compiled library of `structure`'s worst case of `variant`."""
    guaranteed_library.compile_worst_now(structure, get_model(structure), worst_function(structure, *variant)[0],
                                         variant)


def worst_intervals(structure: Structure, model: Model, states: tuple[np.ndarray, np.ndarray, np.ndarray], bx: Box,
                    values: dict[str, np.ndarray], trial_load: float, uncertainty: Uncertainty, com: bool,
                    counted: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per state (columns of q, qd, qdd in `states`) and capacity column the loads every robot of the box admits
    (in trial loads) and the reason code, by `worst_function` (compiled where its library is in the cache);
    `values` the robot's limit inputs (`LimitSet.values`), `com` whether the mass centres move. A counted limit
    without a worst-case bound is refused in one line; a ParameterError too where a load's own torque or force
    moves with the box."""
    moved = tuple(k for k in SUPPORT_AT if not getattr(uncertainty, k).zero)
    variant = (com, moved)
    limits = model.limits
    uncovered = without_worst_case(limits)
    refused = [k for k in uncovered if counted[[i for i, kind in enumerate(limits.kinds) if kind == k]].any()]
    if refused:
        raise ParameterError(f"uncertainty: the {refused[0]} limit has no worst-case bound over the box yet; leave "
                             "it out of counted")
    ext = guaranteed_library.compiled_worst(structure, model, lambda: worst_function(structure, com, moved)[0],
                                            variant)
    lows = {"stall": bx.stall[1], "no_load": bx.no_load[1]}
    highs = {"stall": bx.stall[2], "no_load": bx.no_load[2]}
    if "support" in values:
        lows["support"], highs["support"] = _support_ends(values["support"], bx, uncertainty, moved)
    same = [bx.p, bx.radius, trial_load]
    for k, v in values.items():
        same += [v, lows.get(k, v), highs.get(k, v)]
    count = states[0].shape[1]
    f = worst_function(structure, com, moved)[0] if ext is None else ext["worst"]
    c_lo, c_hi, code, drift, size = guaranteed_library.call(f, count, list(states), same, None if ext is None else
                                                            guaranteed_library.blocks_of(ext, "worst"))
    if not np.all(drift <= 1e-9 * size.max(axis=1, initial=1e-300)[:, None]):  # rounding
        raise ParameterError("uncertainty: a load's torque or force moves with an inertial parameter here: the "
                             "guaranteed load needs it kinematic")
    return c_lo.T, c_hi.T, code.T.astype(int)


def _support_ends(nominal: np.ndarray, bx: Box, uncertainty: Uncertainty, moved: tuple[str, ...]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The support input with each moved number at its lowest and at its highest (`support_corners`' radii)."""
    lo, hi = nominal.copy(), nominal.copy()
    for key in moved:
        v = float(nominal[SUPPORT_AT[key]])
        r = float(getattr(uncertainty, key).radius(v))
        lo[SUPPORT_AT[key]], hi[SUPPORT_AT[key]] = v - r, v + r
    return lo, hi
