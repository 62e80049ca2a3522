"""dlcc: dynamic load-carrying capacity of wheeled mobile manipulators along a given trajectory."""

from .chain.model import Model, Structure
from .chain.structure import get_model
from .errors import ConfigError, DlccError, ParameterError, TaskError
from .model.joint_trajectory import JointTrajectory
from .model.redundancy import BasePosition, Constraint, Custom, ElbowAndToolAngle, JointAngles, Redundancy, ToolAngle
from .model.robot import Base, Link, Motor, Robot
from .model.support import Support
from .model.task import Task
from .model.uncertainty import LinkTolerance, Tolerance, Uncertainty
from .pipeline.batch import Batch, evaluate_many
from .pipeline.capacity import Capacity, Limiting
from .pipeline.evaluate import Balance, Case, Motion, Options, Result, Torques, evaluate
from .pipeline.guaranteed import Guaranteed, guaranteed
from .pipeline.joint_motion import evaluate_motion

__all__ = [
    "Balance", "Base", "BasePosition", "Batch", "Capacity", "Case", "ConfigError", "Constraint", "Custom", "DlccError",
    "ElbowAndToolAngle", "evaluate", "evaluate_many", "evaluate_motion", "get_model", "Guaranteed", "guaranteed",
    "JointAngles", "JointTrajectory", "Limiting", "Link", "LinkTolerance", "Model",
    "Motion", "Motor", "Options", "ParameterError", "Redundancy", "Result", "Robot", "Structure", "Support", "Task",
    "TaskError", "Tolerance", "ToolAngle", "Torques", "Uncertainty",
]
