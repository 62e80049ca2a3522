"""The task: straight segments between task vectors X = (x_e, y_e, X_z), a time law, a grid; and the start
configuration that puts the robot on the task.

Joint positions along the path are found by integrating qdot = J_a⁻¹ [Xdot; 0] (eq 8) from the start configuration
with fixed-step RK4 (`Model.step`), which keeps the whole evaluation one code-generatable CasADi Function. The
integration error is checked in the tests against Case 1's closed form and a CVODES reference (< 1e-9 rad).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ..chain.model import Model
from ..errors import ParameterError, TaskError
from ..model.correction import PathCorrection
from ..model.timelaw import check_time_law

MIN_DURATION, MAX_DURATION = 1e-6, 1e6
"""s: a segment shorter than a microsecond overflows the accelerations (1/T²) into inf and NaN."""


@dataclass(frozen=True)
class Task:
    """An end-effector path with its redundancy variables.

    Attributes
    ----------
    waypoints : task vectors (x_e [m], y_e [m], X_z... [m or rad]) at the segment ends; at least two.
    durations : s, one per segment.
    time_law : "linear", "cubic", "quintic" or "trapezoid", applied on every segment.
    grid : number of grid points m; t_k = (k−1)·T/m, k = 1..m (the paper's A-7 grid, excluding t = T), or
        k·T/(m−1) with include_end.
    heading0 : rad, base heading theta0 at the start (the start configuration is otherwise solved for).
    elbow : +1 or −1, the sign of theta2 in the start configuration (the elbow branch); an error if the start task
        vector has no configuration on that branch.
    q0 : the start configuration, if given instead of solved for; it must satisfy the task at t = 0.
    include_end : put the last grid point at t = T.
    correction : an optional smooth offset of the redundancy variables (see `correction.PathCorrection`).
    coefficients : its (r x K) coefficients, one row per redundancy variable.
    """

    waypoints: tuple[tuple[float, ...], ...]
    durations: tuple[float, ...]
    time_law: str = "cubic"
    grid: int = 40
    heading0: float = 0.0
    elbow: int = 1
    q0: tuple[float, ...] | None = None
    include_end: bool = False
    correction: PathCorrection | None = None
    coefficients: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self) -> None:
        wp = tuple(tuple(float(v) for v in row) for row in self.waypoints)
        object.__setattr__(self, "waypoints", wp)
        object.__setattr__(self, "durations", tuple(float(d) for d in self.durations))
        if len(wp) < 2:
            raise ParameterError("waypoints: give at least two task vectors (start and end)")
        if len({len(r) for r in wp}) != 1:
            raise ParameterError("waypoints: every task vector must have the same length")
        if not all(math.isfinite(v) for r in wp for v in r):
            raise ParameterError("waypoints: values must be finite")
        if len(self.durations) != len(wp) - 1:
            raise ParameterError(f"durations: give one per segment ({len(wp) - 1}), got {len(self.durations)}")
        for i, d in enumerate(self.durations):
            if not (math.isfinite(d) and MIN_DURATION <= d <= MAX_DURATION):
                raise ParameterError(f"durations[{i}] must be a time between {MIN_DURATION:g} and {MAX_DURATION:g} s,"
                                     f" got {d}")
        check_time_law(self.time_law)
        if isinstance(self.grid, bool) or not isinstance(self.grid, int) or self.grid < 1:
            raise ParameterError(f"grid must be a whole number of points >= 1, got {self.grid!r}")
        if self.include_end and self.grid < 2:
            raise ParameterError("grid must have at least 2 points with include_end")
        if self.elbow not in (1, -1):
            raise ParameterError(f"elbow must be +1 or -1, got {self.elbow!r}")
        if not math.isfinite(self.heading0):
            raise ParameterError("heading0 must be finite")
        if self.correction is not None:
            r, k = len(wp[0]) - 2, self.correction.count
            c = np.asarray(self.coefficients if self.coefficients is not None else np.zeros((r, k)), dtype=float)
            if c.shape != (r, k) or not np.all(np.isfinite(c)):
                raise ParameterError(f"coefficients: give {r} rows of {k} finite values (one row per redundancy"
                                     f" variable), got shape {c.shape}")
            object.__setattr__(self, "coefficients", tuple(tuple(row) for row in c.tolist()))
        elif self.coefficients is not None:
            raise ParameterError("coefficients given without a correction")

    @property
    def duration(self) -> float:
        """T, the durations added left to right as the model adds them (`Model.reference_expr`): the grid's last
        instant must be the last segment's end to the bit (Python 3.12's `sum` rounds differently)."""
        return path_duration(self.durations)

    @property
    def segments(self) -> int:
        return len(self.durations)

    def times(self) -> np.ndarray:
        m, total = self.grid, self.duration
        if self.include_end:
            return np.linspace(0.0, total, m)
        return np.arange(m) * (total / m)

    def waypoint_matrix(self) -> np.ndarray:
        """(nx, segments+1), one column per waypoint: the model's `waypoints` input."""
        return np.asarray(self.waypoints, dtype=float).T

    def start_vector(self) -> np.ndarray:
        """The task vector at t = 0: the first waypoint, with a free-start correction's start offset added to the
        redundancy variables (`PathCorrection.start_value`)."""
        x0 = np.asarray(self.waypoints[0], dtype=float)
        if self.correction is not None and self.correction.free_start:
            x0 = x0.copy()
            x0[2:] += self.correction.start_value(np.asarray(self.coefficients))
        return x0


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def path_duration(durations: Sequence[float]) -> float:
    """The sum of the segment durations, added left to right from the first (the model's arithmetic)."""
    total = 0.0
    for d in durations:
        total = total + float(d)
    return total


def kinematics_at(model: Model, q: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
    """`Model.kinematics` at (q, p), its outputs by name (task, tip, mount, centre, joints, ja, det, det_ratio)."""
    kin = model.kinematics
    return dict(zip(kin.name_out(), (np.asarray(v) for v in kin(q, p)), strict=True))


def seed_configuration(model: Model, p: np.ndarray, x: np.ndarray, heading: float, spread: float,
                       shoulder: float = 0.0) -> np.ndarray:
    """A trial configuration with the tip on task vector x: base heading `heading`, the distal joints bent by
    `spread`, the shoulder at `shoulder` − spread/2, F placed so that the tip is on x."""
    q = np.zeros(model.nq)
    q[2] = heading
    q[4:] = spread
    q[3] = shoulder - spread / 2
    q[0:2] = x[0:2] - kinematics_at(model, q, p)["tip"].ravel()  # with F at the origin, put the tip on target
    return q


def gauss_newton(model: Model, p: np.ndarray, x: np.ndarray, q: np.ndarray, free: Sequence[int], *,
                 iterations: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The start-pose solver: damped Gauss–Newton on h(q) = x over the joints `free`, from q (updated in place).

    Yields (h(q) − x, the task rows of J_a over the free joints) at the current q, then, when resumed, takes one
    minimum-norm least-squares step, scaled to move no joint by more than 0.5; stop by leaving the loop. Used by
    `start_configuration` (theta0 fixed) and `config.closest_miss` (every joint free).
    """
    free = list(free)
    for _ in range(iterations):
        out = kinematics_at(model, q, p)
        res = out["task"].ravel() - x
        jac = out["ja"][: model.nx][:, free]
        yield res, jac
        step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
        scale = min(1.0, 0.5 / max(np.max(np.abs(step)), 1e-300))
        q[free] += scale * step


@dataclass(frozen=True)
class StartPose:
    """A solved start configuration q0 and |det J_a| / (product of its row norms) there."""

    q0: np.ndarray
    det_ratio: float


START_CACHE_SIZE = 256
_start_cache: OrderedDict[tuple, StartPose] = OrderedDict()


def start_key(model: Model, p: np.ndarray, task: Task, tol: float) -> tuple:
    """What the start configuration depends on: the redundancy structure (the model), the geometry parameters, the
    start task vector (`Task.start_vector`: with a free-start correction, its coefficients move it), heading0,
    elbow, a given q0 and the tolerance."""
    return (model.structure, np.asarray(p, dtype=float).tobytes(), task.start_vector().tobytes(), task.heading0,
            task.elbow, task.q0, tol)


def start_pose(model: Model, p: np.ndarray, task: Task, *, tol: float = 1e-12) -> StartPose:
    """`start_configuration` and the det ratio there, remembered per `start_key` (the last START_CACHE_SIZE keys):
    a design study or a validated case evaluates the same start many times. A failure is not remembered."""
    key = start_key(model, p, task, tol)
    hit = _start_cache.get(key)
    if hit is not None:
        _start_cache.move_to_end(key)
        return hit
    q0 = start_configuration(model, p, task, tol=tol)
    q0.setflags(write=False)
    pose = StartPose(q0, float(kinematics_at(model, q0, p)["det_ratio"].item()))
    _start_cache[key] = pose
    if len(_start_cache) > START_CACHE_SIZE:
        _start_cache.popitem(last=False)
    return pose


def clear_start_cache() -> None:
    """Forget the remembered start configurations."""
    _start_cache.clear()


def start_configuration(model: Model, p: np.ndarray, task: Task, *, tol: float = 1e-12) -> np.ndarray:
    """The configuration q0 that meets the task vector at t = 0 with the given heading (or checks task.q0).

    Solved by damped Gauss–Newton on h(q) = X(0) over all joints but theta0 (`gauss_newton`), from several
    starting guesses on the requested elbow branch. Raises TaskError naming how far the closest configuration
    misses, or that only the other elbow branch meets the task. Always solves; `start_pose` remembers the answer.
    """
    x0 = task.start_vector()
    if task.q0 is not None:
        q0 = np.asarray(task.q0, dtype=float)
        if q0.shape != (model.nq,):
            raise ParameterError(f"q0 must have {model.nq} entries (x_f, y_f, theta0, theta1..theta{model.n})")
        miss = kinematics_at(model, q0, p)["task"].ravel() - x0
        if np.max(np.abs(miss)) > 1e-9:
            i = int(np.argmax(np.abs(miss)))
            raise TaskError(f"q0 is inconsistent with the start task vector: {model.task_labels[i]} is off by "
                            f"{miss[i]:.3g}")
        return q0
    free = [i for i in range(model.nq) if i != 2]
    best: tuple[float, np.ndarray] | None = None
    found = []
    n = model.n

    def on_branch(q: np.ndarray) -> bool:
        return n < 2 or q[4] * task.elbow >= 0

    def task_miss(q: np.ndarray) -> np.ndarray:
        return kinematics_at(model, q, p)["task"].ravel() - x0

    seeds = [(spread, shoulder) for shoulder in (0.0, np.pi / 2, -np.pi / 2, np.pi)
             for spread in (1.0, 0.5, 1.5, 2.0, 2.5, 0.2, 2.9)]
    for spread, shoulder in seeds:
        q = seed_configuration(model, p, x0, task.heading0, task.elbow * spread, shoulder)
        converged = False
        for res, _ in gauss_newton(model, p, x0, q, free, iterations=100):
            if converged:  # the step after the residual fell below tol is taken, then the solve stops
                break
            converged = bool(np.max(np.abs(res)) < tol)
        miss = float(np.max(np.abs(task_miss(q))))
        wrapped = q.copy()
        wrapped[3:] = _wrap(q[3:])
        # wrap the arm angles into (−pi, pi] unless a task variable sums them (a tool angle would move by 2 pi)
        if float(np.max(np.abs(task_miss(wrapped)))) <= max(miss, 1e-12):
            q = wrapped
        if best is None or miss < best[0]:
            best = (miss, q.copy())
        if miss < 1e-10:
            found.append(q.copy())
            if on_branch(q):
                break
    if not found:
        assert best is not None
        miss, q = best
        res = task_miss(q)
        i = int(np.argmax(np.abs(res)))
        raise TaskError(f"the start task vector is unreachable: the closest configuration misses "
                        f"{model.task_labels[i]} by {abs(res[i]):.4g} (arm reach {_reach(p, n):.4g} m)")
    preferred = [q for q in found if on_branch(q)]
    if not preferred:
        raise TaskError(f"no start configuration on the elbow = {task.elbow:+d} branch (theta2 "
                        f"{'>=' if task.elbow > 0 else '<='} 0) meets the start task vector; one with theta2 = "
                        f"{np.degrees(found[0][4]):.1f} deg does: set elbow = {-task.elbow:+d}")
    return preferred[0]


def _reach(p: np.ndarray, n: int) -> float:
    return float(sum(p[6 + 4 * i] for i in range(n)))
