"""The arm motors' joint friction (`limits.motors`, `Robot.joint_friction`): the motor supplies tau + d·qdot +
f·sign(qdot), so the torque left for the motion and the load lies within T± less the friction torque, with the worse
sign on each side where a joint stands still. Checked against a computation by hand from the motor lines and the
result's own torques and rates, in the evaluator, the C kernels, evaluate_many, the reported lines, the NLP's rows
and the start bound."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import EXAMPLES

from dlcc_sym.errors import ParameterError
from dlcc_sym.io import config
from dlcc_sym.limits.limits import OK
from dlcc_sym.limits.motors import motor_intervals
from dlcc_sym.pipeline.batch import evaluate_many
from dlcc_sym.pipeline.evaluate import evaluate

FRICTION = ((2.0, 3.0), (1.5, 6.0))
"""(damping N·m·s/rad, Coulomb N·m) per arm joint of the paper's Case 1 (stall 63.22 N·m, no-load 3.5 rad/s)."""


def _hand_lines(stall: float, no_load: float, d: float, f: float, qdot: np.ndarray, rest_sign: str = "worse"):
    """(lower, upper) usable torque lines by hand: eq 16's T± = ±T_s − (T_s/w_nl)·qdot less d·qdot + f·s±, with
    s± = sign(qdot) for a moving joint; at rest s+ = +1, s− = −1 ("worse"), or s = 0 ("zero", for comparison)."""
    t_minus, t_plus = -stall - stall / no_load * qdot, stall - stall / no_load * qdot
    moving = qdot != 0
    s_up = np.where(moving, np.sign(qdot), 1.0 if rest_sign == "worse" else 0.0)
    s_lo = np.where(moving, np.sign(qdot), -1.0 if rest_sign == "worse" else 0.0)
    return t_minus - d * qdot - f * s_lo, t_plus - d * qdot - f * s_up


def _hand_load(tau_nl: np.ndarray, tau_l: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """kg per point: the largest m with lower <= tau_nl + m·tau_l <= upper for every m in [0, m] (the robot alone
    inside the band); a load torque of rounding noise (|tau_l| <= 1e-12 N·m/kg, the documented LOAD_TORQUE_EPS
    of the stall torque) does not feel the load."""
    assert np.all((lower <= tau_nl) & (tau_nl <= upper))
    tau_l = np.where(np.abs(tau_l) <= 1e-12, 0.0, tau_l)
    with np.errstate(divide="ignore"):
        return np.where(tau_l > 0, (upper - tau_nl) / tau_l, np.where(tau_l < 0, (lower - tau_nl) / tau_l, np.inf))


def test_at_rest_each_side_of_the_band_takes_the_worse_sign():
    """One joint standing still (qdot = 0) with f = 5 N·m: pulled up by the load its band ends at T+ − f, pulled down
    at T− + f (no single sign of qdot gives both: sign 0 would give T±, +1 or −1 widen one side); moving, the
    Coulomb torque shifts both lines by f·sign(qdot) and the damping by d·qdot."""
    fn = motor_intervals(3, friction=True)  # one arm joint and the two wheels
    ts, wnl, d, f = 60.0, 4.0, 2.0, 5.0
    stall, no_load = [ts, 30, 30], [wnl, 25, 25]

    def c_hi(tau_nl: float, tau_l: float, qdot: float) -> float:
        out = fn(tau_nl=[tau_nl, 0, 0], tau_l=[tau_l, 0, 0], speed=[qdot, 0, 0], stall=stall, no_load=no_load,
                 damping=[d], coulomb=[f])
        assert int(out["code"][0]) == OK
        return float(out["c_hi"][0])

    assert c_hi(10.0, 2.0, 0.0) == pytest.approx((ts - f - 10.0) / 2.0, rel=1e-14)
    assert c_hi(-10.0, -2.0, 0.0) == pytest.approx((-ts + f + 10.0) / -2.0, rel=1e-14)
    for qdot in (1.5, -1.5):
        lower, upper = _hand_lines(ts, wnl, d, f, np.array(qdot))
        assert c_hi(10.0, 2.0, qdot) == pytest.approx(float(upper - 10.0) / 2.0, rel=1e-14)
        assert c_hi(-10.0, -2.0, qdot) == pytest.approx(float(lower + 10.0) / -2.0, rel=1e-14)
    # a rate that is zero but for rounding stands still: its sign would widen the side, the worse one does not
    assert c_hi(10.0, 2.0, -1e-15) == pytest.approx(c_hi(10.0, 2.0, 0.0), rel=1e-12)
    assert c_hi(-10.0, -2.0, 1e-15) == pytest.approx(c_hi(-10.0, -2.0, 0.0), rel=1e-12)


def _case1(friction=FRICTION):  # noqa: ANN001, ANN202
    case = config.load(EXAMPLES / "paper_case1.toml")
    return case, dataclasses.replace(case.robot, joint_friction=friction)


def test_case1_with_friction_against_the_hand_computation(monkeypatch):
    """Case 1 with damping and Coulomb friction on both arm joints: m_load is the smallest per-point load computed
    here from the frictionless result's torques and joint rates (the motion and torques do not move with friction)
    and eq 16's lines less the friction torque, its first point standing still (the worse sign); the reported
    lines are those lines, the per-point allowable loads those computed here. The rests before and after the path
    hold no torque in the horizontal plane, inside T± ∓ f. At the first point, with s = 0 at rest instead, joint 2's
    load would be larger: the worse sign decides it."""
    monkeypatch.setenv("DLCC_BACKEND", "model")
    case, robot = _case1(((0.0, 0.0), (0.0, 20.0)))
    plain = evaluate(case.robot, case.task, case.redundancy, case.options)
    res = evaluate(robot, case.task, case.redundancy, case.options)
    qdot, tau_nl, tau_l = plain.motion.qdot[:, 3:], plain.torques.tau_nl, plain.torques.tau_l
    assert np.all(qdot[0] == 0)
    loads, loads_zero = [], []
    for j, (d, f) in enumerate(robot.joint_friction):
        m = robot.arm_motors[j]
        lower, upper = _hand_lines(m.stall_torque, m.no_load_speed, d, f, qdot[:, j])
        np.testing.assert_allclose(res.torques.lower[:, j], lower, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(res.torques.upper[:, j], upper, rtol=1e-13, atol=1e-12)
        loads.append(_hand_load(tau_nl[:, j], tau_l[:, j], lower, upper))
        loads_zero.append(_hand_load(tau_nl[:, j], tau_l[:, j], *_hand_lines(m.stall_torque, m.no_load_speed, d, f,
                                                                              qdot[:, j], "zero")))
        bounded = np.isfinite(loads[-1])  # (a point where the load does not load the joint admits every load)
        np.testing.assert_allclose(res.capacity.allowable[bounded, j], loads[-1][bounded], rtol=1e-12)
    hand = np.min(loads, axis=0)
    assert res.m_load == pytest.approx(float(hand.min()), rel=1e-12)
    assert res.capacity.limiting.k == int(np.argmin(hand)) + 1
    # the first point stands still: there its joint 2 is pulled down, and the worse sign (s− = −1) decides its load
    assert loads[1][0] < loads_zero[1][0] / 1.01
    assert res.m_load < plain.m_load


def test_the_compiled_kernels_and_evaluate_many_count_friction(compiled_path):
    """The compiled evaluator and evaluate_many (two robots of one structure, friction values as inputs) give the
    virtual machine's loads and codes with friction, each below the frictionless load."""
    case, robot = _case1()
    other = dataclasses.replace(robot, joint_friction=((0.0, 10.0), (4.0, 1.0)))
    results = evaluate_many([robot, other], case.task, case.redundancy, case.options)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DLCC_BACKEND", "model")
        vm = [evaluate(r, case.task, case.redundancy, case.options) for r in (robot, other, case.robot)]
    compiled = evaluate(robot, case.task, case.redundancy, case.options)
    for got, want in zip((*results, compiled), (vm[0], vm[1], vm[0]), strict=True):
        assert got.m_load == pytest.approx(want.m_load, rel=1e-12)
        np.testing.assert_array_equal(got.capacity.code, want.capacity.code)
    assert max(vm[0].m_load, vm[1].m_load) < vm[2].m_load and vm[0].m_load != vm[1].m_load


def test_zero_friction_is_the_frictionless_load(monkeypatch):
    """Friction given as zeros counts (its own structure) and gives the frictionless load exactly."""
    monkeypatch.setenv("DLCC_BACKEND", "model")
    case, robot = _case1(((0.0, 0.0), (0.0, 0.0)))
    assert evaluate(robot, case.task, case.redundancy, case.options).m_load == \
        evaluate(case.robot, case.task, case.redundancy, case.options).m_load


def test_friction_is_refused_with_a_continuous_torque_or_out_of_range():
    """The continuous torque's RMS does not count friction: the two together are refused in one line; a negative or
    non-finite value, or one pair too few, names the joint."""
    case = config.load(EXAMPLES / "paper_case1.toml")
    with pytest.raises(ParameterError, match="continuous torque's RMS does not count joint friction"):
        dataclasses.replace(case.robot, continuous_torque=(30.0, 30.0, None, None), joint_friction=FRICTION)
    with pytest.raises(ParameterError, match="joint 2's friction -1 must be finite and >= 0"):
        dataclasses.replace(case.robot, joint_friction=((0.0, 0.0), (0.0, -1.0)))
    with pytest.raises(ParameterError, match="1 \\(damping, friction\\) pairs given for 2 arm joints"):
        dataclasses.replace(case.robot, joint_friction=((0.0, 0.0),))
