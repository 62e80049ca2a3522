"""A robot's and a task's share of their model `Structure`, the model of a structure (built once per process), and
a robot's numbers for the model's inputs: what a Robot and a Task give the chain, on the chain's side (the pipeline
and the optimiser both read it)."""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from ..errors import ParameterError
from ..limits.limits import LimitSet
from ..limits.ranges import JointRange
from ..limits.registry import limits_for
from ..model.redundancy import BasePosition, JointAngles, Redundancy
from ..model.robot import Robot
from ..model.task import Task
from ..model.timelaw import SplineLaw
from .model import Model, Structure


@lru_cache(maxsize=32)
def get_model(structure: Structure) -> Model:
    """The symbolic model for a structure, built once per process."""
    return Model(structure)


def robot_structure(robot: Robot) -> tuple:
    """The robot's share of its model `Structure`: (n, limit set (`registry.limits_for`), arm kind)."""
    return (robot.n, limits_for(robot), robot.arm_kind)


def task_structure(task: Task) -> tuple:
    """The task's share of its model `Structure`: (segments, time law, correction); a spline law is its shape
    (`SplineLaw`: the number of coefficients), its coefficients an input."""
    law = SplineLaw(len(task.law)) if task.law is not None else task.time_law
    return (task.segments, law, task.correction)


def structure_of(robot: Robot, task: Task, redundancy: Redundancy) -> Structure:
    """The model structure of a robot, task and redundancy: `robot_structure` and `task_structure` (a batch compares
    those parts per distinct robot and task) with the redundancy."""
    n, limits, arm_kind = robot_structure(robot)
    segments, time_law, correction = task_structure(task)
    return Structure(n, redundancy, segments, time_law, correction, limits, arm_kind)


def motion_redundancy(robot: Robot) -> Redundancy:
    """A redundancy that squares J_a for `robot` (the first arm joint angles), so that a joint trajectory's model
    exists; along a given motion J_a is never inverted and none of it is read."""
    r = robot.n + 2 - robot.tool_coordinates
    if r < 1:
        raise ParameterError(f"a joint trajectory needs an arm of at least {robot.tool_coordinates - 1} joints")
    if r <= robot.n:
        return Redundancy(JointAngles(tuple(range(1, r + 1))))
    return Redundancy(BasePosition(), *([JointAngles(tuple(range(1, r - 1)))] if r > 2 else []))


def motion_structure(robot: Robot) -> Structure:
    """The model structure a joint trajectory of `robot` is evaluated with: the robot's own (`robot_structure`),
    one segment of the cubic law (unused: the motion is given) and `motion_redundancy`."""
    n, limits, arm_kind = robot_structure(robot)
    return Structure(n, motion_redundancy(robot), 1, "cubic", None, limits, arm_kind)


def limit_values(model: Model, robot: Robot) -> tuple[ca.SX, ca.DM]:
    """The model's parameter and limit symbols (p, then `Model.limit_names`: stall, no_load[, support]) stacked, and
    `robot`'s numbers for them: substitute them to build a Function of the motion alone (the optimiser's NLP, the
    start bound)."""
    values = model.limits.values(robot)
    return (ca.vertcat(model.params.p, *model.limit_symbols()),
            ca.DM(np.concatenate([robot.parameter_vector(), *(values[n] for n in model.limit_names)])))


def range_bounds(model: Model, robot: Robot) -> np.ndarray | None:
    """(n, 2) the arm joints' position ranges (`Robot.ranges`) where the model has the joint-range limit (the start
    pose then prefers a start inside them), else None."""
    return robot.ranges() if model.limits.find(JointRange) is not None else None


RobotArrays = tuple[np.ndarray, dict[str, np.ndarray]]
"""A robot's numeric inputs: p and the limits' (`LimitSet.values`: stall, no_load[, support]) by name."""


def robot_arrays(robot: Robot, model: Model | None = None) -> RobotArrays:
    """A robot's numeric inputs: p (`parameter_vector`) and the numbers of its model's limits' inputs
    (`LimitSet.values`; `model`: the robot's model, if at hand, else the limits of its own structure)."""
    limits: LimitSet = model.limits if model is not None else limits_for(robot)
    return robot.parameter_vector(), limits.values(robot)
