"""Reports: the results table, results.json (`result_dict` writes an entry, `from_result` reads one back), and the
paper comparison."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..jsonable import array as _arr
from ..jsonable import number as _num
from ..limits.limits import REST_AFTER, REST_BEFORE
from ..model.joint_trajectory import JointTrajectory
from ..model.robot import Robot
from ..pipeline.evaluate import Case, Result
from ..pipeline.grid_check import GridCheck
from ..pipeline.guaranteed import Guaranteed
from .config import SUPPORT_KEYS, from_dict
from .constraints import CUSTOM
from .uncertainty import guaranteed_dict, guaranteed_line, uncertainty_table

USER_OUT = "dlcc_out"
"""Where the commands without a config file write by default (in the working directory): `dlcc paper`,
`dlcc optimize` on the paper preset, `dlcc robots`, `dlcc bench`, `dlcc sweep --bench`. Its layout is that of the
repository's reports/ (paper.md, paper/, optim.md, optim/, ...), which only `dlcc reports` writes: a user's run
never rewrites the checkout's committed reports (.gitignore lists this folder and the <config>_out/, _optim/,
_sweep/, _fastest/, _solve/ folders of the config commands)."""


def result_dict(result: Result, guaranteed: Guaranteed | None = None, grid: GridCheck | None = None
                ) -> dict[str, Any]:
    """The machine-readable result of one case (schema: docs/results.md); with its guaranteed load and the check
    on a finer grid (`pipeline.grid_check`), if given."""
    cap, mot, tor = result.capacity, result.motion, result.torques
    lim = cap.limiting
    robot = result.robot
    return {
        "name": result.name,
        "m_load_kg": _num(cap.m_load),
        "status": cap.status,
        "limiting": None if lim is None else {
            "joint": lim.joint if lim.joint <= robot.n else lim.joint_name,
            "joint_name": lim.joint_name,
            "limit": lim.limit,
            **({"edge": _edge_of(result, lim.joint_name)} if lim.limit == "tipover" else {}),
            "k": lim.k,
            "t": lim.t,
            "ee_xy": list(lim.ee_xy),
            "ee": list(lim.ee),
            "side": lim.side,
        },
        "min_load_kg": _num(cap.c_min * cap.trial_load),
        "joints": robot.joint_names(),
        "columns": list(cap.columns),
        "counted": [n for n, c in zip(cap.columns, cap.counted, strict=True) if c],
        "task_labels": _labels(result),
        "unrealizable": [{"k": k, "joint": j, "reason": r} for k, j, r in cap.unrealizable],
        "jump_points": [] if cap.jump is None else [int(k) + 1 for k in np.flatnonzero(cap.jump)],
        "decided_before_jump": None if cap.before is None else _arr(cap.before),
        "decided_at_rest": _at_rest(cap),
        "t": _arr(mot.t),
        "q": _arr(mot.q),
        "qdot": _arr(mot.qdot),
        "qddot": _arr(mot.qddot),
        "det_ja": None if isinstance(result.task, JointTrajectory) else _arr(mot.det),  # nothing inverted
        "tau_nl": _arr(tor.tau_nl),
        "tau_l": _arr(tor.tau_l),
        "speeds": _arr(tor.speeds),
        "lateral_force_nl": _arr(tor.lateral_nl),
        "lateral_force_l": _arr(tor.lateral_l),
        "ee_xy": _arr(mot.tip[:, :2]),
        "ee": _arr(mot.tip),
        "allowable_load_kg": _arr(cap.allowable_min),
        "allowable_load_per_joint_kg": _arr(cap.allowable[:, : robot.n + 2]),
        **({} if result.balance is None else _balance_dict(result)),
        **({} if guaranteed is None else {"guaranteed": guaranteed_dict(guaranteed, robot.n)}),
        **({} if grid is None else {"grid_check": _grid_dict(grid)}),
        **{p.key: p.as_dict(cap.columns, cap.m_load, cap.limiting is None and p.binding is not None)
           for p in cap.paths},
        "assumptions": assumptions(result),
    }


def _grid_dict(grid: GridCheck) -> dict[str, Any]:
    """results.json's `grid_check` (docs/results.md): `GridCheck.as_dict` with JSON's numbers."""
    d = grid.as_dict()
    return {**d, "m_load_kg": _num(d["m_load_kg"]), "drop": _num(d["drop"])}


def _at_rest(cap: Any) -> list[dict[str, Any]]:
    """Where the robot at rest before the start or after the end decided a column's allowable load: k (1 or the
    last point), the column, and the side ("rest_before", "rest_after")."""
    if cap.sides is None:
        return []
    ks, js = np.nonzero(np.isin(cap.sides, (REST_BEFORE, REST_AFTER)))
    return [{"k": int(k) + 1, "column": cap.columns[j], "side": cap.side_at(int(k), int(j))}
            for k, j in zip(ks, js, strict=True)]


def _edge_of(result: Result, column: str) -> list[list[float]]:
    """The two points (base frame, m) of the support edge of a tipover_e<i> column."""
    assert result.robot.support is not None
    e = result.robot.support.edges[int(column.removeprefix("tipover_e")) - 1]
    return [list(e.a), list(e.b)]


def _balance_dict(result: Result) -> dict[str, Any]:
    """Per point: the ZMP and its distance inside every support edge without load and at m_load, and the allowable
    load of each support limit; enough, with q and the assumptions, to recompute every tip-over number."""
    bal, cap, q = result.balance, result.capacity, result.motion.q
    assert bal is not None
    load = cap.m_load if math.isfinite(cap.m_load) else 0.0
    out: dict[str, Any] = {
        "allowable_load_tipover_kg": _arr(cap.allowable_of("tipover")),
        "zmp_nl": _arr(bal.zmp_nl),
        "zmp_at_m_load": _arr(bal.zmp(load)),
        "zmp_load": _arr(bal.zmp_load),
        "edge_distance_nl": _arr(bal.edge_distance(q, 0.0)),
        "edge_distance_at_m_load": _arr(bal.edge_distance(q, load)),
    }
    if bal.normal_nl is not None:
        out.update(allowable_load_traction_kg=_arr(cap.allowable_of("traction")), normal_load_nl=_arr(bal.normal_nl),
                   weight_nl=_arr(bal.weight_nl), weight_l=_arr(bal.weight_l), wheel_force_nl=_arr(bal.wheel_force_nl),
                   wheel_force_l=_arr(bal.wheel_force_l))
    return {"balance": out}


def _labels(result: Result) -> list[str]:
    if result.redundancy is None:  # a joint trajectory: no task vector
        return []
    return [*result.robot.tool_labels, *result.redundancy.labels(result.robot.n)]


def _motion_dict(task: JointTrajectory) -> dict[str, Any]:
    """A joint trajectory's assumptions: where it came from and how; the motion itself is t, q, qdot, qddot."""
    return {"kind": "joint_trajectory", "source": task.source, "columns": list(task.names), "grid": task.grid,
            "interpolation": task.interpolation, "slip_m_s": task.slip, "slip_t": task.slip_t,
            "projected_moved_m": task.moved,
            "note": "the motion is given: t, q, qdot, qddot of this case (x_f, y_f, theta0, then the arm joints)"}


def _urdf_reference(path: Path) -> str:
    """A shipped URDF as `dlcc:<file>` (valid on every machine), an example-robot-data one as `erd:<name>`, any
    other as its absolute path."""
    from ..spatial.urdf import VENDORED

    path = path.resolve()
    if path.parent == VENDORED.resolve():
        return f"dlcc:{path.name}"
    from ..spatial.robots import name_of

    return name_of(path) or str(path)


def _urdf_dict(robot: Robot) -> dict[str, Any]:
    """A URDF arm as config keys (`from_result` rebuilds it): the file, the chain, the mount."""
    arm = robot.urdf
    assert arm is not None
    return {"urdf": _urdf_reference(Path(arm.path)), "base_link": arm.base_link, "tool_link": arm.tool_link,
            "locked": dict(arm.locked), "tool_offset": list(arm.tool_offset), "mount": [list(r) for r in robot.mount],
            "tool_axes": ["xyz"[i] for i in robot.tool_axes], "gravity": robot.gravity,
            "load_inertia": None if robot.load_gyration is None else list(robot.load_gyration),
            "joints": list(arm.chain.names), "inertia": arm.inertia.vector().tolist(),
            "fixed_inertia": arm.fixed_inertia.vector().tolist()}


def assumptions(result: Result) -> dict[str, Any]:
    """The full parameter set the result was computed with."""
    robot = result.robot
    task = result.task
    return {
        "robot": {
            "links": [asdict(link) for link in robot.links],
            **({} if robot.urdf is None else {"urdf": _urdf_dict(robot)}),
            "base": asdict(robot.base),
            "arm_motors": [_motor_dict(robot, j) for j in range(robot.n)],
            "wheel_motors": {"right": _motor_dict(robot, robot.n), "left": _motor_dict(robot, robot.n + 1)},
            **({} if robot.continuous_torque is None else {"dwell": list(robot.dwell)}),
            "ee_mass": robot.ee_mass,
            "motor_model": robot.motor_model,
            **({} if robot.support is None else {"support": _support_dict(robot)}),
            **_ranges_dict(robot),
            **({} if robot.joint_friction is None else {"joint_friction": _friction_dict(robot)}),
        },
        "task": _motion_dict(task) if isinstance(task, JointTrajectory) else {
            "waypoints": [list(w) for w in task.waypoints],
            "task_labels": _labels(result),
            "durations": list(task.durations),
            "time_law": task.time_law,
            "law": None if task.law is None else list(task.law),
            "grid": task.grid,
            "include_end": task.include_end,
            "heading0": task.heading0,
            "elbow": task.elbow,
            "q0": None if task.q0 is None else list(task.q0),
            "correction": None if task.correction is None else {
                **asdict(task.correction), "values": [list(row) for row in task.coefficients or ()]},
        },
        # the constraints as config tables (docs/config.md), expressions as given: from_result
        "redundancy": None if result.redundancy is None else [c.settings(robot.n)
                                                              for c in result.redundancy.constraints],
        "options": asdict(result.options),
        "units": "SI: m, kg, s, rad, N, N·m; tau_l and lateral_force_l per kg of load",
    }


def _motor_dict(robot: Robot, j: int) -> dict[str, Any]:
    """Motor j (0-based, joint order) as a config's motor table, with its continuous torque where it has one."""
    out = asdict(robot.motors[j])
    cont = robot.continuous_torque
    return out if cont is None or cont[j] is None else {**out, "continuous_torque": cont[j]}


def _friction_dict(robot: Robot) -> dict[str, Any]:
    """The arm joints' friction counted in their motor bands (`Robot.joint_friction`), as `motors.friction`."""
    d, f = robot.friction()  # type: ignore[misc]
    return {"damping": d.tolist(), "coulomb": f.tolist(), "rule": FRICTION_RULE}


FRICTION_RULE = ("the arm motor supplies tau + damping·qdot + coulomb·sign(qdot): its usable lines are T+ − "
                 "damping·qdot − coulomb·s+ and T− − damping·qdot − coulomb·s−, s± = sign(qdot) where |qdot| > "
                 "1e-12, s+ = +1 and s− = −1 where the joint stands still (the worse sign for each side)")


def friction_line(robot: Robot) -> str:
    """The joint friction counted in the arm motors' bands, in one line of the table."""
    d, f = robot.friction()  # type: ignore[misc]
    nums = lambda v: "[" + ", ".join(f"{x:.4g}" for x in v) + "]"  # noqa: E731
    return (f"joint friction counted in the arm motors' bands: damping {nums(d)} N·m·s/rad, coulomb {nums(f)} N·m "
            "(at rest the worse sign)")


def _ranges_dict(robot) -> dict[str, Any]:  # noqa: ANN001
    """With a range on some arm joint, `joint_ranges`: per joint [lo, hi] (rad, m for a prismatic joint), null
    for an end without a bound (`Robot.ranges`)."""
    ranges = robot.ranges()
    if not np.isfinite(ranges).any():
        return {}
    return {"joint_ranges": [[float(v) if math.isfinite(v) else None for v in row] for row in ranges]}


def _support_dict(robot) -> dict[str, Any]:  # noqa: ANN001
    sup = robot.support
    if robot.urdf is None:
        bodies = ("weights and d'Alembert forces of the base at G (height h_base) and of the links, the end-effector "
                  "mass and the load at h_arm; no moments about horizontal axes")
    else:  # a URDF arm: h_arm is unused (config.py refuses it), the bodies sit where the URDF puts them
        bodies = ("the whole robot's ground reaction in 3-D: weight, d'Alembert force and rate of angular momentum of "
                  "every URDF body, the end effector and the load where the URDF and the mount put them, and of the "
                  "base's own mass at G (height h_base)")
    return {
        "points": [list(p) for p in sup.points], "h_base": sup.h_base,
        **({"h_arm": sup.h_arm} if robot.urdf is None else {}), "margin": sup.margin, "g": sup.g, "mu": sup.mu,
        **({} if sup.stiffness is None else {"stiffness": list(sup.stiffness)}),
        **({} if sup.mu is None else {"contact_order": [i + 1 for i in sup.contact_order(robot.base.half_track)]}),
        "edges": [{"a": list(e.a), "b": list(e.b), "normal": list(e.normal), "offset": e.offset} for e in sup.edges],
        "model": f"ground z = 0; {bodies}; edge e holds when W·(offset − margin) − normal·Q_b >= 0 (Q_b the "
                 "gravito-inertial moment about G, base frame)"
                 + (TRACTION_MODEL if sup.mu is not None else ""),
    }


TRACTION_MODEL = ("; traction: the normal loads of a rigid base on vertical springs under the points (stiffness, "
                  "equal if not given), no contact pulls: N minimises sum N_i^2/(2 k_i) with sum N_i = W, "
                  "sum N_i r_i = Q_b, N >= 0; friction pyramid |F| <= mu·N/sqrt(2) per direction, each wheel's "
                  "longitudinal force on its own load, the no-slip force on either wheel alone; both drive wheels on "
                  "the ground; per column the first run of admissible loads from the lightest (normal_load_nl per "
                  "contact in contact_order, points counted from 1)")


def from_result(entry: dict[str, Any]) -> Case:
    """The Case one entry of a results.json's "cases" was computed from, rebuilt from its `assumptions` alone
    (docs/results.md): `config.run(from_result(entry))` recomputes it.

    Parameters
    ----------
    entry : dict
        One entry of a results.json's "cases".

    Returns
    -------
    Case

    Raises
    ------
    ConfigError
        For a constraint given as a Python function (not as a config expression): it has no recorded source.
    """
    a = entry["assumptions"]
    robot, task = a["robot"], a["task"]
    for i, c in enumerate(a["redundancy"] or ()):
        if c.get("family") == CUSTOM and c.get("expression") is None:
            raise ConfigError(f"assumptions.redundancy[{i}]: a constraint given as a Python function cannot be "
                              "rebuilt from results.json; give it as a config expression")
    motors = {"arm": robot["arm_motors"], "wheel_right": robot["wheel_motors"]["right"],
              "wheel_left": robot["wheel_motors"]["left"], "model": robot.get("motor_model", "line"),
              **({} if robot.get("dwell") is None else {"dwell": robot["dwell"]})}
    if robot.get("joint_friction") is not None:
        motors["friction"] = {k: robot["joint_friction"][k] for k in ("damping", "coulomb")}
    motion = None
    if task.get("kind") == "joint_trajectory":  # the motion is the entry's own t, q, qdot, qddot
        motion = JointTrajectory(np.asarray(entry["t"], dtype=float), np.asarray(entry["q"], dtype=float),
                                 np.asarray(entry["qdot"], dtype=float), np.asarray(entry["qddot"], dtype=float),
                                 tuple(task["columns"]), task["interpolation"], task["slip_m_s"], task["slip_t"],
                                 task["projected_moved_m"], task["source"])
    labels = task.get("task_labels", [])
    trajectory: dict[str, Any] = {} if motion is not None else {
        "waypoints": [dict(zip(labels, w, strict=True)) for w in task["waypoints"]],
        "durations": task["durations"], "time_law": task["time_law"], "grid": task["grid"],
        "include_end": task["include_end"], "elbow": task["elbow"]}
    if motion is None and task.get("law") is not None:
        trajectory["law"] = task["law"]
    if motion is None and task.get("q0") is None:
        trajectory["heading0"] = task["heading0"]
    elif motion is None:
        names = ["x_f", "y_f", *(f"theta{i}" for i in range(len(robot["arm_motors"]) + 1))]
        trajectory["q0"] = dict(zip(names, task["q0"], strict=True))
    base = dict(robot["base"])
    if robot.get("support") is not None:
        sup = robot["support"]
        unused = ("h_arm",) if robot.get("urdf") is not None else ()  # older files record a URDF arm's 0
        base["support"] = {k: sup[k] for k in SUPPORT_KEYS if sup.get(k) is not None and k not in unused}
    ranges = [r if r is not None and None not in r else None
              for r in robot.get("joint_ranges") or [None] * len(robot["arm_motors"])]
    arm: dict[str, Any] = {"links": [{**link, **({} if r is None else {"range": r})}
                                     for link, r in zip(robot["links"], ranges, strict=False)],
                           "ee_mass": robot["ee_mass"]}
    if robot.get("urdf") is not None:
        u = robot["urdf"]
        arm = {"urdf": u["urdf"], "base_link": u["base_link"], "tool_link": u["tool_link"], "locked": u["locked"],
               "tool_offset": u["tool_offset"], "mount": {"matrix": u["mount"]}, "tool_axes": u["tool_axes"],
               "gravity": u["gravity"], "ee_mass": robot["ee_mass"],
               **({} if u.get("load_inertia") is None else {"load_inertia": u["load_inertia"]})}
        names = list(u["joints"])
        if any(r is not None for r in ranges):
            arm["ranges"] = {name: r for name, r in zip(names, ranges, strict=True) if r is not None}
    data = {"name": entry["name"], "arm": arm, "base": base, "motors": motors, "options": a["options"],
            **({} if motion is not None else {"redundancy": a["redundancy"], "trajectory": trajectory})}
    if entry.get("guaranteed") is not None:  # the tolerances of its guaranteed load
        data["uncertainty"] = uncertainty_table(entry["guaranteed"]["tolerances"])
    case = from_dict(data, name=entry["name"], motion=motion)
    correction = task.get("correction")
    if correction is not None:
        import dataclasses

        from ..model.correction import PathCorrection

        shape = PathCorrection(correction["coefficients"], correction["free_end"],
                               correction.get("free_start", False))
        values = tuple(tuple(row) for row in correction["values"])
        case = dataclasses.replace(case, task=dataclasses.replace(case.task, correction=shape,
                                                                  coefficients=values))
    return case


def write_json(path: Path, cases: list[Result], extra: dict[str, Any] | None = None,
               guaranteed: dict[str, Guaranteed] | None = None, grids: dict[str, GridCheck] | None = None) -> None:
    """results.json of the cases; `guaranteed`: their guaranteed loads by case name (where computed); `grids`:
    their checks on a finer grid by case name."""
    path.parent.mkdir(parents=True, exist_ok=True)
    got, checked = guaranteed or {}, grids or {}
    doc: dict[str, Any] = {"cases": [result_dict(r, got.get(r.name), checked.get(r.name)) for r in cases]}
    doc.update(extra or {})
    path.write_text(json.dumps(doc, indent=1) + "\n")


def table(cases: list[Result], paper: dict[str, float] | None = None,
          guaranteed: dict[str, Guaranteed] | None = None, grids: dict[str, GridCheck] | None = None) -> str:
    """A plain-text table, one line per case; the end-effector column is as wide as its widest entry (a URDF arm's
    tool point has three coordinates). `guaranteed` (by case name): a column of the guaranteed loads beside the
    nominal ones and a line per case saying where and by which robot of the box it is decided. `grids` (by case
    name): a line per case whose finer grid finds a lower load (`GridCheck.line`)."""
    w = max([8] + [len(r.name) for r in cases])
    lw = max([12] + [len(_limiting_name(r)) for r in cases])
    where = {id(r): _where(r) for r in cases}
    ew = max([18] + [len(text) + 1 for text in where.values()])
    head = f"{'case':<{w}} {'m_load [kg]':>12} {'limiting':>{lw}} {'k':>4} {'t [s]':>7} {'end effector [m]':>{ew}}"
    if paper:
        head += f" {'paper [kg]':>11}"
    got = guaranteed or {}
    if got:
        head += f" {'guaranteed [kg]':>15}"
    lines = [head, "-" * len(head)]
    for r in cases:
        cap = r.capacity
        lim = cap.limiting
        t = "-" if lim is None else f"{lim.t:.3f}"
        row = (f"{r.name:<{w}} {cap.m_load:>12.3f} {_limiting_name(r):>{lw}} "
               f"{lim.k if lim else '-':>4} {t:>7} {where[id(r)]:>{ew}}")
        if paper:
            row += f" {paper[r.name]:>11.3f}" if r.name in paper else f" {'-':>11}"
        if got:
            row += f" {got[r.name].m_load:>15.3f}" if r.name in got else f" {'-':>15}"
        lines.append(row)
        if lim is not None and lim.detail:
            lines.append(f"{'':<{w}} {lim.limit}: {lim.detail}")
        if lim is not None and lim.at_rest:
            lines.append(f"{'':<{w}} decided {lim.at_rest} (standing still: every speed and acceleration zero)")
        if cap.status != "ok":
            lines.append(f"{'':<{w}} {cap.status}")
        for p in cap.paths:
            lines.append(f"{'':<{w}} {p.line(cap.columns, cap.m_load)}")
        if r.robot.joint_friction is not None:
            lines.append(f"{'':<{w}} {friction_line(r.robot)}")
        if r.name in got:
            lines.append(f"{'':<{w}} {guaranteed_line(got[r.name])}")
        check = (grids or {}).get(r.name)
        if check is not None and check.line():
            lines.append(f"{'':<{w}} {check.line()}")
    return "\n".join(lines)


def _limiting_name(result: Result) -> str:
    """The table's limiting column (`Capacity.limiting_name`)."""
    return result.capacity.limiting_name


def _where(result: Result) -> str:
    """The limiting point's end effector for the table: (x, y), or (x, y, z) for a 3-D tool point; "-" if none."""
    lim = result.capacity.limiting
    if lim is None:
        return "-"
    return "({})".format(", ".join(f"{v if abs(v) >= 5e-4 else 0.0:.3f}"
                                   for v in (lim.ee if len(lim.ee) == 3 else lim.ee_xy)))
