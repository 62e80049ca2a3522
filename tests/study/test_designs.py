"""The designs of a study (`study.designs`): ranges, grids and a seeded Latin hypercube."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from dlcc_sym.errors import StudyError
from dlcc_sym.study import designs, run


def _data(path: Path) -> dict:
    return run.read_config(path)


@pytest.mark.parametrize("spec", ["base.mass=1:2", "base.mass=1:2:x", "base.mass=2:1:1", "base.mass=1,a",
                                  "base.mass", "base.mass=1,1", "trajectory.grid=10:20:4"])
def test_malformed_ranges_are_errors(case1_file, spec):
    with pytest.raises(StudyError, match=re.escape(f"--vary {spec}")):
        designs.parse_vary(spec, _data(case1_file))


def test_latin_hypercube_puts_one_design_in_every_stratum_and_is_seeded(case1_file):
    data = _data(case1_file)
    varies = [designs.parse_vary(s, data, sample=True) for s in ("base.mass=10:20", "trajectory.duration=1:3")]
    a = designs.latin_hypercube(varies, 16, seed=3)
    assert a == designs.latin_hypercube(varies, 16, seed=3) != designs.latin_hypercube(varies, 16, seed=4)
    for i, (lo, hi) in enumerate([(10, 20), (1, 3)]):
        strata = sorted(int((d.values[i] - lo) / (hi - lo) * 16) for d in a)
        assert strata == list(range(16))
