"""A regression pin, not a correctness check: the examples' results equal those stored before the limit chain was
rebuilt (limit objects, tip-over, the both-sides check at acceleration jumps; tests/data/regression_before_limits.json,
made by dlcc_sym at commit dfc398e). The refactor was meant to leave every number of these examples alone; a change
here must be explained, not re-pinned silently."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym.io import config
from dlcc_sym.io.report import result_dict

ROOT = Path(__file__).resolve().parents[1]
PIN = json.loads((ROOT / "tests" / "data" / "regression_before_limits.json").read_text())


def _array(x) -> np.ndarray:  # noqa: ANN001
    return np.array([[np.inf if v == "inf" else v for v in row] for row in x], dtype=float)


# The pin was made at 1000 integration steps per path; the evaluator now takes 300 per segment
# (STEPS_PER_SEGMENT), so the outputs moved by that integration error, measured on these examples: m_load by at most
# 2.2e-8 relative (paper_case1), q by at most 5.1e-9 (rad or m, three_link), the per-joint allowable loads by at most
# 2.6e-8 relative except where the load hardly loads a motor (three_link: 6.3e-6 of an 8.5e5 kg entry). The
# tolerances below are those measurements with a margin, far below any printed digit; the statuses and limiting
# points must not move at all.
M_LOAD_RTOL, Q_ATOL, ALLOWABLE_RTOL = 1e-7, 2e-8, 2e-5


@pytest.mark.parametrize("name", sorted(PIN["cases"]))
def test_example_outputs_unchanged(name):
    before = PIN["cases"][name]
    now = result_dict(config.run(config.load(ROOT / "examples" / f"{name}.toml")))
    assert now["m_load_kg"] == pytest.approx(before["m_load_kg"], rel=M_LOAD_RTOL)
    assert now["status"] == before["status"]
    assert (now["limiting"]["joint_name"], now["limiting"]["k"]) == (before["limiting"]["joint_name"],
                                                                   before["limiting"]["k"])
    np.testing.assert_allclose(_array(now["q"]), _array(before["q"]), rtol=0, atol=Q_ATOL)
    a, b = _array(now["allowable_load_per_joint_kg"]), _array(before["allowable_load_per_joint_kg"])
    assert np.array_equal(np.isinf(a), np.isinf(b))
    np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)], rtol=ALLOWABLE_RTOL)
