"""The free time law's two problems and their checks: the largest load at a given duration (`max_load`) and the
shortest duration for a given load (`min_time`), each re-evaluated by the ordinary evaluator with the optimised
law given as the task's spline time law, on the optimiser's grid and on its 10x grid (`optim.nlp.fine_task`).

Where the 10x grid loses more than `LawSettings.max_drop` (0.1 %) of the NLP's load, the NLP exploited the space
between its constraint points: it is solved again, warm-started, with 2·between + 1 points per interval (up to
`max_between`). The shortest duration quoted is the one at which the 10x grid carries the load (`verified`): the
NLP's, or, if the 10x grid falls short there, the smallest time-scaled duration of the same law that carries it;
for the shortest duration the loss is that duration's excess over the NLP's (`LawResult.loss`), since the
duration is the answer (a time-optimal law rides its limits along whole arcs, so between constraint points the
10x grid finds them exceeded by a little: the paper arm on a still base with 7 points per interval, 0.15 % of the
load at the NLP's T, 0.02 % of T).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable

import numpy as np

from dlcc_sym.model.redundancy import Redundancy
from dlcc_sym.model.robot import Robot
from dlcc_sym.model.task import MAX_DURATION, MIN_DURATION, Task
from dlcc_sym.pipeline.evaluate import Options, Result, evaluate
from optim.law_nlp import LawNLP, LawResult, LawRun, LawSettings, law_task, start_law
from optim.nlp import OptimError, fine_task

BISECT_TOL = 1e-4
"""Relative tolerance of the duration bisections (the fixed law's shortest duration, the verified one)."""

Progress = Callable[[str], None] | None


def _checked(robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: LawSettings,
             law: np.ndarray, duration: float, c: np.ndarray | None, open_end: bool = False) -> tuple[Result, Result]:
    """The evaluator on the optimiser's grid and on its 10x grid, with this law, duration and correction."""
    grid_task = law_task(task, settings, law, duration, c, open_end=open_end)
    return (evaluate(robot, grid_task, redundancy, options, name="optimised"),
            evaluate(robot, fine_task(grid_task), redundancy, options, name="optimised_fine"))


def shortest(carries: Callable[[float], float], load: float, start: float) -> float:
    """The smallest duration T (within BISECT_TOL relative) with carries(T) >= load, m_load growing with T (a
    slower path of the same shape needs less torque and speed): bracketing by halving or doubling from `start`,
    then bisection; the value returned carries the load."""
    hi = start
    while carries(hi) < load:
        hi *= 2
        if hi > MAX_DURATION:
            raise OptimError(f"the robot carries less than {load:g} kg along this path however slowly it goes "
                             f"({carries(MAX_DURATION):.6g} kg at {MAX_DURATION:g} s)")
    lo = hi / 2
    while lo > MIN_DURATION and carries(lo) >= load:
        hi, lo = lo, lo / 2
    while hi - lo > BISECT_TOL * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if carries(mid) >= load else (mid, hi)
    return hi


def max_load(robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: LawSettings,
             duration: float | None = None, *, warm: LawResult | None = None, progress: Progress = None
             ) -> LawResult:
    """The largest load at `duration` (default: the task's) over the free law and, with `settings.coefficients`,
    the redundancy correction; the first iterate is `warm`'s law and correction, or the configured law as a
    spline (`start_law`) with the straight-line resolution."""
    big_t = task.duration if duration is None else float(duration)
    law0 = warm.law if warm is not None else start_law(task, settings.law_coefficients)
    c0 = _warm_correction(task, settings, warm)
    return _refined(robot, task, redundancy, options, settings, law0, c0, progress,
                    lambda nlp, law, c, load0: nlp.solve(law, c, big_t, load0, duration=big_t), None, big_t)


def min_time(robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: LawSettings,
             load: float, *, warm: LawResult | None = None, progress: Progress = None) -> LawResult:
    """The shortest duration at which the robot carries `load` kg, T a variable of the NLP; the first iterate is
    `warm`'s law and correction at its duration, or the configured law (as a spline) at its own shortest duration
    for the load (a bisection on the evaluator, the law's shape kept)."""
    if not (math.isfinite(load) and load >= 0):
        raise OptimError(f"the load must be a finite number of kg >= 0, got {load}")
    open_end = LawNLP(robot, task, redundancy, options, settings).open_end  # its refusals before the bisection
    law0 = warm.law if warm is not None else start_law(task, settings.law_coefficients)
    c0 = _warm_correction(task, settings, warm)
    if warm is not None and warm.m_load >= load:
        t0 = warm.duration
    else:
        def carries(t: float) -> float:  # law0 and c0 as they are when called
            return evaluate(robot, law_task(task, settings, law0, t, c0, open_end=open_end),
                            redundancy, options).m_load

        try:
            t0 = shortest(carries, load, task.duration)
        except OptimError:
            if settings.correction is None:
                raise
            # the straight line carries nothing at any speed (on Case 1 it ends singular at t = T): start from
            # the largest load's optimum at the configured duration, whose correction leaves the singularity
            if progress:
                progress(f"start: the straight line carries less than {load:g} kg at any speed; from the largest "
                         f"load at {task.duration:g} s")
            warm = max_load(robot, task, redundancy, options, dataclasses.replace(settings, max_drop=math.inf),
                            progress=progress)  # a first iterate: one run, no refinement
            law0, c0 = warm.law, warm.coefficients
            t0 = shortest(carries, load, warm.duration)
    if progress:
        progress(f"start: the {'warm' if warm is not None else task.time_law} law carries {load:g} kg from "
                 f"{t0:.4f} s")
    return _refined(robot, task, redundancy, options, settings, law0, c0, progress,
                    lambda nlp, law, c, _: nlp.solve(law, c, t0, load, load=load), load, t0)


def _warm_correction(task: Task, settings: LawSettings, warm: LawResult | None) -> np.ndarray | None:
    corr = settings.correction
    if corr is None:
        return None
    if warm is not None and warm.coefficients is not None and warm.coefficients.shape[1] == corr.count:
        return warm.coefficients
    return np.zeros((task.redundancy_size, corr.count))


def _refined(robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: LawSettings,
             law0: np.ndarray, c0: np.ndarray | None, progress: Progress,
             run_nlp: Callable[[LawNLP, np.ndarray, np.ndarray | None, float], LawRun], target: float | None,
             duration0: float) -> LawResult:
    """Solve, check on the optimiser's grid and its 10x grid, and solve again with more constraint points while
    the 10x grid loses more than max_drop."""
    current, runs, refinements = settings, [], []
    best: LawResult | None = None
    while True:
        nlp = LawNLP(robot, task, redundancy, options, current)
        start, _ = _checked(robot, task, redundancy, options, current, law0, duration0, c0, nlp.open_end) \
            if target is None else (None, None)
        load0 = start.m_load if start is not None and 0 < start.m_load < math.inf else 0.0
        run = run_nlp(nlp, law0, c0, load0)
        runs.append(run)
        if progress:
            progress(f"between = {current.between}: {run.status}, {run.iterations} iterations, {run.seconds:.1f} s "
                     f"({'compiled' if run.compiled else 'virtual machine'}), "
                     f"T = {run.duration:.4f} s, m = {run.load:.4f} kg")
        if not run.converged:
            if best is not None:
                break
            raise OptimError(f"IPOPT found no free law ({run.status}; the last iterate violates the constraints by "
                             f"{run.violation:.1e})")
        optimised, fine = _checked(robot, task, redundancy, options, current, run.law, run.duration, run.coefficients,
                                   nlp.open_end)
        result = LawResult(current, nlp.ends, run.law, run.duration, run.load, run.coefficients, optimised, fine,
                           target, open_end=nlp.open_end)
        refinements.append((current.between, optimised.m_load, fine.m_load))
        if progress:
            progress(f"evaluator: {optimised.m_load:.4f} kg on the optimiser's grid, {fine.m_load:.4f} kg on its "
                     f"10x grid ({100 * result.fine_drop:.3f} % below the NLP's)")
        if target is None and start is not None and optimised.m_load < start.m_load:
            # never worse than the start: the start law is itself a member of the family
            optimised, fine = _checked(robot, task, redundancy, options, current, law0, duration0, c0, nlp.open_end)
            result = LawResult(current, nlp.ends, law0, duration0, start.m_load, c0, optimised, fine, target,
                               open_end=nlp.open_end)
        if target is not None:
            result.quoted = verified(robot, task, redundancy, options, result)
            if progress:
                progress(f"the 10x grid carries {target:g} kg from {result.quoted:.5f} s "
                         f"({100 * result.loss:.3f} % above the NLP's {result.duration:.5f} s)")
        best = result
        if result.loss <= settings.max_drop or current.between >= settings.max_between:
            break
        law0, c0, duration0 = run.law, run.coefficients, run.duration
        current = dataclasses.replace(current, between=2 * current.between + 1)
        if progress:
            progress(f"the 10x grid loses {100 * result.loss:.3f} % (> {100 * settings.max_drop:g} %): solving "
                     f"again with {current.between} constraint points inside every grid interval")
    best.runs, best.refinements = runs, refinements
    return best


def verified(robot: Robot, task: Task, redundancy: Redundancy, options: Options, result: LawResult) -> float:
    """The shortest duration of `result`'s law (time-scaled, its shape and correction kept) at which the 10x grid
    of the optimiser's grid carries the target load: the NLP's duration if it does (within BISECT_TOL)."""
    assert result.target is not None
    if result.fine.m_load >= result.target:
        return result.duration

    def carries(t: float) -> bool:
        grid = law_task(task, result.settings, result.law, t, result.coefficients, open_end=result.open_end)
        return evaluate(robot, fine_task(grid), redundancy, options).m_load >= result.target

    # the 10x grid falls short by little: bracket upwards from the NLP's T by growing steps, then bisect
    lo, step = result.duration, 1e-3 * result.duration
    hi = lo + step
    while not carries(hi):
        lo, step = hi, 2 * step
        hi = lo + step
        if hi > MAX_DURATION:
            raise OptimError(f"the optimised law carries less than {result.target:g} kg on the 10x grid however "
                             "slowly it goes")
    while hi - lo > BISECT_TOL * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if carries(mid) else (mid, hi)
    return hi


def scaled(task: Task, duration: float) -> Task:
    """`task` with its segment durations scaled to a total of `duration` (as `dlcc fastest` varies it)."""
    k = duration / task.duration
    return dataclasses.replace(task, durations=tuple(d * k for d in task.durations))


def law_toml(r: LawResult) -> str:
    """The optimised law as [trajectory] lines for a config (`time_law = "spline"`); with a correction, its
    coefficients too (a results.json's task records them; a config has no key for them)."""
    lines = [f"# the free law carrying {r.m_load:.6g} kg in {r.duration:.6g} s (checked on the optimiser's 10x grid)",
             "[trajectory]", f"duration = {r.duration!r}", 'time_law = "spline"',
             "law = [" + ", ".join(repr(float(v)) for v in r.law) + "]"]
    if r.coefficients is not None:
        c = np.asarray(r.coefficients)
        lines.append(f"# with the redundancy correction (K = {c.shape[1]}): {json.dumps(c.tolist())}")
    return "\n".join(lines) + "\n"
