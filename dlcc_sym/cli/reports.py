"""`dlcc reports`: regenerate a source checkout's committed reports/ (the only command that writes there).

Every other command writes where the user asks, by default into an untracked folder (`USER_OUT`, or next to the
config file), so following the README never rewrites the checkout's reports. Each report is the command below run
with `--out` set to the checkout's reports/ folder; `REPORTS` says which tracked files each one writes (a test
checks that together they cover every file of reports/ that git tracks).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ParameterError
from .options import add_out

ROOT = Path(__file__).resolve().parents[2]
"""The source checkout holding dlcc_sym/ (an editable install): its reports/ and examples/."""


@dataclass(frozen=True)
class Report:
    """One committed report: the dlcc command (its arguments after `dlcc`, without --out) and the files it writes
    under reports/ (glob patterns)."""

    argv: tuple[str, ...]
    writes: tuple[str, ...]


REPORTS: dict[str, Report] = {
    "paper": Report(("paper",), ("paper.md", "paper/*")),
    "optim": Report(("optimize", "--stability", "8"), ("optim.md", "optim/*")),
    "robots": Report(("robots", "examples/tiago.toml", "examples/panda_on_base.toml"), ("robots.md", "robots.json")),
    "bench": Report(("bench",), ("bench.md", "bench.json", "bench.png")),
    "cold": Report(("bench", "--cold"), ("cold.md", "cold.json")),
    "study-bench": Report(("sweep", "--bench"), ("study_bench.md", "study_bench.json")),
    "pareto": Report(("pareto", "examples/paper_case1.toml", "examples/paper_case2.toml", "examples/tiago.toml",
                      "--durations", "1:3:5", "1:3:5", "1.5:4.5:5", "--load", "30", "30", "3"),
                     ("pareto.md", "pareto/*")),
}


def command(name: str, out: Path) -> list[str]:
    """The `dlcc` arguments that regenerate report `name` into `out` (config paths relative to the checkout)."""
    r = REPORTS[name]
    return [str(ROOT / a) if a.endswith(".toml") else a for a in r.argv] + ["--out", str(out)]


def run(args: argparse.Namespace, main: Callable[[list[str]], int]) -> int:
    """`dlcc reports`: each report's command through `main` (the `dlcc` entry point, handed in by the parser's
    module, which imports this one)."""
    names = args.names or list(REPORTS)
    for name in names:
        if name not in REPORTS:
            raise ParameterError(f"reports: no report {name!r}; the reports: {', '.join(REPORTS)}")
    out = Path(args.out) if args.out else ROOT / "reports"
    if args.out is None and not (ROOT / "examples").is_dir():
        raise ParameterError(f"reports: regenerates a source checkout's reports/, and {ROOT} is not one (no "
                             "examples/); give --out")
    for name in names:
        argv = command(name, out)
        if args.dry_run:
            print("dlcc " + " ".join(argv))
            continue
        print(f"== {name}: dlcc {' '.join(argv)}", file=sys.stderr, flush=True)
        start = time.perf_counter()
        rc = main(argv)
        if rc:
            return rc
        print(f"== {name}: {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
    return 0


def register(subparsers: Any, func: Callable[[argparse.Namespace], int]) -> None:
    """The `reports` subcommand; `func(args)` runs it (`run` with the entry point)."""
    p = subparsers.add_parser(
        "reports", help="regenerate the checkout's committed reports/ (" + ", ".join(REPORTS) + ")",
        description="Regenerate the committed reports of a source checkout, each by its dlcc command with --out "
        "reports: " + "; ".join(f"{n}: dlcc {' '.join(r.argv)}" for n, r in REPORTS.items())
        + " (optim and bench take minutes, cold up to an hour). The other commands never write there: by default "
        "they write into ./dlcc_out or next to the config.")
    p.add_argument("names", nargs="*", metavar="NAME",
                   help=f"the reports to regenerate (default: all): {', '.join(REPORTS)}")
    add_out(p, "where to write them (default: the checkout's reports/)")
    p.add_argument("--dry-run", action="store_true", help="print the commands instead of running them")
    p.set_defaults(func=func)
