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


@pytest.mark.parametrize("name", sorted(PIN["cases"]))
def test_example_outputs_unchanged(name):
    before = PIN["cases"][name]
    now = result_dict(config.run(config.load(ROOT / "examples" / f"{name}.toml")))
    assert now["m_load_kg"] == pytest.approx(before["m_load_kg"], rel=1e-9)
    assert now["status"] == before["status"]
    assert (now["limiting"]["joint_name"], now["limiting"]["k"]) == (before["limiting"]["joint_name"],
                                                                   before["limiting"]["k"])
    np.testing.assert_allclose(_array(now["q"]), _array(before["q"]), rtol=1e-9, atol=1e-12)
    a, b = _array(now["allowable_load_per_joint_kg"]), _array(before["allowable_load_per_joint_kg"])
    assert np.array_equal(np.isinf(a), np.isinf(b))
    np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)], rtol=1e-9)
