"""Command-line interface: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from optim.cli import register as register_optimize  # noqa: E402  (the optimiser is a layer above dlcc_sym)

from . import __doc__ as package_doc
from . import codegen_cli, config
from .errors import DlccError
from .evaluate import Result
from .presets import PAPER_VALUES, paper_cases
from .report import result_dict
from .run_cli import register as register_run
from .run_cli import write_outputs


def _paper(args: argparse.Namespace) -> int:
    """`dlcc run` on the two shipped config files (presets.paper_cases), with the paper's column and paper.md."""
    out = Path(args.out)
    start = time.perf_counter()
    results: list[Result] = [config.run(c) for c in paper_cases()]
    elapsed = time.perf_counter() - start
    if args.json == "-":
        print(json.dumps({"cases": [result_dict(r) for r in results]}))
        return 0
    written = write_outputs(results, out / "paper", plots=not args.no_plots, extra={"paper_values_kg": PAPER_VALUES},
                            paper=PAPER_VALUES)
    if not args.no_plots:
        from .paper_report import write_paper_report

        written.append(write_paper_report(out / "paper.md", results))
    print(f"\nevaluated in {elapsed:.2f} s; wrote " + ", ".join(str(p) for p in written))
    return 0


# Other modules add their subcommands here: each entry is register(subparsers), which adds a parser whose
# `func(args) -> int` runs the command. Keep this file a thin layer over the Python API.
_COMMANDS: list = [register_run, codegen_cli.register, register_optimize]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dlcc", description=package_doc)
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("paper", help="reproduce the paper's two case studies (tables, JSON, figures)")
    p.add_argument("--out", default="reports", help="report directory (default: reports)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures and paper.md")
    p.add_argument("--json", metavar="-", choices=["-"],
                   help="'-': print the JSON results on stdout instead of writing files")
    p.set_defaults(func=_paper)
    for register in _COMMANDS:
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0
    except (DlccError, OSError) as exc:  # our errors, and files that cannot be read or written
        if args.debug:
            raise
        print(f"dlcc: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
