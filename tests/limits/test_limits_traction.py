"""The traction limit through the evaluator, against an independent statics computation from the Result's own
numbers (`reference.support_statics`: the compliant support's loads by Newton's method on the programme's dual,
linear programmes for what any nonnegative distribution allows, the friction rule load by load).

The per-point lines in the load are read from what the Result reports (the ZMP and weight without load and per kg,
already checked against hand statics in test_limits_tipover.py, the wheels' longitudinal forces and the no-slip force),
not from the kernel's normal loads."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dlcc_sym import BasePosition, Options, Redundancy, Task, evaluate
from dlcc_sym.io.presets import paper_robot
from dlcc_sym.model.support import Support
from dlcc_sym.reference.support_statics import PointLines, contact_loads, first_interval, grips, point_lines

PENTAGON = ((0.0, -0.25), (0.0, 0.25), (0.45, 0.2), (0.45, -0.2), (-0.35, 0.0))  # casters in front and behind
RECTANGLE = ((0.0, -0.25), (0.0, 0.25), (0.5, 0.25), (0.5, -0.25))
COLUMNS = ("traction_right", "traction_left", "traction_lateral")


@pytest.fixture(autouse=True)
def _vm(monkeypatch):
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # no compile for these supports (the kernels are tested elsewhere)


def _translating(tip: tuple[float, float], support: Support, mount: float = 0.0, grid: int = 12):
    """The paper's robot driving 1 m forward (cubic law, 2 s) with the arm held: F from (mount, 0), the tip from
    `tip`."""
    robot = dataclasses.replace(paper_robot(), support=support)
    task = Task(waypoints=((tip[0], tip[1], mount, 0.0), (tip[0] + 1.0, tip[1], mount + 1.0, 0.0)), durations=(2.0,),
                time_law="cubic", grid=grid, include_end=True)
    return robot, task, Redundancy(BasePosition())


def _any_distribution(points, mu: float, line: PointLines, wheel: int) -> float:  # noqa: ANN001
    """The largest load for which *some* nonnegative distribution in equilibrium gives the wheel its longitudinal
    force within friction (a linear programme in the loads and the load): no model of the loads can certify more."""
    from scipy.optimize import linprog

    pts = np.asarray(points)
    p = len(pts)
    a = np.column_stack([np.ones(p), pts])
    f = line.f_r if wheel == 0 else line.f_l
    k = mu / math.sqrt(2)
    a_eq = np.hstack([a.T, -np.array([[line.w[1]], [line.q1[0]], [line.q1[1]]])])
    a_ub, b_ub = [], []
    for sign in (1, -1):  # ±(f0 + m f1) <= k N_wheel
        row = np.zeros(p + 1)
        row[wheel], row[-1] = -k, sign * f[1]
        a_ub.append(row)
        b_ub.append(-sign * f[0])
    c = np.zeros(p + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[line.w[0], *line.q0], bounds=[(0, None)] * p + [(0, 1e4)],
                  method="highs")
    return float(res.x[-1]) if res.status == 0 else -1.0


def test_casters_behind_never_give_more_grip_than_any_distribution_allows():
    """The tip 0.9 m behind F (behind the axle) on the pentagon: lumped casters went negative and quoted an unbounded
    traction limit, so m_load was the tip-over limit (40.9 kg); no nonnegative distribution lets the right wheel push
    more than the base needs beyond 25.7 kg at the start. Now traction binds there, at what the linear programme
    allows (the front casters lift, the wheels and the rear caster carry the base: statically determinate)."""
    robot, task, red = _translating((-0.9, 0.1), Support(PENTAGON, h_base=0.25, h_arm=0.6, mu=0.9))
    res = evaluate(robot, task, red, Options(counted="tipover+traction"))
    lines = point_lines(res)
    cap = res.capacity
    best = [min(_any_distribution(PENTAGON, 0.9, line, w) for w in (0, 1)) for line in lines]
    assert min(best) < 0.7 * evaluate(robot, task, red, Options(counted="tipover")).m_load
    for k, line in enumerate(lines):
        for w, name in enumerate(COLUMNS[:2]):
            assert cap.allowable[k, cap.columns.index(name)] <= _any_distribution(PENTAGON, 0.9, line, w) * (1 + 1e-9)
    assert res.capacity.limiting.limit == "traction"
    assert res.m_load == pytest.approx(min(best), rel=1e-9)  # here the compliant support reaches the bound


@pytest.mark.parametrize(("support", "tip", "mount"), [
    (Support(PENTAGON, h_base=0.25, h_arm=0.6, mu=0.9, stiffness=(1.0, 1.5, 0.7, 1.0, 2.0)), (-0.9, 0.1), 0.0),
    (Support(RECTANGLE, h_base=0.25, h_arm=0.6, mu=1.0), (1.0, 0.3), 0.4),
])
def test_normal_loads_and_allowable_loads_against_the_programme(support, tip, mount):
    """Per point: the reported normal loads without load are the elastic programme's; per column the allowable load
    is the end of the first run where the friction rule holds by the programme's loads (it holds just below, fails
    just above, and holds from 0)."""
    robot, task, red = _translating(tip, support, mount)
    res = evaluate(robot, task, red, Options(counted="traction"))
    cap = res.capacity
    order = support.contact_order(robot.base.half_track)
    pts = np.asarray(support.points)[order]
    k_springs = np.ones(len(pts)) if support.stiffness is None else np.asarray(support.stiffness)[order]
    checked = 0
    for k, line in enumerate(point_lines(res)):
        ref = contact_loads(pts, k_springs, line.w[0], line.q0)
        np.testing.assert_allclose(res.balance.normal_nl[k], ref.normal, atol=1e-9 * line.w[0])
        for j, name in enumerate(("right", "left", "lateral")):
            top = cap.allowable[k, cap.columns.index(COLUMNS[j])]
            holds = lambda m, name=name, line=line: grips(pts, k_springs, support.mu, 0, 1, line, m)[name]  # noqa: E731
            assert holds(0.0)
            if math.isfinite(top):
                assert holds(top * (1 - 1e-9)), (k, name, top)
                if cap.side_at(k, cap.columns.index(COLUMNS[j])) in ("rest_before", "rest_after"):
                    continue  # the robot at rest decided there: less than the moving state allows
                assert not holds(top * (1 + 1e-7) + 1e-9), (k, name, top)
                checked += 1
    assert checked >= 10


def test_mu_matters_until_a_drive_wheel_lifts():
    """The rectangle with the tip ahead and to the left: casters lumped into one starved the right wheel (its load
    tended to 0.0023 W) and the limit barely moved with mu (11.2 kg at mu = 1, 16.2 kg at mu = 20, tip-over
    32.7 kg). On springs the right wheel keeps its load until it lifts: the limit grows with mu, and for a very large
    mu it is where the reference finds the right wheel's load reaching zero, before the tip-over limit."""
    support = Support(RECTANGLE, h_base=0.25, h_arm=0.6, mu=1.0)
    robot, task, red = _translating((1.0, 0.3), support, 0.4)
    loads = []
    for mu in (0.5, 1.0, 20.0):
        r = dataclasses.replace(robot, support=dataclasses.replace(support, mu=mu))
        loads.append(evaluate(r, task, red, Options(counted="traction")).m_load)
    assert loads[0] < loads[1] < loads[2]
    big = dataclasses.replace(robot, support=dataclasses.replace(support, mu=1e6))
    res = evaluate(big, task, red, Options(counted="traction"))
    lim = res.capacity.limiting
    line = point_lines(res)[lim.row]
    pts = np.asarray(RECTANGLE)

    def right_down(m: float) -> bool:
        sol = contact_loads(pts, np.ones(4), line.w[0] + m * line.w[1], np.add(line.q0, np.multiply(m, line.q1)))
        return sol.feasible and sol.normal[0] > 0

    _, lift = first_interval(right_down, 2 * res.m_load, steps=40)
    assert res.m_load == pytest.approx(lift, rel=1e-6)
    assert res.m_load < evaluate(big, task, red, Options(counted="tipover")).m_load
