"""The optimiser with stability: fixed vs optimised resolutions with tip-over counted, and what freeing the start
pose gains, for the paper's cases on the assumed footprint (`presets.PAPER_SUPPORT`); a section of reports/optim.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from dlcc_sym.io.presets import PAPER_SUPPORT
from dlcc_sym.pipeline.evaluate import Case, Options, evaluate
from optim.bound import start_bound
from optim.nlp import OptimError, OptimResult, OptimSettings, evaluate_with, fine_task, optimiser_task, optimize

COUNTED = ("arm+wheels", "arm+wheels+tipover")
"""The optimiser's default (wheels counted: otherwise the base pushes the load for free), without and with tip-over."""


@dataclass
class StabilityRow:
    """One optimisation: a case, what is counted, whether the start pose is kept."""

    case: str
    counted: str
    free_start: bool
    fixed_paper_grid: float
    """kg, the straight-line resolution on the paper's grid."""
    result: OptimResult | None
    start_bound: float | None
    """kg, the start bound (only for a kept start pose: with a free start there is none)."""
    error: str = ""

    @property
    def m_load(self) -> float:
        return self.result.m_load if self.result is not None else math.nan


def stability_study(cases: list[Case], coefficients: int, base: OptimSettings, progress=None) -> list[StabilityRow]:
    """Every case on the assumed footprint, optimised with `coefficients` per variable for each of COUNTED, with the
    start pose kept and freed.

    The four problems of a case are nested: a free start contains the kept one (start offset 0), and dropping the
    tip-over limit only enlarges the feasible set. Each NLP is local, so each is warm-started from the best member
    of a smaller problem already solved, and never reported below it: the table's orderings then hold by
    construction, not by luck of the local solver."""
    rows = []
    for case in cases:
        robot = dataclasses.replace(case.robot, support=PAPER_SUPPORT)
        solved: dict[tuple[str, bool], OptimResult] = {}
        for counted, free in ((COUNTED[1], False), (COUNTED[1], True), (COUNTED[0], False), (COUNTED[0], True)):
            options = Options(counted=counted, trial_load=case.options.trial_load,
                              singular_tol=case.options.singular_tol, residual_tol=case.options.residual_tol)
            fixed = evaluate(robot, case.task, case.redundancy, options).m_load
            bound = None if free else start_bound(robot, case.task, case.redundancy, options)[0]
            settings = dataclasses.replace(base, coefficients=coefficients, free_start=free)
            warms = [(_with_start(r.coefficients, free, r.settings.free_start)) for (cnt, fr), r in solved.items()
                     if fr <= free and (cnt == counted or cnt == COUNTED[1])]
            if progress:
                progress(f"{case.name} with {counted}, start {'free' if free else 'kept'}, K = {coefficients}")
            try:
                result = _best_of(robot, case, options, settings, warms, progress)
            except OptimError as exc:
                rows.append(StabilityRow(case.name, counted, free, fixed, None, bound, str(exc)))
                continue
            solved[(counted, free)] = result
            rows.append(StabilityRow(case.name, counted, free, fixed, result, bound))
    return rows


def _with_start(c: np.ndarray, free: bool, has_start: bool) -> np.ndarray:
    """Coefficients of a kept-start member in a free-start family: a zero start offset in front."""
    c = np.asarray(c, dtype=float)
    return np.hstack([np.zeros((c.shape[0], 1)), c]) if free and not has_start else c


def _best_of(robot, case: Case, options: Options, settings: OptimSettings, warms: list[np.ndarray],
             progress) -> OptimResult:
    """The best of: the NLP from the straight line, the NLP warm-started from the best of `warms` (members of this
    family found for smaller problems) and that member itself. IPOPT may fail or end lower from either start, so
    neither alone is trusted; a member is a feasible resolution of this family whatever the solver does."""
    grid = optimiser_task(case.task, settings)
    best_warm, best_value = None, -math.inf
    for w in warms:
        value = evaluate_with(robot, grid, case.redundancy, options, w).m_load
        if value > best_value:
            best_warm, best_value = w, value
    found: list[OptimResult] = []
    error: OptimError | None = None

    def solve(warm: np.ndarray | None) -> None:
        nonlocal error
        try:
            found.append(optimize(robot, case.task, case.redundancy, options, settings, warm=warm,
                                  progress=progress))
        except OptimError as exc:
            error = exc

    solve(None)
    if best_warm is not None and not (found and found[0].m_load >= best_value):
        solve(best_warm)  # from the member too: the straight line's optimum does not beat it
    if best_warm is not None and all(r.m_load < best_value for r in found):
        zero = np.zeros_like(best_warm)
        found.append(OptimResult(settings, best_warm, math.nan,
                                 evaluate_with(robot, grid, case.redundancy, options, zero, name="fixed"),
                                 evaluate_with(robot, grid, case.redundancy, options, best_warm),
                                 evaluate_with(robot, fine_task(grid), case.redundancy, options, best_warm,
                                               name="optimised_fine"),
                                 [], ["the warm member kept (IPOPT ended lower or failed)"], []))
    if not found:
        assert error is not None
        raise error
    return max(found, key=lambda r: r.m_load)


def markdown(rows: list[StabilityRow], coefficients: int) -> list[str]:
    """The section of reports/optim.md."""
    sup = PAPER_SUPPORT
    lines = [
        "## With tip-over, and with a free start pose",
        "",
        "The paper's cases again on an assumed footprint (our assumption, as in `reports/paper.md`: drive wheels",
        f"at (0, ±0.25) m, casters at (0.5, ±0.20) m from G, h_base = {sup.h_base:g} m, h_arm = {sup.h_arm:g} m,",
        f"margin {sup.margin:g} m), the wheels counted as above, without and with the tip-over limit. The NLP takes",
        "the tip-over rows from the same limit objects as the evaluator; every optimum is re-evaluated by the",
        "ordinary evaluator. **Kept start**: the start pose is the straight line's (the start bound caps every such",
        "resolution). **Free start**: the redundancy variables' start values are free too (the end effector's start",
        "is kept and the robot starts at rest; one more coefficient per variable, the start's offset, beside the",
        f"K = {coefficients}), so the start bound no longer applies. Each NLP is local: the table's problems are",
        "nested (free ⊇ kept, without tip-over ⊇ with), so each is also started from the best member of the",
        "smaller ones and never reported below it; the free-start values are local optima, lower bounds of what a",
        "free start can gain.",
        "",
        "| case | counted | start | fixed, paper grid [kg] | optimised [kg] | 10x grid [kg] | start bound [kg] |"
        " binding limit (optimised) | gain of the free start |",
        "|---|---|---|---:|---:|---:|---:|---|---:|",
    ]
    kept = {(r.case, r.counted): r for r in rows if not r.free_start}
    for r in rows:
        if r.result is None:
            lines.append(f"| {r.case} | {r.counted} | {'free' if r.free_start else 'kept'} | {r.fixed_paper_grid:.3f}"
                         f" | - | - | {_kg(r.start_bound)} | {r.error} | - |")
            continue
        lim = r.result.optimised.capacity.limiting
        where = "-" if lim is None else f"{lim.joint_name}, t = {lim.t:.3f} s"
        gain = "-"
        if r.free_start:
            base = kept.get((r.case, r.counted))
            if base is not None and base.result is not None and base.m_load > 0:
                gain = f"{r.m_load / base.m_load:.3f}x"
        lines.append(f"| {r.case} | {r.counted} | {'free' if r.free_start else 'kept'} | {r.fixed_paper_grid:.3f} |"
                     f" {r.m_load:.3f} | {r.result.fine.m_load:.3f} | {_kg(r.start_bound)} | {where} | {gain} |")
    lines.append("")
    return lines


def _kg(value: float | None) -> str:
    if value is None:
        return "-"
    return "inf" if math.isinf(value) else f"{value:.3f}"
