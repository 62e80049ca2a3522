"""The numpy pipeline's own checks (its agreement with the compiled path is in tests/compiled/test_runtime.py)."""

from __future__ import annotations

import pytest

from dlcc_sym import Redundancy
from dlcc_sym.chain.model import Structure
from dlcc_sym.reference import numpy_pipeline


def test_numpy_pipeline_rejects_custom_constraints(cases):
    from dlcc_sym import Custom

    c = cases["case1"]
    red = Redundancy(Custom(lambda g: g.centre, ("x_g", "y_g")))
    structure = Structure(2, red)
    with pytest.raises(Exception, match="built-in redundancy"):
        numpy_pipeline.Kinematics(structure, c.robot.parameter_vector())
