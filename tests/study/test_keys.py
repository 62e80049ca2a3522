"""Config keys by path (`study.keys`): read and replaced with 0-based indices, the duration scaling every
segment, and bad keys named."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from dlcc_sym.errors import ConfigError
from dlcc_sym.io import config
from dlcc_sym.study import keys, run

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _data(path: Path) -> dict:
    return run.read_config(path)


def test_keys_read_and_replace_by_path_with_zero_based_indices(case1_file):
    data = _data(case1_file)
    new = keys.replace(data, {"arm.links[1].length": 0.7, "motors.arm.stall_torque": 80.0, "trajectory.grid": 25.0})
    case = config.from_dict(new)
    assert [link.length for link in case.robot.links] == [0.5, 0.7]  # [1] is the second link, as in error messages
    assert case.robot.arm_motors[0].stall_torque == 80.0 and case.task.grid == 25
    assert data["arm"]["links"][1]["length"] == 0.5  # the base config is not modified
    assert isinstance(new["trajectory"]["grid"], int)


def test_duration_key_scales_every_segment_of_a_timed_path():
    data = _data(EXAMPLES / "multi_waypoint.toml")
    assert keys.get(data, "trajectory.duration") == 4.0
    case = config.from_dict(keys.replace(data, {"trajectory.duration": 2.0}))
    assert case.task.durations == pytest.approx((0.75, 0.75, 0.5))


@pytest.mark.parametrize(("key", "message"), [
    ("arm.links[0].lenght", "did you mean 'length'"),
    ("arm.links[2].length", "arm.links has 2 entries"),
    ("trajectory.time_law", "not a number"),
    ("base.mass[0]", "not an array"),
    ("arm..links", "not a config key"),
])
def test_bad_keys_name_the_key(case1_file, key, message):
    with pytest.raises(ConfigError, match=re.escape(message)) as err:
        keys.get(_data(case1_file), key)
    assert str(err.value).startswith(key) and "\n" not in str(err.value)
