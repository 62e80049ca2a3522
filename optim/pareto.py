"""The payload–cycle-time front: the largest load against the duration T for the configured (fixed) law, the free
law with the straight-line resolution, and the free law with the resolution optimised too; and, for a given load,
each one's shortest duration. `dlcc pareto` writes them (CSV, JSON, a figure with one curve each and the configured
T marked, the optimised law at the configured T as config lines for `dlcc run`, a markdown summary).

The fixed law's loads are the evaluator's on the task's own grid (what `dlcc run` and `dlcc fastest` give); the
free laws' are the evaluator's on the 10x grid of the optimiser's grid with the optimised law as the task's spline
time law (`LawResult.m_load`, the conservative of its two checks).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dlcc_sym.errors import DlccError
from dlcc_sym.pipeline.evaluate import Case, Options, evaluate
from optim.free_law import Progress, law_toml, max_load, min_time, scaled, shortest
from optim.law_nlp import LawResult, LawSettings

CURVES = ("fixed", "free", "free_resolution")
"""The front's curves: the configured law (straight line), the free law (straight line), the free law with the
resolution optimised."""


@dataclass
class Front:
    """One case's front: per duration (s) the load (kg, NaN where no law carries anything) of every curve
    (`CURVES`), why a free curve has none there, and with a target load each curve's shortest duration."""

    name: str
    config_duration: float
    time_law: str
    counted: str
    settings: LawSettings
    coefficients: int
    durations: list[float]
    loads: dict[str, list[float]]
    why: dict[str, list[str]]
    target: float | None = None
    fastest: dict[str, float] = field(default_factory=dict)
    fastest_why: dict[str, str] = field(default_factory=dict)
    laws: dict[str, LawResult] = field(default_factory=dict)
    """The free curves' optima at the configured duration."""
    seconds: float = 0.0

    def at_config(self, curve: str) -> float:
        return self.loads[curve][self.durations.index(self.config_duration)]


def default_durations(duration: float, count: int = 9) -> list[float]:
    """count durations from 0.5·T to 1.5·T with T among them (count odd: T in the middle)."""
    return sorted({round(v, 12) for v in np.linspace(0.5 * duration, 1.5 * duration, count)} | {duration})


def front(case: Case, options: Options, settings: LawSettings, coefficients: int, durations: list[float],
          load: float | None = None, progress: Progress = None) -> Front:
    """The front of `case` (one path segment) at `durations` (the configured one added), and with `load` each
    curve's shortest duration for it. The free curves go from the longest duration to the shortest, each
    optimum the next one's first iterate; the resolution curve starts from the free law's optimum at the same
    duration."""
    start = time.perf_counter()
    task = case.task
    durations = sorted(set(durations) | {task.duration})
    free_s = dataclasses.replace(settings, coefficients=0)
    res_s = dataclasses.replace(settings, coefficients=coefficients)
    loads = {c: [math.nan] * len(durations) for c in CURVES}
    why = {c: [""] * len(durations) for c in CURVES}
    out = Front(case.name, task.duration, task.time_law, options.counted or "", settings, coefficients, durations,
                loads, why, load)
    for i, d in enumerate(durations):
        loads["fixed"][i] = evaluate(case.robot, scaled(task, d), case.redundancy, options).m_load
    warm: dict[str, LawResult | None] = {"free": None, "free_resolution": None}
    for i in reversed(range(len(durations))):
        d = durations[i]
        for curve, s in (("free", free_s), ("free_resolution", res_s)):
            first = warm[curve] or (warm["free"] if curve == "free_resolution" else None)
            try:
                r = max_load(case.robot, task, case.redundancy, options, s, d, warm=first)
            except DlccError as exc:
                why[curve][i] = str(exc).splitlines()[0]
                if progress:
                    progress(f"{case.name} {curve} at {d:.4g} s: {why[curve][i]}")
                continue
            loads[curve][i], warm[curve] = r.m_load, r
            if d == task.duration:
                out.laws[curve] = r
            if progress:
                progress(f"{case.name} {curve} at {d:.4g} s: {r.m_load:.4f} kg ({r.iterations} iterations, "
                         f"{r.seconds:.1f} s)")
    if load is not None:
        _fastest(case, options, free_s, res_s, load, out, progress)
    out.seconds = time.perf_counter() - start
    return out



def _fastest(case: Case, options: Options, free_s: LawSettings, res_s: LawSettings, load: float, out: Front,
             progress: Progress) -> None:
    task = case.task

    def carries(d: float) -> float:
        return evaluate(case.robot, scaled(task, d), case.redundancy, options).m_load

    try:
        out.fastest["fixed"] = shortest(carries, load, task.duration)
    except DlccError as exc:
        out.fastest_why["fixed"] = str(exc).splitlines()[0]
    warm = None
    for curve, s in (("free", free_s), ("free_resolution", res_s)):
        try:
            r = min_time(case.robot, task, case.redundancy, options, s, load, warm=warm)
            out.fastest[curve] = r.quoted
            warm = r
        except DlccError as exc:
            out.fastest_why[curve] = str(exc).splitlines()[0]
        if progress:
            done = f"{out.fastest[curve]:.4f} s" if curve in out.fastest else out.fastest_why[curve]
            progress(f"{case.name} {curve}: shortest duration for {load:g} kg: {done}")


# ---------------------------------------------------------------------------------------------- outputs
LABELS = {"fixed": "{law} law, straight-line resolution", "free": "free law, straight-line resolution",
          "free_resolution": "free law, resolution optimised (K = {k})"}


def label(f: Front, curve: str) -> str:
    return LABELS[curve].format(law=f.time_law, k=f.coefficients)


def write(f: Front, out: Path, *, plots: bool = True) -> list[Path]:
    """<name>_front.csv, .json, <name>_law.toml (the best free law at the configured duration) and, with `plots`,
    <name>_front.png."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{f.name}_front.csv", out / f"{f.name}_front.json"]
    with paths[0].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["duration_s", *(f"{c}_kg" for c in CURVES)])
        for i, d in enumerate(f.durations):
            w.writerow([repr(d), *(_cell(f.loads[c][i]) for c in CURVES)])
    doc = {"name": f.name, "config_duration_s": f.config_duration, "time_law": f.time_law, "counted": f.counted,
           "law_coefficients": f.settings.law_coefficients, "coefficients": f.coefficients,
           "curves": {c: label(f, c) for c in CURVES}, "durations_s": f.durations,
           "loads_kg": {c: [None if math.isnan(v) else v for v in f.loads[c]] for c in CURVES},
           "why": f.why, "target_kg": f.target, "fastest_s": f.fastest, "fastest_why": f.fastest_why,
           "ends": next(iter(f.laws.values())).ends if f.laws else None,
           "seconds": f.seconds}
    paths[1].write_text(json.dumps(doc, indent=1) + "\n")
    best = max(f.laws.values(), key=lambda r: r.m_load, default=None)
    if best is not None:
        paths.append(out / f"{f.name}_law.toml")
        paths[-1].write_text(law_toml(best))
    if plots:
        paths.append(figure(f, out / f"{f.name}_front.png"))
    return paths


def _cell(v: float) -> str:
    return "" if math.isnan(v) else repr(float(v))



def figure(f: Front, path: Path) -> Path:
    """One curve per resolution and law, load against duration, the configured duration marked."""
    from dlcc_sym.plots.style import new_figure, save_png

    fig = new_figure(8, 5)
    ax = fig.subplots()
    styles = {"fixed": ("--", "#7f7f7f", "s"), "free": ("-", "#1f77b4", "o"), "free_resolution": ("-", "#d62728", "^")}
    for c in CURVES:
        ls, color, marker = styles[c]
        ax.plot(f.durations, f.loads[c], ls, color=color, marker=marker, ms=4, label=label(f, c))
    ax.axvline(f.config_duration, color="0.3", lw=0.8, ls=":")
    ax.text(f.config_duration, 0.98, f" configured T = {f.config_duration:g} s", transform=ax.get_xaxis_transform(),
            va="top", fontsize=8)
    if f.target is not None:
        ax.axhline(f.target, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("duration T [s]")
    ax.set_ylabel("largest load m_load [kg]")
    ax.set_ylim(bottom=0)
    ax.set_title(f"{f.name}: payload against cycle time (counted: {f.counted})")
    ax.legend(fontsize=8)
    save_png(fig, path)
    return path


def _cell_text(value: float, digits: int, why: str) -> str:
    """A table cell: the number, or "none" with the reason's first clause (a table cell holds no "|")."""
    if not math.isnan(value):
        return f"{value:.{digits}f}"
    return "none: " + why.split(" (")[0].split(":")[0].replace("|", "\\|") if why else "none"


def markdown(fronts: list[Front], source: str, folder: str = "") -> str:
    """The summary page: per case the load at the configured duration and the shortest duration for the target
    load per curve, the front itself (the load per duration and curve), and links to the CSV and the figure (in
    `folder`, relative to the page)."""
    lines = ["# Payload against cycle time: the time law optimised", "",
             f"Generated by `dlcc pareto` on {source}; every number below was computed by that run. The free law "
             "is a cubic B-spline of s over t/T ([the time law](../docs/timelaw.md)); its loads are the "
             "evaluator's on the 10x grid of the optimiser's grid (t = 0 .. T; short of T where the straight line "
             "ends singular, as the task's grid) with the optimised law given as a "
             "spline time law, the fixed law's on the task's own grid (as `dlcc run`). An empty cell says why the "
             "curve has no optimum there.", ""]
    for f in fronts:
        ends = next(iter(f.laws.values())).ends if f.laws else "as configured"
        lines += [f"## {f.name}", "",
                  f"Counted: {f.counted}; free law: {f.settings.law_coefficients} coefficients, ends {ends}; "
                  f"computed in {f.seconds:.0f} s.", ""]
        i = f.durations.index(f.config_duration)
        head, sep = f"| curve | m_load at T = {f.config_duration:g} s [kg] |", "|---|---:|"
        if f.target is not None:
            head, sep = head + f" shortest T for {f.target:g} kg [s] |", sep + "---:|"
        lines += [head, sep]
        for c in CURVES:
            row = f"| {label(f, c)} | {_cell_text(f.loads[c][i], 3, f.why[c][i])} |"
            if f.target is not None:
                row += f" {_cell_text(f.fastest.get(c, math.nan), 4, f.fastest_why.get(c, ''))} |"
            lines.append(row)
        lines += ["", "| T [s] | " + " | ".join(f"{label(f, c)} [kg]" for c in CURVES) + " |",
                  "|---:|" + "---:|" * len(CURVES)]
        for j, d in enumerate(f.durations):
            mark = " (configured)" if d == f.config_duration else ""
            lines.append(f"| {d:g}{mark} | " + " | ".join(_cell_text(f.loads[c][j], 3, f.why[c][j])
                                                          for c in CURVES) + " |")
        lines += ["", f"![front]({folder}{f.name}_front.png) ([CSV]({folder}{f.name}_front.csv))", ""]
    return "\n".join(lines)
