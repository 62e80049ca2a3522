"""The free time law on the command line: `dlcc optimize --time-law free` and `dlcc fastest --time-law free` (thin
commands over `optim.free_law`)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from ..errors import ParameterError
from ..pipeline.evaluate import Options
from .options import check_out_dir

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
                       free_end=not getattr(args, "fixed_end", False))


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
    for k in [0, *(args.coefficients or [4])]:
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
