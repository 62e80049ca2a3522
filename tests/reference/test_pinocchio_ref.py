"""The Pinocchio reference of `dlcc bench`: an independent inverse dynamics of the same robot."""

from __future__ import annotations

import numpy as np
import pytest

from dlcc_sym import evaluate


@pytest.mark.parametrize("which", ["case1", "case2"])
def test_pinocchio_model_gives_our_torques_and_load(cases, which):
    """The benchmark's Pinocchio loop (pin.rnea on a planar root joint plus revolute-z arm joints) computes the
    same joint and wheel torques, with and without the load, and the same m_load on the paper's cases: an
    independent inverse dynamics of the same robot."""
    pytest.importorskip("pinocchio")
    from dlcc_sym.reference import pinocchio_ref

    c = cases[which]
    r = evaluate(c.robot, c.task, c.redundancy, c.options)
    ml = c.options.trial_load
    models = (pinocchio_ref.build_model(c.robot, c.robot.ee_mass),
              pinocchio_ref.build_model(c.robot, c.robot.ee_mass + ml))
    tau_nl, tau_l = pinocchio_ref.joint_torques(c.robot, models, r.motion.q, r.motion.qdot, r.motion.qddot)
    scale = np.max(np.abs(r.torques.tau_nl))
    assert np.max(np.abs(tau_nl - r.torques.tau_nl)) < 1e-12 * scale
    assert np.max(np.abs(tau_l / ml - r.torques.tau_l)) < 1e-12 * np.max(np.abs(r.torques.tau_l))
    m_load = pinocchio_ref.loop(c.robot, models, r.motion.q, r.motion.qdot, r.motion.qddot, r.torques.speeds,
                                r.capacity.counted, ml)
    assert m_load == pytest.approx(r.m_load, rel=1e-12)
