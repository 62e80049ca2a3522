"""dlcc: dynamic load-carrying capacity of wheeled mobile manipulators along a given trajectory."""

from .capacity import Capacity, Limiting
from .constraints import BasePosition, Constraint, Custom, ElbowAndToolAngle, JointAngles, Redundancy, ToolAngle
from .errors import ConfigError, DlccError, ParameterError, TaskError
from .evaluate import Balance, Case, Motion, Options, Result, Torques, evaluate, evaluate_many, get_model
from .model import Model, Structure
from .robot import Base, Link, Motor, Robot
from .support import Support
from .trajectory import Task

__all__ = [
    "Balance", "Base", "BasePosition", "Capacity", "Case", "ConfigError", "Constraint", "Custom", "DlccError",
    "ElbowAndToolAngle", "evaluate", "evaluate_many", "get_model", "JointAngles", "Limiting", "Link", "Model",
    "Motion", "Motor", "Options", "ParameterError", "Redundancy", "Result", "Robot", "Structure", "Support", "Task",
    "TaskError", "ToolAngle", "Torques",
]
