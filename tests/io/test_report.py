"""results.json as a record: what it reports can be recomputed from what it holds."""

from __future__ import annotations

import dataclasses
import json
import math

import casadi as ca
import numpy as np
import pytest

from dlcc_sym import Custom, Redundancy, Task, ToolAngle, evaluate
from dlcc_sym.io import config, report
from dlcc_sym.io.presets import paper_cases


def _unit(a):
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _normal(a):
    return np.stack([-np.sin(a), np.cos(a)], axis=-1)


def test_results_json_recomputes_every_tipover_number(tmp_path):
    """From results.json alone (q, q̇, q̈ and the recorded assumptions), plane kinematics in numpy give the bodies'
    positions and accelerations, hence the ZMP, its distance inside every edge and the tip-over allowable load:
    they equal what the file reports."""
    import json

    from dlcc_sym.io.config import run
    from dlcc_sym.io.presets import tipover_cases
    from dlcc_sym.io.report import write_json

    case = tipover_cases()[0]
    write_json(tmp_path / "results.json", [run(case)])
    d = json.loads((tmp_path / "results.json").read_text())["cases"][0]
    rob = d["assumptions"]["robot"]
    sup = rob["support"]
    q, qd, qdd = (np.array(d[k], dtype=float) for k in ("q", "qdot", "qddot"))
    g, h_b, h_a = sup["g"], sup["h_base"], sup["h_arm"]
    th, w, al = q[:, 2], qd[:, 2], qdd[:, 2]
    l0 = rob["base"]["l0"]
    centre = q[:, :2] - l0 * _unit(th)
    a_centre = qdd[:, :2] - l0 * (al[:, None] * _normal(th) - (w**2)[:, None] * _unit(th))
    bodies = [(rob["base"]["mass"], centre, a_centre, h_b)]
    pos, acc = q[:, :2].copy(), qdd[:, :2].copy()
    phi, dphi, ddphi = th.copy(), w.copy(), al.copy()
    for i, link in enumerate(rob["links"]):
        phi, dphi, ddphi = phi + q[:, 3 + i], dphi + qd[:, 3 + i], ddphi + qdd[:, 3 + i]
        rel = ddphi[:, None] * _normal(phi) - (dphi**2)[:, None] * _unit(phi)
        bodies.append((link["mass"], pos + link["com"] * _unit(phi), acc + link["com"] * rel, h_a))
        pos, acc = pos + link["length"] * _unit(phi), acc + link["length"] * rel
    bodies.append((rob["ee_mass"], pos, acc, h_a))
    mass = sum(b[0] for b in bodies)
    zmp_nl = sum(m * (g * r - z * a) for m, r, a, z in bodies) / (g * mass)
    zmp_load = pos - h_a * acc / g
    bal = d["balance"]
    np.testing.assert_allclose(bal["zmp_nl"], zmp_nl, atol=1e-12)
    np.testing.assert_allclose(bal["zmp_load"], zmp_load, atol=1e-12)

    def inside(z):
        rel = z - centre
        xb = np.cos(th) * rel[:, 0] + np.sin(th) * rel[:, 1]
        yb = -np.sin(th) * rel[:, 0] + np.cos(th) * rel[:, 1]
        return np.stack([e["offset"] - e["normal"][0] * xb - e["normal"][1] * yb for e in sup["edges"]], axis=1)

    m_load = d["m_load_kg"]
    np.testing.assert_allclose(bal["edge_distance_nl"], inside(zmp_nl), atol=1e-12)
    np.testing.assert_allclose(bal["edge_distance_at_m_load"],
                               inside((mass * zmp_nl + m_load * zmp_load) / (mass + m_load)), atol=1e-12)
    # the tip-over allowable load: per edge, the load that puts the ZMP `margin` inside it
    def roots(zmp_nl, zmp_load):
        d0, d1 = inside(zmp_nl) - sup["margin"], inside(zmp_load) - sup["margin"]
        with np.errstate(divide="ignore"):
            return np.where(d1 < 0, mass * d0 / -d1, np.inf)

    moving = roots(zmp_nl, zmp_load)
    # before the start the robot stands in the first pose: every acceleration zero, the ZMPs the mass centres'
    static = roots(sum(m * r for m, r, _, _ in bodies) / mass, pos)
    moving[0] = np.minimum(moving[0], static[0])
    assert [r["k"] for r in d["decided_at_rest"]] == [1]  # (the rest after the end would need q(T): not here)
    allowed = np.array([np.inf if v == "inf" else v for v in bal["allowable_load_tipover_kg"]], dtype=float)
    np.testing.assert_allclose(allowed, moving.min(axis=1), rtol=1e-10)
    assert d["limiting"]["limit"] == "tipover" and len(d["limiting"]["edge"]) == 2


def test_a_3d_tool_point_keeps_the_table_aligned_and_the_json_consistent(tmp_path):
    """TIAGo's tool point has three coordinates: the table's end-effector column overflowed its 18 characters, and
    results.json's per-point ee_xy was 3-D while limiting.ee_xy was 2-D. Per point, ee_xy is (x, y) now and ee
    every coordinate, as in limiting."""
    import json
    from pathlib import Path

    from dlcc_sym.io import config
    from dlcc_sym.io.report import table, write_json

    result = config.run(config.load(Path(__file__).resolve().parents[2] / "examples" / "tiago.toml"))
    head, rule, row = table([result]).splitlines()[:3]
    assert len(head) == len(rule) == len(row) and row.endswith(")")
    assert row[head.index("t [s]") + len("t [s]")] == " "  # the t column's right edge is not run over
    write_json(tmp_path / "results.json", [result])
    (case,) = json.loads((tmp_path / "results.json").read_text())["cases"]
    k = case["limiting"]["k"] - 1
    assert np.shape(case["ee_xy"]) == (len(case["t"]), 2) and np.shape(case["ee"]) == (len(case["t"]), 3)
    assert case["ee_xy"][k] == case["limiting"]["ee_xy"] and case["ee"][k] == case["limiting"]["ee"]
    np.testing.assert_array_equal(np.asarray(case["ee"])[:, :2], case["ee_xy"])


def test_results_json_recomputes_the_traction_numbers(tmp_path, monkeypatch):
    """From results.json alone (the support's points, stiffness order and mu, q, the weights, ZMPs and forces per
    point), the compliant support's reference (`reference.support_statics`) gives the reported normal loads, and at
    every point the reported traction allowable load grips on all three columns and one of them slips just beyond
    (where the moving robot decided it)."""
    import dataclasses
    import json
    import math
    from pathlib import Path

    from dlcc_sym.io.config import load, run
    from dlcc_sym.io.report import write_json
    from dlcc_sym.reference.support_statics import PointLines, contact_loads, grips

    monkeypatch.setenv("DLCC_BACKEND", "vm")
    case = load(Path(__file__).parents[2] / "examples" / "footprint.toml")
    case = dataclasses.replace(case, task=dataclasses.replace(case.task, grid=8))
    write_json(tmp_path / "results.json", [run(case)])
    d = json.loads((tmp_path / "results.json").read_text())["cases"][0]
    rob, bal = d["assumptions"]["robot"], d["balance"]
    sup = rob["support"]
    order = [i - 1 for i in sup["contact_order"]]
    pts = np.array(sup["points"], dtype=float)[order]
    springs = np.array(sup.get("stiffness", [1.0] * len(pts)), dtype=float)[order]
    q = np.array(d["q"], dtype=float)
    centre = q[:, :2] - rob["base"]["l0"] * _unit(q[:, 2])
    rest = {item["k"] - 1 for item in d["decided_at_rest"] if item["column"].startswith("traction")}
    checked = 0
    for k in range(len(q)):
        e, n = _unit(q[k, 2]), _normal(q[k, 2])
        w0, w1 = bal["weight_nl"][k], bal["weight_l"][k]
        q0 = w0 * (np.array(bal["zmp_nl"][k]) - centre[k])
        q1 = w1 * (np.array(bal["zmp_load"][k]) - centre[k])
        line = PointLines((w0, w1), (q0 @ e, q0 @ n), (q1 @ e, q1 @ n),
                          (bal["wheel_force_nl"][k][0], bal["wheel_force_l"][k][0]),
                          (bal["wheel_force_nl"][k][1], bal["wheel_force_l"][k][1]),
                          (d["lateral_force_nl"][k], d["lateral_force_l"][k]))
        ref = contact_loads(pts, springs, w0, line.q0)
        np.testing.assert_allclose(bal["normal_load_nl"][k], ref.normal, atol=1e-9 * w0)
        top = bal["allowable_load_traction_kg"][k]
        assert all(grips(pts, springs, sup["mu"], 0, 1, line, top * (1 - 1e-9)).values()), k
        if math.isfinite(top) and k not in rest:
            assert not all(grips(pts, springs, sup["mu"], 0, 1, line, top * (1 + 1e-7) + 1e-9).values()), k
            checked += 1
    assert checked > 3


def test_results_json_of_a_python_function_constraint_says_it_cannot_be_rebuilt():
    from dlcc_sym.io.report import result_dict

    case1 = paper_cases()[0]
    reach = Custom(lambda g: ca.norm_2(g.tip - g.mount), ("reach",))
    task = Task(waypoints=((0.5, 0.0, 0.8, 0.0), (1.5, 0.75, 0.8, math.radians(60))), durations=(2.0,), grid=10)
    entry = json.loads(json.dumps(result_dict(evaluate(case1.robot, task, Redundancy(reach, ToolAngle())))))
    assert entry["assumptions"]["redundancy"][0]["labels"] == ["reach"]
    with pytest.raises(config.ConfigError, match=r"assumptions.redundancy\[0\].*Python function"):
        report.from_result(entry)


def test_results_json_recomputes_the_continuous_torque(tmp_path):
    """From results.json alone (its weights, dwells, per-point tau_nl and tau_l, holding torques): each motor's RMS
    at m_load and its largest load (the quadratic's root by numpy), the binding motor at its continuous torque; the
    table names it without a point; `from_result` rebuilds the continuous torques and dwell."""
    case = paper_cases()[0]
    robot = dataclasses.replace(case.robot, continuous_torque=(20.0, 30.0, 5.0, None), dwell=(0.5, 1.0))
    res = evaluate(robot, case.task, case.redundancy, case.options, name="case1")
    path = tmp_path / "results.json"
    report.write_json(path, [res])
    entry = json.loads(path.read_text())["cases"][0]
    c = entry["continuous_torque"]
    w, tau_nl, tau_l = (
        np.array(c["weights_s"]), np.array(entry["tau_nl"]), np.array(entry["tau_l"]))
    hn, hl, dwell = np.array(c["hold_tau_nl"]), np.array(c["hold_tau_l"]), np.array(c["dwell_s"])
    m = entry["m_load_kg"]
    for j, motor in enumerate(c["motors"]):
        def mean_sq(load, j=j):  # noqa: ANN001, ANN202
            tau, hold = tau_nl[:, j] + load * tau_l[:, j], hn[:, j] + load * hl[:, j]
            return (w @ tau**2 + dwell @ hold**2) / c["cycle_s"]

        assert math.sqrt(mean_sq(m)) == pytest.approx(motor["rms_at_m_load_Nm"], rel=1e-12)
        if motor["continuous_Nm"] is None:
            continue
        a = mean_sq(1.0) / 2 + mean_sq(-1.0) / 2 - mean_sq(0.0)
        b = (mean_sq(1.0) - mean_sq(-1.0)) / 2
        roots = np.roots([a, b, mean_sq(0.0) - motor["continuous_Nm"] ** 2])
        assert motor["max_load_kg"] == pytest.approx(float(roots.real.max()), rel=1e-9)
    binding = c["motors"][0]
    assert c["binding"] == "joint1" and c["decides_m_load"] and entry["limiting"] is None
    assert binding["rms_at_m_load_Nm"] == pytest.approx(20.0, rel=1e-12)
    assert c["motors"][2]["counted"] is False  # a wheel's, under counted = "arm"
    assert "joint1 RMS" in report.table([res]).splitlines()[2]
    rebuilt = report.from_result(entry)
    assert rebuilt.robot.continuous_torque == robot.continuous_torque and rebuilt.robot.dwell == robot.dwell
