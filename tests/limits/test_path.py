"""The whole-path limit interface (`limits.path`): a limit written against it alone and listed in the registry is
counted by every evaluation path and shown by the table, results.json and the figure, with no other module naming
it; the continuous torque is the registry's one whole-path limit, made from the robot's config values."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import matplotlib
import numpy as np
import pytest

from dlcc_sym import evaluate, evaluate_many
from dlcc_sym.io.report import result_dict, table
from dlcc_sym.limits import registry
from dlcc_sym.limits.continuous import ContinuousTorque
from dlcc_sym.limits.path import PathCapacity, PathLimit, PathMotion

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


@dataclass(frozen=True)
class _WorstCaseCapacity(PathCapacity):
    """The heaviest load whose peak torque magnitude over the motion, |tau_nl + m·tau_l| at every point, stays
    within `limit` on joint 1 (a whole-path bound written without any per-point column of its own)."""

    limit: float
    hi: float
    counted: np.ndarray
    binding: int | None

    key = "worst_case_torque"

    @property
    def m_hi(self) -> float:
        return self.hi if self.counted.any() else math.inf

    @property
    def m_lo(self) -> float:
        return 0.0

    @property
    def empty(self) -> list[int]:
        return []

    def conflict(self) -> str:
        return "joint 1's peak torque within its worst case"

    def limiting_name(self, columns: tuple[str, ...]) -> str:
        return f"{columns[0]} worst case"

    def line(self, columns: tuple[str, ...], m_load: float) -> str:
        return f"worst case torque on {columns[0]}: {self.limit} N·m admits up to {self.hi:.3f} kg"

    def as_dict(self, columns: tuple[str, ...], m_load: float, decides: bool) -> dict[str, Any]:
        return {"limit_Nm": self.limit, "max_load_kg": self.hi, "decides_m_load": decides}

    def figure_lines(self) -> list[tuple[int, float, str, bool]]:
        return [(0, self.hi, f"worst case ≤ {self.hi:.4g} kg", bool(self.counted[0]))]


@dataclass(frozen=True)
class _WorstCase(PathLimit):
    limit: float

    name = "worst_case_torque"

    @classmethod
    def for_robot(cls, robot):  # noqa: ANN001, ANN206
        return cls(0.8 * robot.motors[0].stall_torque)

    def reduce(self, motion: PathMotion) -> _WorstCaseCapacity:
        nl, ld = motion.tau_nl[:, 0], motion.tau_l[:, 0]
        # |nl + m·ld| <= limit at every point: m <= (limit − sign(ld)·nl)/|ld| where ld != 0
        feel = np.abs(ld) > 0
        hi = float(np.min((self.limit - np.sign(ld[feel]) * nl[feel]) / np.abs(ld[feel]))) if feel.any() else math.inf
        return _WorstCaseCapacity(self.limit, hi, motion.counted[:1].copy(), 0)


def test_a_path_limit_from_the_registry_alone_is_counted_and_reported(cases, monkeypatch):
    """A whole-path limit listed in `PATH_LIMIT_TYPES` and nowhere else: m_load is the smaller of the per-point
    capacity and its bound recomputed here from the result's own torques, no point limits it, and the table,
    results.json, the figure's lines and evaluate_many carry it."""
    case = cases["case1"]
    plain = evaluate(case.robot, case.task, case.redundancy, case.options)
    monkeypatch.setattr(registry, "PATH_LIMIT_TYPES", (*registry.PATH_LIMIT_TYPES, _WorstCase))
    res = evaluate(case.robot, case.task, case.redundancy, case.options)
    tor = res.torques
    limit = 0.8 * case.robot.motors[0].stall_torque
    loads = np.linspace(0.0, plain.m_load, 20001)
    ok = [m for m in loads if np.all(np.abs(tor.tau_nl[:, 0] + m * tor.tau_l[:, 0]) <= limit)]
    assert max(ok) < plain.m_load  # the bound decides: it is tighter than every per-point limit
    assert res.m_load == pytest.approx(max(ok), abs=plain.m_load / 20000)
    assert res.capacity.limiting is None and res.capacity.status == "ok"
    assert [p.key for p in res.capacity.paths] == ["worst_case_torque"]
    assert "joint1 worst case" in table([res]) and "worst case torque on joint1" in table([res])
    entry = result_dict(res)["worst_case_torque"]
    assert entry["decides_m_load"] and entry["max_load_kg"] == res.m_load
    from dlcc_sym.plots.figures import allowable_load_figure

    fig = allowable_load_figure(res)
    drawn = [ln for ln in fig.axes[0].get_lines() if "worst case" in ln.get_label()]
    assert len(drawn) == 1 and drawn[0].get_label() == f"joint 1: worst case ≤ {res.m_load:.4g} kg"
    assert set(drawn[0].get_ydata()) == {res.m_load}
    plt.close(fig)
    batch = evaluate_many([case.robot, case.robot], case.task, case.redundancy, case.options)
    assert [r.m_load for r in batch] == [res.m_load, res.m_load]
    # not counted: reported, not deciding (its column is joint 1's, counted as joint 1 is)
    wheels = dataclasses.replace(case.options, counted="wheels")
    loose = evaluate(case.robot, case.task, case.redundancy, wheels)
    assert not loose.capacity.paths[0].counted.any() and loose.capacity.limiting is not None


def test_the_continuous_torque_is_the_registry_s_path_limit(cases):
    """A robot with continuous torques gets the continuous torque as its one whole-path limit, with its values and
    dwells; a robot without gets none (and its capacity no whole-path entry)."""
    case = cases["case1"]
    assert registry.path_limits_for(case.robot) == ()
    robot = dataclasses.replace(case.robot, continuous_torque=(20.0, None, None, None), dwell=(0.5, 1.0))
    (lim,) = registry.path_limits_for(robot)
    assert isinstance(lim, ContinuousTorque) and lim.dwell == (0.5, 1.0)
    assert lim.continuous[0] == 20.0 and all(math.isnan(v) for v in lim.continuous[1:])
    assert evaluate(case.robot, case.task, case.redundancy, case.options).capacity.paths == ()
