"""Command-line interface: a thin layer over the Python API, on the top floor (it imports every stage, `optim` and
`benchmarks`; nothing imports it).

This module builds the parser and runs the `paper` command; one module per command family beside it: `run` (`run`,
`check`), `codegen` (`codegen`, and `bench`, whose measurements are the top-level `benchmarks` package), `study`
(`sweep`, `fastest`, `solve`), `optimize`, `map`, `timelaw` (`pareto`, and the free time law of `optimize` and
`fastest`); `options` holds the options every command shares, defined once. `python -m dlcc_sym.cli` runs `main`
(`__main__`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path

from .. import __doc__ as package_doc
from ..errors import DlccError
from ..io import config
from ..io.presets import PAPER_TOLERANCES, PAPER_VALUES, paper_cases, tipover_cases
from ..io.report import result_dict
from ..pipeline.evaluate import Result
from ..pipeline.grid_check import grid_check
from ..pipeline.guaranteed import guaranteed
from . import reports
from .codegen import register as register_codegen
from .map import register as register_map
from .optimize import register as register_optimize
from .options import USER_OUT, add_debug, add_json, add_no_plots, add_out, check_figures, check_out_dir
from .run import register as register_run
from .run import write_outputs
from .status import compile_status
from .status import enabled as status_enabled
from .study import register as register_study
from .timelaw import register as register_timelaw


def _paper(args: argparse.Namespace) -> int:
    """`dlcc run` on the two shipped config files (presets.paper_cases), with the paper's column and paper.md, and
    each case again with tip-over counted on the assumed footprint (presets.tipover_cases)."""
    out = Path(args.out)
    if args.json != "-":
        check_out_dir(out)
        check_figures(not args.no_plots)
    start = time.perf_counter()
    cases = paper_cases()
    results: list[Result] = [config.run(c) for c in cases + tipover_cases(cases)]
    robust = {r.name: guaranteed(r, PAPER_TOLERANCES) for r in results}
    grids = {r.name: check for r in results if (check := grid_check(r)) is not None}
    elapsed = time.perf_counter() - start
    if args.json == "-":
        print(json.dumps({"cases": [result_dict(r, robust[r.name], grids.get(r.name)) for r in results]}))
        return 0
    written = write_outputs(results, out / "paper", plots=not args.no_plots, extra={"paper_values_kg": PAPER_VALUES},
                            paper=PAPER_VALUES, guaranteed=robust, grids=grids)
    if not args.no_plots:
        from ..io.paper_report import write_paper_report

        written.append(write_paper_report(out / "paper.md", results[:len(cases)], results[len(cases):], robust,
                                          grids))
    print(f"\nevaluated in {elapsed:.2f} s; wrote " + ", ".join(str(p) for p in written))
    return 0


# Other modules add their subcommands here: each entry is register(subparsers), which adds a parser whose
# `func(args) -> int` runs the command. Keep this file a thin layer over the Python API.
_COMMANDS: list = [register_run, register_codegen, register_optimize, register_study, register_map, register_timelaw,
                   lambda sub: reports.register(sub, lambda args: reports.run(args, main))]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dlcc", description=package_doc)
    add_debug(parser, top=True)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("paper", help="reproduce the paper's two case studies (tables, JSON, figures)",
                       description="Evaluate the paper's two case studies (the shipped configs "
                       "dlcc_sym/io/data/paper_case1.toml and paper_case2.toml): the table with the paper's column, "
                       "<out>/paper/results.json, the figures and <out>/paper.md.")
    add_out(p, f"report directory (default: {USER_OUT}; `dlcc reports` writes the checkout's reports/)",
            default=USER_OUT)
    add_no_plots(p, "skip the figures and paper.md")
    add_json(p)
    p.set_defaults(func=_paper)
    for register in _COMMANDS:
        register(sub)
    for choice in sub.choices.values():  # --debug after the subcommand too
        add_debug(choice)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with compile_status(status_enabled(bool(getattr(args, "quiet", False)))):
            return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0
    except (DlccError, OSError) as exc:  # our errors, and files that cannot be read or written
        if args.debug:
            traceback.print_exc()
        print(f"dlcc: error: {exc}", file=sys.stderr)
        return 2

