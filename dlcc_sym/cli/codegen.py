"""CLI commands of the code generator: `dlcc codegen [CONFIG] --out DIR [--case case1|case2]` and `dlcc bench`."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from ..errors import ParameterError
from .options import add_out, check_out_dir


def _show_warnings() -> None:
    """Print the package logger's warnings (e.g. the VM fallback) on stderr; the library itself stays silent."""
    log = logging.getLogger("dlcc")
    if not any(isinstance(h, logging.StreamHandler) and not isinstance(h, logging.NullHandler)
               for h in log.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setLevel(logging.WARNING)
        handler.setFormatter(logging.Formatter("%(message)s"))
        log.addHandler(handler)


def _codegen(args: argparse.Namespace) -> int:
    from ..compiled.export import export
    from ..compiled.runtime import kernels_for
    from ..io.presets import paper_cases
    from ..pipeline.evaluate import get_model, structure_of
    from ..pipeline.start_pose import start_configuration

    if args.config and args.case is not None:
        raise ParameterError(f"--case: chooses a paper case, but the config {args.config} gives the case; drop "
                             "--case or the config")
    check_out_dir(args.out)
    if args.config:
        from ..io import config

        case = config.load(Path(args.config))
    else:
        case = {c.name: c for c in paper_cases()}[args.case or "case1"]
    structure = structure_of(case.robot, case.task, case.redundancy)
    p = case.robot.parameter_vector()
    stall, no_load = case.robot.motor_vectors()
    example = dict(q0=start_configuration(get_model(structure), p, case.task), t=case.task.times(), p=p,
                   waypoints=case.task.waypoint_matrix(), durations=case.task.durations,
                   trial_load=case.options.trial_load, stall=stall, no_load=no_load,
                   counted=case.options.counted_mask(case.robot.n, get_model(structure).limits.kinds),
                   singular_tol=case.options.singular_tol, residual_tol=case.options.residual_tol)
    if case.robot.support is not None:
        example["support"] = case.robot.support_vector()
    label = f"config {args.config}" if args.config else f"paper {case.name}"
    written = export(Path(args.out), kernels_for(structure), example, case_name=label)
    print("wrote " + ", ".join(str(w) for w in written))
    print(f"build and run: make -C {args.out} && {Path(args.out) / 'example'}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .bench import run_in_child

    check_out_dir(args.out)
    return run_in_child(args)


def register(subparsers: argparse._SubParsersAction) -> None:
    _show_warnings()
    p = subparsers.add_parser("codegen", help="export the generated C library, a Makefile and an example main.c",
                              description="Write the generated C sources of a model, its header, a Makefile, a "
                              "CMakeLists.txt and an example main.c that evaluates the case and prints m_load "
                              "(docs/codegen.md).")
    p.add_argument("config", nargs="?", help="a config file (docs/config.md) whose model to export; default: a paper"
                                             " case")
    add_out(p, "directory to write the sources into", required=True)
    p.add_argument("--case", choices=("case1", "case2"), default=None,
                   help="without CONFIG: the paper case whose model structure (and inputs, in main.c) to export "
                        "(default case1)")
    p.set_defaults(func=_codegen)
    b = subparsers.add_parser("bench", help="time the compiled path, CasADi's VM and numpy (reports/bench.*)",
                              description="Time one trajectory evaluation of a paper case on the compiled path, "
                              "CasADi's virtual machine and the plain-numpy implementation, for growing grids, in "
                              "a fresh interpreter with one BLAS thread; writes <out>/bench.json and bench.png.")
    from .bench import add_arguments

    add_arguments(b)
    b.set_defaults(func=_bench)
