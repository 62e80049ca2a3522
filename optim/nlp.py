"""The outer NLP: maximise the load over the coefficients of a path correction (epigraph form).

Decision variables: the correction coefficients c (r x K), the load m (kg), and the joint states and rates at the
grid points (multiple shooting: each grid interval is integrated by RK4 and must meet the next state). Constraints at
every grid point and every counted joint: T−(qdot) <= tau_nl + m·tau_l <= T+(qdot) (tau_l per kg) and the same
with no load (so every load up to m fits), |speed| <= (1 − margin)·w_nl, the Hadamard ratio of J_a >= a margin;
and every counted limit's load rows with the robot at rest in the start pose (before t = 0) and the end pose (after
T, the last point); with whole-path limits (`limits.path`, the continuous torque), each carried column's mean over
the cycle (the trapezoid on the constraint points and the two rests) within its bound, with and without the load
(one row each, summed over the points: `nlp_blocks.Blocks.paths`), e.g. each counted motor's mean square torque
within its continuous torque squared. IPOPT through `nlpsol`, exact
derivatives by CasADi, warm-started from the straight-line resolution (c = 0).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import casadi as ca
import numpy as np

from dlcc_sym.chain.model import Model
from dlcc_sym.chain.structure import get_model, range_bounds, structure_of
from dlcc_sym.errors import DlccError, ParameterError
from dlcc_sym.limits.registry import path_rows
from dlcc_sym.model.correction import PathCorrection
from dlcc_sym.model.redundancy import Redundancy
from dlcc_sym.model.robot import Robot
from dlcc_sym.model.task import Task, path_duration
from dlcc_sym.pipeline.evaluate import Options, Result, evaluate
from dlcc_sym.pipeline.grid_check import finer
from dlcc_sym.pipeline.start_pose import start_configuration
from optim.end_pose import singular_end
from optim.nlp_build import nlp_functions
from optim.nlp_layout import PARAM_ORDER, NlpStructure, coefficient_windows, point_instants

log = logging.getLogger("dlcc")

AGREEMENT_TOL = 1e-6
"""Relative: the NLP's optimal load and the ordinary evaluator's on the same grid and coefficients. Both evaluate the
same limits on the same motion, integrated by RK4 inside the NLP and by the evaluator's two-step scheme, each far
below this; a larger gap means the two compute different models (a defect, never noise), so `optimize` warns."""

SHOOTING_ITERATIONS = 80
"""IPOPT iterations the shooting NLP gets before `LoadNLP.solve_with_fallback` hands over to the lifted one (the
paper cases converge in 10-45)."""


class OptimError(DlccError):
    """The optimiser found no resolution it can vouch for (infeasible request, solver failure)."""


@dataclass(frozen=True)
class OptimSettings:
    """Settings of the outer NLP.

    coefficients : K, correction coefficients per redundancy variable.
    free_end : whether the redundancy variables' end values may move.
    free_start : whether their start values may move too (the first coefficient; the end effector's start is kept
        and the robot starts at rest): the start pose becomes an NLP variable, so the start bound no longer caps it.
    bound : box on every coefficient, in the variable's unit (m or rad).
    substeps : RK4 steps per grid interval inside the NLP (the evaluator that checks the result uses its own).
    between : extra constraint points inside every grid interval (0: constraints at the grid points only).
    det_margin : lower bound on J_a's Hadamard ratio |det| / product of row norms.
    speed_margin : speeds are kept within (1 − speed_margin)·w_nl at the constraint points, so that the speed
        between them (checked on the 10x grid, `fine_task`) does not pass the no-load speed.
    starts : number of IPOPT runs: the straight line first, then random starts (seeded).
    seed : seed of the random starts.
    vary : the redundancy variables that get a correction (by label, e.g. ("beta",)); None: all of them.
    max_drop : largest accepted relative loss of m_load from the optimiser's grid to its 10x grid.
    max_between : the most constraint points per interval the refinement goes to.
    max_iter : IPOPT iteration limit.
    max_seconds : IPOPT wall-time limit per run, s.
    """

    coefficients: int = 4
    free_end: bool = True
    free_start: bool = False
    bound: float = 1.0
    substeps: int = 2
    between: int = 1
    det_margin: float = 2e-2
    speed_margin: float = 1e-2
    starts: int = 1
    seed: int = 0
    max_iter: int = 500
    max_seconds: float = 120.0
    vary: tuple[str, ...] | None = None
    max_drop: float = 0.01
    max_between: int = 7
    verbose: bool = False

    def __post_init__(self) -> None:
        PathCorrection(self.coefficients, self.free_end, self.free_start)
        for name in ("substeps", "starts"):
            if getattr(self, name) < 1:
                raise ParameterError(f"{name} must be >= 1")
        if self.between < 0:
            raise ParameterError("between must be >= 0")
        if not self.bound > 0:
            raise ParameterError("bound must be positive")


@dataclass
class OptimResult:
    """The optimum and its checks.

    m_load_nlp : kg, the NLP's optimal load. coefficients : (r, K). fixed : the straight-line evaluation.
    optimised : the ordinary evaluator on the optimiser's grid; fine : the same on that grid's 10x grid
    (`fine_task`).
    """

    settings: OptimSettings
    coefficients: np.ndarray
    m_load_nlp: float
    fixed: Result
    optimised: Result
    fine: Result
    solve_seconds: list[float]
    statuses: list[str]
    iterations: list[int]
    history: list[tuple[int, float, str]] = field(default_factory=list)
    refinements: list[tuple[int, float, float]] = field(default_factory=list)
    """(between, m_load on the optimiser's grid, m_load on its 10x grid) for every solve of the refinement."""

    @property
    def m_load(self) -> float:
        return self.optimised.m_load

    @property
    def agreement(self) -> float:
        """|NLP optimum − ordinary evaluator on the same grid| in kg."""
        return abs(self.m_load_nlp - self.optimised.m_load)

    @property
    def disagreement(self) -> float:
        """`agreement` relative to the evaluator's m_load (to the NLP's where that is 0)."""
        scale = max(abs(self.optimised.m_load), abs(self.m_load_nlp))
        return self.agreement / scale if scale > 0 else 0.0

    @property
    def agrees(self) -> bool:
        """The NLP and the evaluator agree within AGREEMENT_TOL (relative)."""
        return self.disagreement <= AGREEMENT_TOL

    @property
    def fine_drop(self) -> float:
        """Relative drop of m_load from the optimiser's grid to its 10x grid."""
        return 1 - self.fine.m_load / self.optimised.m_load if self.optimised.m_load > 0 else 0.0


def fine_task(task: Task) -> Task:
    """The 10x grid of `task`'s grid (`pipeline.grid_check.finer`, which `dlcc run`'s grid check uses too): the
    same time span and end convention, ten times as many intervals, so every point of the grid is a point
    of its 10x grid. The one definition of "the 10x grid" in the optimiser and its report."""
    return finer(task)


def check_coefficients(k: int, task: Task, between: int = 1, option: str = "-K") -> None:
    """Refuse K (coefficients per redundancy variable) outside 1 .. the optimiser grid's intervals before anything
    is built: the NLP constrains the load at the optimiser's points only (`optimiser_task`), so more shapes than
    intervals between them add nothing it can see, while its size grows with K (K = 1000 on the paper's 40 points
    built for minutes)."""
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ParameterError(f"{option} {k}: must be a whole number >= 1 (coefficients per redundancy variable)")
    most = (task.grid - 1) * (between + 1)
    if k > most:
        raise ParameterError(f"{option} {k}: more coefficients than the optimiser's grid has intervals ({most}: the "
                             f"task's {task.grid} points with {between} constraint point(s) inside each interval); "
                             f"give K <= {most} (the free-base bound has {task.grid - 1}, one per grid interval) "
                             "or a finer grid")


def det_margin(settings: OptimSettings, start_ratio: float) -> float:
    """The NLP's lower bound on J_a's Hadamard ratio: the settings', or half the start pose's if that is lower
    (the start pose is fixed: a margin above its own ratio would make every resolution infeasible)."""
    return min(settings.det_margin, 0.5 * start_ratio)


def optimiser_task(task: Task, settings: OptimSettings) -> Task:
    """The task on the optimiser's grid: t = 0 .. T inclusive, (m − 1)·(between + 1) + 1 points.

    The end point is always constrained: with a free end the optimiser could otherwise hide a singular or saturated
    finish between the last point of the paper's grid (which stops at (m − 1)·T/m) and T.
    """
    points = (task.grid - 1) * (settings.between + 1) + 1
    corr = PathCorrection(settings.coefficients, settings.free_end, settings.free_start)
    return dataclasses.replace(task, grid=max(points, 2), include_end=True, correction=corr, coefficients=None)


def nlp_structure(robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: OptimSettings,
                  *, stages: bool = False) -> tuple[Model, NlpStructure]:
    """The model and the NLP structure of `LoadNLP(robot, task, ...)`, without building anything (`compile_ahead`
    compiles a study's NLPs side by side from these)."""
    if task.law is not None:
        raise ParameterError("trajectory.time_law: the resolution optimiser takes a named time law (linear, cubic, "
                             "quintic, trapezoid), not a spline law's coefficients; set time_law to one of those")
    grid = optimiser_task(task, settings)
    model = get_model(structure_of(robot, grid, redundancy))
    counted = tuple(bool(c) for c in options.counted_mask(model.limits))
    windows, width = coefficient_windows(grid.correction, grid.grid)
    return model, NlpStructure(model.structure, grid.grid, settings.substeps, counted, windows, width, stages,
                               path_rows(robot, counted))


class LoadNLP:
    """The NLP for one robot, task, family and settings: multiple shooting, lifted at the constraint points only.

    q, qdot and qddot at every constraint point are decision variables tied by J_a(q) qdot − [Xdot; 0] = 0 and
    J_a qddot + Jdot_a qdot − [Xddot; 0] = 0; each interval is `substeps` RK4 steps from (q_i, qdot_i) whose stage
    derivatives are solved inside the block (`nlp_blocks.small_solve`: block triangular form and adjugates, cheap
    to differentiate twice, where a symbolic QR was not), and must meet q_{i+1}: the discretisation of
    `Model.step`. With `stages`, every stage derivative is a variable too (the lifted NLP: a KKT system ~3x as
    costly per IPOPT iteration, but iterates that may leave the dynamics: `solve_with_fallback`; docs/design.md).

    The NLP's functions depend on the structure only (`nlp_layout.NlpStructure`); this object holds the numbers:
    the parameter vector `p` (robot, motors, support, waypoints, durations, grid times, start pose, B-spline
    values) and the bounds (boxes, margins).
    """

    def __init__(self, robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: OptimSettings,
                 *, stages: bool = False):
        self.robot, self.redundancy, self.options, self.settings = robot, redundancy, options, settings
        self.given_task, self._lifted = task, None
        self.task = optimiser_task(task, settings)
        self.model, self.structure = model, st = nlp_structure(robot, task, redundancy, options, settings,
                                                               stages=stages)
        self.r, self.k = model.nr, self.task.correction.count
        pv = robot.parameter_vector()
        self.q0 = start_configuration(model, pv, self.task, ranges=range_bounds(model, robot))
        self.det_margin = det_margin(settings, float(model.kinematics(self.q0, pv)[7]))
        self.times = times = self.task.times()
        labels = model.task_labels[model.task_dim:]
        vary = labels if settings.vary is None else settings.vary
        unknown = [v for v in vary if v not in labels]
        if unknown:
            raise ParameterError(f"vary: {unknown} are not redundancy variables of this family ({labels})")
        self.functions = fns = nlp_functions(model, st)
        lay = fns.layout
        limits = list(model.limits.values(robot).values())  # in Model.limit_names' order
        self.p = self._parameters(limits)
        gate_lb, gate_ub = (np.asarray(v).ravel() for v in fns.bounds(pv, *limits, settings.speed_margin))
        npts, n_eq = len(times), lay.g_tau
        self.lbg = np.concatenate([np.zeros(n_eq), -np.inf * np.ones(lay.n_load * npts), np.tile(gate_lb, npts),
                                   self.det_margin * np.ones(npts), -np.inf * np.ones(2 * lay.n_load),
                                   -np.inf * np.ones(lay.n_path)])
        self.ubg = np.concatenate([np.zeros(n_eq), np.tile(lay.load_ub, npts), np.tile(gate_ub, npts),
                                   np.inf * np.ones(npts), np.tile(lay.load_ub, 2),  # the rests at both ends
                                   np.ones(lay.n_path)])  # each whole-path limit's mean within its bound
        self.varied = np.array([label in vary for label in labels])
        box = settings.bound * np.repeat(self.varied[:, None], self.k, axis=1).ravel(order="F")  # c is vec'd
        rest = lay.nvar - self.r * self.k - 1
        self.lbx = np.concatenate([-box, [0.0], -np.inf * np.ones(rest)])
        self.ubx = np.concatenate([box, [np.inf], np.inf * np.ones(rest)])

    @property
    def solver(self) -> ca.Function:
        """IPOPT on this NLP with the settings' iteration and time limits (its `p` is `self.p`)."""
        return self.solver_for()

    def solver_for(self, max_iter: int | None = None) -> ca.Function:
        """`solver` with another iteration limit (None: the settings')."""
        s = self.settings
        return self.functions.solver(s.max_iter if max_iter is None else max_iter, s.max_seconds, s.verbose)

    def solve_with_fallback(self, c0: np.ndarray, load0: float) -> Solve:
        """`solve` with at most `SHOOTING_ITERATIONS` iterations, then, if that did not converge, the lifted NLP
        (every stage derivative a variable: its iterates may leave the dynamics, which moves them off a singular
        straight line the shooting intervals cannot cross, e.g. Case 1 on a 6-point grid) from the same start."""
        run = self.solve(c0, load0, min(self.settings.max_iter, SHOOTING_ITERATIONS))
        if run.converged or self.structure.stages:
            return run
        if self._lifted is None:
            self._lifted = LoadNLP(self.robot, self.given_task, self.redundancy, self.options, self.settings,
                                   stages=True)
        lifted = self._lifted.solve(c0, load0)
        return lifted._replace(seconds=run.seconds + lifted.seconds, iterations=run.iterations + lifted.iterations)

    def _parameters(self, limits: list[np.ndarray]) -> np.ndarray:
        """The NLP's parameter vector (`nlp_layout.PARAM_ORDER`); the B-spline values at the instants the NLP
        evaluates the reference, computed as the evaluator computes them (tau = t/T clipped to [0, 1])."""
        st, lay = self.structure, self.functions.layout
        times = self.times
        points, stages = point_instants(times, st.substeps)
        total = path_duration(self.task.durations)
        tau = np.minimum(np.maximum(np.concatenate([points, stages.ravel()]) / total, 0.0), 1.0)
        n, w, ni = len(times), st.width, stages.shape[1]
        # a padded window's slots past the last coefficient read zeros (`nlp_layout.PAD_WIDTH`)
        s0, s1, s2 = (np.vstack([np.asarray(v), np.zeros((w, tau.size))]) for v in self.functions.basis(tau[None, :]))
        win = [st.windows[min(i, n - 2)] for i in range(n)]
        used = np.zeros(s0.shape, dtype=bool)
        table_pt = np.empty((3 * w, n))
        for i in range(n):
            cols = slice(win[i], win[i] + w)
            table_pt[:, i] = np.concatenate([s0[cols, i], s1[cols, i], s2[cols, i]])
            used[cols, i] = True
        table_int = np.empty((ni * w, n - 1))
        for i in range(n - 1):
            cols, at = slice(st.windows[i], st.windows[i] + w), n + i * ni + np.arange(ni)
            table_int[:, i] = s1[cols][:, at].ravel(order="F")
            used[cols, n + i * ni: n + (i + 1) * ni] = True
        if any(np.any(s[~used] != 0) for s in (s0, s1, s2)):
            raise OptimError("internal: a B-spline is nonzero outside its interval's coefficient window "
                             "(nlp_layout.coefficient_windows)")
        parts = {"p": self.robot.parameter_vector(), "limits": np.concatenate(limits),
                 "path": self._path_parameters(),
                 "waypoints": self.task.waypoint_matrix().ravel(order="F"), "durations": np.array(self.task.durations),
                 "times": times, "q0": self.q0, "basis_point": table_pt.ravel(order="F"),
                 "basis_interval": table_int.ravel(order="F")}
        for name, size in lay.param_sizes.items():
            assert parts[name].size == size, name
        return np.concatenate([np.asarray(parts[name], dtype=float).ravel() for name in PARAM_ORDER])

    def _path_parameters(self) -> np.ndarray:
        """The whole-path limits' parameters (`nlp_layout.PARAM_ORDER`): per limit with rows, per carried column
        1/(T_c·b) (b its bound, T_c = rest before + T + rest after), then the two rests (s); empty where none."""
        out = [np.zeros(0)]
        for path in self.structure.paths:
            lim = path.limit(self.robot)
            before, after = lim.rests
            cycle = before + path_duration(self.task.durations) + after
            out.append(np.concatenate([1.0 / (cycle * lim.nlp_bounds(path.columns)), [before, after]]))
        return np.concatenate(out)

    def start_pose(self, c0: np.ndarray) -> np.ndarray:
        """The start configuration for coefficients c0: the kept one, or with a free start the one that meets the
        shifted start task vector (`Task.start_vector`)."""
        if not self.settings.free_start:
            return self.q0
        task = dataclasses.replace(self.task, coefficients=tuple(map(tuple, np.asarray(c0, dtype=float))))
        return start_configuration(self.model, self.robot.parameter_vector(), task,
                                   ranges=range_bounds(self.model, self.robot))

    def initial_guess(self, c0: np.ndarray, load0: float) -> np.ndarray:
        rest = np.asarray(self.functions.guess(c0, self.start_pose(c0), self.p)).ravel()
        return np.concatenate([c0.ravel(order="F"), [load0], rest])

    def solve(self, c0: np.ndarray, load0: float, max_iter: int | None = None) -> Solve:
        x0 = self.initial_guess(c0, load0)
        solver = self.solver_for(max_iter)
        start = time.perf_counter()
        sol = solver(x0=x0, p=self.p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        seconds = time.perf_counter() - start
        stats = solver.stats()
        x = np.asarray(sol["x"]).ravel()
        g = np.asarray(sol["g"]).ravel()
        violation = float(np.max(np.concatenate([[0.0], self.lbg - g, g - self.ubg, self.lbx - x, x - self.ubx])))
        c = x[: self.r * self.k].reshape((self.r, self.k), order="F")
        return Solve(c, float(x[self.r * self.k]), str(stats["return_status"]), int(stats["iter_count"]), seconds,
                     violation)


CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
"""The IPOPT statuses of a run that found an optimum (the free time law's runs read the same)."""


class Solve(NamedTuple):
    """One IPOPT run: its last iterate (c, load in kg), status, iterations, wall time in s, and the iterate's
    largest constraint violation (scaled units: torques per stall torque, speeds per no-load speed)."""

    c: np.ndarray
    load: float
    status: str
    iterations: int
    seconds: float
    violation: float

    @property
    def converged(self) -> bool:
        return self.status in CONVERGED


def evaluate_with(robot: Robot, task: Task, redundancy: Redundancy, options: Options, coefficients: np.ndarray,
                  name: str = "optimised") -> Result:
    """The ordinary evaluator on a corrected path (`task` carries the correction and the grid)."""
    t = dataclasses.replace(task, coefficients=tuple(map(tuple, np.asarray(coefficients))))
    return evaluate(robot, t, redundancy, options, name=name)


def optimize(robot: Robot, task: Task, redundancy: Redundancy, options: Options | None = None,
             settings: OptimSettings | None = None, *, warm: np.ndarray | None = None,
             progress=None) -> OptimResult:
    """Maximise m_load over the correction of `redundancy`'s straight line; check the optimum independently.

    The first IPOPT run starts from `warm` coefficients if given, else from the straight line (c = 0).

    The optimum is re-evaluated by the ordinary evaluator on the optimiser's grid and on a 10x finer one. If the
    finer grid loses more than `settings.max_drop`, the NLP exploited the space between its constraint points:
    it is solved again, warm-started, with twice as many constraint points per interval (up to `max_between`).
    """
    options = options or Options(counted="arm+wheels")
    settings = settings or OptimSettings()
    check_coefficients(settings.coefficients, task, settings.between, "coefficients")
    current, refinements = settings, []
    spent: list[float] = []
    iterations: list[int] = []
    while True:
        result = _optimize_once(robot, task, redundancy, options, current, warm, progress)
        refinements.append((current.between, result.m_load, result.fine.m_load))
        if result.fine_drop <= settings.max_drop or current.between >= settings.max_between:
            result.refinements = refinements
            result.solve_seconds = spent + result.solve_seconds  # every IPOPT run that led here
            result.iterations = iterations + result.iterations
            if not result.agrees:
                log.warning(disagreement_warning(result))
            return result
        spent, iterations = spent + result.solve_seconds, iterations + result.iterations
        warm = result.coefficients
        current = dataclasses.replace(current, between=2 * current.between + 1)
        if progress:
            progress(f"the 10x grid loses {100 * result.fine_drop:.2f} % (> {100 * settings.max_drop:g} %): solving "
                     f"again with {current.between} constraint points inside every grid interval")


def _optimize_once(robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: OptimSettings,
                   warm: np.ndarray | None, progress) -> OptimResult:
    grid_task = optimiser_task(task, settings)
    zero = np.zeros((task.redundancy_size, grid_task.correction.count))
    fixed = evaluate_with(robot, grid_task, redundancy, options, zero, name="fixed")
    if not settings.free_end:
        _check_fixed_end(robot, grid_task, redundancy, settings, fixed, progress)
    nlp = LoadNLP(robot, task, redundancy, options, settings)
    rng = np.random.default_rng(settings.seed)
    best: tuple[float, np.ndarray, float] | None = None
    seconds, statuses, iters, history = [], [], [], []
    for i in range(settings.starts):
        if i == 0:
            c0 = zero if warm is None else warm
        else:
            c0 = rng.uniform(-0.3, 0.3, zero.shape) * settings.bound * nlp.varied[:, None]
        load0 = fixed.m_load if i == 0 and np.isfinite(fixed.m_load) else 0.0
        if i == 0 and warm is not None:
            # the warm start's own load on this grid: IPOPT's first iterate then meets the load rows (from the
            # straight line's, a refinement took 71 iterations instead of 21, Case 2 K = 8 between = 3)
            own = evaluate_with(robot, grid_task, redundancy, options, c0, name="warm").m_load
            load0 = own if 0 < own < np.inf else load0
        run = nlp.solve_with_fallback(c0, load0)
        seconds.append(run.seconds)
        statuses.append(run.status)
        iters.append(run.iterations)
        evaluated = evaluate_with(robot, grid_task, redundancy, options, run.c, name="optimised") \
            if run.converged else None
        checked = evaluated.m_load if evaluated is not None else 0.0
        history.append((i + 1, checked, run.status))
        if progress:
            progress(f"start {i + 1}/{settings.starts}: {run.status}, {run.iterations} iterations, "
                     f"{run.seconds:.2f} s, {_outcome(run, evaluated)}")
        if evaluated is not None and (best is None or checked > best[0].m_load):
            best = (evaluated, run.c, run.load)
    if best is None and fixed.m_load > 0:
        # no run converged, but the straight line (c = 0) is itself a member of the family: report it
        best = (fixed, zero, fixed.m_load)
        if progress:
            progress(f"no IPOPT run converged ({', '.join(sorted(set(statuses)))}): keeping the straight line")
    if best is None or max(best[0].m_load, fixed.m_load) <= 0:
        raise OptimError(_infeasible_message(fixed, statuses))
    optimised, c, load = best
    if optimised.m_load < fixed.m_load:
        # never worse than the start: the straight line is itself a member of the family (c = 0)
        optimised, c, load = fixed, zero, fixed.m_load
    optimised = dataclasses.replace(optimised, name="optimised")
    fine = evaluate_with(robot, fine_task(grid_task), redundancy, options, c, name="optimised_fine")
    return OptimResult(settings, c, load, fixed, optimised, fine, seconds, statuses, iters, history)


def disagreement_warning(result: OptimResult) -> str:
    """The one line `optimize` warns with when the NLP's optimum and the evaluator's differ beyond AGREEMENT_TOL."""
    return (f"dlcc optimize: warning: K = {result.settings.coefficients}: the NLP's optimum {result.m_load_nlp:.6g} kg "
            f"and the evaluator's {result.optimised.m_load:.6g} kg on the same grid and coefficients differ by "
            f"{result.disagreement:.1e} relative (tolerance {AGREEMENT_TOL:g}): the NLP's model is not the "
            "evaluator's; the evaluator's value is the one quoted")


def _outcome(run: Solve, evaluated: Result | None) -> str:
    """The progress line's verdict on one IPOPT run: the NLP's load beside the ordinary evaluator's, or why the
    evaluator was not asked (an unconverged iterate violates the NLP's own constraints: its load means nothing)."""
    if evaluated is None:
        return (f"not converged: the last iterate (m_load {run.load:.4f} kg) violates the constraints by "
                f"{run.violation:.1e}, not evaluated")
    why = "" if evaluated.m_load > 0 else f": {evaluated.capacity.status}"
    return f"m_load {run.load:.4f} kg (evaluator {evaluated.m_load:.4f} kg{why})"


def check_end_pose(robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: OptimSettings,
                   progress=None) -> None:
    """With a fixed end (`free_end=False`), raise OptimError if no end pose the NLP may reach meets its singularity
    margin: the check every `optimize` makes first, here without building anything (a study makes it before it
    compiles its NLPs, so the answer does not wait for them). It does not depend on K."""
    if settings.free_end:
        return
    grid_task = optimiser_task(task, settings)
    zero = np.zeros((task.redundancy_size, grid_task.correction.count))
    fixed = evaluate_with(robot, grid_task, redundancy, options, zero, name="fixed")
    _check_fixed_end(robot, grid_task, redundancy, settings, fixed, progress)


def _check_fixed_end(robot: Robot, grid_task: Task, redundancy: Redundancy, settings: OptimSettings, fixed: Result,
                     progress) -> None:
    """Raise OptimError before any IPOPT run if no fixed end pose can meet the NLP's singularity margin."""
    model = get_model(structure_of(robot, grid_task, redundancy))
    p = robot.parameter_vector()
    q0 = start_configuration(model, p, grid_task, ranges=range_bounds(model, robot))
    margin = det_margin(settings, float(model.kinematics(q0, p)[7]))
    why = singular_end(model, p, np.asarray(grid_task.waypoints[-1]), fixed.motion.q[-1], margin, progress)
    if why is not None:
        raise OptimError(why)


def _infeasible_message(fixed: Result, statuses: list[str]) -> str:
    why = fixed.capacity.status
    return (f"IPOPT found no resolution in this family that keeps every counted limit ("
            f"{', '.join(sorted(set(statuses)))}); the straight-line resolution is {why}")
