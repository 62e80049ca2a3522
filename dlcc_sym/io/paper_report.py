"""reports/paper.md: our numbers beside the paper's, the assumptions, and why the two differ."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..model.robot import Link, Motor
from ..pipeline.evaluate import Result, evaluate
from ..pipeline.grid_check import GridCheck
from ..pipeline.guaranteed import Guaranteed
from .presets import PAPER_LIMITING_POINT, PAPER_SUPPORT, PAPER_VALUES, paper_cases


def _line_offset(result: Result, point: tuple[float, float]) -> float:
    """m, distance of a point from the commanded straight end-effector line."""
    a = np.array(result.task.waypoints[0][:2])
    b = np.array(result.task.waypoints[-1][:2])
    p = np.array(point)
    d = (b - a) / np.linalg.norm(b - a)
    r = p - a
    return float(abs(r[0] * d[1] - r[1] * d[0]))


def _sensitivity() -> list[tuple[str, float, float]]:
    """m_load of both cases when one unprinted assumption changes (not a fit: a measure of what the gaps mean)."""
    rows = []
    base = paper_cases()

    def run(label, change):
        values = []
        for case in base:
            robot, task, options = change(case.robot, case.task, case.options)
            values.append(evaluate(robot, task, case.redundancy, options).m_load)
        rows.append((label, *values))

    run("preset (as above)", lambda r, t, o: (r, t, o))
    for mass in (2.5, 10.0):
        run(f"links of {mass:g} kg each",
            lambda r, t, o, m=mass: (dataclasses.replace(r, links=(Link.uniform(0.5, m), Link.uniform(0.5, m))), t, o))
    for law in ("quintic", "trapezoid"):
        run(f"{law} time law", lambda r, t, o, law=law: (r, dataclasses.replace(t, time_law=law), o))
    run("k1 = 136.22 N·m (other reading)", lambda r, t, o: (
        dataclasses.replace(r, arm_motors=(Motor(136.22, 3.5),) * 2), t, o))
    run("grid of 400 points (10x)", lambda r, t, o: (r, dataclasses.replace(t, grid=400), o))
    run("grid includes t = T (41 points)", lambda r, t, o: (r, dataclasses.replace(t, grid=41, include_end=True), o))
    run("wheel motors counted too", lambda r, t, o: (r, t, dataclasses.replace(o, counted="arm+wheels")))
    return rows


def _tipover_section(results: list[Result], tipover: list[Result]) -> list[str]:
    """The cases again with tip-over counted on the assumed footprint (our assumption; the paper ignores it)."""
    if not tipover:
        return []
    sup = PAPER_SUPPORT
    by_name = {r.name: r for r in results}
    lines = [
        "",
        "## With tip-over (our assumption, not the paper's)",
        "",
        "The paper counts only the motors. A load the robot cannot carry without falling over is not an allowable",
        "load, so `dlcc paper` evaluates both cases again with the zero-moment point (ZMP) required to stay inside the",
        "base's support polygon. Assumed footprint (base frame: origin G, x forward, y left): "
        + ", ".join(f"({x:g}, {y:g})" for x, y in sup.points) + " m (the drive wheels and two casters);",
        f"G at h_base = {sup.h_base:g} m, the arm's plane (links, end effector, load) at h_arm = {sup.h_arm:g} m,",
        f"margin {sup.margin:g} m, g = {sup.g:g} m/s², no traction limit. The model: docs/design.md, 'Tip-over and",
        "traction'.",
        "",
        "| case | m_load, motors only [kg] | m_load with tip-over [kg] | binding limit | edge (base frame) [m] |"
        " k | t [s] | end effector [m] |",
        "|---|---:|---:|---|---|---:|---:|---|",
    ]
    for r in tipover:
        base = by_name.get(r.name.removesuffix("_tipover"))
        lim = r.capacity.limiting
        if lim is None:
            lines.append(f"| {r.name} | {base.m_load if base else math.nan:.3f} | {r.m_load:.3f} | - | - | - | - | - |")
            continue
        edge = lim.detail.removeprefix("edge ").removesuffix(" m (base frame)") if lim.limit == "tipover" else "-"
        lines.append(f"| {r.name} | {base.m_load if base else math.nan:.3f} | {r.m_load:.3f} | {lim.joint_name} |"
                     f" {edge} | {lim.k} | {lim.t:.3f} | ({lim.ee_xy[0]:.3f}, {lim.ee_xy[1]:.3f}) |")
    lines += ["", "Figures: `paper/<case>_tipover_*.png` (the support polygon and the ZMP trace in the motion plot)."]
    return lines


def _guaranteed_section(results: list[Result], robust: dict[str, Guaranteed]) -> list[str]:
    """Each case's guaranteed load under PAPER_TOLERANCES beside its nominal load (our assumption)."""
    if not robust:
        return []
    lines = [
        "",
        "## Guaranteed over tolerances (our assumption, not the paper's)",
        "",
        "No robot is built to its nominal numbers. The load every robot within ±10 % on each link's mass and inertia",
        "and ±5 % on each motor's stall torque and no-load speed carries (the mass centres, the base and the end",
        "effector exact), exactly: the binding robot of that box carries it (docs/guaranteed.md).",
        "",
        "| case | m_load, nominal [kg] | guaranteed [kg] | share | limiting | k | t [s] | binding robot |",
        "|---|---:|---:|---:|---|---:|---:|---|",
    ]
    for r in results:
        g = robust.get(r.name)
        if g is None:
            continue
        lim = g.limiting
        moved = "-" if g.vertex is None else ", ".join(f"{name} {value:.4g}" for name, _, value in g.vertex.moved)
        where = "- | - | -" if lim is None else f"{lim.joint_name} | {lim.k} | {lim.t:.3f}"
        lines.append(f"| {r.name} | {r.m_load:.3f} | {g.m_load:.3f} | {g.m_load / r.m_load:.1%} | {where} | {moved} |")
    return lines


def _grid_section(results: list[Result], grids: dict[str, GridCheck]) -> list[str]:
    """Each case's load on the 10x grid beside the quoted one (`pipeline.grid_check`)."""
    if not grids:
        return []
    lines = [
        "",
        "## Between the grid points",
        "",
        "The limits are checked at the 40 grid points, which stop at T − T/m. Each case again on 10x the grid (the",
        "same times and ten points per interval): where it finds less, the 40 points miss the worst point (for the",
        "cubic law, the hardest deceleration at t = T; for Case 1 also the stretched arm there), and the lower load",
        "is the one to quote for a robot (docs/method.md).",
        "",
        "| case | m_load, 40 points [kg] | m_load, 10x grid [kg] | below by | limiting | k | t [s] |",
        "|---|---:|---:|---:|---|---:|---:|",
    ]
    for r in results:
        g = grids.get(r.name)
        if g is None or g.skipped:
            continue
        where = "- | - | -" if g.k is None else f"{g.limiting} | {g.k} | {g.t:.3f}"
        lines.append(f"| {r.name} | {r.m_load:.3f} | {g.m_load:.3f} | {g.drop:.1%} | {where} |")
    return lines


def write_paper_report(path: Path, results: list[Result], tipover: list[Result] | None = None,
                       robust: dict[str, Guaranteed] | None = None, grids: dict[str, GridCheck] | None = None
                       ) -> Path:
    by_name = {r.name: r for r in results}
    lines = [
        "# The paper's two case studies, reproduced",
        "",
        "Generated by `dlcc paper`; every number below was computed by that run. The paper: \"maximum allowable load",
        "of mobile manipulators for a given trajectory\", IJE Transactions A 16(3), 2003 (our reading of it:",
        "`../shared/paper/NOTES.md`).",
        "",
        "| case | redundancy constraints | m_load (ours) | m_load (paper) | limiting joint | k | t [s] |"
        " end effector (ours) [m] | end effector (paper) [m] |",
        "|---|---|---:|---:|---|---:|---:|---|---|",
    ]
    for r in results:
        lim = r.capacity.limiting
        pp = PAPER_LIMITING_POINT.get(r.name)
        lines.append(
            f"| {r.name} | {r.redundancy.name} | {r.m_load:.3f} kg | {PAPER_VALUES.get(r.name, math.nan):.3f} kg |"
            f" {lim.joint_name} | {lim.k} | {lim.t:.3f} | ({lim.ee_xy[0]:.3f}, {lim.ee_xy[1]:.3f}) |"
            f" {pp if pp else '-'} |")
    c1, c2 = by_name.get("case1"), by_name.get("case2")
    ratio = c1.m_load / c2.m_load if c1 and c2 and c2.m_load > 0 else math.nan
    lines += [
        "",
        f"Our Case 1 / Case 2 ratio is {ratio:.3f}; the paper's is {PAPER_VALUES['case1'] / PAPER_VALUES['case2']:.3f}."
        " Both say the same thing: prescribing the base point F carries more than prescribing the elbow and tool",
        "angles on the same end-effector path, so the maximum allowable load depends on how redundancy is resolved.",
        "",
        "## Assumptions (what the paper does not print)",
        "",
        "From the paper (our reading, NOTES.md): l0 = 0.40 m, l1 = l2 = 0.50 m; all arm motors alike, no-load speed",
        "w_nl = 3.5 rad/s, stall torque k1 = 63.22 N·m (the garbled \"22.631\" read with its digit groups swapped);",
        "T = 2 s; m = 40 grid points; straight lines between the task vectors; Case 1 starts at F = (0, 0),",
        "theta0 = 0 with the elbow branch theta2 = +120 deg; Case 2's task vector (x_e, y_e, alpha, beta) runs from",
        "(0.5 m, 0, 0 deg, 120 deg) to (1.5 m, 0.75 m, 60 deg, 180 deg).",
        "",
        "Assumed by us and used for every number here:",
        "",
        "- links: uniform rods of 5 kg each, mass centre at mid-length (lc = l/2), I = m l²/12; end-effector mass 0;",
        "- the load: a point mass at the tip, no inertia (as in the paper); the arm moves in a horizontal plane,",
        "  so gravity gives no joint torque;",
        "- time law: cubic, s = 3τ² − 2τ³ (the paper does not say; with a constant-speed law the load torque on a",
        "  straight line is zero and the capacity unbounded);",
        "- grid: t_k = (k−1)·T/m, k = 1..40 (the paper's A-7), which leaves out t = T where Case 1's arm is straight;",
        "- Case 2 starts with theta0 = 0 (the paper gives the initial heading for Case 1 only);",
        "- base (only for the wheel torques, which are reported, not counted, as in the paper): 50 kg,",
        "  2.0 kg·m² about G, wheel radius 0.10 m, half track 0.25 m, wheel motors 30 N·m stall / 25 rad/s no-load.",
        "",
        "## Why our numbers differ from the paper's",
        "",
        "1. **Parameters not printed.** The link masses, mass-centre distances and inertias, the end-effector mass and",
        "   the time law enter every torque, and the paper gives none of them. The table below shows how far the",
        "   answer moves when one assumption changes. We do not fit them to the paper's numbers.",
        "2. **The sign misprint in eqs 27–28.** As printed, H16 and H25 (the omega1² terms) carry a minus sign;",
        "   Newton–Euler and an independent Lagrangian derivation both give plus (tests/model/test_dynamics.py checks",
        "   our Newton–Euler against both the Lagrangian and the corrected eqs 27–28 to 1e-10, and that the printed",
        "   version does not match). If the authors computed with the printed sign, their torques differ from ours.",
    ]
    if c1:
        off = _line_offset(c1, PAPER_LIMITING_POINT["case1"])
        lines += [
            "3. **Case 1's printed limiting point lies off the commanded line.** The commanded end-effector path runs",
            f"   from (0.5, 0) to (1.5, 0.75) m; the paper's limiting point (1.276, 0.612) m lies {off * 1000:.0f} mm",
            "   from that line, so the paper's trajectory (or its printout) is not exactly the one it states. Ours",
            f"   lies on the line ({_line_offset(c1, c1.capacity.limiting.ee_xy):.1e} m off).",
            "4. **Where the limit falls, and the grid.** Case 1's limit is at the last grid point, where the arm is",
            "   nearly straight and the elbow must turn fast: the path ends in a singular pose (the arm exactly",
            "   straight at t = T), so Case 1's value depends on how close the grid gets to T (see the 400-point",
            "   and the t = T rows below: it falls towards 0). The paper's 40-point grid, which stops at 1.95 s, is",
            "   part of what its number means. Case 2's limit is early in the motion, where the cubic law's",
            "   acceleration is largest (the paper reports the very first point), and does not move with the grid.",
        ]
    rows = _sensitivity()
    lines += [
        "",
        "## Sensitivity to the unprinted assumptions",
        "",
        "| change from the preset | Case 1 m_load [kg] | Case 2 m_load [kg] |",
        "|---|---:|---:|",
    ]
    lines += [f"| {label} | {a:.3f} | {b:.3f} |" for label, a, b in rows]
    lines += [
        "",
        "## Figures",
        "",
    ]
    for r in results:
        lines += [
            f"### {r.name}",
            "",
            f"![motion](paper/{r.name}_motion.png)",
            f"![allowable load](paper/{r.name}_allowable_load.png)",
            f"![joints](paper/{r.name}_joints.png)",
            f"![torques](paper/{r.name}_torques.png)",
            "",
        ]
    lines += _tipover_section(results, tipover or [])
    lines += _guaranteed_section(results + list(tipover or []), robust or {})
    lines += _grid_section(results + list(tipover or []), grids or {})
    lines += ["", "Machine-readable results: [paper/results.json](paper/results.json).", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return path

