"""The shape of the load NLP of one structure: `NlpStructure` (what fixes its functions), the coefficient windows
of the grid intervals, `Layout` (sizes and offsets of the variables x, the constraints g and the parameters p) and
the instants where the NLP evaluates the reference.

Everything here is plain numbers (no graph): a warm process rebuilds the layout from the cache's meta.json.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlcc_sym.chain.model import Structure
from dlcc_sym.limits.path import PathRows
from dlcc_sym.model.correction import DEGREE, PathCorrection

NLP_VERSION = "2"
"""Bump when the generated NLP changes in a way neither the structure nor the code hash sees."""


@dataclass(frozen=True)
class NlpStructure:
    """What fixes the NLP's functions: the model structure (with its path correction), the number of constraint
    points, RK4 substeps per interval, the counted limit columns, and each interval's coefficient window."""

    model: Structure
    points: int
    substeps: int
    counted: tuple[bool, ...]
    windows: tuple[int, ...]
    width: int
    stages: bool = False
    """Every RK4 stage derivative a variable (the lifted fallback, `optim.nlp.optimize`); else solved inside."""
    paths: tuple[PathRows, ...] = ()
    """The rows of the robot's whole-path limits (`registry.path_rows`: the continuous torque's, per counted motor
    with one): each a mean over the cycle, one row per carried column with the load and one without it, summed over
    every constraint point and the rests (`nlp_blocks.Blocks`); () where none carries any."""

    @property
    def correction(self) -> PathCorrection:
        assert self.model.correction is not None
        return self.model.correction

    def description(self) -> dict[str, object]:
        s = self.model
        return {"n": s.n, "redundancy": s.redundancy.name, "segments": s.segments, "time_law": s.time_law,
                "correction": repr(s.correction), "limits": repr(s.limits), "points": self.points,
                "substeps": self.substeps, "counted": list(self.counted), "windows": list(self.windows),
                "width": self.width, "stages": self.stages, "version": NLP_VERSION,
                **path_entries(self.paths)}


def path_entries(paths: tuple[PathRows, ...]) -> dict[str, list[bool]]:
    """The structure's description entries of the whole-path limits' rows: per limit its columns under its
    `nlp_key` ("continuous": per motor, whether its continuous torque counts)."""
    return {rows.kind.nlp_key: list(rows.columns) for rows in paths}


def coefficient_windows(corr: PathCorrection, points: int) -> tuple[tuple[int, ...], int]:
    """Per grid interval of a uniform `points`-point grid on [0, T], the first of the `width` consecutive
    coefficients (per redundancy variable) whose shape functions may be nonzero on it, and that width.

    A cubic B-spline b_j lives on [knot_j, knot_{j+4}]; a shape is one spline or the sum of two (the tied ends).
    The intervals are widened by 1e-9 of T, so rounding of the grid times cannot leave a spline out (the values are
    checked against the window when the NLP is solved, `NlpFunctions.parameters`)."""
    nb = corr.basis_size
    knots = [0.0] * (DEGREE + 1) + list(corr.knots()) + [1.0] * (DEGREE + 1)
    shapes = [{j} for j in range(2, nb - 2)]
    if corr.free_end:
        shapes.append({nb - 2, nb - 1})
    if corr.free_start:
        shapes.insert(0, {0, 1})
    spans = []
    for i in range(points - 1):
        lo, hi = i / (points - 1) - 1e-9, (i + 1) / (points - 1) + 1e-9
        live = {j for j in range(nb) if knots[j] < hi and knots[j + DEGREE + 1] > lo}
        active = [s for s, parts in enumerate(shapes) if parts & live] or [0]
        spans.append((min(active), max(active)))
    width = max(min(max(b - a + 1 for a, b in spans), corr.count), PAD_WIDTH)
    return tuple(min(a, max(0, corr.count - width)) for a, _ in spans), width


PAD_WIDTH = DEGREE + 2
"""Windows narrower than this (K < 5) are padded to it with slots that read a zero (`Layout.window_index`) and
zero B-spline values: the width is then the same for every K of a structure, and so are the NLP's blocks (one
blocks library for the family, its free-base bound and their refinements). A padded slot adds 0·0 to the
correction's sums and its derivatives are dropped, so the values do not change (tested bit for bit)."""


# ---------------------------------------------------------------------------------------------- layout
class JointStates:
    """The offsets both NLPs share: the joint states q_2..q_n from `i_q`, then the rates v_1..v_n and the
    accelerations w_1..w_n, nq each, and point 1's state at `start_index` (a variable or, past x, a parameter)."""

    nq: int
    points: int

    @property
    def i_q(self) -> int:
        raise NotImplementedError

    @property
    def start_index(self) -> int:
        raise NotImplementedError

    @property
    def i_v(self) -> int:
        return self.i_q + self.nq * (self.points - 1)

    @property
    def i_a(self) -> int:
        return self.i_v + self.nq * self.points

    def q_index(self, i: int) -> np.ndarray:
        """x indices of point i's joint state (0-based i)."""
        if i == 0:
            return self.start_index + np.arange(self.nq)
        return self.i_q + self.nq * (i - 1) + np.arange(self.nq)


@dataclass
class Layout(JointStates):
    """Sizes and offsets of the NLP's variables x, constraints g and parameters p (all plain ints and lists, kept
    in the cache's meta.json so that a warm process needs no graph)."""

    nq: int
    nx_task: int
    r: int
    k: int
    points: int
    substeps: int
    width: int
    free_start: bool
    n_load: int
    n_gate: int
    load_ub: list[float]
    param_sizes: dict[str, int]
    n_inst: int = 0
    stages: bool = False
    n_path: int = 0
    """The whole-path limits' rows (`g_path`): per limit and carried column, with the load and without it."""

    @property
    def n_stage(self) -> int:
        """Stage derivative variables per interval (lifted: all but the first, the point's own qdot)."""
        return self.nq * (4 * self.substeps - 1) if self.stages else 0

    @property
    def n_int(self) -> int:
        """Outputs of one interval block: (lifted) the RK4 stage residuals, and the continuity."""
        return self.nq * 4 * self.substeps if self.stages else self.nq

    @property
    def n_pt(self) -> int:
        return 2 * self.nq + self.n_load + self.n_gate + 1

    @property
    def n_start(self) -> int:
        return self.nx_task + 1 if self.free_start else 0

    @property
    def nvar(self) -> int:
        n = self.points
        return self.r * self.k + 1 + (self.nq if self.free_start else 0) + self.nq * (n - 1) + 2 * self.nq * n \
            + self.n_stage * (n - 1)

    @property
    def ncon(self) -> int:
        n = self.points
        return self.n_start + 2 * self.nq * n + self.n_int * (n - 1) + (self.n_load + self.n_gate + 1) * n \
            + 2 * self.n_load + self.n_path

    @property
    def nparam(self) -> int:
        return sum(self.param_sizes.values())

    # variable offsets
    @property
    def i_load(self) -> int:
        return self.r * self.k

    @property
    def i_start(self) -> int:
        return self.r * self.k + 1

    @property
    def i_q(self) -> int:
        return self.i_start + (self.nq if self.free_start else 0)

    @property
    def start_index(self) -> int:
        """Point 1's state: a variable with a free start, else the kept start pose, a parameter indexed past x."""
        return self.i_start if self.free_start else self.nvar

    @property
    def i_stage(self) -> int:
        return self.i_a + self.nq * self.points

    def window_index(self, start: int) -> np.ndarray:
        """x indices of vec(c[:, start:start + width]) (c is vec'd column by column); a slot past the last
        coefficient (a padded window, `PAD_WIDTH`) reads the zero past x and the kept start pose (`i_zero`)."""
        return np.array([(start + w) * self.r + rho if start + w < self.k else self.i_zero
                         for w in range(self.width) for rho in range(self.r)])

    @property
    def i_zero(self) -> int:
        """The index of a zero in the vector the blocks read (x, then the kept start pose, then this zero)."""
        return self.nvar + self.nq

    def eq_offset(self, i: int) -> int:
        return self.n_start + i * (2 * self.nq + self.n_int)

    @property
    def g_tau(self) -> int:
        return self.eq_offset(self.points - 1) + 2 * self.nq

    @property
    def g_speed(self) -> int:
        return self.g_tau + self.n_load * self.points

    @property
    def g_det(self) -> int:
        return self.g_speed + self.n_gate * self.points

    @property
    def g_rest(self) -> int:
        """The rest rows: the load rows at rest in the start pose, then in the end pose (the last point, T)."""
        return self.g_det + self.points

    @property
    def g_path(self) -> int:
        """The whole-path limits' rows, after the rests': each a sum over the points and the rests (<= 1)."""
        return self.g_rest + 2 * self.n_load

    def to_json(self) -> dict[str, object]:
        return dict(self.__dict__)


PARAM_ORDER = ("p", "limits", "waypoints", "durations", "times", "q0", "basis_point", "basis_interval", "path")
"""The parameter vector's parts in order; "path" holds per whole-path limit with rows (`NlpStructure.paths`) its
scales 1/(T_c·b) per carried column (b its bound, `PathLimit.nlp_bounds`, T_c the cycle) and then its two rests in
s; empty where none has rows."""


def point_instants(times: np.ndarray, substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """The instants where the NLP evaluates the reference: the grid points, and per interval its RK4 stage instants
    in the order the interval block uses them (each computed by the same arithmetic as in the block)."""
    out = []
    for i in range(len(times) - 1):
        h = (times[i + 1] - times[i]) / substeps
        for j in range(substeps):
            t0 = times[i] + j * h
            out += ([t0] if j > 0 else []) + [t0 + h / 2, t0 + h]
    return np.asarray(times, dtype=float), np.array(out, dtype=float).reshape(len(times) - 1, 3 * substeps - 1)

