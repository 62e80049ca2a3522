"""The options every `dlcc` command shares, defined once: --debug, --out, --json, --no-plots, --quiet (and --counted's
type and default, shared by the optimisers); and the checks made before any work is done: that an output directory
can be written, that the figures can be drawn as the environment asks (`check_figures`)."""

from __future__ import annotations

import argparse
import contextlib
import tempfile
from pathlib import Path

from ..errors import ParameterError
from ..io.report import USER_OUT  # noqa: F401  (re-exported: the commands' default output folder)
from ..limits.registry import COUNTED_PARTS, limits_for
from ..pipeline.evaluate import counted_parts


def add_debug(parser: argparse.ArgumentParser, *, top: bool = False) -> None:
    """--debug: show the traceback of an error. Accepted before and after the subcommand; on a subcommand it
    defaults to SUPPRESS so that it does not reset a --debug given before the subcommand."""
    parser.add_argument("--debug", action="store_true", default=False if top else argparse.SUPPRESS,
                        help="show the traceback of an error (the exit code stays 2)")


def add_out(parser: argparse.ArgumentParser, help: str, *, default: str | None = None,
            required: bool = False) -> None:
    parser.add_argument("--out", default=default, required=required, help=help)


def add_json(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", metavar="-", choices=["-"],
                        help="'-': print the JSON results on stdout instead of writing files")


def add_no_plots(parser: argparse.ArgumentParser, help: str = "skip the figures") -> None:
    parser.add_argument("--no-plots", action="store_true", help=help)


def add_quiet(parser: argparse.ArgumentParser, help: str = "no progress or note lines") -> None:
    parser.add_argument("--quiet", action="store_true", help=help)


def check_out_dir(out: str | Path, option: str = "--out") -> Path:
    """Make sure `out` is, or can be made, a directory dlcc can write files into; raise ParameterError naming
    `option` otherwise. Leaves no trace: directories created for the test are removed again."""
    out = Path(out)
    if not str(out).strip():
        raise ParameterError(f"{option}: give a directory to write into")
    if out.exists() and not out.is_dir():
        raise ParameterError(f"{option}: {out} is an existing file, not a directory; give a directory")
    missing = [d for d in (out, *out.parents) if not d.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ParameterError(f"{option}: cannot write into {out} ({reason}); give a writable directory") from None
    finally:
        for d in missing:  # deepest first
            with contextlib.suppress(OSError):
                d.rmdir()
    return out


def check_figures(plots: bool) -> None:
    """With figures to draw, refuse a bad $DLCC_FIGURE_WORKERS now, not after the evaluation (ParameterError)."""
    if plots:
        from ..plots.workers import figure_workers

        figure_workers(1)


def default_counted(robot) -> str:  # noqa: ANN001
    """The optimisers' default --counted (`optimize`, `pareto`): the arm and wheel motors (otherwise the base pushes
    the load for free) and, with a support polygon, its limits (tip-over, and traction with a friction
    coefficient)."""
    parts = {"wheels", *limits_for(robot).default_parts}
    return "+".join(p for p in COUNTED_PARTS if p in parts)


def counted_type(text: str) -> str:
    """--counted's argparse type: the parts joined by '+', or the parser's one-line error."""
    try:
        return "+".join(counted_parts(text))
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
