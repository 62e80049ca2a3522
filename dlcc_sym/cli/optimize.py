"""`dlcc optimize`: the optimised redundancy resolution against the fixed one, for the paper preset or a config."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import ParameterError
from ..pipeline.evaluate import Options
from .options import USER_OUT, add_no_plots, add_out, add_quiet, check_out_dir, counted_type, default_counted
from .timelaw import add_law_options

BOX = 1.0
"""m or rad, --box's default: every correction coefficient within ±1."""


def _optimize(args: argparse.Namespace) -> int:
    from optim.nlp import OptimSettings, check_coefficients
    from optim.report import compare_job, optimised_jobs, study, table, write

    from ..io import config
    from ..io.presets import paper_cases
    from ..io.uncertainty import nominal_only

    if args.time_law == "free":
        from .timelaw import optimize_free

        return optimize_free(args, default_counted)
    if args.duration is not None:
        raise ParameterError("--duration: with --time-law free (the fixed law keeps the config's duration)")
    if args.config and args.case is not None:
        raise ParameterError(f"--case: chooses a paper case, but the config {args.config} gives the case; drop "
                             "--case or the config")
    if args.config:
        cases = [nominal_only(config.load(Path(args.config)), "optimize")]
        out = Path(args.out) if args.out else Path(args.config).parent / f"{Path(args.config).stem}_optim"
        source = f"`{args.config}`"
    else:
        cases = [c for c in paper_cases() if (args.case or "all") in ("all", c.name)]
        out = Path(args.out or USER_OUT)
        source = "the paper preset"
    check_out_dir(out)
    if args.grid is not None:
        import dataclasses

        cases = [dataclasses.replace(c, task=dataclasses.replace(c.task, grid=args.grid)) for c in cases]
    base = OptimSettings(free_end=not args.fixed_end, free_start=args.free_start, bound=_box(args),
                         between=args.between, starts=args.starts)
    coefficients = args.coefficients or [4, 8, 12]
    for case in cases:  # before any work: a K the grid cannot hold would build for minutes
        for k in coefficients:
            check_coefficients(k, case.task, args.between)
    progress = None if args.quiet else (lambda line: print(f"  {line}", file=sys.stderr))
    studies = []
    if args.stability is not None and args.config:
        raise ParameterError("--stability: studies the paper's cases on the assumed footprint; drop the config")
    drawings: list = []  # figures drawn in worker processes while the next study computes
    start = workers = None
    if not args.no_plots:
        from ..plots.workers import draw_later, import_soon, start_workers

        workers = start_workers(background=True)  # forked now, before the study starts any thread
        if workers is None:
            import_soon()

        def start(s: Any) -> None:  # the optimised resolution's figures, once a study's family members are in
            drawings.append(draw_later(optimised_jobs(s, out), background=True, pool=workers))
    try:
        for case in cases:
            counted = args.counted or default_counted(case.robot)
            if args.config and args.counted is None and case.options.resolved(case.robot).counted != counted \
                    and not args.quiet:
                print(f"  note: optimising with {counted} counted (the config counts "
                      f"{case.options.resolved(case.robot).counted});"
                      " --counted chooses", file=sys.stderr)
            options = Options(counted=counted, trial_load=case.options.trial_load,
                              singular_tol=case.options.singular_tol, residual_tol=case.options.residual_tol)
            s = study(case, options, coefficients, base, bound=not args.no_bound,
                      search_evaluations=args.search, progress=progress, optimised=start)
            studies.append(s)
            if start is not None:
                drawings.append(draw_later([compare_job(s, out)], background=True, pool=workers))
        stability = None
        if args.stability is not None:
            from optim.stability import stability_study

            stability = stability_study(cases, args.stability, base, progress)
        print(table(studies), flush=True)  # the answer, before the figures are waited for
        written = write(studies, base, out, plots=not args.no_plots, source=source, stability=stability,
                        stability_k=args.stability or 0, drawings=drawings)
    finally:
        for drawing in drawings:
            drawing.close()
        if workers is not None:
            workers.close()
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _box(args: argparse.Namespace) -> float:
    """--box, or the old spelling --bound (which read as the opposite of --no-bound, an unrelated option)."""
    if args.old_box is None:
        return args.box
    if args.box != BOX:
        raise ParameterError("--bound: the old spelling of --box, given beside --box; keep --box")
    if not args.quiet:
        print("  note: --bound (the coefficients' box) is now --box; --bound still works for now", file=sys.stderr)
    return args.old_box


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("optimize", help="search the redundancy resolution that carries the most",
                              description="Maximise m_load over smooth corrections of the redundancy variables' "
                                          "straight lines (IPOPT), against the fixed resolution and the free-base "
                                          "bound. Without CONFIG: the paper preset's two cases.")
    p.add_argument("config", nargs="?", help="a config file (docs/config.md); default: the paper preset")
    p.add_argument("--case", default=None, choices=("all", "case1", "case2"),
                   help="without CONFIG: the paper case (default: all)")
    p.add_argument("--coefficients", "-K", type=int, nargs="+", default=None,
                   help="B-spline coefficients per redundancy variable, one study each (default: 4 8 12; with "
                        "--time-law free: 4, after the straight line)")
    p.add_argument("--fixed-end", action="store_true", help="keep the redundancy variables' end values")
    p.add_argument("--counted", default=None, type=counted_type,
                   help="what limits the load: arm, wheels, tipover, traction joined by '+' (default: arm+wheels, "
                        "plus the support's limits if the robot has one; with 'arm' alone the base pushes for free)")
    p.add_argument("--free-start", action="store_true",
                   help="free the redundancy variables' start values too (the end effector's start is kept, the "
                        "robot starts at rest; the start bound then no longer applies)")
    p.add_argument("--stability", type=int, metavar="K", default=None,
                   help="also optimise the paper's cases on the assumed footprint with K coefficients, with and "
                        "without tip-over, start kept and free (a section of optim.md; several minutes)")
    p.add_argument("--grid", type=int, help="grid points (default: the task's)")
    p.add_argument("--between", type=int, default=1, help="constraint points inside every interval (default 1)")
    p.add_argument("--box", type=float, default=BOX, metavar="M",
                   help="box on every coefficient, |c| <= M in m or rad (default 1)")
    p.add_argument("--bound", dest="old_box", type=float, default=None, help=argparse.SUPPRESS)  # the old --box
    p.add_argument("--starts", type=int, default=1, help="IPOPT runs: the straight line, then random starts")
    p.add_argument("--no-bound", action="store_true", help="skip the free-base bound and the start bound (the "
                                                            "two upper bounds of the table)")
    p.add_argument("--search", type=_non_negative, default=0, metavar="N",
                   help="also run a derivative-free search with N evaluations (first K)")
    add_law_options(p, resolution="; with the straight-line resolution and each -K's correction")
    p.add_argument("--duration", type=float, metavar="S", help="with --time-law free: the duration T, s (default: "
                                                               "the config's)")
    add_out(p, f"report directory (default: {USER_OUT}, or <config>_optim next to a config)")
    add_no_plots(p)
    add_quiet(p, "no progress lines and no notes")
    p.set_defaults(func=_optimize)
