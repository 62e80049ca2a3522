"""The optimiser's study: fixed vs optimised resolutions, the free-base bound, a derivative-free comparison;
reports/optim.md, reports/optim/results.json and figures."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dlcc_sym.errors import DlccError
from dlcc_sym.io.report import result_dict
from dlcc_sym.pipeline.evaluate import Case, Options, Result, counted_parts, evaluate
from optim.bound import bound_settings, free_base_bound, start_bound
from optim.nlp import (
    AGREEMENT_TOL,
    CONVERGED,
    OptimError,
    OptimResult,
    OptimSettings,
    check_end_pose,
    fine_task,
    nlp_structure,
    optimize,
)
from optim.nlp_build import compile_ahead
from optim.search import SearchResult, random_search
from optim.stability import StabilityRow
from optim.stability import markdown as stability_markdown

if TYPE_CHECKING:
    from dlcc_sym.plots.workers import Drawing, FigureJob


@dataclass
class CaseStudy:
    case: Case
    options: Options
    fixed_paper_grid: Result
    families: list[OptimResult] = field(default_factory=list)
    bound: OptimResult | None = None
    search: SearchResult | None = None
    search_k: int = 0
    seconds: float = 0.0
    start_bound: float | None = None
    """kg; inf where t = 0 limits nothing; None if not computed (`bound=False`, `--no-bound`)."""
    start_active: list[str] = field(default_factory=list)
    fixed_fine_grid: Result | None = None
    failed: list[tuple[int, str]] = field(default_factory=list)
    """(K, why) of the family members IPOPT found no optimum for, while another K found one."""

    @property
    def best(self) -> OptimResult:
        return max(self.families, key=lambda r: r.m_load)


def _ratio(load: float, fixed: float) -> str:
    """load / fixed ("1.23x"), or "unbounded" where the fixed load is 0."""
    return f"{load / fixed:.2f}x" if fixed > 0 else "unbounded (the fixed carries 0 kg)"


def _times(load: float, fixed: float, what: str) -> str:
    """`load` as a multiple of `what`'s load `fixed` ("1.23x the fixed resolution"), or, where that carries nothing
    (a joint out of its range, unrealizable), the two side by side ("against 0.000 kg for the fixed resolution")."""
    return f"{load / fixed:.2f}x {what}" if fixed > 0 else f"against {fixed:.3f} kg for {what}"


def study(case: Case, options: Options, ks: list[int], base: OptimSettings, *, bound: bool = True,
          search_evaluations: int = 0, progress=None,
          optimised: Callable[[CaseStudy], object] | None = None) -> CaseStudy:
    """The fixed resolution, the optimised family members (one per K) and, with `bound`, the free-base bound and
    the start bound. `optimised(study)` is called once the family members are in (`CaseStudy.best` known), before
    the bounds: `dlcc optimize` starts drawing the best member's figures there."""
    start = time.perf_counter()
    if ks:  # a singular fixed end fails every K alike: say so before compiling any NLP
        check_end_pose(case.robot, case.task, case.redundancy, options,
                       OptimSettings(**{**asdict(base), "coefficients": ks[0]}), progress)
    ahead = _compile_ahead(case, options, ks, base, bound)  # queued before the fixed evaluation's own compile
    try:
        fixed = evaluate(case.robot, case.task, case.redundancy, options, name=f"{case.name}_fixed")
        s = CaseStudy(case, options, fixed)
        s.fixed_fine_grid = evaluate(case.robot, fine_task(case.task), case.redundancy, options,
                                     name=f"{case.name}_fixed_fine")
        if bound:
            s.start_bound, s.start_active = start_bound(case.robot, case.task, case.redundancy, options)
        first_error: OptimError | None = None
        for k in ks:
            settings = OptimSettings(**{**asdict(base), "coefficients": k})
            if progress:
                progress(f"{case.name}: {case.redundancy.name}, K = {k}")
            try:
                s.families.append(optimize(case.robot, case.task, case.redundancy, options, settings,
                                           progress=progress))
            except OptimError as exc:  # this K found nothing: the study goes on with the others
                first_error = first_error or exc
                s.failed.append((k, str(exc)))
                if progress and (s.families or k != ks[-1]):  # else the command's error says it, once
                    more = "; going on with the other K" if k != ks[-1] else ""
                    progress(f"{case.name}: K = {k} gave no optimum ({exc}){more}")
        if first_error is not None and not s.families:  # no K found one: the first K's reason
            raise first_error
        if optimised is not None:
            optimised(s)
        if bound:
            if progress:
                progress(f"{case.name}: free-base bound (K = {case.task.grid - 1})")
            s.bound = free_base_bound(case.robot, case.task, case.redundancy, options, s.best, progress=progress)
    except BaseException:
        for future in ahead:  # an error ends the command: do not compile what it will not use
            future.cancel()
        raise
    if search_evaluations:
        k = ks[0]
        if progress:
            progress(f"{case.name}: derivative-free search, K = {k}, {search_evaluations} evaluations")
        s.search = random_search(case.robot, case.task, case.redundancy, options,
                                 OptimSettings(**{**asdict(base), "coefficients": k}), evaluations=search_evaluations)
        s.search_k = k
    s.seconds = time.perf_counter() - start
    return s


def _compile_ahead(case: Case, options: Options, ks: list[int], base: OptimSettings, bound: bool) -> list:
    """Start compiling the study's NLPs that are not in the disk cache side by side (`nlp_build.compile_ahead`):
    one per K, and the free-base bound's when its K does not depend on which member is best. Returns the builds'
    futures. Bad settings are reported where they are used, as without this."""
    try:
        settings = [OptimSettings(**{**asdict(base), "coefficients": k}) for k in ks]
        if bound and settings and max(ks) <= case.task.grid - 1:
            settings.append(bound_settings(case.task, settings[-1], max(ks)))
        return compile_ahead([nlp_structure(case.robot, case.task, case.redundancy, options, s) for s in settings])
    except DlccError:
        return []


def _limits(result: Result) -> list[tuple[str, float, float]]:
    """Per counted column (a motor, a support edge, a wheel's friction): (name, smallest allowable load in kg,
    where in s)."""
    cap = result.capacity
    names = list(cap.columns) if cap.columns else result.robot.joint_names()
    rows = []
    for j in np.flatnonzero(cap.counted):
        k = int(np.argmin(cap.allowable[:, j]))
        rows.append((names[j], float(cap.allowable[k, j]), float(result.motion.t[k])))
    return rows


def _drop(coarse: Result, fine: Result) -> float:
    return 1 - fine.m_load / coarse.m_load if coarse.m_load > 0 else 0.0


def _first_reason(result: Result) -> str:
    k, joint, reason = result.capacity.unrealizable[0] if result.capacity.unrealizable else (1, "", "no fit")
    return f"{reason.split(' (')[0]} at t = {result.motion.t[k - 1]:.3f} s"


def _agreement(r: OptimResult) -> str:
    """The table's NLP − evaluator cell: kg, flagged where it exceeds AGREEMENT_TOL."""
    return f"{r.agreement:.1e}" + ("" if r.agrees else f" (**{r.disagreement:.1e} relative: above the tolerance**)")


def _ipopt_line(r: OptimResult) -> str:
    """Every IPOPT run's time and iterations added, and the starts that did not converge (their last iterates
    were not evaluated: the load quoted is the evaluator's on a converged run's coefficients)."""
    failed = [s for s in r.statuses if s not in CONVERGED]
    line = f"{sum(r.solve_seconds):.2f} s, {sum(r.iterations)} iterations"
    if failed:
        line += (f"; {len(failed)} of {len(r.statuses)} starts not converged ({', '.join(sorted(set(failed)))}), "
                 "not evaluated")
    return line


PAPER_SOURCE = "the paper preset"
"""`markdown`'s source for the paper's cases: the report then links paper.md, which `dlcc paper` writes beside it."""


_SUPPORT_ROWS = {"tipover": "the zero-moment point inside every support edge by the margin (tip-over)",
                 "traction": "each drive wheel's ground force within friction (traction)"}
"""What the NLP's rows of each counted support limit ask, as optim.md says it."""


def markdown(studies: list[CaseStudy], base: OptimSettings, source: str = PAPER_SOURCE) -> str:
    paper = source == PAPER_SOURCE
    counted = sorted({s.options.counted for s in studies})
    grids = sorted({s.case.task.grid for s in studies})
    wheels = all("wheels" in counted_parts(c) for c in counted)
    parts = {p for c in counted for p in counted_parts(c)}
    lines = [
        "# Optimising the redundancy resolution",
        "",
        f"Generated by `dlcc optimize` on {source}; every number below was computed by that run"
        + (" (assumptions of the paper preset: [paper.md](paper.md))." if paper else "."),
        "The extra task variables X_z(t) follow their family's straight line plus",
        "a smooth correction: K cubic B-spline coefficients per variable, zero value and rate at the start (the start",
        "configuration is kept), zero rate at the end,"
        f" {'free' if base.free_end else 'fixed'} end value, coefficients within ±{base.bound:g} (m or rad).",
        f"**Counted: {', '.join(counted)}**"
        + (" — the wheel motors are counted: without them the optimiser could push the load with the base for free."
           if wheels else " — the wheel motors are not counted, so the base's effort is free: read these numbers"
           " with care."),
        "",
        "The NLP (epigraph form, IPOPT through `nlpsol`, exact CasADi derivatives) constrains every counted limit,",
        "with the load and without it (so every load up to m fits): each counted joint's torque to its motor band"
        + "".join(f", {_SUPPORT_ROWS[p]}" for p in _SUPPORT_ROWS if p in parts)
        + (", each counted motor's RMS over the cycle to its continuous torque (the trapezoid on the constraint points,"
           " one row summed over them)" if _continuous(studies) else "") + ", every speed to",
        f"{1 - base.speed_margin:g}·w_nl, and the Hadamard ratio of J_a to ≥ {base.det_margin:g} (or half the start's"
        " if that is lower), at the points of the optimiser's grid: the task's grid"
        f" ({', '.join(map(str, grids))} points) spread over [0, T] with the end point t = T included and"
        f" {base.between} constraint point(s) inside every interval (more where the 10x check asks for it).",
        "Each optimum is re-evaluated by the ordinary evaluator (its two-step scheme, 300 steps per path segment at"
        " least) on the optimiser's grid and on"
        " its 10x grid. The **10x grid** of a grid (`optim.nlp.fine_task`) spans the same times with ten times as"
        " many intervals and holds every point of the grid: for the fixed rows that of the task's grid, for the"
        " optimised rows that of the optimiser's grid (constraint points included).",
        "",
        "The **start bound** is rigorous: at t = 0 every resolution that keeps the start pose has the robot at rest",
        "with the path's end-effector acceleration; only the redundancy variables' acceleration is free, the torques",
        "are affine in it, and the largest load any such resolution can carry at t = 0 is a small linear programme",
        "(`optim.bound.start_bound`). The **free-base** row is the finest family (one coefficient per grid interval),",
        "warm-started from the best one: a local optimum, not a proof.",
        "",
    ]
    for s in studies:
        c = s.case
        fixed_opt = s.families[0].fixed
        lines += [
            f"## {c.name}: {c.redundancy.name}",
            "",
            "| resolution | m_load [kg] | on its 10x grid [kg] | drop | NLP − evaluator [kg] | IPOPT |",
            "|---|---:|---:|---:|---:|---|",
            f"| fixed (straight line), the task's grid | {s.fixed_paper_grid.m_load:.3f} |"
            f" {s.fixed_fine_grid.m_load:.3f} | {100 * _drop(s.fixed_paper_grid, s.fixed_fine_grid):.2f} % | | |",
            f"| fixed (straight line), optimiser grid incl. t = T | {fixed_opt.m_load:.3f}"
            + ("" if fixed_opt.m_load > 0 else f" ({_first_reason(fixed_opt)})") + " | | | | |",
        ]
        for r in s.families:
            lines.append(f"| optimised, K = {r.settings.coefficients} (between = {r.settings.between}) |"
                         f" {r.m_load:.3f} | {r.fine.m_load:.3f} | {100 * r.fine_drop:.2f} % | {_agreement(r)} |"
                         f" {_ipopt_line(r)} |")
        for k, why in s.failed:
            lines.append(f"| optimised, K = {k} | no optimum: {why} | | | | |")
        if s.bound is not None:
            b = s.bound
            lines.append(f"| **free base** (finest family), K = {b.settings.coefficients}"
                         f" (between = {b.settings.between}) |"
                         f" {b.m_load:.3f} | {b.fine.m_load:.3f} | {100 * b.fine_drop:.2f} % | {_agreement(b)} |"
                         f" {_ipopt_line(b)} |")
        lines.append(f"| **start bound** (t = 0, any resolution keeping the start pose) | {_kg(s.start_bound)} |"
                     " | | | |")
        best = s.best
        lines += ["", f"Best family member: K = {best.settings.coefficients}, {best.m_load:.3f} kg"
                      f" ({_times(best.m_load, s.fixed_paper_grid.m_load, 'the fixed resolution')} on the task's grid,"
                      f" {_times(best.m_load, s.fixed_fine_grid.m_load, 'the fixed one')} on the task's 10x"
                      f" grid). {_start_bound_sentence(s)}"]
        if s.bound is not None and s.bound.m_load > 0:
            gap = 1 - best.m_load / s.bound.m_load
            lines.append(f"It is within {100 * gap:.2f} % of the free-base bound {s.bound.m_load:.3f} kg"
                         f" (target 5 %: {'met' if gap <= 0.05 else 'NOT met'}).")
        if s.search is not None:
            same = next((r for r in s.families if r.settings.coefficients == s.search_k), None)
            ipopt = ("no optimum at this K" if same is None else
                     f"{same.m_load:.3f} kg in {_ipopt_line(same)}")  # that K may have failed (s.failed)
            lines.append(f"Derivative-free (1+λ) search over the same K = {s.search_k} coefficients:"
                         f" {s.search.m_load:.3f} kg after {s.search.evaluations} evaluations in"
                         f" {s.search.seconds:.1f} s, against IPOPT's {ipopt}.")
        ref = s.bound if s.bound is not None else best
        which = ("the free-base optimum" if s.bound is not None else
                 f"the best family member (K = {ref.settings.coefficients})")
        lines += ["", f"Where {which} is limited (smallest allowable load per counted limit on its 10x grid):", "",
                  "| limit | smallest allowable load [kg] | at t [s] |", "|---|---:|---:|"]
        for name, kg, t in _limits(ref.fine):
            lines.append(f"| {name} | {kg:.3f} | {t:.3f} |")
        cont = ref.fine.capacity.path("continuous_torque")
        for j in [] if cont is None else map(int, cont.counted.nonzero()[0]):  # a whole-path limit: no time
            lines.append(f"| {ref.fine.capacity.columns[j]} RMS (continuous torque) | {cont.hi[j]:.3f} | whole path |")
        lines += ["", f"![before/after](optim/{c.name}_compare.png)",
                  f"![optimised motion](optim/{c.name}_optimised_motion.png)",
                  f"![optimised torques](optim/{c.name}_optimised_torques.png)", ""]
    lines += _targets(studies, paper)
    return "\n".join(lines) + "\n"


def _continuous(studies: list[CaseStudy]) -> bool:
    """Some case counts a continuous torque (the NLP's RMS rows)."""
    found = (s.best.optimised.capacity.path("continuous_torque") for s in studies)
    return any(cont is not None and cont.counted.any() for cont in found)


def _kg(bound: float | None) -> str:
    """A start bound for the tables: kg, "inf" where t = 0 limits nothing, "-" where it was not computed."""
    if bound is None:
        return "-"
    return f"{bound:.3f}" if math.isfinite(bound) else "inf"


def _start_bound_sentence(s: CaseStudy) -> str:
    if s.start_bound is None:
        return "The start bound was not computed (--no-bound)."
    if not math.isfinite(s.start_bound):
        return ("The start bound is inf: no counted motor limits the load at t = 0 (the path starts without"
                " acceleration), so it bounds nothing.")
    reached = s.best.m_load >= s.start_bound * (1 - 1e-6)
    cont = s.best.optimised.capacity.path("continuous_torque")
    whole = ("" if cont is None or not cont.counted.any() else
             " It leaves out the continuous torque (the RMS over the cycle, a whole-path limit t = 0 alone cannot "
             "see): a limit left out can only raise it, so it stays a bound.")
    return (f"The start bound is {s.start_bound:.3f} kg with {', '.join(s.start_active) or 'no motor'} at the limit"
            + (": the optimum reaches it, so no resolution that keeps the start pose carries more." if reached else
               "; the optimum is limited later in the motion.") + whole)


def _targets(studies: list[CaseStudy], paper: bool = True) -> list[str]:
    better_fixed = max(s.fixed_paper_grid.m_load for s in studies)
    best = max(studies, key=lambda s: s.best.m_load)
    lines = ["## Targets", ""]
    lines.append(f"- Better fixed case: {better_fixed:.3f} kg; 2x would be {2 * better_fixed:.3f} kg. Best optimised:"
                 f" {best.best.m_load:.3f} kg ({best.case.name}, {_ratio(best.best.m_load, better_fixed)}).")
    fine_fixed = max(s.fixed_fine_grid.m_load for s in studies)
    lines.append("- The fixed values depend on the grid where a path ends near a singular pose"
                 + (" (Case 1's arm is straight at t = T)" if paper else "")
                 + f": on the 10x grid the better fixed case carries {fine_fixed:.3f} kg, against"
                 f" which the best optimum is {_ratio(best.best.m_load, fine_fixed)}.")
    top = max(studies, key=lambda s: s.best.m_load)
    if top.start_bound is None:
        lines.append("- The start bound was not computed (--no-bound).")
    elif top.start_bound < 2 * better_fixed:
        reached = top.best.m_load >= top.start_bound * (1 - 1e-6)
        lines.append(f"- 2x the task-grid value is out of reach for any resolution that keeps the start pose:"
                     f" {top.case.name}'s start bound is {top.start_bound:.3f} kg"
                     f" ({', '.join(top.start_active)} at their limits at t = 0), and its optimum"
                     f" {top.best.m_load:.3f} kg {'reaches it' if reached else 'is below it'}.")
    else:
        lines.append(f"- The start bound {_kg(top.start_bound)} kg does not rule out 2x.")
    worst_drop = max(r.fine_drop for s in studies for r in s.families)
    members = [r for s in studies for r in [*s.families, *([s.bound] if s.bound is not None else [])]]
    worst_agree = max(r.disagreement for r in members)
    missed = [f"{s.case.name} K = {r.settings.coefficients}" for s in studies
              for r in [*s.families, *([s.bound] if s.bound is not None else [])] if not r.agrees]
    slow = max(sum(r.solve_seconds) for s in studies for r in s.families)
    lines += [f"- Largest 10x-grid drop of an accepted optimum: {100 * worst_drop:.2f} % (target 1 %).",
              f"- Largest NLP vs evaluator disagreement on the optimiser's grid: {worst_agree:.1e} relative"
              f" (target {AGREEMENT_TOL:g}: " + ("met)." if not missed else
                                                 f"**NOT met** at {', '.join(missed)}: the NLP's model is not the "
                                                 "evaluator's there; the evaluator's value is quoted)."),
              f"- Slowest optimum: {slow:.2f} s in IPOPT, all its runs (refinements) added (target 1 s per run).", ""]
    return lines


COMPARE_CUT = 4.0
"""The comparison figure's allowable-load axis ends at this multiple of the largest m_load it shows."""


def compare_figure(s: CaseStudy):  # noqa: ANN201 (a matplotlib Figure; matplotlib is imported lazily)
    """The straight line against the best family member (the table's "optimised"), and the free-base bound if
    computed: base paths with arm snapshots, and the allowable load along the trajectory, each on its optimiser grid
    (the straight line on the best member's). The legend gives each load with its grid's size, and the straight
    line's load on the task's grid where it differs (Case 1's optimiser grid holds the singular t = T: 0 kg there,
    62.097 kg in the table)."""
    from dlcc_sym.plots.style import new_figure

    best = s.best
    curves = [(best.fixed, "--", "#7f7f7f", "straight line"),
              (best.optimised, "-", "#1f77b4", f"optimised, K = {best.settings.coefficients}")]
    if s.bound is not None:
        curves.append((s.bound.optimised, ":", "#2ca02c", f"free base, K = {s.bound.settings.coefficients}"))
    cut = COMPARE_CUT * max(max(res.m_load for res, *_ in curves), 1.0)
    fig = new_figure(12, 5)
    ax1, ax2 = fig.subplots(1, 2)
    for res, style, _, label in curves[:2]:
        pos = res.positions
        ax1.plot(pos.mount[:, 0], pos.mount[:, 1], style, color="#1f77b4", label=f"F, {label}")
        ax1.plot(pos.centre[:, 0], pos.centre[:, 1], style, color="#8c564b", label=f"G, {label}")
        for k in np.linspace(0, len(res.motion.t) - 1, 5).astype(int):
            j = pos.joints[k]
            ax1.plot(j[:, 0], j[:, 1], style, color="#7f7f7f", lw=1.5, alpha=0.8)
    ax1.plot(pos.joints[:, -1, 0], pos.joints[:, -1, 1], "k-", lw=2, label="end effector")
    task_grid = s.fixed_paper_grid.m_load
    for res, style, color, label in curves:
        # above the cut (or unbounded) the curve is drawn just past the top edge, so it visibly leaves the axis
        other = (f"; {task_grid:.3f} kg on the task's {len(s.fixed_paper_grid.motion.t)}" if res is best.fixed
                 and not math.isclose(res.m_load, task_grid, rel_tol=1e-9) else "")
        ax2.plot(res.motion.t, np.minimum(res.capacity.allowable_min, 1.05 * cut), style, color=color,
                 label=f"{label}: m_load {res.m_load:.3f} kg on {len(res.motion.t)} points{other}")
        ax2.axhline(res.m_load, ls=":", lw=0.8, color=color)
    ax2.set_ylim(0, cut)
    ax1.set_aspect("equal")
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("y [m]")
    ax1.legend(fontsize=8)
    ax1.set_title("base path and arm snapshots: straight line vs optimised")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("allowable load, min over the counted limits [kg]")
    ax2.set_title("allowable load along the trajectory")
    ax2.text(0.5, 0.98, f"axis cut at {cut:.4g} kg = {COMPARE_CUT:g}x the largest m_load:\ncurves that leave the top"
             " allow more there", transform=ax2.transAxes, ha="center", va="top", fontsize=8,
             bbox={"fc": "white", "ec": "0.7", "alpha": 0.9})
    ax2.legend(fontsize=8, title_fontsize=8, title="each on its optimiser grid, t = 0 .. T (T included)")
    fig.suptitle(f"{s.case.name}: {s.case.redundancy.name}, straight line vs optimised"
                 f" ({s.options.counted} counted)")
    return fig


def optimised_jobs(s: CaseStudy, out: Path) -> list[FigureJob]:
    """The figures of a study's optimised resolution: the table's "optimised", the best family member (not the
    free-base bound), in `out`/optim."""
    from dlcc_sym.plots.figures import case_jobs

    res = dataclasses.replace(s.best.optimised, name=f"{s.case.name}_optimised")
    return case_jobs(res, out / "optim")


def compare_job(s: CaseStudy, out: Path) -> FigureJob:
    """The straight line against the optimised resolution and the bounds (needs the finished study)."""
    from dlcc_sym.plots.workers import FigureJob

    for res in (s.best.fixed, s.best.optimised):  # computed here, not in a worker (`workers._Pool`)
        res.positions  # noqa: B018
    return FigureJob(compare_figure, (s,), out / "optim" / f"{s.case.name}_compare.png")


def figure_jobs(s: CaseStudy, out: Path) -> list[FigureJob]:
    return [*optimised_jobs(s, out), compare_job(s, out)]


def write(studies: list[CaseStudy], base: OptimSettings, out: Path, *, plots: bool = True,
          source: str = "the paper preset", stability: list[StabilityRow] | None = None,
          stability_k: int = 0, drawings: Sequence[Drawing] | None = None) -> list[Path]:
    """results.json, the figures and optim.md. `drawings`: the figures already being drawn (`figure_jobs` through
    `workers.draw_later`), waited for here; otherwise, with `plots`, every study's figures are drawn here."""
    folder = out / "optim"
    folder.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"settings": asdict(base), "cases": []}
    for s in studies:
        entry: dict[str, Any] = {
            "name": s.case.name,
            "family": s.case.redundancy.name,
            "fixed_paper_grid": result_dict(s.fixed_paper_grid),
            "fixed_fine_grid_m_load_kg": s.fixed_fine_grid.m_load if s.fixed_fine_grid else None,
            "start_bound_kg": (None if s.start_bound is None else s.start_bound if math.isfinite(s.start_bound)
                               else "inf"),
            "start_bound_active": s.start_active,
            "start_bound_note": ("not computed (--no-bound)" if s.start_bound is None else
                                 None if math.isfinite(s.start_bound) else "no counted motor limits the load at t = 0"),
            "optimised": [_optim_dict(r) for r in s.families],
            "failed": [{"coefficients_per_variable": k, "error": why} for k, why in s.failed],
            "free_base_bound": None if s.bound is None else _optim_dict(s.bound),
            "search": None if s.search is None else {"coefficients_per_variable": s.search_k,
                                                     "m_load_kg": s.search.m_load,
                                                     "evaluations": s.search.evaluations,
                                                     "seconds": s.search.seconds,
                                                     "coefficients": s.search.coefficients.tolist()},
        }
        doc["cases"].append(entry)
    if stability:
        doc["stability"] = [{"case": r.case, "counted": r.counted, "free_start": r.free_start,
                             "fixed_paper_grid_kg": r.fixed_paper_grid, "start_bound_kg": r.start_bound,
                             "error": r.error or None, "optimised": None if r.result is None else _optim_dict(r.result)}
                            for r in stability]
    (folder / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
    written = [folder / "results.json"]
    if drawings is not None:  # started by the caller while it computed
        for drawing in drawings:
            written += drawing.wait()
    elif plots:  # every case's figures at once, in worker processes where there are cores
        from dlcc_sym.plots.workers import draw

        written += draw([job for s in studies for job in figure_jobs(s, out)])
    md = out / "optim.md"
    text = markdown(studies, base, source)
    if stability:
        text = text.rstrip("\n") + "\n\n" + "\n".join(stability_markdown(stability, stability_k))
    md.write_text(text)
    written.append(md)
    return written


def _optim_dict(r: OptimResult) -> dict[str, Any]:
    d = result_dict(r.optimised)
    d.update({
        "coefficients_per_variable": r.settings.coefficients,
        "coefficients": r.coefficients.tolist(),
        "between": r.settings.between,
        "m_load_nlp_kg": r.m_load_nlp,
        "m_load_fine_grid_kg": r.fine.m_load,
        "fine_grid_drop": r.fine_drop,
        "ipopt_seconds": r.solve_seconds,
        "ipopt_iterations": r.iterations,
        "ipopt_status": r.statuses,
        "refinements": [{"between": b, "m_load_kg": m, "fine_grid_kg": f} for b, m, f in r.refinements],
    })
    return d


def table(studies: list[CaseStudy]) -> str:
    w = max([8] + [len(s.case.name) for s in studies])
    f = max([22] + [len(s.case.redundancy.name) for s in studies])
    head = (f"{'case':<{w}} {'family':<{f}} {'fixed [kg]':>11} {'optimised [kg]':>15} {'K':>3} {'free base':>11}"
            f" {'start bound':>12}")
    rows = [head, "-" * len(head)]
    for s in studies:
        best = s.best
        bound = f"{s.bound.m_load:>11.3f}" if s.bound is not None else f"{'-':>11}"
        rows.append(f"{s.case.name:<{w}} {s.case.redundancy.name:<{f}} {s.fixed_paper_grid.m_load:>11.3f}"
                    f" {best.m_load:>15.3f} {best.settings.coefficients:>3} {bound} {_kg(s.start_bound):>12}")
    return "\n".join(rows)


__all__ = ["CaseStudy", "compare_figure", "study", "table", "write"]
