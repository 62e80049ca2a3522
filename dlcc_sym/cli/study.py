"""`dlcc sweep`, `dlcc fastest` and `dlcc solve`: thin commands over `study.run` and `study.search`."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from ..errors import StudyError
from ..study import keys
from .options import USER_OUT, add_json, add_no_plots, add_out, add_quiet, check_out_dir
from .timelaw import add_law_options


def _out(args: argparse.Namespace, suffix: str) -> Path:
    path = Path(args.config)
    return Path(args.out) if args.out else path.parent / f"{path.stem}_{suffix}"


def _sweep(args: argparse.Namespace) -> int:
    from ..study.run import make_study, sweep, write_summary

    if args.bench:
        from benchmarks.sweep import main as bench

        return bench(args)
    if args.config is None:
        raise StudyError("sweep: give a CONFIG file (or --bench)")
    if args.optimize and args.guaranteed:
        raise StudyError("--guaranteed with --optimize: the optimiser does not maximise the guaranteed load yet; "
                         "drop one of them")
    if args.optimize and args.coefficients < 1:
        raise StudyError(f"-K (--coefficients) {args.coefficients}: must be at least 1 (coefficients per redundancy "
                         "variable)")
    study = make_study(Path(args.config), args.vary or [], samples=args.samples, seed=args.seed,
                       optimize=args.optimize, coefficients=args.coefficients, guaranteed=args.guaranteed)
    out = check_out_dir(_out(args, "sweep"))
    outcome = sweep(study, out, jobs=args.jobs, scheduler=args.scheduler, connect_timeout=args.connect_timeout,
                    progress=None if not args.quiet else False)
    written = [out / "results.csv", write_summary(out, study, outcome)]
    if not args.no_plots and outcome.rows:
        from ..study.plots import sweep_figure

        written.append(sweep_figure(study, outcome.rows, out))
    counts: dict[str, int] = {}
    for r in outcome.rows:
        counts[r.status] = counts.get(r.status, 0) + 1
    resumed = f", {outcome.resumed} resumed from an earlier run" if outcome.resumed else ""
    lost = (f", {len(outcome.lost)} of them lost during the run ({', '.join(outcome.lost)}; their tasks ran again "
            "on the others)" if outcome.lost else "")
    print(f"{len(outcome.rows)} designs ({outcome.evaluated} evaluated in {outcome.seconds:.2f} s on "
          f"{outcome.backend} x{outcome.workers}{lost}{resumed}): " + ", ".join(f"{n} {k}" for k, n in counts.items()))
    best = max((r for r in outcome.rows if r.status != "failed"), key=lambda r: r.m_load, default=None)
    if best is not None:
        values = ", ".join(f"{k} = {v:.6g}" for k, v in zip(study.keys, best.values, strict=True))
        what = "guaranteed load" if args.guaranteed else "most"
        print(f"{what}: {best.m_load:.6g} kg at {values} (binding {best.limit or 'none'}"
              f"{'' if best.k is None else f', k = {best.k}'})")  # a whole-path limit ("joint1 RMS"): no k
    for r in outcome.failed[:3]:
        print(f"failed design {r.number}: {r.detail}", file=sys.stderr)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _search(args: argparse.Namespace, key: str, name: str) -> int:
    from ..study.run import json_safe, read_config
    from ..study.search import solve

    if not (math.isfinite(args.load) and args.load > 0):  # the flags named here; the API names its arguments
        raise StudyError(f"--load {args.load:g}: must be a positive mass in kg")
    if args.tol is not None and not (math.isfinite(args.tol) and args.tol > 0):
        raise StudyError(f"--tol {args.tol:g}: must be positive (in the key's unit)")
    bracket = _range(args.range) if args.range else None
    data = read_config(Path(args.config), args.guaranteed)
    out = None if args.json == "-" else check_out_dir(_out(args, name))
    result = solve(data, key, args.load, tol=args.tol, bracket=bracket)
    if out is None:
        print(json.dumps(json_safe(result.as_dict())))
        return 0
    r = result.row
    unit = " s" if result.key == keys.DURATION else ""
    what = "shortest duration" if result.key == keys.DURATION else result.key
    which = "smallest" if result.direction > 0 else "largest"
    found = "" if result.monotone and result.monotone_overall else " found (m_load is not monotone: see the notes)"
    carries = "every robot within the tolerances carries" if args.guaranteed else "carries"
    load = "guaranteed load" if args.guaranteed else "m_load"
    print(f"{what}: {result.value:.6g}{unit}, within {result.tol:.3g}{unit} (the {which} value{found} that "
          f"{carries} {args.load:g} kg: {load} {r.m_load:.6g} kg; the config has {result.start:.6g}{unit})")
    if r.limit:
        print(f"binding: {r.limit}" + ("" if r.k is None else f" at k = {r.k}, t = {r.t:.4g} s"))
    for note in result.notes:
        print(f"note: {note}")
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(json_safe(result.as_dict()), indent=1) + "\n")
    written = [out / f"{name}.json"]
    if not args.no_plots:
        from ..study.plots import search_figure

        written.append(search_figure(result, out, name))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise StudyError(f"--range {text}: write LO:HI, e.g. 20:200") from None
    if not lo < hi:
        raise StudyError(f"--range {text}: LO must be below HI")
    return lo, hi


def _fastest(args: argparse.Namespace) -> int:
    if args.time_law == "free" and args.guaranteed:
        raise StudyError("--guaranteed with --time-law free: the free time law's NLP does not maximise the "
                         "guaranteed load yet; drop one of them")
    if args.time_law == "free":
        from .timelaw import fastest_free

        return fastest_free(args)
    if args.coefficients:
        raise StudyError("--coefficients: with --time-law free (the fixed law keeps the config's resolution)")
    return _search(args, keys.DURATION, "fastest")


def _solve(args: argparse.Namespace) -> int:
    return _search(args, args.key, "solve")


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _guaranteed_option(p: Any) -> None:
    p.add_argument("--guaranteed", action="store_true",
                   help="the guaranteed load (every robot within the config's [uncertainty] tolerances carries it) "
                        "instead of the nominal one")


def _search_options(p: Any) -> None:
    p.add_argument("config", help="the TOML config file")
    p.add_argument("--load", type=float, required=True, metavar="KG", help="the load to carry, kg")
    p.add_argument("--tol", type=float, help="tolerance on the value (default: 1 ms for the duration, else "
                                             "1e-6 of the config value, or of --range's larger end if it is 0)")
    p.add_argument("--range", metavar="LO:HI", help="the bracket to search (default: from the config value)")
    _guaranteed_option(p)
    add_out(p, "output directory (default: <config dir>/<config stem>_<command>)")
    add_no_plots(p, "skip the figure")
    add_json(p)


def register(subparsers: Any) -> None:
    s = subparsers.add_parser(
        "sweep", help="evaluate many designs: a grid, a list or a Latin hypercube over config keys",
        description="Evaluate the config with numeric keys replaced, over a grid (KEY=START:STOP:N, several "
        "--vary give the product), a list (KEY=a,b,c) or a Latin hypercube (--samples N over KEY=START:STOP). "
        "Keys are written as in the config and dlcc's error messages: trajectory.duration, base.mass, "
        "motors.arm.stall_torque, arm.links[0].length (array indices count from 0). Writes results.csv (one row "
        "per design, appended as they come: run again with the same --out to resume), summary.json and m_load.png.")
    s.add_argument("config", nargs="?", help="the TOML config file")
    s.add_argument("--vary", action="append", metavar="KEY=RANGE", help="a key and its values (repeatable)")
    s.add_argument("--samples", type=_positive_int, metavar="N", help="N Latin-hypercube designs over the ranges")
    s.add_argument("--seed", type=int, default=0, help="seed of the Latin hypercube (default 0)")
    s.add_argument("--optimize", action="store_true", help="run the optimiser per design (slow: seconds each)")
    s.add_argument("--coefficients", "-K", type=int, default=4, metavar="K",
                   help="with --optimize: coefficients per redundancy variable (default 4)")
    _guaranteed_option(s)
    s.add_argument("--jobs", "-j", type=_positive_int, help="worker processes (default: the cores; 1 for a small "
                                                            "sweep)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster (tcp://host:8786); needs the "
                                                          "[cluster] extra")
    s.add_argument("--connect-timeout", type=float, default=5.0, metavar="S",
                   help="seconds to wait for the Dask scheduler (default 5)")
    add_out(s, f"output directory (default: <config dir>/<config stem>_sweep; with --bench: {USER_OUT})")
    add_no_plots(s, "skip the figure")
    add_quiet(s, "no progress bar")
    s.add_argument("--bench", action="store_true", help="measure designs per second (serial, 2 processes, a "
                                                        "2-worker LocalCluster) into <out>/study_bench.json")
    s.set_defaults(func=_sweep)
    f = subparsers.add_parser(
        "fastest", help="the shortest duration at which the robot carries a load",
        description="The shortest duration of the config's path (time law and path kept; all segment durations "
        "scaled together) for which m_load >= KG: bracketing, a monotonicity check on the bracket, bisection to "
        "1 ms. Prints the duration and the binding limit; writes fastest.json and the m_load(duration) curve. With "
        "--time-law free the time law is optimised too (the duration a variable of the NLP, not a bisection).")
    _search_options(f)
    add_law_options(f, resolution="; -K optimises the resolution with it")
    f.add_argument("--coefficients", "-K", type=int, default=0,
                   help="with --time-law free: the resolution's B-spline coefficients per redundancy variable "
                        "(default 0: the straight line)")
    add_quiet(f, "no progress lines")
    f.set_defaults(func=_fastest)
    v = subparsers.add_parser(
        "solve", help="the value of a config key at which the robot carries a load",
        description="The value of a numeric key (e.g. motors.arm.stall_torque, base.mass, arm.links[0].length) at "
        "which m_load reaches KG: the smallest if m_load grows with the key, the largest if it falls (the "
        "direction is detected). Brackets by halving/doubling the config value, or takes --range.")
    _search_options(v)
    v.add_argument("--for", dest="key", required=True, metavar="KEY", help="the config key to solve for")
    v.set_defaults(func=_solve)
