"""A derivative-free search over the same coefficients, to compare with IPOPT: a (1+λ) evolution strategy on the
ordinary evaluator's m_load, with the step size adapted by the 1/5 success rule."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dlcc_sym.model.redundancy import Redundancy
from dlcc_sym.model.robot import Robot
from dlcc_sym.model.task import Task
from dlcc_sym.pipeline.evaluate import Options
from optim.nlp import OptimSettings, evaluate_with, optimiser_task


@dataclass(frozen=True)
class SearchResult:
    m_load: float
    coefficients: np.ndarray
    evaluations: int
    seconds: float


def random_search(robot: Robot, task: Task, redundancy: Redundancy, options: Options, settings: OptimSettings,
                  *, evaluations: int = 2000, offspring: int = 8, seed: int = 0) -> SearchResult:
    """Maximise m_load over the coefficients (box ±settings.bound) without derivatives, from c = 0."""
    grid_task = optimiser_task(task, settings)
    rng = np.random.default_rng(seed)
    r = task.redundancy_size
    shape = (r, settings.coefficients + (1 if settings.free_start else 0))

    def load(c: np.ndarray) -> float:
        return evaluate_with(robot, grid_task, redundancy, options, c).m_load

    start = time.perf_counter()
    best_c = np.zeros(shape)
    best = load(best_c)
    sigma = 0.1 * settings.bound
    used = 1
    while used + offspring <= evaluations:
        wins = 0
        for _ in range(offspring):
            cand = np.clip(best_c + sigma * rng.standard_normal(shape), -settings.bound, settings.bound)
            value = load(cand)
            used += 1
            if value > best:
                best, best_c, wins = value, cand, wins + 1
        sigma *= 1.5 if wins > offspring / 5 else 0.85
        sigma = max(sigma, 1e-6 * settings.bound)
    return SearchResult(best, best_c, used, time.perf_counter() - start)
