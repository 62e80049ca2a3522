"""The free-base bound: the same NLP with the redundancy variables free at every grid interval.

One cubic B-spline coefficient per grid interval and variable (K = m − 1, or the family's K if that is more) with 3
extra constraint points per interval is as fine as the grid can resolve, so no smooth parameterised family on that
grid can do better than this (up to local optima: it is warm-started from the family's optimum, refitted).
"""

from __future__ import annotations

import math

from dlcc_sym.model.correction import PathCorrection, refit
from dlcc_sym.model.redundancy import Redundancy
from dlcc_sym.model.robot import Robot
from dlcc_sym.model.task import Task
from dlcc_sym.pipeline.evaluate import Options
from optim.nlp import OptimResult, OptimSettings, optimize


def bound_settings(task: Task, base: OptimSettings, family_k: int = 1, *, between: int = 3) -> OptimSettings:
    """The free-base bound's settings: one coefficient per grid interval, and never fewer than the family's
    `family_k` it is warm-started from (a short grid); `base`'s ends, box, substeps and margins."""
    k = max(task.grid - 1, family_k, 1)
    return OptimSettings(coefficients=k, free_end=base.free_end, free_start=base.free_start, bound=base.bound,
                         substeps=base.substeps, between=between, det_margin=base.det_margin,
                         speed_margin=base.speed_margin, max_between=max(between, base.max_between))


def free_base_bound(robot: Robot, task: Task, redundancy: Redundancy, options: Options,
                    warm: OptimResult | None = None, *, between: int = 3, progress=None) -> OptimResult:
    base = warm.settings if warm is not None else OptimSettings()
    settings = bound_settings(task, base, base.coefficients if warm is not None else 1, between=between)
    k = settings.coefficients
    start = None
    if warm is not None:
        start = refit(PathCorrection(base.coefficients, base.free_end, base.free_start), warm.coefficients,
                      PathCorrection(k, base.free_end, base.free_start))
    return optimize(robot, task, redundancy, options, settings, warm=start, progress=progress)


def start_bound(robot: Robot, task: Task, redundancy: Redundancy, options: Options) -> tuple[float, list[str]]:
    """An upper bound on m_load for every resolution that keeps the start configuration, from t = 0 alone.

    At t = 0⁺ the robot has zero speed (every correction has zero rate there) in the given start pose, and the end
    effector's acceleration is the path's. The only freedom left is the redundancy variables' acceleration z, and
    qddot = J_a⁻¹ [Xddot_e(0); z; 0] is affine in z, so every limit's bands are too (at zero speed the motor band
    is T− = −T_s, T+ = T_s). Before t = 0 the robot stands still in that pose (zero acceleration too): every
    resolution shares that rest state, whose rows do not depend on z. The largest load coefficient C with every
    counted limit's rows at both (`limits.constraint_rows`: with the load C and without it) is a small programme in
    (z, C). Returns (bound in kg, the capacity columns at their limit in the solution); the bound is inf (and no
    column is named) where nothing counted limits the load at t = 0.
    """
    import casadi as ca
    import numpy as np

    from dlcc_sym.chain.structure import get_model, limit_values, range_bounds, structure_of
    from dlcc_sym.limits.limits import constraint_rows
    from dlcc_sym.pipeline.start_pose import start_configuration

    options = options.resolved(robot)
    model = get_model(structure_of(robot, task, redundancy))
    p = robot.parameter_vector()
    q0 = start_configuration(model, p, task, ranges=range_bounds(model, robot))
    _, _, xdd = (np.asarray(v).ravel() for v in model.reference(0.0, task.waypoint_matrix(),
                                                                  np.array(task.durations)))
    r = model.nr
    z = ca.SX.sym("z", r)
    c = ca.SX.sym("C")
    ja = ca.Function("ja", [model.q, model.params.p], [model.ja])(q0, p)
    qdd = ca.solve(ja, ca.vertcat(ca.DM(xdd[:model.task_dim]), z, 0))
    counted = list(options.counted_mask(model.limits))
    zero = ca.SX.zeros(model.nq)
    moving = constraint_rows(model.limits, model.state_expr(zero, qdd, ca.SX(options.trial_load)), counted, c)
    rest = constraint_rows(model.limits, model.state_expr(zero, zero, ca.SX(options.trial_load)), counted, c)
    columns = moving.columns + rest.columns
    symbols, values = limit_values(model, robot)
    g = ca.substitute(ca.substitute(ca.vertcat(*moving.load, *rest.load), symbols, values), model.q, ca.DM(q0))
    solver = ca.nlpsol("start_bound", "ipopt", {"x": ca.vertcat(z, c), "f": -c, "g": g},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-12})
    cap = 1e6 / options.trial_load
    sol = solver(x0=np.zeros(r + 1), lbx=[-np.inf] * r + [0.0], ubx=[np.inf] * r + [cap], lbg=-np.inf, ubg=0.0)
    value = float(sol["x"][-1])
    if value >= cap * (1 - 1e-9):
        return math.inf, []  # the cap binds, not a limit: t = 0 bounds nothing (e.g. a path that starts unaccelerated)
    gv = np.asarray(sol["g"]).ravel()
    names = model.limits.columns
    active = sorted({columns[i] for i, v in enumerate(gv) if abs(v) < 1e-6}, key=int)
    return value * options.trial_load, [names[j] for j in active]
