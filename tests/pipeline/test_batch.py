"""`evaluate_many` and its `Batch` (`pipeline.batch`): every design equal to its single evaluation (all outputs
and loads only, in lanes or not), results made once, shared objects, and refusals that name the design."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import fields_equal

from dlcc_sym import evaluate, get_model
from dlcc_sym.pipeline.evaluate import structure_of

pytestmark = pytest.mark.usefixtures("compiled_path")  # the C batch (lanes, loads only) against the C single call


# ---------------------------------------------------------------- the compiled reduction against capacity.capacity
def _footprint():
    from pathlib import Path

    from dlcc_sym.io import config

    return config.load(Path(__file__).resolve().parents[2] / "examples" / "footprint.toml")


# ---------------------------------------------------------------- evaluate_many
def _varied(c, rng, designs, *, correction=None):
    """Designs around case c: link lengths and masses, motors, durations, the end waypoint, the trial load (and the
    correction's coefficients) all varied."""
    from dlcc_sym import Motor

    robots, tasks, options = [], [], []
    for _ in range(designs):
        links = tuple(dataclasses.replace(link, length=link.length * rng.uniform(0.95, 1.1),
                                          mass=link.mass * rng.uniform(0.5, 2)) for link in c.robot.links)
        motors = tuple(Motor(m.stall_torque * rng.uniform(0.7, 1.5), m.no_load_speed * rng.uniform(0.8, 1.2))
                       for m in c.robot.arm_motors)
        robots.append(dataclasses.replace(c.robot, links=links, arm_motors=motors))
        end = tuple(v + rng.uniform(-0.03, 0.03) for v in c.task.waypoints[-1])
        task = dataclasses.replace(c.task, waypoints=(*c.task.waypoints[:-1], end),
                                   durations=tuple(d * rng.uniform(0.8, 1.3) for d in c.task.durations))
        if correction is not None:
            r = len(end) - 2
            task = dataclasses.replace(task, correction=correction,
                                       coefficients=tuple(tuple(rng.uniform(-0.05, 0.05, correction.count))
                                                          for _ in range(r)))
        tasks.append(task)
        options.append(dataclasses.replace(c.options, trial_load=float(rng.uniform(0.5, 3))))
    return robots, tasks, options


@pytest.mark.parametrize("which", ["case1", "case2", "footprint", "correction", "include_end"])
def test_evaluate_many_equals_the_loop_of_single_evaluations(cases, which):
    from dlcc_sym import evaluate_many
    from dlcc_sym.model.correction import PathCorrection

    c = _footprint() if which == "footprint" else cases["case2" if which in ("correction", "include_end") else which]
    rng = np.random.default_rng(len(which))
    robots, tasks, options = _varied(c, rng, 5, correction=PathCorrection(3) if which == "correction" else None)
    if which == "include_end":  # grids through t = T and the paper's grid, mixed in one batch
        tasks = [dataclasses.replace(t, include_end=i % 2 == 0, grid=57) for i, t in enumerate(tasks)]
    many = evaluate_many(robots, tasks, c.redundancy, options, names=[f"d{i}" for i in range(5)])
    assert many.names == tuple(f"d{i}" for i in range(5))
    loads = set()
    for i, got in enumerate(many):
        one = evaluate(robots[i], tasks[i], c.redundancy, options[i], name=f"d{i}")
        fields_equal(got, one)
        assert many.m_load[i] == one.m_load  # the batch's loads, read without making a Result
        loads.add(got.m_load)
    assert len(loads) == 5  # the designs really differ


def _bits_equal(x: np.ndarray, y: np.ndarray) -> bool:
    """Equal to the bit (so -0.0 is not 0.0), any NaN equal to any NaN."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return x.shape == y.shape and bool(np.all((np.isnan(x) & np.isnan(y)) | (x.view(np.int64) == y.view(np.int64))))


def _lanes_case(cases, which):
    """Six designs (one full group of four lanes, then two padded to four) that differ where lanes can diverge:
    durations (restart steps and acceleration jumps on different grid indices, the before kernel run for some
    lanes only), robots, loads, one design whose path leaves the arm's reach (singular, then not followed: NaN and
    codes in its lane only) and one with motors too weak for any load, beside designs that are fine."""
    from pathlib import Path

    from dlcc_sym import Motor
    from dlcc_sym.io import config

    rng = np.random.default_rng(12)
    if which == "jumps":  # three segments, trapezoid: waypoints and knees on the grid for some durations only
        c = config.load(Path(__file__).resolve().parents[2] / "examples" / "multi_waypoint.toml")
        base = dataclasses.replace(c.task, time_law="trapezoid", grid=72)
        durations = [(1.5, 1.5, 1.0), (1.8, 1.8, 1.2), (1.3, 1.7, 1.0), (1.6, 1.2, 1.2), (1.5, 1.5, 1.0),
                     (1.5, 1.2, 1.3)]
    else:
        c = cases["case1"]
        base = c.task
        durations = [(d,) for d in (2.0, 1.7, 2.6, 3.1, 2.2, 1.9)]
    robots, tasks, options = [], [], []
    for i, dur in enumerate(durations):
        links = tuple(dataclasses.replace(link, mass=link.mass * rng.uniform(0.7, 1.4)) for link in c.robot.links)
        scale = 0.02 if i == 4 else rng.uniform(0.8, 1.3)  # design 5: no load fits
        motors = tuple(Motor(m.stall_torque * scale, m.no_load_speed) for m in c.robot.arm_motors)
        robots.append(dataclasses.replace(c.robot, links=links, arm_motors=motors))
        task = dataclasses.replace(base, durations=dur)
        if i == 2 and which != "jumps":  # design 3 reaches past the straight arm
            end = (task.waypoints[-1][0] + 0.1, *task.waypoints[-1][1:])
            task = dataclasses.replace(task, waypoints=(task.waypoints[0], end))
        tasks.append(task)
        options.append(dataclasses.replace(c.options, trial_load=float(rng.uniform(0.5, 3))))
    return c, robots, tasks, options


@pytest.mark.parametrize("which", ["case1", "jumps"])
def test_evaluate_many_in_lanes_equals_single_evaluations(cases, which):
    """The lanes (`compiled/lanes.py`: four designs per vector in lockstep) give each design the bits of its own
    `evaluate()`, whatever its neighbours do."""
    from dlcc_sym import evaluate_many
    from dlcc_sym.compiled import runtime
    from dlcc_sym.compiled.backend import trajectory_function

    c, robots, tasks, options = _lanes_case(cases, which)
    fn = trajectory_function(get_model(structure_of(robots[0], tasks[0], c.redundancy)), tasks[0].grid)
    if isinstance(fn, runtime.CompiledTrajectory):
        assert fn._lib.dlcc_lane_width() >= 2  # the batch really runs in lanes
    many = evaluate_many(robots, tasks, c.redundancy, options)
    singles = [evaluate(r, t, c.redundancy, o, name=f"design{i + 1}")
               for i, (r, t, o) in enumerate(zip(robots, tasks, options, strict=True))]
    for got, one in zip(many, singles, strict=True):
        fields_equal(got, one)
        for part, names in (("motion", ("q", "qdot", "qddot", "det", "residual")), ("torques", ("tau_nl", "tau_l"))):
            for name in names:
                assert _bits_equal(getattr(getattr(got, part), name), getattr(getattr(one, part), name)), name
    loads = [r.m_load for r in singles]
    assert loads[4] == 0 and min(np.delete(loads, [2, 4])) > 0  # the weak design alone carries nothing
    if which == "jumps":  # jumps on the grid for some designs only: the before kernel ran in some lanes
        on_jump = [int(np.asarray(r.capacity.jump).sum()) for r in singles]
        assert min(on_jump) < max(on_jump) and max(on_jump) > 0
    else:  # design 3 leaves the task; the others follow it to the end
        codes = [np.asarray(r.motion.code) for r in singles]
        assert np.any(codes[2] != 0) and all(np.all(codes[i] == 0) for i in (0, 1, 3, 5))


def test_a_batch_is_a_sequence_of_results_made_once(cases):
    import pickle

    from dlcc_sym import Batch, evaluate_many

    c = cases["case1"]
    tasks = [dataclasses.replace(c.task, durations=(d,)) for d in (1.5, 2.0, 3.0, 4.0)]
    many = evaluate_many(c.robot, tasks, c.redundancy, c.options)
    assert isinstance(many, Batch) and len(many) == 4
    assert many[-1] is many[3] and [r is s for r, s in zip(many[1:3], (many[1], many[2]), strict=True)] == [True] * 2
    with pytest.raises(IndexError):
        many[4]
    assert not many.m_load.flags.writeable
    back = pickle.loads(pickle.dumps(many))
    assert back.names == many.names and np.array_equal(back.m_load, many.m_load)
    fields_equal(back[2], many[2])  # made once, then kept (above); a pickle holds the results themselves


def test_evaluate_many_gives_each_designs_guaranteed_load(cases):
    import pickle

    from dlcc_sym import ParameterError, evaluate_many
    from dlcc_sym.io.presets import PAPER_TOLERANCES
    from dlcc_sym.model.uncertainty import Tolerance, Uncertainty
    from dlcc_sym.pipeline.guaranteed import guaranteed

    c = cases["case1"]
    tasks = [dataclasses.replace(c.task, durations=(d,)) for d in (1.5, 2.0, 3.0)]
    motors_only = Uncertainty(stall_torque=Tolerance(0.05))
    for tolerances in (PAPER_TOLERANCES, [PAPER_TOLERANCES, motors_only, PAPER_TOLERANCES]):
        many = evaluate_many(c.robot, tasks, c.redundancy, c.options, uncertainty=tolerances)
        each = tolerances if isinstance(tolerances, list) else [tolerances] * 3
        alone = [guaranteed(evaluate(c.robot, t, c.redundancy, c.options), u) for t, u in zip(tasks, each,
                                                                                             strict=True)]
        assert np.array_equal(many.guaranteed_load, [g.m_load for g in alone])
        assert [g.vertex.moved for g in many.guaranteed] == [g.vertex.moved for g in alone]
        assert np.all(many.guaranteed_load < many.m_load)
    back = pickle.loads(pickle.dumps(many))
    assert np.array_equal(back.guaranteed_load, many.guaranteed_load)
    with pytest.raises(ParameterError, match="uncertainty: give one, or one per design|gives 2 values for 3"):
        evaluate_many(c.robot, tasks, c.redundancy, c.options, uncertainty=[motors_only] * 2)
    with pytest.raises(ParameterError, match="no guaranteed load without tolerances"):
        evaluate_many(c.robot, tasks, c.redundancy, c.options).guaranteed_load  # noqa: B018


def test_evaluate_many_shares_a_single_robot_or_task(cases):
    from dlcc_sym import evaluate_many

    c = cases["case1"]
    tasks = [dataclasses.replace(c.task, durations=(d,)) for d in (1.5, 2.0, 3.0)]
    many = evaluate_many(c.robot, tasks, c.redundancy, c.options)
    assert [r.name for r in many] == ["design1", "design2", "design3"]
    for got, task in zip(many, tasks, strict=True):
        fields_equal(got, evaluate(c.robot, task, c.redundancy, c.options, name=got.name))
    assert many[0].m_load < many[1].m_load < many[2].m_load  # slower is lighter on the motors


def test_evaluate_many_refuses_designs_of_different_structure(cases):
    from dlcc_sym import Options, ParameterError, evaluate_many

    c = cases["case1"]
    cubic, quintic = c.task, dataclasses.replace(c.task, time_law="quintic")
    with pytest.raises(ParameterError, match=r"design 2 cannot be evaluated with design 1: .*time_law"):
        evaluate_many(c.robot, [cubic, quintic], c.redundancy)
    with pytest.raises(ParameterError, match=r"design 2 .*grid has 41 points"):
        evaluate_many(c.robot, [cubic, dataclasses.replace(cubic, grid=41)], c.redundancy)
    with pytest.raises(ParameterError, match=r"design 2 .*options.counted"):
        evaluate_many(c.robot, cubic, c.redundancy, [Options(counted="arm"), Options(counted="arm+wheels")])
    with pytest.raises(ParameterError, match=r"gives 2 values for 3 designs"):
        evaluate_many([c.robot] * 3, [cubic, cubic], c.redundancy)


def _summary_of(result):
    """What `Batch.summary` must give for a Result, from its own capacity."""
    from dlcc_sym.pipeline.batch import Summary

    cap, lim = result.capacity, result.capacity.limiting
    return Summary(cap.m_load, cap.c_max, cap.c_min, lim.joint_name if lim else None, lim.k if lim else None,
                   lim.t if lim else None, lim.side if lim else None, len(cap.unrealizable))


def _bits(summary):
    return tuple(np.float64(v).tobytes() if isinstance(v, float) else v for v in dataclasses.astuple(summary))


@pytest.mark.parametrize("which", ["case1", "jumps", "long"])
def test_evaluate_many_loads_only_equals_single_evaluations(cases, which):
    """outputs="loads": no per-point output written, the capacities reduced in the lane pass (or, for a lone
    remainder design, by the scalar kernels into a block of its own); the loads and summaries equal each design's
    own evaluate() to the bit, as do the full batch's; a Result read is that evaluate() itself. "long": grids past
    DLCC_PAD_MAX_M, where the full batch runs a remainder on the scalar kernels and the loads-only batch pads it
    (7 designs: 4 + 3) or runs it alone (5: 4 + 1)."""
    from dlcc_sym import evaluate_many

    c, robots, tasks, options = _lanes_case(cases, "case1" if which == "long" else which)
    if which == "long":
        tasks = [dataclasses.replace(t, grid=150) for t in tasks]
        robots, tasks, options = [*robots, robots[0]], [*tasks, tasks[3]], [*options, options[1]]
    singles = [evaluate(r, t, c.redundancy, o, name=f"design{i + 1}")
               for i, (r, t, o) in enumerate(zip(robots, tasks, options, strict=True))]
    for designs in ((len(singles), 5) if which == "long" else (len(singles),)):
        loads = evaluate_many(robots[:designs], tasks[:designs], c.redundancy, options[:designs], outputs="loads")
        full = evaluate_many(robots[:designs], tasks[:designs], c.redundancy, options[:designs])
        for i, one in enumerate(singles[:designs]):
            want = _summary_of(one)
            assert _bits(loads.summary(i)) == _bits(want) == _bits(full.summary(i)), i
            assert loads.m_load[i].tobytes() == np.float64(one.m_load).tobytes()
        fields_equal(loads[2], singles[2])  # the design's own evaluate(), made when read
    statuses = {r.capacity.status.split(" ")[0] for r in singles}
    assert {"ok", "unrealizable"} <= statuses and any(_summary_of(r).unrealizable for r in singles)
    with pytest.raises(Exception, match="outputs must be 'all' or 'loads'"):
        evaluate_many(robots, tasks, c.redundancy, options, outputs="some")


def test_loads_only_batch_equals_the_full_batch_on_nonfinite_and_singular_designs(cases):
    """NaN parameters (non-finite points from the start), a start off the task (not followed), singular points
    (det_ratio below a raised singular_tol near the stretched end), in a full group and in a remainder padded only
    without outputs (m = 150): the capacities of the loads-only C call equal, to the bit, those of the full call and
    `dlcc_reduce` of each design's outputs written by it."""
    from dlcc_sym.compiled.runtime import CompiledTrajectory
    from dlcc_sym.limits.limits import NONFINITE, NOT_FOLLOWED, OK, SINGULAR
    from dlcc_sym.pipeline.batch import stack_designs

    c = cases["case1"]
    task = dataclasses.replace(c.task, grid=150)
    tasks = [dataclasses.replace(task, durations=(d,)) for d in (2.0, 1.7, 2.6, 3.1, 2.2, 1.9, 2.4)]
    call = stack_designs(c.robot, tasks, c.redundancy, dataclasses.replace(c.options, singular_tol=0.01))
    if not isinstance(call.fn, CompiledTrajectory):
        pytest.skip("no compiled library")
    call.inputs["p"][1, 0] = np.nan  # in the full group
    call.inputs["p"][5, 3] = np.nan  # in the remainder
    call.inputs["q0"][2, 4] += 1e-3  # off the task from the start
    block, lay, caps = call.run()
    none, _, caps_loads = call.run(outputs=False)
    assert none is None
    codes = block[lay.motion:].view(np.int64).reshape(len(tasks), -1)
    assert NONFINITE in codes[1] and NONFINITE in codes[5] and np.all(codes[2] == NOT_FOLLOWED)
    assert SINGULAR in codes[0] and SINGULAR in codes[6] and OK in codes[6]
    for i in range(len(tasks)):
        assert bytes(caps_loads[i]) == bytes(caps[i]), i
        outs = [block[i * lay.per_design + at:i * lay.per_design + at + rows * lay.m].reshape((rows, lay.m), order="F")
                for at, rows in lay.views.values()]
        want, motion = call.fn.reduce(outs, call.counted, call.options.singular_tol, call.options.residual_tol,
                                      float(call.inputs["trial_load"][i, 0]))
        assert bytes(want) == bytes(caps[i]) and np.array_equal(motion, codes[i]), i


@pytest.mark.parametrize("m", [1, 2, 3])
def test_loads_only_on_the_shortest_grids_and_counted_subsets(cases, m):
    """outputs="loads" where the lane group has no step at all (m = 1: only the last point's scalar kernel, its
    values copied into the tile) or one or two steps, for 1, 2, 3, 5 and 8 designs (lone, padded and full groups,
    two groups), each design's trial load its own, counted "arm" and "arm+wheels": the loads and summaries equal
    each design's own evaluate() to the bit."""
    from dlcc_sym import evaluate_many

    c = cases["case1"]
    rng = np.random.default_rng(m)
    for designs, counted in ((1, "arm"), (2, "arm+wheels"), (3, "arm"), (5, "arm+wheels"), (8, "arm")):
        tasks = [dataclasses.replace(c.task, grid=m, durations=(float(d),)) for d in rng.uniform(1.5, 3.0, designs)]
        options = [dataclasses.replace(c.options, counted=counted, trial_load=float(w))
                   for w in rng.uniform(0.5, 3.0, designs)]
        loads = evaluate_many(c.robot, tasks, c.redundancy, options, outputs="loads")
        for i, (task, opts) in enumerate(zip(tasks, options, strict=True)):
            want = _summary_of(evaluate(c.robot, task, c.redundancy, opts))
            assert _bits(loads.summary(i)) == _bits(want), (designs, i)
            assert loads.m_load[i].tobytes() == np.float64(want.m_load).tobytes()
        assert loads.summary(-1) == loads.summary(designs - 1)


def test_evaluate_many_names_the_first_design_that_differs_among_shared_objects(cases):
    """check_structure compares each distinct object once: a differing task, options or robot shared by several
    designs, with design 1's objects repeated after it, still refuses, naming the first design that differs; equal
    but distinct objects are accepted."""
    from dlcc_sym import ParameterError, evaluate_many

    c = cases["case1"]
    cubic, quintic = c.task, dataclasses.replace(c.task, time_law="quintic")
    other = dataclasses.replace(c.options, singular_tol=1e-3)
    with pytest.raises(ParameterError, match=r"design 3 cannot be evaluated with design 1: .*time_law"):
        evaluate_many(c.robot, [cubic, cubic, quintic, cubic, quintic], c.redundancy)
    with pytest.raises(ParameterError, match=r"design 2 .*singular_tol"):  # options at 2 and 4, grid at 3
        evaluate_many(c.robot, [cubic, cubic, dataclasses.replace(cubic, grid=41), cubic], c.redundancy,
                      [c.options, other, c.options, other])
    heavier = dataclasses.replace(c.robot, links=(*c.robot.links[:1], dataclasses.replace(c.robot.links[1], mass=3.0)))
    longer = dataclasses.replace(c.robot, base=dataclasses.replace(c.robot.base, l0=0.5))
    many = evaluate_many([c.robot, heavier, dataclasses.replace(c.robot), heavier], cubic, c.redundancy,
                         [c.options, dataclasses.replace(c.options)] * 2, outputs="loads")
    assert many.m_load[0] == many.m_load[2] != many.m_load[1] == many.m_load[3]
    evaluate_many([c.robot, longer], cubic, c.redundancy)  # parameters only: the same structure


def test_evaluate_many_names_the_design_whatever_check_fails_first():
    """In design order: a later design's options that cannot resolve (tip-over counted on a robot without a
    support) do not hide an earlier design's other structure, and a design whose robot has no structure with this
    redundancy, or whose options fail, is named (they went unnamed)."""
    from pathlib import Path

    from dlcc_sym import ParameterError, evaluate_many
    from dlcc_sym.io import config

    fp = config.load(Path(__file__).resolve().parents[2] / "examples" / "footprint.toml")
    bare = dataclasses.replace(fp.robot, support=None)
    tipover = dataclasses.replace(fp.options, counted="arm+tipover")
    cubic = dataclasses.replace(fp.task, time_law="cubic" if fp.task.time_law != "cubic" else "quintic")
    with pytest.raises(ParameterError, match=r"design 2 cannot be evaluated with design 1: .*time_law"):
        evaluate_many([fp.robot, fp.robot, bare], [fp.task, cubic, fp.task], fp.redundancy, tipover)
    with pytest.raises(ParameterError, match=r"^design 1: counted: 'tipover' needs the base's support"):
        evaluate_many([bare, fp.robot], fp.task, fp.redundancy, tipover)
    longer = dataclasses.replace(fp.robot, links=(*fp.robot.links, fp.robot.links[-1]),
                                 arm_motors=(*fp.robot.arm_motors, fp.robot.arm_motors[-1]))
    with pytest.raises(ParameterError, match=r"^design 3: redundancy .* needs exactly"):
        evaluate_many([fp.robot, fp.robot, longer], fp.task, fp.redundancy, fp.options)
