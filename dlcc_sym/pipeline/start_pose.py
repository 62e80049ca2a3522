"""The start configuration that puts the robot on the task: one Gauss-Newton solver (`gauss_newton`), shared by
`start_configuration` and `checks.closest_miss`, and a cache of solved start poses (`start_pose`).

Joint positions along the path are then found by integrating qdot = J_a⁻¹ [Xdot; 0] (eq 8) from the start
configuration with fixed-step RK4 (`Model.step`), which keeps the whole evaluation one code-generatable CasADi
Function. The integration error is checked in the tests against Case 1's closed form and a CVODES reference
(< 1e-9 rad).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ..chain.model import Model
from ..errors import ParameterError, TaskError
from ..model.task import Task


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def kinematics_at(model: Model, q: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
    """`Model.kinematics` at (q, p), its outputs by name (task, tip, mount, centre, joints, ja, det, det_ratio)."""
    kin = model.kinematics
    return dict(zip(kin.name_out(), (np.asarray(v) for v in kin(q, p)), strict=True))


def seed_configuration(model: Model, p: np.ndarray, x: np.ndarray, heading: float, spread: float,
                       shoulder: float = 0.0, arm: np.ndarray | None = None) -> np.ndarray:
    """A trial configuration with the tip on task vector x (a spatial arm: over it): base heading `heading`, the
    distal joints bent by `spread`, the shoulder at `shoulder` − spread/2 (a spatial arm: every joint at `spread`,
    the first at `shoulder`), or the arm joints at `arm` if given, F placed so that the tip is on x."""
    q = np.zeros(model.nq)
    q[2] = heading
    q[4:] = spread
    q[3] = shoulder - spread / 2 if model.task_dim == 2 else shoulder
    if arm is not None:
        q[3:] = arm
    q[0:2] = x[0:2] - kinematics_at(model, q, p)["tip"].ravel()[:2]  # with F at the origin, put the tip on target
    return q


def gauss_newton(model: Model, p: np.ndarray, x: np.ndarray, q: np.ndarray, free: Sequence[int], *,
                 iterations: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The start-pose solver: damped Gauss–Newton on h(q) = x over the joints `free`, from q (updated in place).

    Yields (h(q) − x, the task rows of J_a over the free joints) at the current q, then, when resumed, takes one
    minimum-norm least-squares step, scaled to move no joint by more than 0.5; stop by leaving the loop. Used by
    `start_configuration` (theta0 fixed) and `checks.closest_miss` (every joint free).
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


def start_key(model: Model, p: np.ndarray, task: Task, tol: float, ranges: np.ndarray | None = None) -> tuple:
    """What the start configuration depends on: the redundancy structure (the model), the geometry parameters, the
    start task vector (`Task.start_vector`: with a free-start correction, its coefficients move it), heading0,
    elbow, a given q0, the tolerance and the joints' ranges."""
    return (model.structure, np.asarray(p, dtype=float).tobytes(), task.start_vector().tobytes(), task.heading0,
            task.elbow, task.q0, tol, None if ranges is None else np.asarray(ranges, dtype=float).tobytes())


def start_pose(model: Model, p: np.ndarray, task: Task, *, tol: float = 1e-12, ranges: np.ndarray | None = None
               ) -> StartPose:
    """`start_configuration` and the det ratio there, remembered per `start_key` (the last START_CACHE_SIZE keys):
    a design study or a validated case evaluates the same start many times. A failure is not remembered."""
    key = start_key(model, p, task, tol, ranges)
    hit = _start_cache.get(key)
    if hit is not None:
        _start_cache.move_to_end(key)
        return hit
    q0 = start_configuration(model, p, task, tol=tol, ranges=ranges)
    q0.setflags(write=False)
    pose = StartPose(q0, float(kinematics_at(model, q0, p)["det_ratio"].item()))
    _start_cache[key] = pose
    if len(_start_cache) > START_CACHE_SIZE:
        _start_cache.popitem(last=False)
    return pose


_generation = [0]


def start_cache_generation() -> int:
    """A number that changes whenever the remembered start configurations are forgotten (`clear_start_cache`): a
    caller that keeps a start pose of its own (`evaluate`'s prepared arguments) drops it then."""
    return _generation[0]


def clear_start_cache() -> None:
    """Forget the remembered start configurations."""
    _start_cache.clear()
    _generation[0] += 1


def start_configuration(model: Model, p: np.ndarray, task: Task, *, tol: float = 1e-12,
                        ranges: np.ndarray | None = None) -> np.ndarray:
    """The configuration q0 that meets the task vector at t = 0 with the given heading (or checks task.q0).

    Solved by damped Gauss–Newton on h(q) = X(0) over all joints but theta0 (`gauss_newton`), from several
    starting guesses on the requested elbow branch. Raises TaskError naming how far the closest configuration
    misses, or that only the other elbow branch meets the task. Always solves; `start_pose` remembers the answer.
    With `ranges` ((n, 2) the arm joints' position ranges, `Robot.ranges`) a start with every joint inside them is
    preferred: the seeds go on until one is found; where none is, the first start found is taken, and the
    evaluation reports its joints outside their ranges at the first point (the joint-range limit).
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

    planar = model.task_dim == 2

    def on_branch(q: np.ndarray) -> bool:  # a spatial arm has no single elbow sign: any solution will do
        return not planar or n < 2 or q[4] * task.elbow >= 0

    def task_miss(q: np.ndarray) -> np.ndarray:
        return kinematics_at(model, q, p)["task"].ravel() - x0

    def inside(q: np.ndarray) -> bool:
        return ranges is None or bool(np.all((q[3:] >= ranges[:, 0]) & (q[3:] <= ranges[:, 1])))

    seeds = [(spread, shoulder) for shoulder in (0.0, np.pi / 2, -np.pi / 2, np.pi)
             for spread in ((1.0, 0.5, 1.5, 2.0, 2.5, 0.2, 2.9) if planar else (0.3, -0.3, 0.8, -0.8, 0.0))]

    def trials() -> Iterator[np.ndarray]:
        for spread, shoulder in seeds:
            yield seed_configuration(model, p, x0, task.heading0, task.elbow * spread, shoulder)
        if ranges is not None:  # none inside the ranges yet: from the middle of each joint's range
            bounded = np.isfinite(ranges).all(axis=1)
            mid = np.zeros(len(ranges))
            mid[bounded] = ranges[bounded].mean(axis=1)
            yield seed_configuration(model, p, x0, task.heading0, 0.0, arm=mid)

    for q in trials():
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
            if on_branch(q) and inside(q):
                break
    if not found:
        assert best is not None
        miss, q = best
        res = task_miss(q)
        i = int(np.argmax(np.abs(res)))
        reach = f" (arm reach {_reach(p, n):.4g} m)" if model.arm.kind == "planar" else ""  # p holds the links
        raise TaskError(f"the start task vector is unreachable: the closest configuration misses "
                        f"{model.task_labels[i]} by {abs(res[i]):.4g}{reach}")
    preferred = [q for q in found if on_branch(q)]
    if not preferred:
        raise TaskError(f"no start configuration on the elbow = {task.elbow:+d} branch (theta2 "
                        f"{'>=' if task.elbow > 0 else '<='} 0) meets the start task vector; one with theta2 = "
                        f"{np.degrees(found[0][4]):.1f} deg does: set elbow = {-task.elbow:+d}")
    return next((q for q in preferred if inside(q)), preferred[0])


def _reach(p: np.ndarray, n: int) -> float:
    return float(sum(p[6 + 4 * i] for i in range(n)))
