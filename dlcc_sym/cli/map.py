"""`dlcc map CONFIG`: the payload map of a config's robot (docs/maps.md)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import ParameterError
from ..io import config
from ..io.map_report import largest_line, summary, write_csv, write_summary
from ..io.uncertainty import nominal_only
from ..pipeline.evaluate import Case
from ..pipeline.map import PLANES, MapSpec, payload_map
from .options import USER_OUT, add_json, add_no_plots, add_out, check_out_dir

PAPER = "paper"
"""`dlcc map paper`: the paper's robot on the assumed footprint, arm motors and tip-over counted (Case 1's)."""


def _case(text: str) -> tuple[Case, Path]:
    if text == PAPER:
        from ..io.presets import tipover_cases

        return tipover_cases()[0], Path(USER_OUT) / "paper_map"
    path = Path(text)
    return nominal_only(config.load(path), "map"), path.parent / f"{path.stem}_map"


def _accel(text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ParameterError(f"--accel: give the tool's acceleration as comma-separated numbers in m/s², e.g. "
                             f"2,0,0; got {text!r}") from None


def _map(args: argparse.Namespace) -> int:
    case, default = _case(args.config)
    out = Path(args.out) if args.out else default
    if args.json != "-":
        check_out_dir(out)
    options = case.options if args.counted is None else dataclasses.replace(case.options, counted=args.counted)
    spec = MapSpec(plane=args.plane, height=args.height, cell=args.cell, samples=args.samples,
                   candidates=args.candidates, accel=_accel(args.accel), seed=args.seed)
    if case.robot.continuous_torque is not None:
        print("note: the map does not count motors.*.continuous_torque: the RMS over a cycle is a whole path's limit, "
              "and a map's poses have no path (dlcc run counts it)", file=sys.stderr)
    start = time.perf_counter()
    pm = payload_map(case.robot, case.redundancy, options, spec, name=case.name)
    seconds = time.perf_counter() - start
    if args.json == "-":
        print(json.dumps(summary(pm, seconds)))
        return 0
    out.mkdir(parents=True, exist_ok=True)
    written = [write_csv(pm, out / f"{case.name}_map.csv"), write_summary(pm, out / f"{case.name}_map.json", seconds)]
    if not args.no_plots:
        from ..plots.map import write_map_figure

        written.append(write_map_figure(pm, out / f"{case.name}_map.png"))
    s = summary(pm, seconds)
    print(f"{case.name}: {s['reachable']} of {s['cells']} cells reachable ({spec.cell:g} m), {largest_line(s)}; "
          f"binding: {', '.join(f'{k} {v}' for k, v in sorted(s['binding_cells'].items()))}")
    print(f"mapped in {seconds:.2f} s; wrote " + ", ".join(str(p) for p in written))
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("map", help="payload map: the capacity over a grid of tool positions",
                              description="The capacity of the config's robot over a grid of tool positions, each "
                              "cell at the best pose found over the arm's redundancy, held still (or with --accel, "
                              "the tool accelerating from rest); CSV, JSON summary and a heat map (docs/maps.md). "
                              "CONFIG 'paper': the paper's robot on the assumed footprint, tip-over counted.")
    p.add_argument("config", help="the TOML config file, or 'paper'")
    p.add_argument("--cell", type=float, default=0.05, help="cell size, m (default 0.05)")
    p.add_argument("--plane", choices=PLANES, default="horizontal", help="a URDF arm's plane: horizontal (at "
                   "--height) or vertical (x-z through the base); a planar arm maps its own plane")
    p.add_argument("--height", type=float, default=None, help="the horizontal plane's height, m (default: the "
                   "median height of the sampled tool points)")
    p.add_argument("--samples", type=int, default=20000, help="arm configurations sampled over the joint ranges "
                   "(default 20000)")
    p.add_argument("--candidates", type=int, default=6, help="poses projected onto each cell (default 6)")
    p.add_argument("--accel", default=None, metavar="AX,AY[,AZ]", help="the tool's acceleration from rest, m/s², "
                   "base frame (a dynamic map; the config's redundancy resolves the joints)")
    p.add_argument("--counted", default=None, help="what limits the load (default: the config's options.counted)")
    p.add_argument("--seed", type=int, default=0, help="the samples' random seed")
    add_out(p, f"output directory (default: <config dir>/<config stem>_map; 'paper': ./{USER_OUT}/paper_map)")
    add_no_plots(p, "skip the heat map")
    add_json(p)
    p.set_defaults(func=_map)
