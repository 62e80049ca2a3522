"""`dlcc run CONFIG` and `dlcc check CONFIG`: evaluate or validate a config file (docs/config.md)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..io import checks, config
from ..io.report import result_dict, table, write_json
from ..pipeline.evaluate import Result
from ..pipeline.grid_check import GridCheck, grid_check
from ..pipeline.guaranteed import Guaranteed, guaranteed
from .options import USER_OUT, add_json, add_no_plots, add_out, check_figures, check_out_dir


def default_out(path: Path) -> Path:
    """<config dir>/<config stem>_out/"""
    return path.parent / f"{path.stem}_out"


def case_figures_or_none() -> Any:
    """plots.case_figures, or None where the plotting module is not available."""
    try:
        from ..plots.figures import case_figures
    except ImportError:
        return None
    return case_figures


def write_outputs(results: list[Result], out: Path, *, plots: bool, extra: dict[str, Any] | None = None,
                  paper: dict[str, float] | None = None, guaranteed: dict[str, Guaranteed] | None = None,
                  grids: dict[str, GridCheck] | None = None) -> list[Path]:
    """Print the table; write out/results.json and, if `plots`, each case's figures into out (all cases' at once,
    in worker processes where there are cores). Returns the files. `guaranteed`: the cases' guaranteed loads by
    name, a column of the table and an entry of results.json; `grids`: the cases' checks on a finer grid by name,
    a line of the table where the finer grid finds less, and an entry of results.json."""
    print(table(results, paper, guaranteed, grids))
    write_json(out / "results.json", results, extra, guaranteed, grids)
    written = [out / "results.json"]
    if plots and case_figures_or_none() is not None:
        from ..plots.figures import case_jobs
        from ..plots.workers import draw

        written += draw([job for r in results
                         for job in case_jobs(r, out, None if guaranteed is None else guaranteed.get(r.name))])
    return written


def _run(args: argparse.Namespace) -> int:
    path = Path(args.config)
    out = Path(args.out) if args.out else default_out(path)
    start = time.perf_counter()
    case = config.load(path)  # a bad file is reported before the output directory
    if args.trajectory is not None:
        from ..io.trajectory import SLIP_TOL, with_motion

        replaced = case.redundancy is not None
        case = with_motion(case, args.trajectory, slip_tol=SLIP_TOL if args.slip_tol is None else args.slip_tol,
                           project=args.project_base)
        if replaced and args.json != "-":
            print(f"note: the motion is {args.trajectory}'s joint trajectory; the config's [trajectory] and "
                  "redundancy are not used")
    if args.json != "-":
        check_out_dir(out)
        check_figures(not args.no_plots)
    result = config.run(case)
    robust = None if case.uncertainty is None else guaranteed(result, case.uncertainty)
    check = grid_check(result)
    elapsed = time.perf_counter() - start
    extra = {"config": str(path.resolve())}
    if args.json == "-":
        print(json.dumps({"cases": [result_dict(result, robust, check)], **extra}))
        return 0
    written = write_outputs([result], out, plots=not args.no_plots, extra=extra,
                            guaranteed=None if robust is None else {result.name: robust},
                            grids=None if check is None else {result.name: check})
    print(f"\nevaluated in {elapsed:.2f} s; wrote " + ", ".join(str(p) for p in written))
    return 0


def _check(args: argparse.Namespace) -> int:
    path = Path(args.config)
    case = config.load(path)
    checked = checks.validate(case)
    checks.start_in_ranges(case, checked)
    print(f"{path}: ok")
    print(checks.describe(case, checked))
    return 0


def _robots(args: argparse.Namespace) -> int:
    from ..io.robots_report import write_robots_report

    if args.list:
        from ..spatial.robots import listing

        print(listing())
        if not args.configs:
            return 0
    if not args.configs:
        raise ConfigError("robots: give URDF configs (e.g. examples/tiago.toml), or --list for the robots of "
                          "example-robot-data")

    cases = [config.load(Path(c)) for c in args.configs]
    for path, case in zip(args.configs, cases, strict=True):
        if case.uncertainty is not None:  # not ignored: the report states one box for every robot
            raise ConfigError(f"{path}: uncertainty: dlcc robots gives every robot's guaranteed load under its own "
                              "stated tolerances (±10 % masses and inertias, ±5 % motor constants); remove the "
                              "[uncertainty] table")
        if case.robot.urdf is None:
            raise ConfigError(f"{path}: arm: not a URDF arm (dlcc robots compares URDF robots with their makers)")
    out = check_out_dir(Path(args.out))
    start = time.perf_counter()
    written = write_robots_report(cases, out)
    print((out / "robots.md").read_text().split("\n\n## Why")[0])
    print(f"\nevaluated in {time.perf_counter() - start:.2f} s; wrote " + ", ".join(str(p) for p in written))
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("run", help="evaluate a config file: table, results.json, figures",
                              description="Evaluate the maximum allowable load of the robot and trajectory in a "
                              "TOML config file (schema: docs/config.md).")
    p.add_argument("config", help="the TOML config file")
    p.add_argument("--trajectory", metavar="FILE", help="evaluate the joint trajectory in FILE (CSV, JSON, ROS "
                   "YAML: docs/trajectories.md) instead of the config's task path")
    p.add_argument("--slip-tol", type=float, default=None, metavar="M_S", help="the base's largest sideways "
                   "velocity along --trajectory, m/s (default 1e-3)")
    p.add_argument("--project-base", action="store_true", help="project --trajectory's base motion onto the "
                   "no-slip constraint instead of refusing it")
    add_out(p, "output directory (default: <config dir>/<config stem>_out)")
    add_no_plots(p)
    add_json(p)
    p.set_defaults(func=_run)
    c = subparsers.add_parser("check", help="validate a config file without evaluating the trajectory",
                              description="Check a config file: schema, units and ranges, every waypoint "
                              "reachable, the start configuration solved and not singular.")
    c.add_argument("config", help="the TOML config file")
    c.set_defaults(func=_check)
    r = subparsers.add_parser("robots", help="URDF robots: the load along the path, held still, and the maker's "
                              "payload (robots.md)",
                              description="For each URDF config: m_load along its path, the static capacity held "
                              "still at every pose of the path and with the arm stretched out, beside the maker's "
                              "published payload; writes <out>/robots.md and robots.json.")
    r.add_argument("configs", nargs="*", help="TOML config files of URDF arms, e.g. examples/tiago.toml")
    r.add_argument("--list", action="store_true", help="list the robots arm.urdf = \"erd:NAME\" names (the "
                   "example-robot-data package: pip install 'dlcc[robots]')")
    add_out(r, f"report directory (default: {USER_OUT})", default=USER_OUT)
    r.set_defaults(func=_robots)
