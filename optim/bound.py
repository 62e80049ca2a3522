"""The free-base bound: the same NLP with the redundancy variables free at every grid interval.

One cubic B-spline coefficient per grid interval and variable (K = m − 1) with 3 extra constraint points per
interval is as fine as the grid can resolve, so no smooth parameterised family on that grid can do better than
this (up to local optima: it is warm-started from the family's optimum, so it is never below it).
"""

from __future__ import annotations

from dlcc_sym.constraints import Redundancy
from dlcc_sym.correction import PathCorrection, refit
from dlcc_sym.evaluate import Options
from dlcc_sym.robot import Robot
from dlcc_sym.trajectory import Task

from .nlp import OptimResult, OptimSettings, optimize


def free_base_bound(robot: Robot, task: Task, redundancy: Redundancy, options: Options,
                    warm: OptimResult | None = None, *, between: int = 3, progress=None) -> OptimResult:
    k = max(task.grid - 1, 1)
    base = warm.settings if warm is not None else OptimSettings()
    settings = OptimSettings(coefficients=k, free_end=base.free_end, bound=base.bound, substeps=base.substeps,
                             between=between, det_margin=base.det_margin, speed_margin=base.speed_margin,
                             max_between=max(between, base.max_between))
    start = None
    if warm is not None:
        start = refit(PathCorrection(base.coefficients, base.free_end), warm.coefficients,
                      PathCorrection(k, base.free_end))
    return optimize(robot, task, redundancy, options, settings, warm=start, progress=progress)
