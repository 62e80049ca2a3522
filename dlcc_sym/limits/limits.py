"""The limits: every bound on the load, defined once, as objects the evaluator, the C kernels, the NLP and the
start bound all consume (toppra's constraint objects, transposed to payload).

A limit turns the symbolic quantities at one grid point (`PointState`) into *bands* that are affine in the load
coefficient C (the load in units of the trial load m_l):

    lower <= value + C·per_load <= upper        (upper may be absent: a one-sided band),

each band in one *column* of the capacity table (a motor, a support-polygon edge, a drive wheel's friction). A
band with no per_load is a *gate*: it does not depend on the load (the no-load speed). That one form serves every
consumer:

* the evaluator and the C kernel reduce a column's bands to its admissible interval [c_lo, c_hi] with C >= 0 and
  a reason code when it is empty (`LimitSet.intervals`);
* the NLP constrains every band at C = 0 and at C = m/m_l (both ends suffice: the bands are affine in C);
* the start bound's programme takes the same bands at t = 0.

A limit whose admissible loads are not the meet of affine bands (the traction's normal loads are piecewise affine in
the load: `grip`) gives its columns' intervals itself (`Limit.intervals`) and its optimiser rows (`Limit.rows`).

The motor band T− <= tau_nl + C·tau_l <= T+ with T± = ±T_s − (T_s/w_nl)·speed (eq 16) is one band; eq 16 is written
only in `MotorBand.bands`. A band whose per_load is rounding noise (|per_load| <= LOAD_TORQUE_EPS·scale) does not
feel the load. To add a limit: a subclass of `Limit` in a module of its own
(`motors`, `tipover`, `traction`: its shape, inputs, columns, bands, reason codes), a line in `registry`, and its
test.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..model.arm import Balance
from ..model.kinematics import Geometry
from ..model.support import SupportLayout, SupportSymbols

if TYPE_CHECKING:
    from ..model.robot import Robot
    from .worst import WorstBox

@dataclass(frozen=True)
class Reason:
    """A reason code: its name (the C header's enumerator DLCC_<name>, `enum dlcc_code`) and what the reports say."""

    name: str
    text: str


OK, SINGULAR, NOT_FOLLOWED, NONFINITE = 0, 3, 4, 5
"""The motion's reason codes (the trajectory's, not a limit's: J_a singular, the task not followed, a non-finite
value), at the numbers they always had; the limits' codes (`Limit.reasons`) take the others (`number_reasons`)."""
MOTION_REASONS = (
    Reason("OK", "ok"),
    Reason("SINGULAR", "augmented Jacobian J_a singular (|det| / product of row norms below tolerance)"),
    Reason("NOT_FOLLOWED", "the joint trajectory does not follow the task (unreachable, or past a singular point)"),
    Reason("NONFINITE", "non-finite value in the motion or torques"),
)

CORE_CODES: dict[str, int] = dict(zip((r.name for r in MOTION_REASONS), (OK, SINGULAR, NOT_FOLLOWED, NONFINITE),
                                      strict=True))
CODES: dict[str, int] = dict(CORE_CODES)
"""Every reason code by name: the motion's, and the limits' as `registry` numbers them (`number_reasons`, on
importing `dlcc_sym.limits`)."""
REASONS: dict[int, str] = {CODES[r.name]: r.text for r in MOTION_REASONS}
"""Each code's text, what the reports say (the motion's and the limits')."""
CODE_NAMES: dict[int, str] = {CODES[r.name]: r.name for r in MOTION_REASONS}
"""Each code's name in the C header (`enum dlcc_code`: DLCC_<NAME>)."""


def reason_code(name: str) -> int:
    """The number of the reason code `name` (`CODES`)."""
    try:
        return CODES[name]
    except KeyError:
        raise KeyError(f"reason code {name!r} is not numbered: no limit of registry.LIMIT_TYPES declares it "
                       f"(Limit.reasons)") from None


def reason_numbers(types: tuple[type[Limit], ...]) -> dict[int, Reason]:
    """The numbers of the reasons the limits `types` declare (`Limit.reasons`): column group by column group in the
    order of `types`, the reasons of the limits that share an owner's columns (`Limit.shares`: gates, which decide
    before the owner's empty columns do) before the owner's own, each the next number the motion's codes leave
    free. So the codes keep the numbers they had when they were written by hand (OVERSPEED 1, NO_FIT 2, TIPOVER 6,
    ...) and a new limit's code takes the next free one."""
    order: list[Reason] = []
    for owner in (t for t in types if t.shares is None):
        for kind in [t for t in types if t.shares == owner.name] + [owner]:
            order += [r for r in kind.reasons if r not in order]
    names = [r.name for r in order]
    twice = sorted({n for n in names if names.count(n) > 1} | {n for n in names if n in CORE_CODES})
    if twice:
        raise ValueError(f"reason code {twice[0]} declared twice (with different texts, or as a motion code)")
    free = (c for c in range(len(CORE_CODES) + len(order)) if c not in CORE_CODES.values())
    return {next(free): r for r in order}


def number_reasons(types: tuple[type[Limit], ...]) -> None:
    """Number the limits' reasons (`reason_numbers`) into `CODES`, `REASONS` and `CODE_NAMES` (the registry does,
    with its `LIMIT_TYPES`)."""
    for number, reason in reason_numbers(types).items():
        CODES[reason.name] = number
        REASONS[number] = reason.text
        CODE_NAMES[number] = reason.name


LOAD_TORQUE_EPS = 1e-12
"""A row's load coefficient |b| below this fraction of its scale counts as zero (rounding noise, e.g. where the
path's acceleration is exactly zero): the row then does not feel the load, rather than giving a meaningless 1e17.
For a motor the scale is the stall torque (|tau_l| for the trial load <= 1e-12·T_s)."""


@dataclass(frozen=True)
class PointState:
    """The symbolic quantities at one grid point that the limits read. World frame, SI units.

    geo : the mechanism at q (`Geometry`: q itself, the bodies' positions). tau_nl, tau_l : (n+2) joint torques
    (arm joints, wheel_right, wheel_left) without load, and the trial load's share (eq 15). speeds : (n+2) motor
    speeds. wheel_force_nl/_l : (2) longitudinal wheel forces (right, left), N. lateral_nl/_l : the no-slip force,
    N. inputs : the limits' own inputs by name (`LimitSet.input_sizes`: the symbols the model made for them, e.g.
    "stall", "no_load", "support"). balance : with a support, the weight and the gravito-inertial moment about G
    (the arm kind's `balance`, `arm.Balance`).
    """

    geo: Geometry
    tau_nl: ca.SX
    tau_l: ca.SX
    speeds: ca.SX
    wheel_force_nl: ca.SX
    wheel_force_l: ca.SX
    lateral_nl: ca.SX
    lateral_l: ca.SX
    trial_load: ca.SX
    inputs: dict[str, ca.SX] = field(default_factory=dict)
    balance: Balance | None = None


@dataclass(frozen=True)
class Band:
    """lower <= value + C·per_load <= upper in one column.

    upper None: no upper bound. per_load None: a gate, independent of the load. scale: |per_load| <=
    LOAD_TORQUE_EPS·scale counts as 0. norm: a positive constant in the band's unit (the NLP divides by it).
    code: the name of the reason when the band is violated whatever the load (a gate's; for load bands the
    limit's `empty_code` names an empty column), one of its limit's `reasons`.
    """

    column: int
    value: ca.SX
    per_load: ca.SX | None
    lower: ca.SX
    upper: ca.SX | None
    scale: ca.SX
    norm: ca.SX
    code: str


class Limit:
    """One kind of bound on the load: whether and how it applies to a robot (`for_robot`), the inputs it reads with
    their sizes and their numbers on a robot, its columns (names, counted parts) and its bands at a point.

    A limit is a small frozen dataclass whose fields are its shape (a support's layout, the motors' model): equal
    limits give identical Functions, and a model `Structure` holds the `LimitSet` of its robot."""

    name = "limit"
    all_parts: tuple[str, ...] = ()
    """Every part of `Options.counted` its columns may count as, whatever the robot (`registry.COUNTED_PARTS`)."""
    needs = ""
    """What a robot needs for this limit to apply: the error when a part of it is counted on a robot without it."""
    reasons: tuple[Reason, ...] = ()
    """The reason codes this limit's columns may give (their names and texts; `registry` numbers them): its
    gates' codes and its `empty_code`."""
    empty_code = "NO_FIT"
    """The name of the reason when the column's bands admit no common C >= 0 (the motor band's by default)."""
    nlp_margin = 0.0
    """The NLP keeps this limit's gates at least nlp_margin·norm inside their bounds (a cliff, such as the
    no-load speed, is then not grazed between constraint points)."""
    shares: str | None = None
    """The name of an earlier limit whose columns this one's bands go into (None: columns of its own)."""
    always = False
    """Its columns count whatever `Options.counted` says (a property of the motion, as J_a's singularity: the
    joints' ranges); it then has no part of its own in `COUNTED_PARTS`."""

    @classmethod
    def for_robot(cls, robot: Robot) -> Limit | None:
        """This limit with its shape for `robot`, or None where it does not apply to it."""
        raise NotImplementedError

    def inputs(self, n: int) -> dict[str, int]:
        """The kernels' inputs this limit reads besides the trial load, name -> size, for an arm of n joints (in
        `PointState.inputs` under those names): every list of the limits' inputs loops over the limit set
        (`LimitSet.input_names`, `LimitSet.values`)."""
        return {}

    def columns(self, n: int) -> tuple[str, ...]:
        raise NotImplementedError

    def bands(self, s: PointState) -> list[Band]:
        raise NotImplementedError

    def intervals(self, s: PointState) -> list[tuple[ca.SX, ca.SX]] | None:
        """Per own column its admissible loads (c_lo, c_hi) in units of the trial load (lo > hi: none), for a limit
        whose admissible loads are not the meet of bands affine in the load; None (the default): `bands` give
        them. They are intersected with the column's bands, if it has any."""
        return None

    def worst(self, s: PointState, box: WorstBox) -> list[Band] | None:
        """Bands at their worst over `box` (`worst.WorstBox`), which a load satisfies exactly when it satisfies
        this limit's bands at `s` for every robot of the box; None (the default): no worst-case bound."""
        return None

    def rows(self, s: PointState, load: ca.SX) -> list[tuple[int, ca.SX, ca.SX]]:
        """With `intervals`, the optimisers' rows: per own column (column, a row <= 0 exactly when every load in
        [0, load] is admissible given that no load is, a row <= 0 exactly when no load is), each finite; the second
        is kept `no_load_margin` inside like the bands' rows without the load."""
        return []

    def values(self, robot: Robot) -> dict[str, np.ndarray]:
        """The numbers of `inputs` for `robot`, by name."""
        return {}

    def parts(self, n: int) -> tuple[str, ...]:
        """Per column, the part of `Options.counted` that counts it (default: the limit's name)."""
        return (self.name,) * len(self.columns(n))

    @property
    def default_parts(self) -> tuple[str, ...]:
        """The parts counted when `Options.counted` is None (default: all of the limit's)."""
        return (self.name,)


@dataclass(frozen=True)
class SupportLimit(Limit):
    """A limit of the base's support (tip-over, traction): its shape is the support's `layout`, its input the
    support's numbers (`Support.vector`, read as `SupportSymbols`)."""

    layout: SupportLayout

    def inputs(self, n: int) -> dict[str, int]:
        return {"support": self.layout.size}

    def support(self, s: PointState) -> SupportSymbols:
        """The support's symbols at `s` (views of its input "support")."""
        return SupportSymbols.of(self.layout, s.inputs["support"])

    def values(self, robot: Robot) -> dict[str, np.ndarray]:
        return {"support": robot.support_vector()}


def motor_lines(stall, no_load, speed, box: bool = False):  # noqa: ANN001, ANN201  (SX or numpy alike)
    """The motor's torque–speed lines (eq 16): T− = −T_s − (T_s/w_nl)·speed, T+ = T_s − (T_s/w_nl)·speed. The one
    place eq 16 is written: the limits' bands and the evaluator's reported lines both use it. `box`: the box model
    instead, ±T_s whatever the speed (a URDF's effort limit; the speed gate stays)."""
    if box:
        return -stall + 0 * speed, stall + 0 * speed
    v = stall / no_load * speed
    return -stall - v, stall - v


ZERO_SPEED = 1e-12
"""rad/s (m/s): a joint rate within ±ZERO_SPEED counts as standing still for the sign of its Coulomb friction (a
rate that is zero but for rounding takes the worse sign on both sides, as an exact zero does)."""


def friction_shift(damping, coulomb, speed):  # noqa: ANN001, ANN201  (SX or numpy alike)
    """(lower, upper) friction torques to subtract from the motor lines T−, T+ at the joint rate `speed`:
    d·qdot + f·s− and d·qdot + f·s+, with s± = sign(qdot) where |qdot| > ZERO_SPEED, s+ = +1 and s− = −1 where
    the joint stands still (the worse sign for each side)."""
    if isinstance(speed, ca.SX | ca.MX):
        s_up = ca.if_else(speed < -ZERO_SPEED, -1, 1)
        s_lo = ca.if_else(speed > ZERO_SPEED, 1, -1)
    else:
        s_up = np.where(speed < -ZERO_SPEED, -1.0, 1.0)
        s_lo = np.where(speed > ZERO_SPEED, 1.0, -1.0)
    viscous = damping * speed
    return viscous + coulomb * s_lo, viscous + coulomb * s_up


@dataclass(frozen=True)
class LimitSet:
    """The limits of one model structure, their columns side by side: the capacity table's columns.

    A limit whose `shares` names an earlier limit writes its rows into that limit's columns (the no-load speed
    into the motors')."""

    limits: tuple[Limit, ...]
    n: int
    offsets: tuple[int, ...] = field(init=False)
    columns: tuple[str, ...] = field(init=False)
    kinds: tuple[str, ...] = field(init=False)
    """Per column, the name of the limit that owns it ("motor", "tipover", "traction")."""
    parts: tuple[str, ...] = field(init=False)
    """Per column, the part of `Options.counted` that counts it ("arm", "wheels", "tipover", "traction")."""

    def __post_init__(self) -> None:
        offsets, columns, kinds, parts, owner = [], [], [], [], {}
        for lim in self.limits:
            if lim.shares is not None:
                offsets.append(owner[lim.shares])
                continue
            owner[lim.name] = len(columns)
            offsets.append(len(columns))
            names = lim.columns(self.n)
            columns += names
            kinds += [lim.name] * len(names)
            parts += lim.parts(self.n)
        object.__setattr__(self, "offsets", tuple(offsets))
        object.__setattr__(self, "columns", tuple(columns))
        object.__setattr__(self, "kinds", tuple(kinds))
        object.__setattr__(self, "parts", tuple(parts))

    @property
    def default_parts(self) -> tuple[str, ...]:
        """The parts counted by default (`Limit.default_parts` of each limit with columns of its own): the arm's
        motors, and a support's tip-over and traction where the structure has them."""
        return tuple(p for lim in self.limits if lim.shares is None for p in lim.default_parts)

    def counted(self, parts: tuple[str, ...] | None = None) -> np.ndarray:
        """Which columns count: those of `parts` (`Options.counted`'s), or with None the `default_parts`."""
        chosen = parts if parts is not None else self.default_parts
        return np.array([p in chosen for p in self.parts], dtype=bool) | self.always

    @property
    def always(self) -> np.ndarray:
        """Per column, whether it counts whatever `Options.counted` says (`Limit.always`)."""
        owner = {lim.name: lim for lim in self.limits}
        return np.array([owner[kind].always for kind in self.kinds], dtype=bool)

    @property
    def input_sizes(self) -> dict[str, int]:
        """The limits' inputs besides the trial load, name -> size, each once, in the order the limits declare them
        (`Limit.inputs`): stall, no_load and, with a support, support."""
        out: dict[str, int] = {}
        for lim in self.limits:
            for name, size in lim.inputs(self.n).items():
                if out.setdefault(name, size) != size:
                    raise ValueError(f"limit {lim.name} reads input {name} of size {size}, another of {out[name]}")
        return out

    @property
    def input_names(self) -> tuple[str, ...]:
        """`input_sizes`' names, in order."""
        return tuple(self.input_sizes)

    def symbols(self) -> dict[str, ca.SX]:
        """Fresh symbols of `input_sizes`, by name (a model makes them once: `PointState.inputs`)."""
        return {name: ca.SX.sym(name, size) for name, size in self.input_sizes.items()}

    def values(self, robot: Robot) -> dict[str, np.ndarray]:
        """`robot`'s numbers for `input_names`, by name in that order (each from the first limit that reads it)."""
        out: dict[str, np.ndarray] = {}
        for lim in self.limits:
            for name, value in lim.values(robot).items():
                out.setdefault(name, value)
        return {name: out[name] for name in self.input_names}

    def find(self, kind: type[Limit]) -> Limit | None:
        """The set's limit of class `kind`, or None."""
        return next((lim for lim in self.limits if isinstance(lim, kind)), None)

    def describer(self, robot: Robot, q: np.ndarray, rests: Callable[[], np.ndarray] | None = None
                  ) -> Callable[[int, int], str]:
        """(column, reason code) -> the reason's text: `REASONS`, or where a limit words its own code with the
        numbers of the motion (`describe(robot, q, rests)`, e.g. the joint ranges: which range, by how much) its
        text; `rests()`, if given, the poses the robot rests in that are not grid points (the end pose where the
        grid stops short of T), asked for only when a text needs them."""
        own: dict[int, Callable[[int], str]] = {}
        for lim, at in zip(self.limits, self.offsets, strict=True):
            describe = getattr(lim, "describe", None)
            if describe is not None and lim.shares is None:
                text = describe(robot, q, rests)
                own.update({at + i: (lambda i=i, text=text: text(i)) for i in range(len(lim.columns(self.n)))})
        empty = self.empty_codes

        def reason(column: int, code: int) -> str:
            if column in own and code == empty[column]:
                return own[column]()
            return REASONS[code]

        return reason

    @property
    def support_layout(self) -> SupportLayout | None:
        """The support's layout where a limit reads the support (`SupportLimit`): the model then builds the base's
        balance (its weight and moment about G) for them; None without."""
        lim = self.find(SupportLimit)
        return None if lim is None else lim.layout

    @property
    def box(self) -> bool:
        """The arm joints' motors follow the box model (`MotorBand.box`)."""
        return any(getattr(lim, "box", False) for lim in self.limits)

    def motor_bounds(self, stall, no_load, speed, friction=None):  # noqa: ANN001, ANN201 (numpy, a row per point)
        """(lower, upper) torque bounds of every motor at its speed (`motor_lines`; the box model's arm joints), the
        arm joints' less their friction torque where `friction` (damping, coulomb per arm joint, `Robot.friction`)
        is given (`friction_shift`): the torque left for the motion and the load."""
        lower, upper = motor_lines(stall, no_load, speed)
        n = self.n
        if self.box:
            lower[..., :n], upper[..., :n] = motor_lines(stall[:n], no_load[:n], speed[..., :n], True)
        if friction is not None:
            down, up = friction_shift(friction[0], friction[1], speed[..., :n])
            lower[..., :n] -= down
            upper[..., :n] -= up
        return lower, upper

    @property
    def empty_codes(self) -> tuple[int, ...]:
        """Per column, the reason code when its bands admit no load (its limit's `empty_code`)."""
        owner = {lim.name: lim for lim in self.limits}
        return tuple(reason_code(owner[kind].empty_code) for kind in self.kinds)

    def bands(self, s: PointState) -> list[tuple[Limit, Band]]:
        """Every band with its column index in the whole table."""
        out = []
        for lim, at in zip(self.limits, self.offsets, strict=True):
            out += [(lim, dataclasses.replace(b, column=at + b.column)) for b in lim.bands(s)]
        return out

    def intervals(self, s: PointState) -> tuple[ca.SX, ca.SX, ca.SX]:
        """Per column, the admissible load coefficients [c_lo, c_hi] (C >= 0) and the reason code (eqs 17–22).

        A band's ends, in units of the load, are (lower − value)/per_load and (upper − value)/per_load, in either
        order; a band that does not feel the load admits every C if its value lies within it and none otherwise
        (lo 0 > hi −inf). A column is the intersection of its bands. An empty column gives c_lo = +inf, c_hi = 0
        and its limit's `empty_code`; a violated gate gives the gate's code (OVERSPEED) instead.
        """
        own = [(at + i, lim, lo, hi) for lim, at in zip(self.limits, self.offsets, strict=True)
               for i, (lo, hi) in enumerate(lim.intervals(s) or ())]
        return self.reduce_bands(own, self.bands(s))

    def reduce_bands(self, own: list[tuple], bands: list[tuple[Limit, Band]]) -> tuple[ca.SX, ca.SX, ca.SX]:
        """Per column the intersection of the limits' own intervals (`own`: column, limit, lo, hi) and of the
        bands (with their columns in the table), by `intervals`' rules (`worst.worst_intervals` too)."""
        ncol = len(self.columns)
        lo: list[ca.SX | None] = [None] * ncol
        hi: list[ca.SX | None] = [None] * ncol
        gate: list[tuple[ca.SX, int] | None] = [None] * ncol
        empty_code = list(self.empty_codes)
        for j, _, own_lo, own_hi in own:
            lo[j] = own_lo if lo[j] is None else ca.fmax(lo[j], own_lo)
            hi[j] = own_hi if hi[j] is None else ca.fmin(hi[j], own_hi)
        for _, b in bands:
            j = b.column
            if b.per_load is None:
                out = b.value < b.lower if b.upper is None else ca.fabs(b.value) > b.upper if _symmetric(b) else \
                    ca.logic_or(b.value < b.lower, b.value > b.upper)
                number = reason_code(b.code)
                gate[j] = (out, number) if gate[j] is None else (ca.logic_or(gate[j][0], out), number)
                continue
            band_lo, band_hi = _band_interval(b)
            lo[j] = band_lo if lo[j] is None else ca.fmax(lo[j], band_lo)
            hi[j] = band_hi if hi[j] is None else ca.fmin(hi[j], band_hi)
        c_lo, c_hi, code = [], [], []
        for j in range(ncol):
            lo_j = ca.SX(0) if lo[j] is None else lo[j]
            hi_j = ca.SX(ca.inf) if hi[j] is None else hi[j]
            empty = lo_j > hi_j
            if gate[j] is None:
                bad, cj = empty, empty * empty_code[j]
            else:
                out, gate_code = gate[j]
                bad = ca.logic_or(out, empty)
                cj = out * gate_code + ca.logic_and(empty, ca.logic_not(out)) * empty_code[j]
            c_lo.append(ca.if_else(bad, ca.inf, lo_j))
            c_hi.append(ca.if_else(bad, 0, hi_j))
            code.append(cj)
        return ca.vertcat(*c_lo), ca.vertcat(*c_hi), ca.vertcat(*code)


def _symmetric(b: Band) -> bool:
    """lower is structurally −upper (the no-load speed's ±w_nl): one |value| test instead of two."""
    return b.upper is not None and ca.is_equal(b.lower, -b.upper, 2)


def _band_interval(b: Band) -> tuple[ca.SX, ca.SX]:
    """[lo, hi] of C >= 0 within one band (lo > hi: empty)."""
    assert b.per_load is not None
    loaded = ca.fabs(b.per_load) > LOAD_TORQUE_EPS * b.scale
    to_lower = b.lower - b.value
    if b.upper is None:
        end = to_lower / b.per_load
        inside = to_lower <= 0
        hi = ca.if_else(loaded, ca.if_else(b.per_load < 0, end, ca.inf), ca.if_else(inside, ca.inf, -ca.inf))
        lo = ca.if_else(loaded, ca.if_else(b.per_load > 0, ca.fmax(end, 0), 0), 0)
        return lo, hi
    to_upper = b.upper - b.value
    x, y = to_upper / b.per_load, to_lower / b.per_load
    inside = ca.logic_and(to_lower <= 0, to_upper >= 0)
    hi = ca.if_else(loaded, ca.fmax(x, y), ca.if_else(inside, ca.inf, -ca.inf))
    lo = ca.if_else(loaded, ca.fmax(ca.fmin(x, y), 0), 0)
    return lo, hi


SIDE_CODES = {0: None, -1: "before", 1: "after", -2: "rest_before", 2: "rest_after"}
"""Which side of a point decided a column (`side` outputs, the C reduction's `side`) -> `Limiting.side`: 0 the point
itself (no second side there); at an interior acceleration jump -1 the side before it, 1 the side after; at the
path's ends -2 the robot at rest before the start (t = 0⁻), 2 at rest after the end (T⁺). At the ends the point's
own evaluation (0⁺, T⁻) is the moving robot: 0."""
BEFORE, AFTER, REST_BEFORE, REST_AFTER = -1, 1, -2, 2
NO_SIDE, ON_JUMP, AT_START, AT_END = range(4)
"""The per-point flag (`jump` output, `Model.sides_expr`): the second side a point has, none, the side before an
interior jump, the rest before the start (t = 0), the rest after the end (t = T)."""


@cache
def intersect_function(rows: int, empty_codes: tuple[int, ...] | None = None) -> ca.Function:
    """(c_lo, c_hi, code, side) of a point and of its other side (the side before an acceleration jump, or the
    robot at rest at the path's ends) -> their intersection c_lo, c_hi, code and side, elementwise over `rows`
    columns.

    A column is bad (code != OK) if it is bad on either side (the point's own code first), and its limit's empty
    code (`empty_codes`, default NO_FIT) if both sides are fine but their intervals do not overlap. `side` is the
    other side's code (`SIDE_CODES`) where it decided the allowable load (its code is bad and the point's is not,
    or its c_hi is strictly smaller), the point's own `side` elsewhere: so a point with two other sides (a jump on
    the last point, and the rest after the end) is intersected twice.
    """
    lo_a, hi_a, code_a, side_a, lo_b, hi_b, code_b, side_b = (
        ca.SX.sym(s, rows) for s in ("lo_a", "hi_a", "code_a", "side_a", "lo_b", "hi_b", "code_b", "side_b"))
    empty = ca.DM(list(empty_codes) if empty_codes is not None else [reason_code("NO_FIT")] * rows)
    bad_a, bad_b = code_a != OK, code_b != OK
    lo, hi = ca.fmax(lo_a, lo_b), ca.fmin(hi_a, hi_b)
    code = ca.if_else(bad_a, code_a, ca.if_else(bad_b, code_b, ca.if_else(lo > hi, empty, OK)))
    bad = code != OK
    other = ca.if_else(bad_a, 0, ca.if_else(bad_b, 1, hi_b < hi_a))
    return ca.Function("intersect", [lo_a, hi_a, code_a, side_a, lo_b, hi_b, code_b, side_b],
                       [ca.if_else(bad, ca.inf, lo), ca.if_else(bad, 0, hi), code, ca.if_else(other, side_b, side_a)],
                       ["c_lo_point", "c_hi_point", "code_point", "side_point", "c_lo_other", "c_hi_other",
                        "code_other", "side_other"],
                       ["c_lo", "c_hi", "code", "side"])


@cache
def jump_select_function(rows: int, empty_codes: tuple[int, ...] | None = None) -> ca.Function:
    """(jump, the point's c_lo, c_hi, code, side, the other side's) -> c_lo, c_hi, code, side: the intersection
    (`intersect_function`) where jump (the point's flag, `NO_SIDE`...) is nonzero, the point's own elsewhere."""
    jump = ca.SX.sym("jump")
    sides = [ca.SX.sym(s, rows) for s in ("lo_a", "hi_a", "code_a", "side_a", "lo_b", "hi_b", "code_b", "side_b")]
    inter = intersect_function(rows, empty_codes)
    both = inter(*sides)
    return ca.Function("jump_select", [jump, *sides], [ca.if_else(jump != 0, x, y) for x, y in
                                                       zip(both, sides[:4], strict=True)],
                       ["jump", *inter.name_in()], list(inter.name_out()))


@dataclass(frozen=True)
class ConstraintRows:
    """A limit set's rows for an optimiser, lb <= g <= ub: `load` rows hold with the load C on board and without it
    (affine in C, so every load in [0, C] fits), `gate` rows (the no-load speed) with the limit's margin."""

    load: list[ca.SX]
    load_ub: list[float]
    """Per load row its upper bound: 0 with the load, −no_load_margin without it."""
    gate: list[ca.SX]
    gate_lb: list[ca.SX]
    gate_ub: list[ca.SX]
    columns: list[int]
    """Per load row, its capacity column (for naming the active limits)."""


def constraint_rows(limits: LimitSet, s: PointState, counted: list[bool], load: ca.SX,
                    margins: dict[str, float] | None = None, no_load_margin: float = 0.0) -> ConstraintRows:
    """The NLP's and the start bound's rows of every counted column at one point (normalised by the bands' norms):
    (value + C·per_load − upper)/norm <= 0 and (lower − value − C·per_load)/norm <= 0, then the same at C = 0 (a
    limit with its own `intervals`: its `rows`); gates value/norm within [lower/norm + margin, upper/norm −
    margin], margin the limit's `nlp_margin` unless `margins` gives one by limit name. The rows without the load
    can be kept `no_load_margin` (per norm) inside: there the evaluator's cliff is (no load fits), while with the
    load a violation only lowers m_load."""
    margins = margins or {}
    rows = ConstraintRows([], [], [], [], [], [])
    loaded: dict[int, list[ca.SX]] = {}
    unloaded: dict[int, list[ca.SX]] = {}
    for lim, b in limits.bands(s):
        if not counted[b.column]:
            continue
        if b.per_load is None:
            rows.gate.append(b.value / b.norm)
            margin = margins.get(lim.name, lim.nlp_margin)
            rows.gate_lb.append(b.lower / b.norm + margin)
            rows.gate_ub.append((ca.inf if b.upper is None else b.upper / b.norm) - margin)
            continue
        for value, out in ((b.value + load * b.per_load, loaded), (b.value, unloaded)):
            side = [] if b.upper is None else [(value - b.upper) / b.norm]
            out.setdefault(b.column, []).extend(side + [(b.lower - value) / b.norm])
    for lim, at in zip(limits.limits, limits.offsets, strict=True):
        for i, with_load, without in lim.rows(s, load):
            if counted[at + i]:
                loaded.setdefault(at + i, []).append(with_load)
                unloaded.setdefault(at + i, []).append(without)
    for j in loaded:  # per column: with the load, then without (the order the NLP always had)
        rows.load.extend(loaded[j] + unloaded[j])
        rows.load_ub.extend([0.0] * len(loaded[j]) + [-no_load_margin] * len(unloaded[j]))
        rows.columns.extend([j] * (len(loaded[j]) + len(unloaded[j])))
    return rows
