"""CLI commands of the code generator: `dlcc codegen [CONFIG] --out DIR [--case case1|case2]` and `dlcc bench`
(`--cold`: the first run against the tenth)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ParameterError
from .options import USER_OUT, add_out, check_out_dir

if TYPE_CHECKING:
    from ..pipeline.evaluate import Case


def _show_warnings() -> None:
    """Print the package logger's warnings (e.g. the VM fallback) on stderr; the library itself stays silent."""
    log = logging.getLogger("dlcc")
    if not any(isinstance(h, logging.StreamHandler) and not isinstance(h, logging.NullHandler)
               for h in log.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setLevel(logging.WARNING)
        handler.setFormatter(logging.Formatter("%(message)s"))
        log.addHandler(handler)


def _continuous_inputs(case: Case) -> tuple[dict[str, object], str]:
    """main.c's inputs of `dlcc_continuous` for a case with continuous torques (none without): the continuous
    torques and dwells, and the holding torques at rest in q(0) and q(T) as the evaluator computes them (the
    library's kernels give the trajectory's torques, not the robot's at rest in a pose); and the line that says
    which entries of the library leave the continuous torque out, with the load they give here ("" without)."""
    from dataclasses import replace

    from ..limits.continuous import ContinuousCapacity, ContinuousTorque
    from ..pipeline.evaluate import evaluate

    limit = ContinuousTorque.for_robot(case.robot)
    if limit is None:
        return {}, ""
    result = evaluate(case.robot, case.task, case.redundancy, case.options)
    cont = result.capacity.path(ContinuousCapacity.key)
    bare = replace(case.robot, continuous_torque=None, dwell=(0.0, 0.0))
    alone = evaluate(bare, case.task, case.redundancy, case.options).m_load
    note = (f"note: only dlcc_continuous counts the continuous torque (main.c calls it after dlcc_capacity: "
            f"{result.m_load:.6g} kg); dlcc_capacity, dlcc_reduce, dlcc_many and dlcc_reduce_lanes leave it out "
            f"({alone:.6g} kg here): call dlcc_continuous after them, as dlcc_model.h says")
    return {"continuous": cont.continuous, "dwell": cont.dwell, "hold_nl": cont.hold_nl, "hold_l": cont.hold_l}, note


def _codegen(args: argparse.Namespace) -> int:
    from ..chain.structure import get_model, structure_of
    from ..compiled.export import export
    from ..compiled.runtime import kernels_for
    from ..io.presets import paper_cases
    from ..pipeline.start_pose import start_configuration

    if args.config and args.case is not None:
        raise ParameterError(f"--case: chooses a paper case, but the config {args.config} gives the case; drop "
                             "--case or the config")
    check_out_dir(args.out)
    if args.config:
        from ..io import config
        from ..io.uncertainty import nominal_only

        case = nominal_only(config.load(Path(args.config)), "codegen")
    else:
        case = {c.name: c for c in paper_cases()}[args.case or "case1"]
    structure = structure_of(case.robot, case.task, case.redundancy)
    p, model = case.robot.parameter_vector(), get_model(structure)
    example = dict(q0=start_configuration(model, p, case.task), t=case.task.times(), p=p,
                   waypoints=case.task.waypoint_matrix(), durations=case.task.durations,
                   trial_load=case.options.trial_load, **model.limits.values(case.robot),
                   counted=case.options.counted_mask(model.limits),
                   singular_tol=case.options.singular_tol, residual_tol=case.options.residual_tol)
    inputs, note = _continuous_inputs(case)
    example.update(inputs)
    label = f"config {args.config}" if args.config else f"paper {case.name}"
    written = export(Path(args.out), kernels_for(structure), example, case_name=label)
    print("wrote " + ", ".join(str(w) for w in written))
    print(f"build and run: make -C {args.out} && {Path(args.out) / 'example'}")
    if note:
        print(note)
    return 0


def _bench(args: argparse.Namespace) -> int:
    from benchmarks import evaluator

    check_out_dir(args.out)
    if args.cold:
        from benchmarks import cold

        rep = cold.run(Path(args.out), only=args.goal, warm_runs=args.warm_runs)
        print(cold.markdown(rep), end="")
        print("wrote " + ", ".join(str(Path(args.out) / f) for f in ("cold.json", "cold.md")))
        return 0  # a goal missed is the report's finding, not a failure of the command
    if not evaluator.single_threaded():  # numpy is loaded: the benchmark runs in a fresh interpreter
        return evaluator.run_in_child(args)
    rep = evaluator.run(Path(args.out), large=args.large, case=args.case, repeat=args.repeat,
                        optimiser=not args.no_optimiser)
    print(evaluator.summary(rep))
    print("wrote " + ", ".join(str(Path(args.out) / f) for f in ("bench.json", "bench.md", "bench.png")))
    return 0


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
    b = subparsers.add_parser("bench", help="time the compiled path, CasADi's VM and numpy (<out>/bench.*)",
                              description="Time one trajectory evaluation of a paper case on the compiled path, "
                              "CasADi's virtual machine and the plain-numpy implementation, for growing grids, in "
                              "a fresh interpreter with one BLAS thread; writes <out>/bench.json and bench.png.")
    add_out(b, f"report directory (default: {USER_OUT}; `dlcc reports bench` writes reports/)", default=USER_OUT)
    b.add_argument("--large", action="store_true", help="also m = 1e6")
    b.add_argument("--case", choices=("case1", "case2"), default="case1", help="paper case (default case1)")
    b.add_argument("--repeat", type=int, default=7, help="runs per timing of the compiled path (median)")
    b.add_argument("--no-optimiser", action="store_true",
                   help="skip the optimiser's timings (NLP build, IPOPT per run, `dlcc optimize`; minutes)")
    from benchmarks.cold import GOALS, WARM_RUNS

    b.add_argument("--cold", action="store_true",
                   help="instead: the first run on an empty cache against warm runs, for the commands a new user "
                        "meets, each held to its goal (<out>/cold.*; up to an hour)")
    b.add_argument("--goal", action="append", choices=[g.name for g in GOALS],
                   help="with --cold: only this command (repeatable; default all)")
    b.add_argument("--warm-runs", type=int, default=WARM_RUNS,
                   help=f"with --cold: warm runs per command (median; default {WARM_RUNS})")
    b.set_defaults(func=_bench)
