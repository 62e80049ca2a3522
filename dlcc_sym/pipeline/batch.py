"""`evaluate_many`: many parameter sets of one model structure in one compiled call, and its `Batch` of results.

The designs' inputs are stacked row by row straight from the arguments (each distinct robot, task and start pose
read once), the compiled library evaluates and reduces every design in one C call (`dlcc_many`), and each design's
`Result` is made only when it is first read: a study that reads the loads (`Batch.m_load`) pays for no `Result`,
and with ``outputs="loads"`` the C call writes no per-point output at all (`Batch.summary` gives where each load
is decided; a `Result` read is then that design's own `evaluate()`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import overload

import numpy as np

from ..chain.model import Model, Structure
from ..chain.structure import (
    RobotArrays,
    get_model,
    range_bounds,
    robot_arrays,
    robot_structure,
    structure_of,
    task_structure,
)
from ..compiled.backend import trajectory_function
from ..compiled.runtime import CompiledTrajectory, OutputViews
from ..errors import DlccError, ParameterError, TaskError
from ..limits.limits import REST_AFTER
from ..limits.registry import path_limits_for
from ..model.joint_trajectory import JointTrajectory
from ..model.redundancy import Redundancy
from ..model.robot import Robot
from ..model.task import Task, grid_times
from ..model.uncertainty import Uncertainty
from .capacity import SIDES
from .evaluate import Options, Result, assemble_reduced, check_task, counted_columns, evaluate, singular_start
from .guaranteed import Guaranteed, guaranteed
from .joint_motion import evaluate_motion, evaluate_motions
from .start_pose import StartPose, start_pose

OUTPUTS = ("all", "loads")
"""`evaluate_many`'s outputs= choices."""


@dataclass(frozen=True)
class Summary:
    """One design's capacity as the compiled reduction gives it, without any per-point output (`Batch.summary`):
    the fields of its `Result.capacity` of the same meaning, equal to them.

    m_load : kg. c_max, c_min : the load coefficients (`Capacity.c_max`, `.c_min`).
    limit : the limiting column's name (`Limiting.joint_name`), k its 1-based grid point, t (s) its time, side
        which side of the point decided (`Limiting.side`); all None where `Capacity.limiting` is None.
    unrealizable : the number of counted (point, column) pairs that are unrealizable (`len(Capacity.unrealizable)`).
    """

    m_load: float
    c_max: float
    c_min: float
    limit: str | None
    k: int | None
    t: float | None
    side: str | None
    unrealizable: int


class Batch(Sequence[Result]):
    """The results of `evaluate_many`, one per design, in the order given: a sequence of `Result` (index, slice,
    iterate, `len`), each made when first read and then kept.

    Attributes
    ----------
    names : tuple of str
        The designs' names.
    m_load : ndarray
        (designs,) kg, their loads, read without making any `Result` (read-only).
    guaranteed : tuple of Guaranteed, or None
        Each design's guaranteed load over its tolerances (`evaluate_many(uncertainty=...)`), else None.
    """

    def __init__(self, names: Sequence[str], m_load: np.ndarray, make: Callable[[int], Result] | None = None,
                 results: Sequence[Result] | None = None,
                 summaries: Callable[[int], Summary] | None = None) -> None:
        self.names = tuple(names)
        self.m_load = np.array(m_load, dtype=float)
        self.m_load.setflags(write=False)
        self._make = make
        self._results: list[Result | None] = list(results) if results is not None else [None] * len(self.names)
        self._summaries = summaries
        self.guaranteed: tuple[Guaranteed, ...] | None = None

    @property
    def guaranteed_load(self) -> np.ndarray:
        """(designs,) kg, each design's guaranteed load (`Guaranteed.m_load`); a `ParameterError` without
        tolerances."""
        if self.guaranteed is None:
            raise ParameterError("evaluate_many: no guaranteed load without tolerances (give uncertainty=...)")
        return np.array([g.m_load for g in self.guaranteed], dtype=float)

    @classmethod
    def of(cls, results: Sequence[Result]) -> Batch:
        """A batch of results already made."""
        return cls([r.name for r in results], np.array([r.m_load for r in results], dtype=float), results=results)

    def summary(self, i: int) -> Summary:
        """Design i's `Summary`: from the compiled capacities, without making its `Result` (from the `Result` where
        the batch holds results already made)."""
        j = range(len(self))[i]
        if self._summaries is not None:
            return self._summaries(j)
        cap = self[j].capacity
        lim = cap.limiting
        return Summary(cap.m_load, cap.c_max, cap.c_min, lim.joint_name if lim else None, lim.k if lim else None,
                       lim.t if lim else None, lim.side if lim else None, len(cap.unrealizable))

    def __len__(self) -> int:
        return len(self.names)

    @overload
    def __getitem__(self, i: int) -> Result: ...

    @overload
    def __getitem__(self, i: slice) -> list[Result]: ...

    def __getitem__(self, i: int | slice) -> Result | list[Result]:
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        j = range(len(self))[i]  # an IndexError past either end, negative indices from the end
        got = self._results[j]
        if got is None:
            assert self._make is not None
            got = self._results[j] = self._make(j)
        return got

    def __iter__(self) -> Iterator[Result]:
        return (self[j] for j in range(len(self)))

    def __reduce__(self) -> tuple:
        return (_restored, (list(self), self.guaranteed))

    def __repr__(self) -> str:
        return f"Batch({len(self)} designs, m_load {self.m_load.min():.6g}..{self.m_load.max():.6g} kg)"


def _restored(results: list[Result], guaranteed: tuple[Guaranteed, ...] | None) -> Batch:
    batch = Batch.of(results)
    batch.guaranteed = guaranteed
    return batch


def _per_design(name: str, value: object, kind: type, designs: int | None) -> list:
    items = [value] if isinstance(value, kind) else list(value)  # type: ignore[call-overload]
    if not items or not all(isinstance(v, kind) for v in items):
        raise ParameterError(f"evaluate_many: {name} must be a {kind.__name__} or a non-empty list of them")
    if designs is not None and len(items) not in (1, designs):
        raise ParameterError(f"evaluate_many: {name} gives {len(items)} values for {designs} designs (give one, "
                             f"or one per design)")
    return items


def evaluate_one(robot: Robot, task: Task | JointTrajectory, redundancy: Redundancy | None, options: Options,
                 name: str = "case") -> Result:
    """`evaluate`, or `joint_motion.evaluate_motion` where the task is a joint trajectory."""
    if isinstance(task, JointTrajectory):
        return evaluate_motion(robot, task, options, name=name)
    assert redundancy is not None
    return evaluate(robot, task, redundancy, options, name=name)


def evaluate_many(robots: Robot | Sequence[Robot], tasks: Task | Sequence[Task], redundancy: Redundancy,
                  options: Options | Sequence[Options] | None = None, *,
                  names: Sequence[str] | None = None, outputs: str = "all",
                  uncertainty: Uncertainty | Sequence[Uncertainty] | None = None) -> Batch:
    """`evaluate` for many parameter sets of one model structure in one compiled call (the C library's
    `dlcc_many`, four designs at a time in SIMD lanes).

    The designs may differ in every number (link lengths and masses, motors, support polygon, waypoints,
    durations, correction coefficients, trial load) but not in structure: the same number of links, segments, time
    law, correction and support layout, the same grid size, counted columns and tolerances.

    Parameters
    ----------
    robots : Robot or sequence of Robot
        One robot shared by every design, or one per design.
    tasks : Task or sequence of Task
        Likewise; or joint trajectories (`JointTrajectory`, one or one per design; redundancy None): the capacity
        along each given motion (`joint_motion.evaluate_motions`).
    redundancy : Redundancy
        Shared by every design.
    options : Options, sequence of Options, or None
        Likewise; None: the default `Options()`.
    names : sequence of str or None
        The designs' names (default "design1", …).
    outputs : str
        "all" (the default): the C call writes every design's per-point outputs, and each Result is made from views
        of them when first read. "loads": the C call computes the capacities alone and writes no per-point output
        (less than half the time on long grids, where the outputs' memory traffic dominates); `Batch.m_load` and
        `Batch.summary` come from it, and a Result, when first read, is that design's own `evaluate()` call (its
        full cost, once). Choose "loads" when most designs are read by their loads only (a sweep, a search), "all"
        when most Results are read. A design with a continuous torque (a whole-path limit, reduced from its
        torques: `pipeline.path_limits`) makes every design's Result at once, whichever is chosen.
    uncertainty : Uncertainty, sequence of Uncertainty, or None
        Tolerances (one for every design, or one per design): each design's guaranteed load too
        (`Batch.guaranteed`, `Batch.guaranteed_load`), `guaranteed.guaranteed` of its Result, one design after
        the other (the nominal loads stay one compiled call).

    Returns
    -------
    Batch
        One Result per design, each equal to the bit to `evaluate` of that design, and the loads (kg) and
        summaries equal to those Results' own.

    Raises
    ------
    ParameterError
        A design whose structure differs from the first's, named by its number (1-based).
    """
    if outputs not in OUTPUTS:
        raise ParameterError(f"evaluate_many: outputs must be 'all' or 'loads', got {outputs!r}")
    if uncertainty is not None:
        batch = evaluate_many(robots, tasks, redundancy, options, names=names, outputs=outputs)
        tolerances = _per_design("uncertainty", uncertainty, Uncertainty, len(batch))
        batch.guaranteed = tuple(guaranteed(r, tolerances[0 if len(tolerances) == 1 else i])
                                 for i, r in enumerate(batch))
        return batch
    if isinstance(tasks, JointTrajectory) or (isinstance(tasks, Sequence) and tasks
                                              and isinstance(tasks[0], JointTrajectory)):
        return Batch.of(evaluate_motions(robots, tasks, options, names=names))  # type: ignore[arg-type]
    call = stack_designs(robots, tasks, redundancy, options, names=names)
    d, model = call.designs, call.model

    def single(i: int) -> Result:
        return evaluate(d.robot(i), d.task(i), redundancy, d.option(i), name=call.names[i], model=model)

    if not isinstance(call.fn, CompiledTrajectory):  # the VM or the model path: the loop of single evaluations
        return Batch.of([single(i) for i in range(d.designs)])
    # a whole-path limit (the continuous torque) reduces each design's torques: every output, every Result made
    path_limits = any(path_limits_for(r) for r in d.robots)
    block, lay, caps = call.run(outputs=outputs == "all" or path_limits)
    summaries = _summaries(caps, call)
    if block is None:  # loads only: a Result is the design's own evaluate(), made when first read
        return Batch(call.names, np.ctypeslib.as_array(caps)["m_load"], single, summaries=summaries)
    motion = block[lay.motion:].view(np.int64).reshape(d.designs, -1)
    times, motors, counted = call.times, call.motors, call.counted

    def make(i: int) -> Result:
        return assemble_reduced(call.names[i], d.robot(i), d.task(i), redundancy, d.resolved(i), model, times[i],
                                motors[i], counted, OutputViews(block, i * lay.per_design, lay), caps[i], motion[i])

    if path_limits:
        return Batch.of([make(i) for i in range(d.designs)])
    return Batch(call.names, np.ctypeslib.as_array(caps)["m_load"], make, summaries=summaries)


def _summaries(caps: object, call: Stacked) -> Callable[[int], Summary]:
    """Design i's `Summary` from the C capacities (as `capacity.reduced_capacity` reads them for its `Capacity`)."""
    columns = call.model.limits.columns
    assert call.times is not None

    def summary(i: int) -> Summary:
        cap = caps[i]  # type: ignore[index]
        k, j = int(cap.k), int(cap.joint)
        limiting = j >= 0 and not math.isinf(cap.c_max)
        side = SIDES[int(cap.side)] if limiting else None
        t = float(call.times[i, k]) if limiting else None
        if side == SIDES[REST_AFTER]:  # the end pose at T, as `Limiting.t` (the grid may stop short of T)
            t = call.designs.task(i).duration
        return Summary(float(cap.m_load), float(cap.c_max), float(cap.c_min), columns[j] if limiting else None,
                       k + 1 if limiting else None, t, side, int(cap.n_unrealizable))

    return summary


@dataclass
class Stacked:
    """`evaluate_many`'s checked arguments before the compiled call: the designs, their model and trajectory
    function (compiled, or the VM's when it cannot be), and — for a compiled function — the inputs stacked one row
    per design (`CompiledTrajectory.evaluate_stacked`), the (D, m) grid times, the motor vectors per design and the
    counted columns. `run()` is the compiled call alone (what `dlcc bench` times as the batch's kernel)."""

    designs: _Designs
    names: list[str]
    model: Model
    fn: object
    inputs: dict[str, np.ndarray] = field(default_factory=dict)
    times: np.ndarray | None = None
    motors: list = field(default_factory=list)
    counted: np.ndarray | None = None
    options: Options | None = None

    def run(self, outputs: bool = True) -> tuple[np.ndarray | None, object, object]:
        """`CompiledTrajectory.evaluate_stacked` on the stacked inputs: the output block (None without `outputs`),
        its layout, the capacities."""
        assert isinstance(self.fn, CompiledTrajectory) and self.options is not None
        return self.fn.evaluate_stacked(self.inputs, self.counted, self.options.singular_tol,
                                        self.options.residual_tol, outputs)


def stack_designs(robots: Robot | Sequence[Robot], tasks: Task | Sequence[Task], redundancy: Redundancy,
                  options: Options | Sequence[Options] | None = None, *,
                  names: Sequence[str] | None = None) -> Stacked:
    """The arguments of `evaluate_many` checked (the same errors, naming the design) and, for the compiled path,
    stacked for its one call."""
    robot_list = _per_design("robots", robots, Robot, None)
    task_list = _per_design("tasks", tasks, Task, None)
    option_list = _per_design("options", Options() if options is None else options, Options, None)
    designs = max(len(robot_list), len(task_list), len(option_list))
    robot_list, task_list, option_list = (_per_design(n, v, k, designs) for n, v, k in (
        ("robots", robot_list, Robot), ("tasks", task_list, Task), ("options", option_list, Options)))
    if names is not None and len(names) != designs:
        raise ParameterError(f"evaluate_many: names gives {len(names)} names for {designs} designs")
    label = list(names) if names is not None else [f"design{i + 1}" for i in range(designs)]
    designs_of = _Designs(robot_list, task_list, option_list, designs)
    try:
        structure = structure_of(robot_list[0], task_list[0], redundancy)
        model = get_model(structure)
    except DlccError as exc:
        raise type(exc)(f"design 1: {exc}") from None
    designs_of.check_structure(structure, redundancy)
    fn = trajectory_function(model, task_list[0].grid)
    if not isinstance(fn, CompiledTrajectory):
        return Stacked(designs_of, label, model, fn)
    stacked, times, motors = designs_of.stack(model, fn)
    times.setflags(write=False)
    first = designs_of.resolved(0)
    counted = counted_columns(first, model.limits)
    return Stacked(designs_of, label, model, fn, stacked, times, motors, counted, first)


class _Designs:
    """The designs' arguments (each list one long, shared, or one per design) and what is derived from them, once
    per distinct object: a robot's arrays, a task's inputs, a start pose, resolved options."""

    def __init__(self, robots: list[Robot], tasks: list[Task], options: list[Options], designs: int) -> None:
        self.robots, self.tasks, self.options, self.designs = robots, tasks, options, designs
        self._resolved: dict[tuple[int, int], Options] = {}
        self._all: list[Options] | None = None

    def robot(self, i: int) -> Robot:
        return self.robots[i if len(self.robots) > 1 else 0]

    def task(self, i: int) -> Task:
        return self.tasks[i if len(self.tasks) > 1 else 0]

    def option(self, i: int) -> Options:
        return self.options[i if len(self.options) > 1 else 0]

    def per_design(self) -> tuple[list[Robot], list[Task]]:
        """The robot and the task of every design (a shared one repeated)."""
        d = self.designs
        return (self.robots if len(self.robots) > 1 else self.robots * d,
                self.tasks if len(self.tasks) > 1 else self.tasks * d)

    def resolved(self, i: int) -> Options:
        """Design i's options, `Options.resolved` once per distinct (options, support)."""
        opts, robot = self.option(i), self.robot(i)
        key = (id(opts), id(robot.support))
        hit = self._resolved.get(key)
        if hit is None:
            try:
                hit = self._resolved[key] = opts.resolved(robot)
            except DlccError as exc:  # e.g. a counted limit this design's robot lacks
                raise type(exc)(f"design {i + 1}: {exc}") from None
        return hit

    def all_resolved(self) -> list[Options]:
        """`resolved` of every design (one object per distinct (options, support))."""
        if self._all is None:
            shared = len(self.options) == 1 and len(self.robots) == 1
            self._all = [self.resolved(0)] * self.designs if shared else [self.resolved(i)
                                                                          for i in range(self.designs)]
        return self._all

    def check_structure(self, structure: Structure, redundancy: Redundancy) -> None:
        """A ParameterError naming the first design that cannot share design 1's compiled call: each distinct robot,
        task and resolved options compared with design 1's once."""
        robot0, task0, first = self.robots[0], self.tasks[0], self.resolved(0)
        want_robot, want_task = robot_structure(robot0), (*task_structure(task0), task0.grid)
        tolerances = _shared_options(first)
        robot_ok: dict[int, bool] = {}
        for robot in self.robots:
            if id(robot) not in robot_ok:
                robot_ok[id(robot)] = robot is robot0 or robot_structure(robot) == want_robot
        task_ok: dict[int, bool] = {}
        for task in self.tasks:  # with the grid size, which the compiled call shares too
            if id(task) not in task_ok:
                task_ok[id(task)] = task is task0 or (*task_structure(task), task.grid) == want_task
        if all(robot_ok.values()) and all(task_ok.values()):
            self.all_resolved()  # every design's options (one that fails is named), into self._resolved
            opts_ok = {id(o): _shared_options(o) == tolerances for o in self._resolved.values()}
            if all(opts_ok.values()):
                return
        robots, tasks = self.per_design()
        for i in range(1, self.designs):  # in design order: the first design that cannot join is the one named
            robot, task = robots[i], tasks[i]
            if not (robot_ok[id(robot)] and task_ok[id(task)]):
                _refuse(i, structure, redundancy, robot, task, task0, None, first)
            opts = self.resolved(i)
            if _shared_options(opts) != tolerances:
                _refuse(i, structure, redundancy, robot, task, task0, opts, first)

    def stack(self, model: Model, fn: CompiledTrajectory) -> tuple[dict[str, np.ndarray], np.ndarray, list]:
        """The compiled call's inputs, one row per design (`CompiledTrajectory.evaluate_stacked`), the (D, m) grid
        times and per design its motor vectors; the errors of `evaluate` (a bad task, a singular or unreachable
        start) naming the design. Each input is built for all designs at once from the arguments, with the same
        arithmetic as `trajectory_inputs` on one design (so the same bits)."""
        d, robots, tasks = self.designs, self.robots, self.tasks
        arrays: dict[int, RobotArrays] = {}
        for robot in robots:
            if id(robot) not in arrays:
                arrays[id(robot)] = robot_arrays(robot, model)
        checked: set[int] = set()
        starts: dict[tuple, StartPose] = {}
        q0 = np.empty((d, model.nq))
        resolved = self.all_resolved()
        robot_of, task_of = self.per_design()
        for i in range(d):
            robot, task, opts = robot_of[i], task_of[i], resolved[i]
            try:
                if id(task) not in checked:
                    check_task(model, task)
                    checked.add(id(task))
                key = (id(robot), task.waypoints[0], task.heading0, task.elbow, task.q0, task.correction,
                       task.coefficients if task.correction is not None and task.correction.free_start else None)
                start = starts.get(key)
                if start is None:
                    start = starts[key] = start_pose(model, arrays[id(robot)][0], task,
                                                      ranges=range_bounds(model, robot))
                if not start.det_ratio >= opts.singular_tol:
                    raise TaskError(singular_start(start.det_ratio, opts.singular_tol))
            except DlccError as exc:
                raise type(exc)(f"design {i + 1}: {exc}") from None
            q0[i] = start.q0
        per_robot = [arrays[id(r)] for r in robots]
        stacked = {"q0": q0, "trial_load": _rows([[o.trial_load] for o in resolved], d)}
        stacked["p"] = _rows([a[0] for a in per_robot], d)
        for name in model.limit_names:
            stacked[name] = _rows([a[1][name] for a in per_robot], d)
        stacked.update(_task_inputs(tasks, d))
        motors = [(a[1]["stall"], a[1]["no_load"]) for a in per_robot]
        return stacked, stacked["t"], motors if len(motors) > 1 else motors * d


def _rows(values: list, designs: int) -> np.ndarray:
    """A (designs, size) C-contiguous float64 array: one row per value, or one value repeated on every row."""
    a = np.array(values, dtype=float).reshape(len(values), -1)
    return a if len(values) == designs else np.ascontiguousarray(np.broadcast_to(a, (designs, a.shape[1])))


def _task_inputs(tasks: list[Task], designs: int) -> dict[str, np.ndarray]:
    """The task inputs (t, waypoints, durations, coefficients, law) of every design, as `trajectory_inputs` makes them
    for one (the waypoint and coefficient matrices in column-major order), computed for all designs at once."""
    first = tasks[0]
    times = grid_times(np.array([t.duration for t in tasks]), first.grid, np.array([t.include_end for t in tasks]))
    out = {"t": times,
           # (nx, segments+1) in column-major order: the waypoints one after the other
           "waypoints": _distinct_rows([t.waypoints for t in tasks]),
           "durations": np.array([t.durations for t in tasks], dtype=float)}
    if first.correction is not None:  # (r, K) in column-major order
        out["coefficients"] = np.array([t.coefficients for t in tasks], dtype=float).transpose(0, 2, 1).reshape(
            len(tasks), -1)
    if first.law is not None:
        out["law"] = np.array([t.law for t in tasks], dtype=float)
    return {k: np.ascontiguousarray(v) if len(tasks) == designs else
            np.ascontiguousarray(np.broadcast_to(v, (designs, v.shape[1]))) for k, v in out.items()}


SHARED_OPTIONS = ("counted", "singular_tol", "residual_tol")
"""The resolved options every design of one compiled call shares (`_refuse` names the one that differs)."""


def _shared_options(opts: Options) -> tuple:
    return tuple(getattr(opts, k) for k in SHARED_OPTIONS)


def _distinct_rows(values: list) -> np.ndarray:
    """`np.array(values, dtype=float).reshape(len(values), -1)`, each distinct object (e.g. the waypoints that the
    tasks of a duration sweep share) converted once: the same numbers, ~1 us per design less."""
    index: dict[int, int] = {}
    rows: list = []
    at = []
    for v in values:
        j = index.get(id(v))
        if j is None:
            j = index[id(v)] = len(rows)
            rows.append(v)
        at.append(j)
    a = np.array(rows, dtype=float).reshape(len(rows), -1)
    return a if len(rows) == len(values) else a[at]


def _refuse(i: int, structure: Structure, redundancy: Redundancy, robot: Robot, task: Task, task0: Task,
            opts: Options | None, opts0: Options) -> None:
    """The ParameterError saying why design i (0-based) cannot share design 1's compiled call (`opts` None: its
    robot or task differs in structure or grid)."""
    try:
        other = structure_of(robot, task, redundancy)
    except DlccError as exc:  # the design has no structure of its own with this redundancy
        raise type(exc)(f"design {i + 1}: {exc}") from None
    why = ""
    if other != structure:
        fields = [f.name for f in dataclasses.fields(Structure) if getattr(other, f.name) != getattr(structure, f.name)]
        why = f"its model structure differs ({', '.join(fields)})"
    elif task.grid != task0.grid:
        why = f"its grid has {task.grid} points, design 1's {task0.grid}"
    elif opts is not None:
        for key in SHARED_OPTIONS:
            if getattr(opts, key) != getattr(opts0, key):
                why = f"its options.{key} is {getattr(opts, key)!r}, design 1's {getattr(opts0, key)!r}"
                break
    raise ParameterError(f"evaluate_many: design {i + 1} cannot be evaluated with design 1: {why or 'internal'}; "
                         "evaluate designs of different structure in separate calls")
