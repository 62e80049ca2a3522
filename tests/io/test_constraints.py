"""A config's redundancy (`io.constraints`): a custom constraint as a config expression equals the same
constraint written in Python."""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from dlcc_sym import Custom, Redundancy, Task, ToolAngle, evaluate
from dlcc_sym.io import config
from dlcc_sym.io.presets import paper_cases

ROOT = Path(__file__).resolve().parents[2]

EXAMPLES = ROOT / "examples"


def test_a_config_expression_equals_the_same_constraint_in_python():
    """The Python lambda (CasADi) and the config's parsed expression text are two implementations of the same
    constraint: the same m_load, limit and motion."""
    case1 = paper_cases()[0]
    reach = Custom(lambda g: ca.norm_2(g.tip - g.mount), ("reach",))
    task = Task(waypoints=((0.5, 0.0, 0.8, 0.0), (1.5, 0.75, 0.8, math.radians(60))), durations=(2.0,))
    python = evaluate(case1.robot, task, Redundancy(reach, ToolAngle()))
    toml = config.run(config.load(EXAMPLES / "custom_constraint.toml"))
    assert math.isfinite(python.m_load) and python.m_load > 0
    assert python.m_load == pytest.approx(toml.m_load, rel=1e-12)
    np.testing.assert_allclose(python.motion.q, toml.motion.q, atol=1e-12)
