"""reports/robots.md: URDF robots beside their makers' payloads.

For each config: the load it carries along its path (the dynamic capacity), the static capacity along the same
path (held still at every grid pose: gravity alone), the static capacity with the arm stretched out horizontally,
and the maker's published arm payload. The differences say how much of the capacity the motion takes and how the
maker's single number relates to a pose-by-pose torque budget. Per joint: its range (the URDF's), where the path
takes it, its peak torque (the URDF's effort) and a continuous torque beside it, each with where it comes from: the
config's `continuous_torque`, else an assumption stated as one (`ASSUMED_CONTINUOUS_SHARE` of the peak: a URDF
gives peaks only, and neither maker publishes per-joint continuous torques in the sources named), and the load
along the path with those continuous torques counted (the RMS over the motion, `limits.continuous`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..pipeline.capacity import Capacity
from ..pipeline.evaluate import Case, Result, hold
from ..pipeline.guaranteed import Guaranteed, guaranteed
from .config import run
from .presets import PAPER_TOLERANCES

TOLERANCES = PAPER_TOLERANCES
"""The guaranteed column's tolerances: ±10 % on every body's mass and inertia entries, ±5 % on every motor's stall
torque and no-load speed (the URDF's effort and velocity), as for the paper's cases."""


@dataclass(frozen=True)
class Maker:
    """What a maker publishes for an arm, and the pose where a static rating is usually taken."""

    payload_kg: float
    source: str
    stretched: tuple[float, ...]
    """The arm's joints with the arm stretched out horizontally in front (rad)."""
    stretched_note: str


MAKERS = {
    "tiago_no_hand.urdf": Maker(2.0, "PAL Robotics, TIAGo datasheet: arm payload 2 kg (without end effector)",
                                (1.5708, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                                "arm_1 at 90 deg, every other joint 0: the arm straight out in front, horizontal"),
    "panda.urdf": Maker(3.0, "Franka Emika, Panda datasheet: payload 3 kg",
                        (0.0, math.pi / 2, 0.0, -0.07, 0.0, math.pi / 2, math.pi / 4),
                        "joint 2 at 90 deg, joint 4 at its limit -0.07 rad, joint 6 at 90 deg: the arm straight "
                        "out in front, horizontal"),
}


ASSUMED_CONTINUOUS_SHARE = 0.5
"""An assumption, not a maker's figure: where a config gives a joint no continuous torque, the report takes this
share of the URDF's peak (effort) as its continuous torque, labelled "assumed" wherever it is shown."""


@dataclass(frozen=True)
class JointRow:
    """One arm joint: its URDF range (rad; ±inf for a continuous joint), the range the path takes (rad), its peak
    torque (N·m, the URDF's effort; None without <limit>), its continuous torque (N·m) and where that comes from,
    and the RMS of its torque along the path at the load with the continuous torques counted (N·m)."""

    name: str
    lower: float
    upper: float
    path_min: float
    path_max: float
    peak: float | None
    continuous: float | None
    continuous_from: str
    rms: float


@dataclass(frozen=True)
class Row:
    name: str
    urdf: str
    dynamic: Result
    static_min_kg: float
    static_k: int
    static_joint: str
    stretched_kg: float | None
    stretched_joint: str | None
    maker: Maker | None
    joints: tuple[JointRow, ...] = ()
    continuous: Result | None = None
    """The path evaluated with the joints' continuous torques counted."""
    robust: Guaranteed | None = None
    """The guaranteed load along the path over `TOLERANCES` (None where the config counts a continuous torque,
    which the guaranteed load does not cover)."""
    peaks: Result | None = None
    """The path evaluated with the peaks alone: the robot without any continuous torque (`dynamic` where the config
    gives none)."""
    static_status: str = "ok"
    """The held-still capacity's verdict at its smallest pose (`verdict`: "ok", or why it is unrealizable there)."""
    stretched_status: str | None = None
    """The stretched-out pose's verdict (None without a maker's pose)."""


def continuous_torques(case: Case) -> tuple[tuple[float | None, ...], tuple[str, ...]]:
    """Per arm joint the continuous torque (N·m) the report counts and where it comes from: the config's, else
    `ASSUMED_CONTINUOUS_SHARE` of the URDF's peak (None where the URDF gives no effort either)."""
    robot = case.robot
    assert robot.urdf is not None
    given = robot.continuous_torque or (None,) * (robot.n + 2)
    values, sources = [], []
    for j, lim in enumerate(robot.urdf.limits):
        if given[j] is not None:
            values.append(given[j])
            sources.append("config")
        elif lim.effort is not None:
            values.append(ASSUMED_CONTINUOUS_SHARE * lim.effort)
            sources.append(f"assumed: {ASSUMED_CONTINUOUS_SHARE:g} × peak (none in the URDF)")
        else:
            values.append(None)
            sources.append("none (the URDF gives no effort)")
    return tuple(values), tuple(sources)


def joint_rows(case: Case, result: Result) -> tuple[tuple[JointRow, ...], Result]:
    """The joints' ranges and torques (`JointRow`), and the path evaluated with their continuous torques."""
    robot = case.robot
    assert robot.urdf is not None
    values, sources = continuous_torques(case)
    wheels = (robot.continuous_torque or (None,) * (robot.n + 2))[robot.n:]
    cont = run(replace(case, robot=replace(robot, continuous_torque=(*values, *wheels))))
    rms = cont.capacity.path("continuous_torque").rms(  # type: ignore[union-attr]
        cont.m_load if math.isfinite(cont.m_load) else 0.0)
    q = result.motion.q[:, 3:]
    rows = tuple(JointRow(lim.name, lim.lower, lim.upper, float(q[:, j].min()), float(q[:, j].max()), lim.effort,
                          values[j], sources[j], float(rms[j])) for j, lim in enumerate(robot.urdf.limits))
    return rows, cont


def verdict(cap: Capacity) -> str:
    """A held pose's status as `dlcc run` words it, without its count of points (a held pose is its own two rest
    states): "ok", or "unrealizable: <reasons>", or the capacity's other status."""
    if cap.unrealizable:
        return "unrealizable: " + "; ".join(dict.fromkeys(reason for _, _, reason in cap.unrealizable))
    return cap.status


def static_along(case: Case, result: Result) -> tuple[float, int, str, str]:
    """The smallest static capacity over the path's grid poses (held still at each), its 1-based point, joint and
    verdict."""
    best = (math.inf, 0, "-", "ok")
    for k, q in enumerate(result.motion.q):
        cap = hold(case.robot, q, case.redundancy, case.options).capacity
        if cap.m_load < best[0]:
            best = (cap.m_load, k + 1, cap.limiting_name, verdict(cap))
    return best


def robot_row(case: Case) -> Row:
    if case.robot.urdf is None:
        raise ValueError(f"{case.name}: not a URDF arm")
    result = run(case)
    static, k, joint, static_status = static_along(case, result)
    urdf = Path(case.robot.urdf.path).name
    maker = MAKERS.get(urdf)
    stretched = joint_s = stretched_status = None
    if maker is not None:
        q = np.concatenate([case.task.q0[:3] if case.task.q0 is not None else result.motion.q[0, :3],
                            maker.stretched])
        held = hold(case.robot, q, case.redundancy, replace(case.options, counted="arm")).capacity
        stretched, joint_s, stretched_status = held.m_load, held.limiting_name, verdict(held)
    joints, cont = joint_rows(case, result)
    covered = not any(p.counted.any() for p in result.capacity.paths)  # the guaranteed load refuses them
    robust = guaranteed(result, TOLERANCES) if covered else None
    peaks = result if case.robot.continuous_torque is None else run(
        replace(case, robot=replace(case.robot, continuous_torque=None, dwell=(0.0, 0.0))))
    return Row(case.name, urdf, result, static, k, joint, stretched, joint_s, maker, joints, cont, robust, peaks,
               static_status, stretched_status)


def _kg(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def _with(limiting: str, status: str | None) -> str:
    """A limiting cell with its status where that is not "ok" (as `dlcc run` prints it under its row)."""
    return limiting if status in (None, "ok") else f"{limiting}; {status}"


def write_robots_report(cases: list[Case], out: Path) -> list[Path]:
    """reports/robots.md and robots.json for the URDF configs `cases`."""
    rows = [robot_row(c) for c in cases]
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# URDF robots: the load along a path, held still, and the maker's payload",
        "",
        "Generated by `dlcc robots` from the configs named below (their headers state every assumption). The",
        "arm motors are the URDF's effort and velocity limits read as eq 16's torque–speed lines; gravity 9.81 m/s².",
        "",
        "| case | URDF | along the path [kg] | limiting | guaranteed along the path [kg] | limiting | "
        "held still along the path [kg] | limiting | arm stretched out [kg] | limiting | maker's payload [kg] |",
        "| --- | --- | ---: | --- | ---: | --- | ---: | --- | ---: | --- | ---: |",
    ]
    for r in rows:
        lim = r.dynamic.capacity.limiting
        # a whole-path limit (the continuous torque's "<motor> RMS") decides with no point: its name alone
        where = r.dynamic.capacity.limiting_name if lim is None else f"{lim.joint_name}, k = {lim.k}, t = {lim.t:.3f} s"
        g = None if r.robust is None else r.robust.limiting
        robust = ("not covered: a continuous torque counted" if r.robust is None else
                  "-" if g is None else f"{g.joint_name}, k = {g.k}")
        static = "-" if r.static_joint == "-" else f"{r.static_joint}, k = {r.static_k}"
        lines.append(f"| {r.name} | {r.urdf} | {_kg(r.dynamic.capacity.m_load)} | "
                     f"{_with(where, r.dynamic.capacity.status)} | "
                     f"{_kg(None if r.robust is None else r.robust.m_load)} | "
                     f"{_with(robust, None if r.robust is None else r.robust.capacity.status)} | "
                     f"{_kg(r.static_min_kg)} | {_with(static, r.static_status)} | {_kg(r.stretched_kg)} | "
                     f"{_with(r.stretched_joint or '-', r.stretched_status)} | "
                     f"{_kg(r.maker.payload_kg if r.maker else None)} |")
    lines += ["", "Guaranteed: the load every robot within ±10 % on each body's mass and inertia entries and ±5 % on",
              "each motor's stall torque and no-load speed carries along the same path, exact",
              "([guaranteed loads](../docs/guaranteed.md)); the tolerances are our assumption, not the makers'.",
              "", "Held still: the robot at the path's pose k with zero speed and acceleration (`dlcc_sym.hold`), the",
              "smallest over the grid; counted as along the path (arm motors, tip-over with a support). Arm",
              "stretched out: arm motors only, at the pose named below. Makers' numbers:", ""]
    for r in rows:
        if r.maker is not None:
            lines.append(f"- {r.urdf}: {r.maker.source}; stretched pose: {r.maker.stretched_note}.")
    lines += _joint_lines(rows)
    lines += ["", "## Why they differ", "",
              "- A maker's payload is one number for the whole workspace, at speed, usually with the arm stretched",
              "  out; a path's capacity is the torque budget at the poses and accelerations that path takes. Along",
              "  a path the arm rarely sits at full horizontal reach, so the static capacity there is larger; the",
              "  motion then takes its share (the column along the path against held still).",
              "- URDF effort limits are the joints' peak torques as the model file states them; a maker's rating",
              "  leaves margin for continuous duty, control reserve, the wrist's own limits and its end effector",
              "  (TIAGo's 2 kg is without the hand; the Panda's 3 kg includes the gripper's mass).",
              "- dlcc reads the effort as the stall torque of eq 16's line, which lowers the torque available at",
              "  speed; the box model (`motors.model = \"box\"`) reads it as speed-independent.", ""]
    md = out / "robots.md"
    md.write_text("\n".join(lines))
    js = out / "robots.json"
    js.write_text(json.dumps({"robots": [{
        "name": r.name, "urdf": r.urdf, "along_path_kg": r.dynamic.capacity.m_load,
        "along_path_limiting": r.dynamic.capacity.limiting_name, "along_path_status": r.dynamic.capacity.status,
        "guaranteed_status": None if r.robust is None else r.robust.capacity.status,
        "held_still_status": r.static_status, "stretched_status": r.stretched_status,
        "peaks_alone_kg": (r.peaks or r.dynamic).capacity.m_load, "held_still_kg": r.static_min_kg,
        "guaranteed_kg": None if r.robust is None else r.robust.m_load, "guaranteed_tolerances": TOLERANCES.describe(),
        "held_still_k": r.static_k, "held_still_joint": r.static_joint, "stretched_kg": r.stretched_kg,
        "stretched_joint": r.stretched_joint, "maker_payload_kg": r.maker.payload_kg if r.maker else None,
        "maker_source": r.maker.source if r.maker else None,
        "with_continuous_kg": r.continuous.m_load if r.continuous else None,
        "assumed_continuous_share": ASSUMED_CONTINUOUS_SHARE,
        "joints": [{"name": j.name, "lower_rad": _finite(j.lower), "upper_rad": _finite(j.upper), "range_from": "urdf",
                    "path_min_rad": j.path_min, "path_max_rad": j.path_max, "peak_Nm": j.peak,
                    "peak_from": "urdf effort", "continuous_Nm": j.continuous, "continuous_from": j.continuous_from,
                    "rms_Nm": j.rms} for j in r.joints]} for r in rows]}, indent=1) + "\n")
    return [md, js]


def _finite(v: float) -> float | str:
    return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")


def _range(lo: float, hi: float) -> str:
    return "continuous" if not (math.isfinite(lo) or math.isfinite(hi)) else f"{lo:.3f} .. {hi:.3f}"


def _joint_lines(rows: list[Row]) -> list[str]:
    """Per robot, its joints: range, where the path takes them, peak and continuous torque, and the load with the
    continuous torques counted."""
    out = ["", "## Joint ranges, peak and continuous torques", "",
           "Range: the URDF's <limit lower upper> (rad). Peak: the URDF's effort (dlcc's stall torque).",
           "Continuous: the config's `continuous_torque` where it gives one; a URDF states none, and the makers'",
           f"sources above give none per joint, so elsewhere it is an assumption, {ASSUMED_CONTINUOUS_SHARE:g} × peak,",
           "labelled as such. RMS: the joint's torque over the motion at the load along the path with those",
           "continuous torques counted (`motors.arm.continuous_torque`, no dwell)."]
    for r in rows:
        lim = r.continuous.capacity.path("continuous_torque") if r.continuous else None
        binding = "-" if lim is None or lim.binding is None else r.joints[lim.binding].name
        load = r.continuous.m_load if r.continuous else math.nan
        status = r.continuous.capacity.status if r.continuous else "ok"
        out += ["", f"**{r.name}** ({r.urdf}): along the path {_kg((r.peaks or r.dynamic).capacity.m_load)} kg with "
                "the peaks "
                f"alone, {_kg(load)} kg with the continuous torques counted (binding RMS: {binding})"
                + ("." if status == "ok" else f": {status}."), "",
                "| joint | range [rad] | along the path [rad] | peak [N·m] | continuous [N·m] | continuous from | "
                "RMS [N·m] |", "| --- | --- | --- | ---: | ---: | --- | ---: |"]
        for j in r.joints:
            outside = not (j.lower <= j.path_min and j.path_max <= j.upper)
            out.append(f"| {j.name} | {_range(j.lower, j.upper)} | {j.path_min:.3f} .. {j.path_max:.3f}"
                       f"{' (outside)' if outside else ''} | {_kg(j.peak)} | {_kg(j.continuous)} | {j.continuous_from} "
                       f"| {j.rms:.3f} |")
    return out
