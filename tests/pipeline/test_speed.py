"""The fast paths: the start-configuration cache, the compiled capacity reduction, the batch API."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlcc_sym import Link, Redundancy, evaluate, get_model
from dlcc_sym.chain.structure import structure_of
from dlcc_sym.limits.limits import AFTER, AT_END, AT_START, BEFORE, ON_JUMP, REST_AFTER, REST_BEFORE
from dlcc_sym.model.redundancy import BasePosition, JointAngles
from dlcc_sym.pipeline import start_pose as start_pose_module
from dlcc_sym.pipeline.start_pose import clear_start_cache, start_configuration, start_pose


@pytest.fixture
def solves(monkeypatch):
    """Counts the real start-configuration solves behind `start_pose`."""
    calls = []
    real = start_pose_module.start_configuration

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    clear_start_cache()
    monkeypatch.setattr(start_pose_module, "start_configuration", counted)
    yield calls
    clear_start_cache()


def _pose(robot, task, red):
    return start_pose(get_model(structure_of(robot, task, red)), robot.parameter_vector(), task)


def test_start_pose_is_solved_once_and_equals_a_fresh_solve(cases, solves):
    c = cases["case2"]
    first = _pose(c.robot, c.task, c.redundancy)
    again = _pose(c.robot, dataclasses.replace(c.task, durations=(4.0,), grid=77), c.redundancy)
    assert len(solves) == 1  # durations and grid do not move the start
    assert again is first
    fresh = start_configuration(get_model(structure_of(c.robot, c.task, c.redundancy)), c.robot.parameter_vector(),
                                c.task)
    assert np.array_equal(first.q0, fresh)
    assert not first.q0.flags.writeable  # a caller cannot corrupt the cached answer


def test_start_pose_recomputes_when_what_it_depends_on_changes(cases, solves):
    c = cases["case1"]
    base = _pose(c.robot, c.task, c.redundancy)
    longer = dataclasses.replace(c.robot, links=(Link(0.55, *dataclasses.astuple(c.robot.links[0])[1:]),
                                                 *c.robot.links[1:]))
    x0 = c.task.waypoints[0]
    variants = [
        (longer, c.task, c.redundancy),
        (c.robot, dataclasses.replace(c.task, waypoints=((x0[0] + 0.05, *x0[1:]), *c.task.waypoints[1:])),
         c.redundancy),
        (c.robot, dataclasses.replace(c.task, heading0=0.3), c.redundancy),
        (c.robot, dataclasses.replace(c.task, elbow=-c.task.elbow), c.redundancy),
        (c.robot, dataclasses.replace(c.task, q0=tuple(base.q0)), c.redundancy),
    ]
    poses = [_pose(*v) for v in variants]
    assert len(solves) == 1 + len(variants)
    for (robot, task, red), pose in zip(variants, poses, strict=True):
        fresh = start_configuration(get_model(structure_of(robot, task, red)), robot.parameter_vector(), task)
        assert np.array_equal(pose.q0, fresh)
    assert not np.array_equal(poses[0].q0, base.q0) and not np.array_equal(poses[2].q0, base.q0)
    assert np.sign(poses[3].q0[4]) == -np.sign(base.q0[4])


def test_start_pose_recomputes_when_a_free_start_correction_moves_the_start(cases, solves):
    from dlcc_sym.model.correction import PathCorrection

    c = cases["case2"]
    shape = PathCorrection(3, True, True)  # the first coefficient shifts the redundancy variables' start
    rows = np.zeros((2, shape.count))
    tasks = [dataclasses.replace(c.task, correction=shape, coefficients=tuple(map(tuple, rows + [[a], [0.0]] * (
             np.arange(shape.count) == 0)))) for a in (0.0, 0.05)]
    poses = [_pose(c.robot, t, c.redundancy) for t in tasks]
    assert len(solves) == 2
    assert not np.array_equal(poses[0].q0, poses[1].q0)
    for task, pose in zip(tasks, poses, strict=True):
        fresh = start_configuration(get_model(structure_of(c.robot, task, c.redundancy)),
                                    c.robot.parameter_vector(), task)
        assert np.array_equal(pose.q0, fresh)


def test_start_pose_recomputes_for_another_redundancy_structure(solves):
    from conftest import three_link_case

    robot, task, red = three_link_case()  # F and theta3 prescribed
    a = _pose(robot, task, red)
    # the same task vector, read as F and theta2 prescribed
    other = Redundancy(BasePosition(), JointAngles((2,)))
    b = _pose(robot, task, other)
    assert len(solves) == 2
    assert not np.array_equal(a.q0, b.q0)


def test_evaluate_uses_the_cached_start_and_gives_the_same_result(cases, solves):
    c = cases["case1"]
    first = evaluate(c.robot, c.task, c.redundancy, c.options)
    second = evaluate(c.robot, c.task, c.redundancy, c.options)
    assert len(solves) == 1
    assert first.m_load == second.m_load
    assert np.array_equal(first.motion.q, second.motion.q)


# ---------------------------------------------------------------- the compiled reduction against capacity.capacity
def _footprint():
    from pathlib import Path

    from dlcc_sym.io import config

    return config.load(Path(__file__).resolve().parents[2] / "examples" / "footprint.toml")


def _synthetic(fn, m, rng, *, codes, counted):
    """Outputs of the footprint structure's kernel filled with chosen values: every reason code, a singular point,
    a non-finite torque, the path leaving the task, points on a jump with either side deciding."""
    k = fn.kernels
    outs = fn.new_outputs(m)
    o = dict(zip(k.outputs, outs, strict=True))
    for v in outs:
        v[:] = rng.uniform(-1, 1, v.shape)
    nc = k.nc
    o["det_ratio"][:] = rng.uniform(0.01, 1, m)
    o["residual"][:] = 1e-9
    o["code"][:] = codes(rng, (nc, m))
    o["c_lo"][:] = rng.uniform(-2, 0.5, (nc, m))
    o["c_hi"][:] = rng.uniform(0.5, 30, (nc, m))
    o["jump"][:] = 0.0
    o["side"][:] = 0.0  # the kernels' side off the points with a second side
    return o, outs


def _python(o, model, counted, trial_load, t, singular_tol=1e-4, residual_tol=1e-6):
    from dlcc_sym.pipeline.capacity import capacity, point_flags

    a = {key: v.T for key, v in o.items()}
    finite = np.all(np.isfinite(np.hstack([a["q"], a["qdot"], a["qddot"], a["tau_nl"], a["tau_l"]])), axis=1)
    motion = point_flags(a["det_ratio"].ravel(), a["residual"].ravel(), finite, singular_tol=singular_tol,
                         residual_tol=residual_tol)
    cap = capacity(a["c_lo"], a["c_hi"], a["code"].astype(int), motion, counted, trial_load, t, a["tip"],
                   list(model.limits.columns), model.limits.kinds, jump=a["jump"].ravel(), side=a["side"])
    return cap, motion


def _same_answer(fn, o, outs, model, counted, trial_load=1.7, others=()):
    """The C reduction (`dlcc_reduce`) against `capacity.capacity`; and the reduction in lanes (`dlcc_reduce_lanes`,
    what `evaluate_many`'s lane pass runs) on these outputs beside `others` (outputs of the same m) in the other
    lanes, each lane against `dlcc_reduce` of its own outputs."""
    from dlcc_sym.pipeline.capacity import SIDES

    m = outs[0].shape[1]
    t = np.arange(m) * 0.01
    py, motion_py = _python(o, model, counted, trial_load, t)
    c, motion_c = fn.reduce(outs, counted, 1e-4, 1e-6, trial_load)
    assert np.array_equal(motion_c, motion_py)
    assert (c.m_load, c.c_max, c.c_min) == (py.m_load, py.c_max, py.c_min)
    assert c.n_unrealizable == len(py.unrealizable)
    if py.limiting is None:
        assert c.k == -1 or np.isinf(c.c_max)
    else:
        assert (c.k + 1, c.joint + 1, SIDES[c.side]) == (py.limiting.k, py.limiting.joint, py.limiting.side)
    width = fn._lib.dlcc_lane_width()
    if width:
        designs = ([outs, *others] + [outs] * width)[:width]
        loads = [trial_load, 0.9, 2.3, 1.1, 0.7, 1.3, 3.1, 0.4][:width]
        caps, motion = _lanes_reduce(fn, designs, counted, loads)
        for lane, (got, design) in enumerate(zip(caps, designs, strict=True)):
            want, want_motion = fn.reduce(design, counted, 1e-4, 1e-6, loads[lane])
            assert bytes(got) == bytes(want), lane  # every field, to the bit
            assert np.array_equal(motion[lane], want_motion), lane
    return py


def _lanes_reduce(fn, designs, counted, trial_loads, singular_tol=1e-4, residual_tol=1e-6):
    """`dlcc_reduce_lanes` on dlcc_lane_width() designs' outputs at once: their capacities and (width, m) motion
    codes."""
    import ctypes

    from dlcc_sym.compiled.runtime import CapacityStruct, _counted_vector

    f = fn._lib.dlcc_reduce_lanes
    vp = ctypes.c_void_p
    f.argtypes = [ctypes.c_longlong, vp, vp, ctypes.c_double, ctypes.c_double, vp, vp, vp]
    m = designs[0][0].shape[1]
    ptrs = (vp * sum(len(d) for d in designs))(*[o.ctypes.data for d in designs for o in d])
    caps = (CapacityStruct * len(designs))()
    motion = np.empty((len(designs), m), dtype=np.int64)
    loads = np.array(trial_loads, dtype=float)
    mask = _counted_vector(counted, fn.kernels.nc)
    assert f(m, ptrs, mask.ctypes.data, singular_tol, residual_tol, loads.ctypes.data, ctypes.addressof(caps),
             motion.ctypes.data) == 0
    return caps, motion


def test_c_reduction_equals_capacity_on_every_reason_code():
    from dlcc_sym.compiled.runtime import compiled
    from dlcc_sym.pipeline.capacity import NO_FIT, OK, REASONS

    case = _footprint()
    model = get_model(structure_of(case.robot, case.task, case.redundancy))
    fn = compiled(model.structure)
    nc, nj = fn.kernels.nc, case.robot.n + 2
    assert nc > nj  # tip-over edges and traction columns beyond the motors
    rng = np.random.default_rng(12)
    m = 60

    def mixed(rng, shape):  # mostly OK, every reason somewhere
        c = np.where(rng.uniform(size=shape) < 0.7, OK, rng.choice(sorted(REASONS), size=shape))
        return c.astype(float)

    seen_reasons: set[str] = set()
    seen_sides: set[str | None] = set()
    earlier: list = []  # the trials before, in the other lanes
    for trial in range(40):
        counted = rng.uniform(size=nc) < 0.6
        counted[nj + rng.integers(0, nc - nj)] = True  # always a column beyond the motors
        o, outs = _synthetic(fn, m, rng, codes=mixed, counted=counted)
        o["det_ratio"][0, rng.integers(0, m)] = 1e-6  # a singular point
        if trial % 3 == 0:
            o["tau_l"][rng.integers(0, nj), rng.integers(0, m)] = np.nan  # a non-finite point
        if trial % 4 == 0:
            o["residual"][0, rng.integers(m // 2, m)] = 1e-3  # leaves the task: sticky from there
        jumps = rng.choice(np.arange(1, m - 1), 6, replace=False)
        o["jump"][0, jumps] = ON_JUMP
        o["side"][:, jumps] = rng.choice([BEFORE, AFTER], (nc, 6))
        o["jump"][0, [0, -1]] = AT_START, AT_END  # the rests at the ends, deciding some columns
        o["side"][:, 0] = rng.choice([0, REST_BEFORE], nc)
        o["side"][:, -1] = rng.choice([0, REST_AFTER], nc)
        if trial % 2 == 0:  # the first unrealizable point on a jump, decided by either side in turn
            k = jumps[0]
            o["code"][:, :k] = OK
            o["code"][:, k] = NO_FIT
            o["det_ratio"][0, : k + 1] = 0.5
            o["residual"][0, : k + 1] = 1e-9
            o["tau_l"][:, : k + 1] = 0.5
            o["side"][:, k] = BEFORE if trial % 4 == 0 else AFTER
        py = _same_answer(fn, o, outs, model, counted, others=earlier[-7:])
        earlier.append(outs)
        seen_reasons |= {r for _, _, r in py.unrealizable}
        if py.limiting is not None:
            seen_sides.add(py.limiting.side)
    assert seen_reasons == set(REASONS.values()) - {REASONS[OK]}
    assert seen_sides >= {None, "before", "after"}


def test_c_reduction_equals_capacity_in_the_corner_cases():
    from dlcc_sym.compiled.runtime import compiled
    from dlcc_sym.pipeline.capacity import NO_FIT, OK, TIPOVER

    case = _footprint()
    model = get_model(structure_of(case.robot, case.task, case.redundancy))
    fn = compiled(model.structure)
    nc = fn.kernels.nc
    rng = np.random.default_rng(5)
    every = np.ones(nc, bool)
    others = [_synthetic(fn, 20, rng, codes=lambda r, s: np.where(r.uniform(size=s) < 0.8, OK, NO_FIT),
                         counted=every)[1] for _ in range(7)]

    # every counted point unrealizable: m_load 0, the limit at the first point
    o, outs = _synthetic(fn, 20, rng, codes=lambda r, s: np.where(r.uniform(size=s) < 0.5, NO_FIT, TIPOVER),
                         counted=every)
    py = _same_answer(fn, o, outs, model, every, others=others)
    assert py.m_load == 0.0 and len(py.unrealizable) == 20 * nc

    # only uncounted columns bad; no column counted at all
    o, outs = _synthetic(fn, 20, rng, codes=lambda r, s: np.full(s, OK), counted=every)
    py = _same_answer(fn, o, outs, model, np.zeros(nc, bool), others=others)
    assert py.limiting is None and np.isinf(py.m_load)

    # a lower bound above the upper one: unrealizable by c_min > c_max
    o["c_lo"][0, 3] = 1e3
    py = _same_answer(fn, o, outs, model, every, others=others)
    assert py.c_min > py.c_max and py.m_load == 0.0

    # nothing feels the load (every c_hi inf): unbounded, no limiting point
    o["c_lo"][:] = -1.0
    o["c_hi"][:] = np.inf
    py = _same_answer(fn, o, outs, model, every, others=others)
    assert np.isinf(py.m_load) and py.limiting is None


def _fields_equal(x, y, path="result"):
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        assert type(x) is type(y), path
        for f in dataclasses.fields(x):
            _fields_equal(getattr(x, f.name), getattr(y, f.name), f"{path}.{f.name}")
    elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), path
    elif isinstance(x, tuple | list) and x and dataclasses.is_dataclass(x[0]):
        assert len(x) == len(y), path
        for i, (u, v) in enumerate(zip(x, y, strict=True)):
            _fields_equal(u, v, f"{path}[{i}]")
    elif isinstance(x, float) and np.isnan(x):
        assert np.isnan(y), path
    else:
        assert x == y, path


@pytest.mark.parametrize("which", ["case1", "footprint", "multi_waypoint"])
def test_compiled_result_equals_the_python_assembly(cases, which, monkeypatch):
    """The compiled path (C reduction, lazy tables) gives the Result the VM path assembles in Python, field by
    field and bit for bit: with a support (columns beyond the motors) and with acceleration jumps on the grid."""
    from pathlib import Path

    from dlcc_sym.io import config

    if which in cases:
        c = cases[which]
    else:
        c = config.load(Path(__file__).resolve().parents[2] / "examples" / f"{which}.toml")
    if which == "multi_waypoint":  # t_k = k * 0.05 s: grid points on the interior waypoints 1.5 s and 3 s
        c = dataclasses.replace(c, task=dataclasses.replace(c.task, grid=80))
    fast = evaluate(c.robot, c.task, c.redundancy, c.options, name=c.name)
    monkeypatch.setenv("DLCC_BACKEND", "vm")
    slow = evaluate(c.robot, c.task, c.redundancy, c.options, name=c.name)
    _fields_equal(fast, slow)
    if which == "multi_waypoint":
        assert slow.capacity.jump.any()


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
        _fields_equal(got, one)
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
        _fields_equal(got, one)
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
    _fields_equal(back[2], many[2])  # made once, then kept (above); a pickle holds the results themselves


def test_evaluate_many_shares_a_single_robot_or_task(cases):
    from dlcc_sym import evaluate_many

    c = cases["case1"]
    tasks = [dataclasses.replace(c.task, durations=(d,)) for d in (1.5, 2.0, 3.0)]
    many = evaluate_many(c.robot, tasks, c.redundancy, c.options)
    assert [r.name for r in many] == ["design1", "design2", "design3"]
    for got, task in zip(many, tasks, strict=True):
        _fields_equal(got, evaluate(c.robot, task, c.redundancy, c.options, name=got.name))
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


# ---------------------------------------------------------------- evaluate()'s prepared arguments
def test_prepared_arguments_follow_their_objects(cases, solves):
    """`evaluate` remembers its checked inputs per argument objects: a fresh task of each duration (the previous
    one garbage, its id free for reuse) must give its own result, and forgetting the start configurations must
    solve the start again."""
    c = cases["case1"]
    loads = [evaluate(c.robot, dataclasses.replace(c.task, durations=(d,)), c.redundancy, c.options).m_load
             for d in (1.5, 2.0, 3.0, 2.0)]
    assert loads[0] < loads[1] < loads[2] and loads[3] == loads[1]  # slower is lighter on the motors
    assert len(solves) == 1  # durations do not move the start
    evaluate(c.robot, c.task, c.redundancy, c.options)
    clear_start_cache()
    evaluate(c.robot, c.task, c.redundancy, c.options)
    assert len(solves) == 2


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
        _fields_equal(loads[2], singles[2])  # the design's own evaluate(), made when read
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
