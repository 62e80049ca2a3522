"""The free time law: the path parameter s(t) optimised together with (optionally) the redundancy resolution.

s(t) = Σ_j a_j B_j(t/T) is a spline law (`timelaw.SplineLaw`, N coefficients, s(0) = 0, s(T) = 1, coefficients
non-decreasing so ds/dt >= 0, at rest at both ends or as the configured law ends) with the duration T a
variable; the redundancy variables' correction is today's (`correction.PathCorrection`, K coefficients, or none:
the straight-line resolution). Two problems on one NLP (`law_blocks`): the largest load at a given T
(`max_load`), and the shortest T for a given load (`min_time`: T is a variable, not a bisection). Every optimum
is re-evaluated by the ordinary evaluator with the optimised law as the task's spline time law, on the optimiser's
grid and on its 10x grid; where the 10x grid loses more than `max_drop`, the NLP is solved again warm-started with
more constraint points per interval.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from dlcc_sym.chain.structure import get_model, limit_values, range_bounds, structure_of
from dlcc_sym.errors import ParameterError
from dlcc_sym.limits.registry import path_rows
from dlcc_sym.model.correction import PathCorrection, bspline_basis
from dlcc_sym.model.redundancy import Redundancy
from dlcc_sym.model.robot import Robot
from dlcc_sym.model.task import MAX_DURATION, MIN_DURATION, Task
from dlcc_sym.model.timelaw import SPLINE, SplineLaw, spline_fit, spline_values
from dlcc_sym.pipeline.evaluate import Options, Result
from dlcc_sym.pipeline.start_pose import start_configuration
from optim import law_cache
from optim.law_blocks import END_WEIGHTS, PARAMS, LawLayout, LawStructure, law_functions, law_windows, stage_instants
from optim.nlp import CONVERGED, OptimError, det_margin
from optim.nlp_layout import coefficient_windows

OPEN_END_MARGIN = 20.0
"""At a singular end on a grid short of T, the points before T keep J_a's Hadamard ratio above this multiple of
the evaluator's `Options.singular_tol`: approaching a stretched arm at rest the ratio falls in proportion to the
distance to T (the elbow angle goes as sqrt(1 − s), and 1 − s as (T − t)²), and the 10x grid's last point lies ten
times nearer T than the optimiser's."""

ENDS = {"free": 1, "rest": 2, "still": 3}
"""How the free law starts and ends, and how many of its coefficients each end holds: free (any speed >= 0, as the
linear law), at rest (zero speed), still (zero speed and acceleration)."""


@dataclass(frozen=True)
class LawSettings:
    """Settings of the free-law NLP.

    law_coefficients : N, the spline law's coefficients (>= 4; with the ends held, N − 4 (rest) are free).
    ends : "rest", "still" or "free" (`ENDS`); None: as the configured law ends (`ends_of`).
    coefficients : K, the redundancy correction's coefficients per variable; 0: the straight-line resolution.
    free_end, bound, vary : the correction's (`optim.nlp.OptimSettings`).
    substeps, between, det_margin, speed_margin : as the load NLP's.
    max_drop : the largest accepted relative loss of the load from the optimiser's grid to its 10x grid.
    max_between : the most constraint points per interval the refinement goes to.
    """

    law_coefficients: int = 16
    ends: str | None = None
    coefficients: int = 0
    free_end: bool = True
    bound: float = 1.0
    vary: tuple[str, ...] | None = None
    substeps: int = 2
    between: int = 1
    det_margin: float = 2e-2
    speed_margin: float = 1e-2
    max_iter: int = 1000
    max_seconds: float = 600.0
    max_drop: float = 1e-3
    max_between: int = 7
    verbose: bool = False

    def __post_init__(self) -> None:
        SplineLaw(self.law_coefficients)
        if self.ends is not None and self.ends not in ENDS:
            raise ParameterError(f"ends must be one of {', '.join(ENDS)}, got {self.ends!r}")
        if self.coefficients < 0:
            raise ParameterError("coefficients must be >= 0 (0: the straight-line resolution)")
        if self.coefficients:
            PathCorrection(self.coefficients, self.free_end)
        if self.substeps < 1 or self.between < 0:
            raise ParameterError("substeps must be >= 1 and between >= 0")

    @property
    def correction(self) -> PathCorrection | None:
        return PathCorrection(self.coefficients, self.free_end) if self.coefficients else None


def ends_of(task: Task) -> str:
    """How the configured law starts and ends: still (quintic), free (linear; a spline whose end coefficients
    differ), else at rest."""
    if task.time_law == "quintic":
        return "still"
    if task.time_law == "linear":
        return "free"
    if task.time_law == SPLINE:
        a = task.law or ()
        if a[0] != a[1] or a[-1] != a[-2]:
            return "free"
        return "still" if a[2] == a[0] and a[-3] == a[-1] else "rest"
    return "rest"


def start_law(task: Task, count: int) -> np.ndarray:
    """The configured law as N spline coefficients: exact for the cubic and linear laws (and a spline of the same
    size), the least-squares fit otherwise (the free law's first iterate)."""
    if task.time_law == SPLINE and task.law is not None and len(task.law) == count:
        return np.array(task.law)
    if task.time_law == SPLINE:
        tau, t = np.linspace(0, 1, 400), ca.SX.sym("t")
        b = np.asarray(ca.Function("b", [t], [ca.vertcat(*bspline_basis(t, count))]).map(400)(tau[None, :])).T
        y = spline_values(task.law, tau)[0]
        inner = np.linalg.lstsq(b[:, 1:-1], y - b[:, -1], rcond=None)[0]
        return np.concatenate([[0.0], inner, [1.0]])
    return spline_fit(task.time_law, count)


def optimiser_points(grid: int, settings: LawSettings) -> int:
    """The free law's grid on t = 0 .. T inclusive: at least (m − 1)·(between + 1) intervals, a multiple of the law's
    knot spans so that every knot is a constraint point (the law's third derivative jumps at a knot, so a torque's
    rate may jump there: a peak the constraint points would otherwise straddle; a Case of 21 points lost 3.7 % of
    its load between them)."""
    spans = settings.law_coefficients - 3
    return spans * math.ceil(max(grid - 1, 1) * (settings.between + 1) / spans) + 1


def law_task(task: Task, settings: LawSettings, law: np.ndarray, duration: float,
             coefficients: np.ndarray | None = None, *, grid: int | None = None, open_end: bool = False) -> Task:
    """The task with the spline law `law` over `duration` on the optimiser's grid (`optimiser_points`, or `grid`
    points, t = 0 .. T) and the correction's coefficients: what the evaluator checks an optimum on. With
    `open_end` (a singular end, `LawNLP.open_end`) the same points without t = T, the robot at rest in q(T)."""
    points = grid if grid is not None else optimiser_points(task.grid, settings)
    if open_end:
        return dataclasses.replace(law_task(task, settings, law, duration, coefficients, grid=points),
                                   grid=points - 1, include_end=False)
    corr = settings.correction
    c = None if corr is None else tuple(map(tuple, np.zeros((task.redundancy_size, corr.count))
                                            if coefficients is None else np.asarray(coefficients, dtype=float)))
    return dataclasses.replace(task, grid=points, include_end=True, durations=(float(duration),), time_law=SPLINE,
                               law=tuple(float(v) for v in law), correction=corr, coefficients=c)


@dataclass
class LawRun:
    """One IPOPT run: its last iterate (law a, duration T in s, load m in kg, correction c), status, iterations,
    wall time in s, and the largest constraint violation (scaled units)."""

    law: np.ndarray
    duration: float
    load: float
    coefficients: np.ndarray | None
    status: str
    iterations: int
    seconds: float
    violation: float
    compiled: bool = False
    """Whether the run's functions were the compiled library's (`law_cache`), else CasADi's virtual machine."""

    @property
    def converged(self) -> bool:
        return self.status in CONVERGED


class LawNLP:
    """The free-law NLP for one robot, task, family and settings: the numbers (parameter vector, bounds) for the
    functions of its structure (`law_blocks.law_functions`)."""

    def __init__(self, robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: LawSettings):
        if task.segments != 1:
            raise ParameterError(f"the free time law takes a path of one segment; this one has {task.segments} (its "
                                 "robot stops at every waypoint): optimise each segment's config on its own")
        if task.correction is not None:
            raise ParameterError("the free time law starts from the straight-line resolution: the task already has "
                                 "a path correction")
        self.robot, self.task, self.redundancy, self.options, self.settings = robot, task, redundancy, options, settings
        self.ends = settings.ends or ends_of(task)
        n_law = settings.law_coefficients
        grid = law_task(task, settings, spline_fit("linear", n_law), task.duration)
        self.points = n = grid.grid
        self.model = model = get_model(structure_of(robot, grid, redundancy))
        counted = tuple(bool(c) for c in options.counted_mask(model.limits))
        lw, wl = law_windows(SplineLaw(n_law), n)
        corr = settings.correction
        cw, wc = coefficient_windows(corr, n) if corr is not None else ((), 0)
        if corr is not None and wc > corr.count:  # the load NLP pads narrow windows for its blocks library
            cw, wc = tuple(0 for _ in cw), corr.count
        self.structure = st = LawStructure(model.structure, n, settings.substeps, counted, lw, wl, ENDS[self.ends],
                                           cw, wc, path_rows(robot, counted))
        pv = robot.parameter_vector()
        self.q0 = start_configuration(model, pv, grid, ranges=range_bounds(model, robot))
        self.det_margin = det_margin(settings, float(model.kinematics(self.q0, pv)[7]))  # type: ignore[arg-type]
        self.taus = np.linspace(0.0, 1.0, n)
        self.open_end = corr is None and self._singular_end(pv)
        if self.open_end and n < len(END_WEIGHTS):  # g_end would read points before the first
            raise ParameterError(f"trajectory.grid = {task.grid} with --law-coefficients {n_law} and --between "
                                 f"{settings.between} gives the free law {n} constraint points, and its singular end "
                                 f"takes the rates at t = T from the last {len(END_WEIGHTS)}: raise trajectory.grid, "
                                 "--law-coefficients or --between")
        if self.open_end:
            self.structure = st = dataclasses.replace(st, open_end=True)
        self.functions = fns = law_functions(model, st)
        lay = fns.layout
        limits = np.asarray(limit_values(model, robot)[1]).ravel()[pv.size:]
        self.p = self._parameters(pv, limits, np.zeros(2))
        gate_lb, gate_ub = (np.asarray(v).ravel() for v in fns.bounds(pv, *np.split(limits, np.cumsum(
            [s.numel() for s in model.limit_symbols()])[:-1]), settings.speed_margin))
        self.lbg = np.concatenate([np.zeros(lay.g_load), -np.inf * np.ones(lay.n_load * n), np.tile(gate_lb, n),
                                   self.det_margin * np.ones(n), -np.inf * np.ones(2 * lay.n_load),
                                   np.zeros(lay.n_diff), -np.inf * np.ones(lay.n_path)])
        self.ubg = np.concatenate([np.zeros(lay.g_load), np.tile(lay.load_ub, n), np.tile(gate_ub, n),
                                   np.inf * np.ones(n), np.tile(lay.load_ub, 2), np.inf * np.ones(lay.n_diff),
                                   np.zeros(lay.n_path)])  # T_c·(mean g − 1) <= 0 per carried column
        self.lbg, self.ubg = (np.concatenate([b, np.zeros(lay.n_end)]) for b in (self.lbg, self.ubg))
        if self.open_end:
            self._open_end(lay)
        labels = model.task_labels[model.task_dim:]
        vary = labels if settings.vary is None else settings.vary
        unknown = [v for v in vary if v not in labels]
        if unknown:
            raise ParameterError(f"vary: {unknown} are not redundancy variables of this family ({labels})")
        self.varied = np.array([label in vary for label in labels])

    def _singular_end(self, pv: np.ndarray) -> bool:
        """Whether the straight-line resolution ends below the NLP's singularity margin. The joint path is then the
        task's whatever the law, so the end pose cannot be escaped; a task whose grid stops short of T (t_k =
        (k − 1)·T/m, the paper's) is evaluated as the evaluator does it (`_open_end`), one whose grid holds t = T is
        refused, as the evaluator finds the end singular or its acceleration unbounded there (`--fixed-end`'s check
        in the load NLP, `optim.end_pose`)."""
        q_end = self.motion(spline_fit("linear", self.structure.law.count), None)[0][-1]
        ratio = float(self.model.kinematics(q_end, pv)[7])  # type: ignore[arg-type]
        if ratio >= self.det_margin:
            return False
        if self.task.include_end:
            raise OptimError(f"the straight-line resolution ends at a singular pose (|det J_a| / product of row "
                             f"norms {ratio:.2g} at t = T, below the NLP's margin {self.det_margin:g}) and the "
                             "task's grid holds t = T: no time law changes the joint path; optimise the resolution "
                             "with it (coefficients K > 0, a free end) or let the grid stop short of T")
        return True

    def _open_end(self, lay: LawLayout) -> None:
        """A singular end on a grid that stops short of T, handled as the evaluator handles it: the points before
        T and the robot at rest in the end pose q(T). At the singular pose J_a's rows do not give the rates (with
        the law at rest, J_a w = s''·ΔX has no solution), while the rates approaching it have limits: a stretched
        arm's elbow angle goes as sqrt(1 − s), which is ∝ T − t, so its rate stays finite up to T and jumps to 0
        at the rest, and the evaluator's 10x grid finds the load falling towards T (the cubic on Case 1: 62.10 kg
        on the task's 40 points, 54.74 kg on the 10x grid of the optimiser's 78). So at t = T the load and gate
        rows see the limits from the left, extrapolated from the three points before (`law_blocks.END_WEIGHTS`),
        J_a's rows and the det row there are dropped, and the points before T keep the Hadamard ratio above the
        evaluator's singularity tolerance with room for the 10x grid's points nearer T (`OPEN_END_MARGIN`). The
        re-checks evaluate the law on the same points without t = T (`law_task`'s open_end), as `dlcc run` does."""
        n, nq = self.points, lay.nq
        point_rows = np.concatenate([lay.eq_offset(n - 1) + np.arange(2 * nq), [lay.g_det + n - 1]])
        self.lbg[point_rows], self.ubg[point_rows] = -np.inf, np.inf
        self.det_margin = min(self.det_margin, OPEN_END_MARGIN * self.options.singular_tol)
        self.lbg[lay.g_det:lay.g_det + n - 1] = self.det_margin

    # ------------------------------------------------------------------ numbers
    def _parameters(self, pv: np.ndarray, limits: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """The parameter vector (`law_blocks.PARAMS`): the B-spline values at the instants the blocks use, each
        block's window of them (a value outside its window is an internal error)."""
        st, lay, n, sub = self.structure, self.functions.layout, self.points, self.settings.substeps
        stages = stage_instants(self.taus, sub)
        tau = np.concatenate([self.taus, stages.ravel()])
        t = ca.SX.sym("tau")
        law_b = ca.vertcat(*bspline_basis(t, st.law.count))
        d1 = ca.jacobian(law_b, t)
        law_fn = ca.Function("law_basis", [t], [d1, ca.jacobian(d1, t)]).map(tau.size)
        l1, l2 = (np.asarray(v, dtype=float) for v in law_fn(tau[None, :]))
        parts = {"law_point": self._tables(l1, l2, st.law_windows, st.law_width, n, "law"),
                 "law_interval": self._stage_table(l1, st.law_windows, st.law_width, n, "law")}
        corr = st.correction
        if corr is None:
            parts.update(corr_point=np.zeros(0), corr_interval=np.zeros(0))
        else:
            shapes = corr.functions(t)
            c1 = ca.jacobian(shapes, t)
            c_fn = ca.Function("corr_basis", [t], [c1, ca.jacobian(c1, t)]).map(tau.size)
            s1, s2 = (np.asarray(v, dtype=float) for v in c_fn(tau[None, :]))
            parts.update(corr_point=self._tables(s1, s2, st.corr_windows, st.corr_width, n, "correction"),
                         corr_interval=self._stage_table(s1, st.corr_windows, st.corr_width, n, "correction"))
        delta = np.asarray(self.task.waypoints[1], dtype=float) - np.asarray(self.task.waypoints[0], dtype=float)
        path = [np.zeros(0)]
        for rows in st.paths:
            lim = rows.limit(self.robot)
            path.append(np.concatenate([1.0 / lim.nlp_bounds(rows.columns), lim.rests]))
        parts.update(p=pv, limits=limits, delta=delta, q0=self.q0, weights=weights, steps=np.diff(self.taus),
                     path=np.concatenate(path))
        for name, size in lay.sizes.items():
            assert np.asarray(parts[name]).size == size, name
        return np.concatenate([np.asarray(parts[name], dtype=float).ravel() for name in PARAMS])

    @staticmethod
    def _tables(d1: np.ndarray, d2: np.ndarray, windows: tuple[int, ...], width: int, n: int, what: str
                ) -> np.ndarray:
        """Per point the window's first and second derivatives (2·width values, column by column)."""
        out = np.empty((2 * width, n))
        for i in range(n):
            w = windows[min(i, n - 2)]
            outside = np.delete(np.stack([d1[:, i], d2[:, i]]), np.arange(w, w + width), axis=1)
            if np.any(outside != 0):
                raise OptimError(f"internal: a {what} B-spline is nonzero outside point {i + 1}'s window")
            out[:, i] = np.concatenate([d1[w:w + width, i], d2[w:w + width, i]])
        return out.ravel(order="F")

    @staticmethod
    def _stage_table(d1: np.ndarray, windows: tuple[int, ...], width: int, n: int, what: str) -> np.ndarray:
        """Per interval the window's first derivatives at its stage instants (width values per instant)."""
        ni = (d1.shape[1] - n) // max(n - 1, 1)
        out = np.empty((ni * width, n - 1))
        for i in range(n - 1):
            at = n + i * ni + np.arange(ni)
            block, w = d1[:, at], windows[i]
            if np.any(np.delete(block, np.arange(w, w + width), axis=0) != 0):
                raise OptimError(f"internal: a {what} B-spline is nonzero outside interval {i + 1}'s window")
            out[:, i] = block[w:w + width].ravel(order="F")
        return out.ravel(order="F")

    def motion(self, law: np.ndarray, c: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, v, w) at the grid points for law a and correction c, in normalised time (T = 1), by the model's RK4
        (`Model.step`, the NLP's substeps): the warm start's motion."""
        m = self.model
        given = {"waypoints": self.task.waypoint_matrix(), "durations": np.array([1.0]), "law": np.asarray(law)}
        if self.structure.correction is not None:
            given["coefficients"] = np.asarray(c, dtype=float)
        pv = self.robot.parameter_vector()
        step, rates = m.step(self.settings.substeps), m.rates_at()
        qs, vs, ws = [self.q0], [], []
        q = self.q0
        for i, tau in enumerate(self.taus):
            out = rates(q=q, t=tau, p=pv, **given)
            vs.append(np.asarray(out["qdot"]).ravel())
            ws.append(np.asarray(out["qddot"]).ravel())
            if i + 1 < self.points:
                q = np.asarray(step(q=q, t0=tau, t1=self.taus[i + 1], p=pv, **given)["q_next"]).ravel()
                qs.append(q)
        return np.array(qs), np.array(vs), np.array(ws)

    def initial_guess(self, law: np.ndarray, c: np.ndarray | None, duration: float, load: float) -> np.ndarray:
        q, v, w = self.motion(law, c)
        cv = np.zeros(0) if c is None else np.asarray(c, dtype=float).ravel(order="F")
        if self.open_end:  # J_a⁻¹ at the singular end pose is no rate: the limits from the left (`_open_end`)
            k = len(END_WEIGHTS)
            v[-1], w[-1] = (-np.asarray(END_WEIGHTS[1:]) @ r[-2:-k - 1:-1] for r in (v, w))
        return np.concatenate([cv, law, [duration, load], q[1:].ravel(), v.ravel(), w.ravel()])

    def bounds(self, duration: float | None, load: float | None) -> tuple[np.ndarray, np.ndarray]:
        """lbx, ubx: the correction's box, the law's held ends (`ends`; the others bounded by the difference rows
        alone), T fixed or free, m fixed or >= 0."""
        lay, s = self.functions.layout, self.settings
        box = s.bound * np.repeat(self.varied[:, None], lay.k, axis=1).ravel(order="F")
        lo_a, hi_a = -np.inf * np.ones(lay.n_law), np.inf * np.ones(lay.n_law)
        lo_a[:lay.held], hi_a[:lay.held], lo_a[-lay.held:], hi_a[-lay.held:] = 0.0, 0.0, 1.0, 1.0
        lo_t, hi_t = (duration, duration) if duration is not None else (MIN_DURATION, MAX_DURATION)
        lo_m, hi_m = (load, load) if load is not None else (0.0, np.inf)
        rest = lay.nvar - lay.i_q
        return (np.concatenate([-box, lo_a, [lo_t, lo_m], -np.inf * np.ones(rest)]),
                np.concatenate([box, hi_a, [hi_t, hi_m], np.inf * np.ones(rest)]))

    def solve(self, law0: np.ndarray, c0: np.ndarray | None, duration0: float, load0: float, *,
              duration: float | None = None, load: float | None = None) -> LawRun:
        """One IPOPT run: the largest load at `duration` (given), or the shortest duration for `load` (given)."""
        if (duration is None) == (load is None):
            raise ParameterError("give the duration (the largest load) or the load (the shortest duration)")
        lay = self.functions.layout
        weights = np.array([1.0, 0.0]) if duration is None else np.array([0.0, 1.0])
        p = self.p.copy()
        at = sum(lay.sizes[k] for k in PARAMS[:PARAMS.index("weights")])
        p[at:at + 2] = weights
        lbx, ubx = self.bounds(duration, load)
        x0 = np.clip(self.initial_guess(law0, c0, duration0 if duration is None else duration,
                                        load0 if load is None else load), lbx, ubx)
        library = law_cache.library(self.structure)
        solver = self.functions.solver(self.settings.max_iter, self.settings.max_seconds, self.settings.verbose,
                                       library)
        start = time.perf_counter()
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
        seconds = time.perf_counter() - start
        x, g = np.asarray(sol["x"]).ravel(), np.asarray(sol["g"]).ravel()
        violation = float(np.max(np.concatenate([[0.0], self.lbg - g, g - self.ubg, lbx - x, x - ubx])))
        c = None if lay.k == 0 else x[:lay.i_law].reshape((lay.r, lay.k), order="F")
        law = np.clip(x[lay.i_law:lay.i_time], 0.0, 1.0)
        law = np.maximum.accumulate(law)  # IPOPT's 1e-10 slack on the differences: a law that never goes back
        stats = solver.stats()
        return LawRun(law, float(x[lay.i_time]), float(x[lay.i_load]), c, str(stats["return_status"]),
                      int(stats["iter_count"]), seconds, violation, library is not None)


@dataclass
class LawResult:
    """An optimum of the free law and its checks.

    law : the spline coefficients a. duration : s. load_nlp : the NLP's load, kg. coefficients : the correction's
    (r, K), or None. optimised : the ordinary evaluator with this law on the optimiser's grid; fine : on its 10x
    grid. target : the load the shortest duration was asked for (None: the largest load at `duration`).
    quoted : with a target, the shortest duration of this law (time-scaled, shape and correction kept) at which
    the 10x grid carries the target (`free_law.verified`): the duration a user is given, s.
    """

    settings: LawSettings
    ends: str
    law: np.ndarray
    duration: float
    load_nlp: float
    coefficients: np.ndarray | None
    optimised: Result
    fine: Result
    target: float | None = None
    quoted: float | None = None
    runs: list[LawRun] = field(default_factory=list)
    refinements: list[tuple[int, float, float]] = field(default_factory=list)
    open_end: bool = False
    """Whether the end is singular and checked without t = T (`LawNLP.open_end`)."""

    @property
    def m_load(self) -> float:
        """kg, the load the optimised law carries on the 10x grid (the conservative of the two checks)."""
        return min(self.optimised.m_load, self.fine.m_load)

    @property
    def fine_drop(self) -> float:
        """Relative loss of the load from the NLP's optimum (or the target) to the 10x grid."""
        ref = self.target if self.target is not None else self.load_nlp
        return 1 - self.fine.m_load / ref if ref > 0 else 0.0

    @property
    def loss(self) -> float:
        """What the check on the 10x grid costs the answer, relative: the largest load's `fine_drop`; for the
        shortest duration, how much longer the `quoted` duration is than the NLP's."""
        if self.target is None or self.quoted is None:
            return self.fine_drop
        return self.quoted / self.duration - 1

    @property
    def seconds(self) -> float:
        return sum(r.seconds for r in self.runs)

    @property
    def iterations(self) -> int:
        return sum(r.iterations for r in self.runs)

    def task(self, task: Task, duration: float | None = None) -> Task:
        """`task` (its own grid) with this law, this duration (or `duration`) and this correction: what a config's
        `time_law = "spline"` and `law` reproduce."""
        t = law_task(task, self.settings, self.law, self.duration if duration is None else duration,
                     self.coefficients, open_end=self.open_end)
        return dataclasses.replace(t, grid=task.grid, include_end=task.include_end)
