"""The motor band and the intersection of two sides' intervals, against hand values; the inputs the limits declare
and a robot's numbers for them (`Limit.inputs`, `Limit.values`: every consumer's limit inputs come from
`LimitSet.values`), against the robot's own vectors."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from dlcc_sym.chain.structure import get_model, robot_arrays, structure_of
from dlcc_sym.compiled import csource
from dlcc_sym.io import config
from dlcc_sym.limits.limits import (
    CODE_NAMES,
    CODES,
    CORE_CODES,
    OK,
    REASONS,
    Band,
    Limit,
    LimitSet,
    PointState,
    Reason,
    reason_numbers,
)
from dlcc_sym.limits.motors import MotorBand, NoLoadSpeed, motor_intervals
from dlcc_sym.limits.registry import LIMIT_TYPES, NO_FIT, OVERSPEED, limits_for


def _interval(tau_nl, tau_l, speed=0.0, stall=50.0, no_load=5.0):
    lo, hi, code = motor_intervals(1)(tau_nl, tau_l, speed, stall, no_load)
    return float(lo), float(hi), int(code)


@pytest.mark.parametrize(
    ("tau_nl", "tau_l", "speed", "expect"),
    [
        (10.0, 2.0, 0.0, (0.0, 20.0, OK)),  # eq 19: upper line binds, (50 − 10)/2
        (10.0, -4.0, 0.0, (0.0, 15.0, OK)),  # eq 20: lower line binds, (−50 − 10)/−4
        (60.0, -2.0, 0.0, (5.0, 55.0, OK)),  # eq 21: above the band, the load pulls it back in [5, 55]
        (60.0, 2.0, 0.0, (math.inf, 0.0, NO_FIT)),  # above the band and the load pushes further out
        (10.0, 0.0, 0.0, (0.0, math.inf, OK)),  # no load torque: any load
        (10.0, 2.0, 2.5, (0.0, 7.5, OK)),  # T+ = 50 − 10·2.5 = 25: (25 − 10)/2
        (10.0, 2.0, -6.0, (math.inf, 0.0, OVERSPEED)),  # faster than the no-load speed
    ],
)
def test_interval_by_hand(tau_nl, tau_l, speed, expect):
    lo, hi, code = _interval(tau_nl, tau_l, speed)
    assert code == expect[2]
    assert lo == pytest.approx(expect[0])
    assert hi == pytest.approx(expect[1])


def test_sides_intersect_by_hand():
    """The intersection of a point's intervals with its other side's: the tighter end of each, a bad code from
    either side (the point's first), an empty overlap is NO_FIT; `side` is the other side's code where it decided,
    the point's own elsewhere (so a second intersection keeps the first one's verdict)."""
    from dlcc_sym.limits.limits import AFTER, BEFORE, REST_AFTER, intersect_function

    f = intersect_function(1)
    cases = [  # (point: lo, hi, code, side), (other: lo, hi, code, side) -> lo, hi, code, side
        ((0.0, 5.0, OK, AFTER), (1.0, 3.0, OK, BEFORE), (1.0, 3.0, OK, BEFORE)),
        ((0.0, 3.0, OK, AFTER), (0.0, 5.0, OK, BEFORE), (0.0, 3.0, OK, AFTER)),
        ((0.0, 3.0, OK, 0), (math.inf, 0.0, NO_FIT, REST_AFTER), (math.inf, 0.0, NO_FIT, REST_AFTER)),
        ((math.inf, 0.0, OVERSPEED, AFTER), (math.inf, 0.0, NO_FIT, BEFORE), (math.inf, 0.0, OVERSPEED, AFTER)),
        ((4.0, 6.0, OK, AFTER), (0.0, 3.0, OK, BEFORE), (math.inf, 0.0, NO_FIT, BEFORE)),  # no common load
        ((0.0, math.inf, OK, 0), (0.0, math.inf, OK, REST_AFTER), (0.0, math.inf, OK, 0)),
        ((0.0, 3.0, OK, BEFORE), (0.0, 2.0, OK, REST_AFTER), (0.0, 2.0, OK, REST_AFTER)),  # a second other side
        ((0.0, 3.0, OK, BEFORE), (0.0, 4.0, OK, REST_AFTER), (0.0, 3.0, OK, BEFORE)),
    ]
    for point, other, want in cases:
        got = [float(v) for v in f(*point, *other)]
        assert got == list(want), (point, other)


EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _case(name):
    return config.load(EXAMPLES / f"{name}.toml")


@pytest.mark.parametrize(("name", "inputs"), [("paper_case1", ("stall", "no_load")),
                                              ("footprint", ("stall", "no_load", "support")),
                                              ("panda_on_base", ("stall", "no_load", "support", "range"))])
def test_a_robots_limit_inputs_are_its_motors_and_support(name, inputs):
    """Per example robot: the limit set's inputs are the model's (`Model.limit_names`, in its order), their numbers
    are the robot's motor vectors and support vector, and the limits read without a model (`limits_for`, what
    `robot_arrays` takes when no model is at hand) are the model's own."""
    case = _case(name)
    model = get_model(structure_of(case.robot, case.task, case.redundancy))
    assert model.limits.input_names == inputs and model.limit_names == list(inputs)
    assert limits_for(case.robot) == model.limits
    values = model.limits.values(case.robot)
    stall, no_load = case.robot.motor_vectors()
    want = {"stall": stall, "no_load": no_load}
    if case.robot.support is not None:
        want["support"] = case.robot.support_vector()
    if "range" in inputs:  # the URDF's ranges, (lo, hi) per joint (`limits.ranges`)
        want["range"] = case.robot.ranges().ravel()
    assert list(values) == list(inputs)
    for key, value in want.items():
        np.testing.assert_array_equal(values[key], value)
    p, arrays = robot_arrays(case.robot)
    np.testing.assert_array_equal(p, case.robot.parameter_vector())
    assert list(arrays) == list(inputs)
    assert [s.numel() for s in model.limit_symbols()] == [v.size for v in values.values()]


@dataclass(frozen=True)
class _Reach(Limit):
    """A limit with an input of its own and a reason code of its own: a gate |reach| <= 1 in its column."""

    name = "reach"
    reasons = (Reason("REACH", "the tool beyond its reach"),)
    empty_code = "REACH"

    def inputs(self, n: int) -> dict[str, int]:
        return {"reach": 1, "no_load": n + 2}

    def columns(self, n: int) -> tuple[str, ...]:
        return ("reach",)

    def values(self, robot) -> dict[str, np.ndarray]:  # noqa: ANN001
        return {"reach": np.array([robot.n * 1.0]), "no_load": np.zeros(robot.n + 2)}

    def bands(self, s: PointState) -> list[Band]:
        one = ca.SX(1.0)
        return [Band(0, s.inputs["reach"][0], None, -one, one, one, one, "REACH")]


def test_a_new_limits_input_follows_the_others_once():
    """A limit declaring an input of its own and one the motors already read: the set lists the new one after
    the motors' and the shared one once, with the first reader's numbers (the motors')."""
    robot = _case("paper_case1").robot
    limits = LimitSet((MotorBand(), NoLoadSpeed(), _Reach()), robot.n)
    assert limits.input_names == ("stall", "no_load", "reach")
    values = limits.values(robot)
    np.testing.assert_array_equal(values["no_load"], robot.motor_vectors()[1])
    np.testing.assert_array_equal(values["reach"], [robot.n])


def test_the_reason_codes_keep_their_numbers():
    """The codes the limits declare, numbered by the registry, are the numbers results and the exported C's enum
    always had (a regression pin: the numbers themselves are a convention)."""
    assert CODE_NAMES == {0: "OK", 1: "OVERSPEED", 2: "NO_FIT", 3: "SINGULAR", 4: "NOT_FOLLOWED", 5: "NONFINITE",
                          6: "TIPOVER", 7: "TRACTION", 8: "RANGE"}


def test_a_new_limits_reason_code_is_numbered_by_the_registry(monkeypatch):
    """A limit listed after the registry's, declaring a reason of its own: its code is the next free number and
    every other code keeps its own; a set holding it gives that code, with its text, where its gate is violated,
    and the motors' codes where theirs are. A name declared twice is refused."""
    numbers = reason_numbers((*LIMIT_TYPES, _Reach))
    assert {r.name: c for c, r in numbers.items()} == {
        **{name: c for name, c in CODES.items() if name not in CORE_CODES}, "REACH": max(CODES.values()) + 1}
    for c, r in numbers.items():
        monkeypatch.setitem(CODES, r.name, c)
        monkeypatch.setitem(REASONS, c, r.text)
        monkeypatch.setitem(CODE_NAMES, c, r.name)
    limits = LimitSet((MotorBand(), NoLoadSpeed(), _Reach()), 1)
    sym = {k: ca.SX.sym(k, 3) for k in ("tau_nl", "tau_l", "speed", "stall", "no_load")} | {"reach": ca.SX.sym("r")}
    none = ca.SX(0)
    s = PointState(None, sym["tau_nl"], sym["tau_l"], sym["speed"], none, none, none, none,  # type: ignore[arg-type]
                   ca.SX(1), {k: sym[k] for k in ("stall", "no_load", "reach")})
    fn = ca.Function("f", list(sym.values()), [limits.intervals(s)[2]])
    ones = np.ones(3)
    codes = [np.asarray(fn(0.5 * ones, ones, speed, 10 * ones, ones, r)).ravel() for speed, r in
             ((0.0, 0.5), (0.0, 2.0), (2.0, 2.0))]
    assert codes[0].tolist() == [OK] * 4
    assert codes[1].tolist() == [OK] * 3 + [CODES["REACH"]]
    assert codes[2].tolist() == [OVERSPEED] * 3 + [CODES["REACH"]]
    assert limits.describer(None, np.zeros((1, 4)))(3, CODES["REACH"]) == "the tool beyond its reach"  # type: ignore
    with pytest.raises(ValueError, match="NO_FIT declared twice"):
        reason_numbers((*LIMIT_TYPES, type("Clash", (_Reach,), {"reasons": (Reason("NO_FIT", "other"),)})))


def test_every_reason_code_has_a_text_and_a_c_name(cases):
    """REASONS (what the reports say) and CODE_NAMES (the C header's enum dlcc_code) cover the same codes, and the
    header defines each as its number."""
    assert sorted(REASONS) == sorted(CODE_NAMES)
    c = cases["case1"]
    from dlcc_sym.compiled import runtime

    header = csource.sources(runtime.kernels_for(structure_of(c.robot, c.task, c.redundancy)))[csource.HEADER]
    for code, name in CODE_NAMES.items():
        assert f"DLCC_{name} = {code}" in header


def _counted_by_kind(counted: str | None, n: int, kinds: tuple[str, ...]) -> list[bool]:
    """The counted columns by the capacity table's kinds: the first n motors the arm's, the next two the wheels',
    every other column by its limit's name; None: the arm and every support limit present."""
    parts = counted.split("+") if counted is not None else ["arm", *sorted(set(kinds) - {"motor"})]
    return [("arm" if j < n else "wheels") in parts if kind == "motor" else kind == "range" or kind in parts
            for j, kind in enumerate(kinds)]


@pytest.mark.parametrize("name", ["paper_case1", "footprint", "panda_on_base", "three_link"])
def test_each_limit_names_the_part_that_counts_its_columns(name):
    """`LimitSet.counted` (each limit's `parts` and `default_parts`) against the rule by column kind, for every
    counted choice the robot allows, the default included."""
    from dlcc_sym.errors import ParameterError
    from dlcc_sym.pipeline.evaluate import Options

    case = _case(name)
    model = get_model(structure_of(case.robot, case.task, case.redundancy))
    choices = [None, "arm", "wheels", "arm+wheels", "arm+tipover", "tipover+traction", "arm+wheels+tipover+traction"]
    tried = 0
    for counted in choices:
        try:
            options = Options(counted=counted).resolved(case.robot) if counted else Options()
        except ParameterError:
            continue
        tried += 1
        got = options.counted_mask(model.limits)
        assert got.tolist() == _counted_by_kind(counted, case.robot.n, model.limits.kinds), counted
    assert tried >= 4


@pytest.mark.parametrize("name", ["paper_case1", "footprint", "panda_on_base", "tiago"])
def test_the_default_counted_parts_are_the_limits_a_robot_has(name):
    """With counted unset, the evaluator counts the arm and its support's limits, the optimiser the wheels too
    (`LimitSet.default_parts` of the robot's limits): against the robot's support by hand (tip-over with a
    support polygon, traction with its friction coefficient)."""
    from dlcc_sym.cli.options import default_counted
    from dlcc_sym.pipeline.evaluate import Options

    robot = _case(name).robot
    support = [] if robot.support is None else ["tipover"] + ([] if robot.support.mu is None else ["traction"])
    assert Options().resolved(robot).counted == "+".join(["arm", *support])
    assert default_counted(robot) == "+".join(["arm", "wheels", *support])
