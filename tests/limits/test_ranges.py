"""The joint-range limit (`limits.ranges`): the ranges a robot has (a URDF's, read here by Pinocchio's own URDF
parser, not ours; a planar link's from the config), a point outside one unrealizable with its reason, checked
against the result's own joint positions, in the evaluator, the C kernels and evaluate_many alike."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib

import numpy as np
import pytest
from conftest import EXAMPLES, replaced

from dlcc_sym.errors import ConfigError
from dlcc_sym.io import config
from dlcc_sym.limits.limits import OK, reason_code
from dlcc_sym.pipeline.batch import evaluate_many
from dlcc_sym.pipeline.evaluate import evaluate

URDF_EXAMPLES = ("panda_on_base", "tiago")


def _pinocchio_ranges(case) -> np.ndarray:  # noqa: ANN001
    """(n, 2) the chain joints' position ranges as Pinocchio reads the case's URDF (±inf for an unbounded
    joint, which Pinocchio models with two coordinates)."""
    pin = pytest.importorskip("pinocchio")
    data = tomllib.loads((EXAMPLES / f"{case.name}.toml").read_text())
    model = pin.buildModelFromUrdf(str(config.urdf_path(data["arm"]["urdf"], EXAMPLES)))
    out = []
    for joint in case.robot.urdf.chain.joints:
        j = model.joints[model.getJointId(joint.name)]
        out.append((-math.inf, math.inf) if j.nq != 1 else
                   (model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]))
    return np.array(out)


@pytest.mark.parametrize("name", URDF_EXAMPLES)
def test_a_urdf_arms_ranges_are_its_limits_lower_upper(name):
    """Robot.ranges of a URDF arm: each chain joint's <limit lower upper>, as Pinocchio's parser reads the file."""
    case = config.load(EXAMPLES / f"{name}.toml")
    np.testing.assert_allclose(case.robot.ranges(), _pinocchio_ranges(case), rtol=0, atol=1e-12)


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.stem)
def test_todays_examples_stay_inside_their_ranges(path, monkeypatch):
    """Every example's motion keeps each joint inside its range at every grid point: the URDF arms' against
    Pinocchio's reading of their URDF, from the result's own q; the planar examples have no ranges (no column)."""
    monkeypatch.setenv("DLCC_BACKEND", "model")
    case = config.load(path)
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    columns = [j for j, c in enumerate(res.capacity.columns) if c.startswith("range_joint")]
    if case.robot.urdf is None:
        assert not columns
        return
    ranges = _pinocchio_ranges(case)
    q = res.motion.q[:, 3:]
    assert np.all((q >= ranges[:, 0]) & (q <= ranges[:, 1]))
    assert len(columns) == int(np.isfinite(ranges).any(axis=1).sum()) > 0
    assert np.all(res.capacity.code[:, columns] == OK) and np.all(res.capacity.counted[columns])


def _case1_with_range(tmp_path, range_deg: str):  # noqa: ANN001, ANN202
    link = f"    {{ length = 0.5, mass = 5.0, range_deg = {range_deg} }},\n]"
    text = replaced((EXAMPLES / "paper_case1.toml").read_text(), ("    { length = 0.5, mass = 5.0 },\n]", link))
    path = tmp_path / "case1.toml"
    path.write_text(text)
    return config.load(path)


def test_a_point_outside_a_range_is_unrealizable_and_says_which_and_by_how_much(tmp_path, monkeypatch):
    """Case 1 with joint 2 kept within [−90°, 30°] (its motion runs from about 120° down to 5°): exactly the points
    where the result's own q_2 leaves that range are unrealizable (though "arm" alone is counted), m_load is 0, and
    the reason names the joint, its range and the largest excess, computed here from q."""
    monkeypatch.setenv("DLCC_BACKEND", "model")
    case = _case1_with_range(tmp_path, "[-90, 30]")
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    lo, hi = math.radians(-90), math.radians(30)
    q2 = res.motion.q[:, 4]
    outside = (q2 < lo) | (q2 > hi)
    assert 0 < outside.sum() < q2.size
    j = res.capacity.columns.index("range_joint2")
    np.testing.assert_array_equal(res.capacity.code[:, j] == reason_code("RANGE"), outside)
    assert res.m_load == 0
    excess = max(np.max(lo - q2), np.max(q2 - hi))
    text = f"joint 2 outside its range [{lo:.6g}, {hi:.6g}] by {excess:.4g} rad"
    assert text in res.capacity.status
    assert f"first at k={int(np.argmax(outside)) + 1}, range_joint2" in res.capacity.status
    assert {k for k, col, _ in res.capacity.unrealizable if col == "range_joint2"} == set(np.flatnonzero(outside) + 1)




def test_a_range_left_only_at_rest_after_the_end_says_by_how_much(tmp_path, monkeypatch):
    """The three-link example with joint 3 kept below −0.3044 rad: on its grid (t_k = (k − 1)·T/m, the last point
    before T; joint 3 rises to −0.30446 there) every grid point is inside and only the end pose q(T), where the
    robot rests after the path, is outside. The reason said "by 0 rad" (the excess was taken over the grid's points
    alone); it is the end pose's excess, q(T) taken here from the same task on a grid that ends on T."""
    monkeypatch.setenv("DLCC_BACKEND", "model")
    text = replaced((EXAMPLES / "three_link.toml").read_text(),
                    ("{ length = 0.20, mass = 1.5, uniform = true }",
                     "{ length = 0.20, mass = 1.5, uniform = true, range = [-2.0, -0.3044] }"))
    (tmp_path / "three.toml").write_text(text)
    case = config.load(tmp_path / "three.toml")
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    assert np.all(res.motion.q[:, 5] < -0.3044) and res.m_load == 0
    assert res.capacity.limiting.side == "rest_after"
    ended = evaluate(case.robot, dataclasses.replace(case.task, include_end=True), case.redundancy, case.options)
    excess = ended.motion.q[-1, 5] + 0.3044
    assert excess > 1e-6
    found = re.search(r"joint 3 outside its range \[-2, -0.3044\] by ([0-9.e-]+) rad", res.capacity.status)
    assert found is not None, res.capacity.status
    assert float(found.group(1)) == pytest.approx(excess, rel=1e-3)

def test_a_range_left_at_a_singular_end_pose_says_by_how_much(tmp_path, monkeypatch):
    """Case 1 with joint 2 kept above 0.1°: every grid point is inside (θ2 >= 0.086 rad on the grid), and the arm
    ends stretched out, θ2(T) = 0 (|E − F| = l1 + l2), so the rest after the end is outside by 0.1° = 1.745e-3 rad,
    the excess from the closed form. The reason said "by 0 rad" beside the rest's verdict: its end pose was an RK4
    step from the last point, θ2 = 1.8e-3 rad inside the range, where the verdict's is the evaluator's own."""
    monkeypatch.setenv("DLCC_BACKEND", "model")
    case = _case1_with_range(tmp_path, "[0.1, 180]")
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    assert np.all(res.motion.q[:, 4] > math.radians(0.1)) and res.m_load == 0
    assert res.capacity.limiting.side == "rest_after"
    found = re.search(r"joint 2 outside its range \[0.00174533, 3.14159\] by ([0-9.e-]+) rad", res.capacity.status)
    assert found is not None, res.capacity.status
    assert float(found.group(1)) == pytest.approx(math.radians(0.1), rel=1e-3)


def test_the_compiled_kernels_and_evaluate_many_count_a_range(tmp_path, monkeypatch, compiled_path):
    """The compiled evaluator and evaluate_many (its C lanes) give the symbolic model's range codes and loads: a
    tight range makes the design unrealizable, a wide one leaves the paper's load."""
    tight = _case1_with_range(tmp_path, "[-90, 30]")
    wide = _case1_with_range(tmp_path, "[-10, 170]")
    results = evaluate_many([tight.robot, wide.robot], tight.task, tight.redundancy, tight.options)
    compiled = [evaluate(c.robot, c.task, c.redundancy, c.options) for c in (tight, wide)]
    monkeypatch.setenv("DLCC_BACKEND", "model")
    for case, got, one in zip((tight, wide), results, compiled, strict=True):
        vm = evaluate(case.robot, case.task, case.redundancy, case.options)
        assert got.m_load == one.m_load == pytest.approx(vm.m_load, rel=1e-12)  # the model's MX: its last digits
        np.testing.assert_array_equal(got.capacity.code, vm.capacity.code)
        np.testing.assert_array_equal(one.capacity.code, vm.capacity.code)
    assert results[0].m_load == 0 and results[1].m_load > 0
    plain = config.load(EXAMPLES / "paper_case1.toml")
    assert results[1].m_load == pytest.approx(evaluate(plain.robot, plain.task, plain.redundancy,
                                                       plain.options).m_load, rel=1e-12)


def test_a_config_may_tighten_or_widen_a_urdf_range(tmp_path, monkeypatch):
    """arm.ranges replaces a URDF joint's range: widened, the robot's range is the config's; tightened below the
    motion, the points outside are unrealizable; a name off the chain is one clear line."""
    monkeypatch.setenv("DLCC_BACKEND", "model")
    base = (EXAMPLES / "panda_on_base.toml").read_text()
    case = config.load(EXAMPLES / "panda_on_base.toml")
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    q4 = res.motion.q[:, 6]
    mid = float(np.median(q4))

    def load(ranges: str):  # noqa: ANN202
        path = tmp_path / "panda.toml"
        path.write_text(replaced(base, ("\n[base]\n", f"ranges = {ranges}\n\n[base]\n")))
        return config.load(path)

    wide = load("{ panda_joint4 = [-4.0, 1.0] }")
    np.testing.assert_array_equal(wide.robot.ranges()[3], [-4.0, 1.0])
    np.testing.assert_array_equal(np.delete(wide.robot.ranges(), 3, 0), np.delete(case.robot.ranges(), 3, 0))
    tight = load(f"{{ panda_joint4 = [{mid - 10:.17g}, {mid:.17g}] }}")
    got = evaluate(tight.robot, tight.task, tight.redundancy, tight.options)
    j = got.capacity.columns.index("range_joint4")
    np.testing.assert_array_equal(got.capacity.code[:, j] == reason_code("RANGE"), got.motion.q[:, 6] > mid)
    assert got.m_load == 0
    with pytest.raises(ConfigError, match=r"arm.ranges.panda_joint9: not a moving joint"):
        load("{ panda_joint9 = [0, 1] }")


def test_results_json_carries_the_ranges_a_reader_checks_q_against(tmp_path, monkeypatch):
    """results.json is self-contained for the ranges: its robot's joint_ranges and its own q give the unrealizable
    points it lists, and a config rebuilt from the file (`from_result`) has the same ranges."""
    import json

    from dlcc_sym.io.report import from_result, result_dict

    monkeypatch.setenv("DLCC_BACKEND", "model")
    case = _case1_with_range(tmp_path, "[-90, 30]")
    entry = json.loads(json.dumps(result_dict(evaluate(case.robot, case.task, case.redundancy, case.options))))
    lo, hi = entry["assumptions"]["robot"]["joint_ranges"][1]
    q2 = np.asarray(entry["q"], dtype=float)[:, 4]
    outside = set((np.flatnonzero((q2 < lo) | (q2 > hi)) + 1).tolist())
    listed = {u["k"] for u in entry["unrealizable"] if u["joint"] == "range_joint2"}
    assert listed == outside and outside
    np.testing.assert_array_equal(from_result(entry).robot.ranges(), case.robot.ranges())


def test_the_optimisers_rows_keep_every_ranged_joint_inside(monkeypatch):
    """The NLP's and the start bound's rows (`constraint_rows`) hold each ranged joint's q between the URDF's
    bounds as Pinocchio reads them, whatever is counted: at a pose inside the rows are within their bounds, and
    moving one joint past its upper bound breaks exactly that row."""
    import casadi as ca

    from dlcc_sym.chain.structure import get_model, limit_values, structure_of
    from dlcc_sym.limits.limits import constraint_rows

    case = config.load(EXAMPLES / "tiago.toml")
    model = get_model(structure_of(case.robot, case.task, case.redundancy))
    trial = ca.SX.sym("trial")
    state = model.state_expr(model.qd, model.qdd, trial)
    counted = list(case.options.resolved(case.robot).counted_mask(model.limits))
    rows = constraint_rows(model.limits, state, counted, ca.SX.sym("load"))
    symbols, values = limit_values(model, case.robot)
    gates = ca.Function("g", [model.q, model.qd, model.qdd, trial, symbols],
                        [ca.vertcat(*rows.gate), ca.vertcat(*rows.gate_lb), ca.vertcat(*rows.gate_ub)])
    rest = np.zeros(model.nq)
    ranges = _pinocchio_ranges(case)
    q = np.zeros(model.nq)
    q[3:] = ranges.mean(axis=1)
    g, lb, ub = (np.asarray(v).ravel() for v in gates(q, rest, rest, 1.0, values))
    ours = np.flatnonzero([ca.depends_on(row, model.q) for row in rows.gate])  # the speed gates read qdot
    np.testing.assert_array_equal(g[ours], q[3:])
    assert len(ours) == case.robot.n
    np.testing.assert_allclose(np.sort(lb[ours]), np.sort(ranges[:, 0]))
    np.testing.assert_allclose(np.sort(ub[ours]), np.sort(ranges[:, 1]))
    assert np.all((g >= lb) & (g <= ub))
    q[3 + 2] = ranges[2, 1] + 0.01
    g, lb, ub = (np.asarray(v).ravel() for v in gates(q, rest, rest, 1.0, values))
    assert np.flatnonzero(~((g >= lb) & (g <= ub))).size == 1
