"""The free time law on the command line: `dlcc optimize --time-law free`, `dlcc fastest --time-law free` and
`dlcc pareto` (thin commands over `optim.free_law` and `optim.pareto`)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..pipeline.evaluate import Options
from .options import add_no_plots, add_out, add_quiet, check_out_dir, counted_type, default_counted

DEFAULT_LAW_COEFFICIENTS = 16


def add_law_options(p: Any, *, resolution: str) -> None:
    """--time-law and --law-coefficients, shared by optimize and fastest."""
    p.add_argument("--time-law", choices=("fixed", "free"), default="fixed",
                   help="fixed: the config's time law (default); free: optimise s(t) too, a cubic B-spline "
                        "(docs/timelaw.md)" + resolution)
    p.add_argument("--law-coefficients", type=int, default=DEFAULT_LAW_COEFFICIENTS, metavar="N",
                   help=f"with --time-law free: the spline law's coefficients (default {DEFAULT_LAW_COEFFICIENTS})")


def _settings(args: argparse.Namespace, coefficients: int):  # noqa: ANN202
    from optim.law_nlp import LawSettings

    return LawSettings(law_coefficients=args.law_coefficients, coefficients=coefficients,
                       free_end=not getattr(args, "fixed_end", False), between=getattr(args, "between", 1))


def _progress(args: argparse.Namespace):  # noqa: ANN202
    return None if getattr(args, "quiet", False) else (lambda line: print(f"  {line}", file=sys.stderr))


def _case(path: str):  # noqa: ANN202
    from ..io import config

    case = config.load(Path(path))
    if case.task.segments != 1:
        raise ParameterError(f"--time-law free: {path} has a path of {case.task.segments} segments; the free law "
                             "takes one (the robot stops at every waypoint: give each segment its own config)")
    return case


# ---------------------------------------------------------------------------------------------- optimize
def optimize_free(args: argparse.Namespace, counted_of) -> int:  # noqa: ANN001
    """`dlcc optimize CONFIG --time-law free`: the largest load at the configured (or --duration) duration, the
    free law with the straight-line resolution and with each -K's correction."""
    from optim.free_law import law_toml, max_load
    from optim.nlp import OptimError

    if not args.config:
        raise ParameterError("--time-law free: give a CONFIG file")
    case = _case(args.config)
    out = Path(args.out) if args.out else Path(args.config).parent / f"{Path(args.config).stem}_optim"
    check_out_dir(out)
    options = Options(counted=args.counted or counted_of(case.robot), trial_load=case.options.trial_load,
                      singular_tol=case.options.singular_tol, residual_tol=case.options.residual_tol)
    duration = args.duration if args.duration is not None else case.task.duration
    rows, best, warm = [], None, None
    for k in dict.fromkeys([0, *(args.coefficients or [4])]):  # -K 0 is the straight line itself
        try:
            r = max_load(case.robot, case.task, case.redundancy, options, _settings(args, k), duration,
                         warm=warm, progress=_progress(args))
        except OptimError as exc:
            rows.append({"coefficients": k, "error": str(exc)})
            continue
        warm = r if warm is None else warm
        rows.append(_row(k, r))
        best = r if best is None or r.m_load > best.m_load else best
    fixed = _fixed_load(case, options, duration)
    print(_table(case.name, duration, case.task.time_law, fixed, rows), flush=True)
    doc = {"name": case.name, "duration_s": duration, "counted": options.counted, "fixed_law": case.task.time_law,
           "fixed_m_load_kg": fixed, "members": rows}
    out.mkdir(parents=True, exist_ok=True)
    (out / "free_law.json").write_text(json.dumps(doc, indent=1) + "\n")
    written = [out / "free_law.json"]
    if best is not None:
        written.append(out / f"{case.name}_law.toml")
        written[-1].write_text(law_toml(best))
    elif all("error" in r for r in rows):
        raise OptimError(rows[0]["error"])
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _row(k: int, r: Any) -> dict[str, Any]:
    return {"coefficients": k, "duration_s": r.duration, "m_load_nlp_kg": r.load_nlp,
            "m_load_kg": r.optimised.m_load, "m_load_10x_kg": r.fine.m_load, "between": r.settings.between,
            "ends": r.ends, "iterations": r.iterations, "seconds": r.seconds, "law": [float(v) for v in r.law],
            "correction": None if r.coefficients is None else r.coefficients.tolist()}


def _fixed_load(case: Any, options: Options, duration: float) -> float:
    from ..pipeline.evaluate import evaluate

    k = duration / case.task.duration
    task = dataclasses.replace(case.task, durations=tuple(d * k for d in case.task.durations))
    return evaluate(case.robot, task, case.redundancy, options).m_load


def _table(name: str, duration: float, law: str, fixed: float, rows: list[dict[str, Any]]) -> str:
    lines = [f"{name}: the largest load at T = {duration:g} s (the {law} law, straight line: {fixed:.3f} kg on the "
             "task's grid)", f"{'resolution':<22} {'NLP [kg]':>10} {'evaluator [kg]':>15} {'10x grid [kg]':>14} "
             f"{'IPOPT':>18}"]
    for r in rows:
        what = "straight line" if r["coefficients"] == 0 else f"optimised, K = {r['coefficients']}"
        if "error" in r:
            lines.append(f"{what:<22} no optimum: {r['error']}")
            continue
        lines.append(f"{what:<22} {r['m_load_nlp_kg']:>10.3f} {r['m_load_kg']:>15.3f} {r['m_load_10x_kg']:>14.3f} "
                     f"{r['seconds']:>8.1f} s, {r['iterations']:>3} it")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- fastest
def fastest_free(args: argparse.Namespace) -> int:
    """`dlcc fastest CONFIG --load M --time-law free`: the shortest duration, T a variable of the NLP."""
    from optim.free_law import law_toml, min_time, scaled, shortest

    from ..pipeline.evaluate import evaluate

    case = _case(args.config)
    out = None if args.json == "-" else check_out_dir(Path(args.out) if args.out else
                                                      Path(args.config).parent / f"{Path(args.config).stem}_fastest")
    settings = _settings(args, args.coefficients)
    r = min_time(case.robot, case.task, case.redundancy, case.options, settings, args.load,
                 progress=_progress(args))
    quoted = r.quoted

    def carries(d: float) -> float:
        return evaluate(case.robot, scaled(case.task, d), case.redundancy, case.options).m_load

    fixed = shortest(carries, args.load, case.task.duration)
    doc = {"key": "trajectory.duration", "load_kg": args.load, "time_law": "free", "value": quoted,
           "nlp_duration_s": r.duration, "m_load_kg": r.optimised.m_load, "m_load_10x_kg": r.fine.m_load,
           "check_grid": r.fine.task.grid,
           "fixed_law": case.task.time_law, "fixed_law_value": fixed, "coefficients": args.coefficients,
           "law": [float(v) for v in r.law], "iterations": r.iterations, "seconds": r.seconds,
           "correction": None if r.coefficients is None else r.coefficients.tolist()}
    if out is None:
        print(json.dumps(doc))
        return 0
    print(f"shortest duration, free law: {quoted:.6g} s (the NLP's {r.duration:.6g} s; carries {args.load:g} kg on "
          f"the 10x grid: {r.fine.m_load:.6g} kg at the NLP's duration); the {case.task.time_law} law: {fixed:.6g} s")
    out.mkdir(parents=True, exist_ok=True)
    (out / "fastest.json").write_text(json.dumps(doc, indent=1) + "\n")
    (out / "law.toml").write_text(law_toml(dataclasses.replace(r, duration=quoted)))
    print(f"wrote {out / 'fastest.json'}, {out / 'law.toml'}")
    return 0


# ---------------------------------------------------------------------------------------------- pareto
def _pareto(args: argparse.Namespace) -> int:
    from optim.pareto import default_durations, front, markdown, write

    first = Path(args.config[0])
    out = check_out_dir(Path(args.out) if args.out else first.parent / f"{first.stem}_pareto")
    fronts, written = [], []
    # every config's numbers before any front: a bad second range must not end the run after the first's work
    loads = [_load(v) for v in _per_config(args.load, args.config, "--load")]
    spans = _per_config(args.durations, args.config, "--durations")
    cases = [_case(path) for path in args.config]
    ranges = [_durations(span) if span else default_durations(case.task.duration) for case, span in zip(
        cases, spans, strict=True)]
    for case, load, durations in zip(cases, loads, ranges, strict=True):
        counted = args.counted or default_counted(case.robot)
        if args.counted is None and case.options.resolved(case.robot).counted != counted and not args.quiet:
            print(f"  note: {case.name} with {counted} counted (the config counts "
                  f"{case.options.resolved(case.robot).counted}); --counted chooses", file=sys.stderr)
        options = Options(counted=counted, trial_load=case.options.trial_load,
                          singular_tol=case.options.singular_tol, residual_tol=case.options.residual_tol)
        f = front(case, options, _settings(args, args.coefficients), args.coefficients, durations, load,
                  _progress(args))
        fronts.append(f)
        written += write(f, out / "pareto", plots=not args.no_plots)
        for c, v in ((c, f.at_config(c)) for c in f.loads):
            print(f"{f.name}: {c}: {'-' if math.isnan(v) else f'{v:.3f}'} kg at {f.config_duration:g} s"
                  + (f", shortest for {load:g} kg: {f.fastest[c]:.4f} s" if c in f.fastest else ""))
    md = out / "pareto.md"
    md.write_text(markdown(fronts, " ".join(f"`{_shown(p)}`" for p in args.config), "pareto/") + "\n")
    print("wrote " + ", ".join(str(p) for p in [*written, md]))
    return 0


def _per_config(values: list | None, configs: list[str], option: str) -> list:
    """One value per config: none (None each), one for all, or one each, in the configs' order."""
    if not values:
        return [None] * len(configs)
    if len(values) == 1:
        return values * len(configs)
    if len(values) != len(configs):
        raise ParameterError(f"{option}: give one value for all configs or one per config ({len(configs)}), got "
                             f"{len(values)}")
    return list(values)


def _load(value: float | None) -> float | None:
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise ParameterError(f"--load {value:g}: give a finite load >= 0, in kg")
    return value


def _shown(path: str) -> str:
    """A config's path as the summary names it: relative to the working directory where it lies below it (the
    committed report names examples/..., not the checkout's absolute path)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return path


def _durations(text: str) -> list[float]:
    try:
        lo, hi, n = text.split(":")
        lo_f, hi_f, count = float(lo), float(hi), int(n)
    except ValueError:
        raise ParameterError(f"--durations {text}: write LO:HI:N, e.g. 1:3:9") from None
    if not (0 < lo_f < hi_f and count >= 2):
        raise ParameterError(f"--durations {text}: need 0 < LO < HI and N >= 2")
    return [float(v) for v in np.linspace(lo_f, hi_f, count)]


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("pareto", help="the largest load against the duration: fixed law, free law, free "
                                             "law with the resolution optimised",
                              description="The payload-cycle-time front of one-segment paths: per duration the "
                              "largest load with the config's time law, with a free time law (a cubic B-spline of "
                              "s over t/T) on the straight-line resolution, and with the resolution optimised too "
                              "(-K); with --load, each one's shortest duration for that load. Writes "
                              "pareto.md and pareto/: <name>_front.csv, .json, .png, <name>_law.toml.")
    p.add_argument("config", nargs="+", help="config files (docs/config.md), one path segment each")
    p.add_argument("--durations", metavar="LO:HI:N", nargs="+",
                   help="durations to evaluate, s (default: 9 from 0.5 T to 1.5 T); the configured T is always "
                        "one; one range for all configs or one per config")
    p.add_argument("--load", type=float, metavar="KG", nargs="+",
                   help="also each curve's shortest duration for this load; one for all configs or one per config")
    p.add_argument("--coefficients", "-K", type=int, default=4, help="the resolution's B-spline coefficients per "
                                                                     "redundancy variable (default 4)")
    p.add_argument("--law-coefficients", type=int, default=DEFAULT_LAW_COEFFICIENTS, metavar="N",
                   help=f"the spline law's coefficients (default {DEFAULT_LAW_COEFFICIENTS})")
    p.add_argument("--counted", default=None, type=counted_type,
                   help="what limits the load (default: arm+wheels, plus the support's limits, as dlcc optimize)")
    add_out(p, "output directory (default: <stem>_pareto next to the first config)")
    add_no_plots(p, "skip the figures")
    add_quiet(p, "no progress lines")
    p.set_defaults(func=_pareto)
