"""Exception types of dlcc. Every message names the parameter or key at fault and, where it can, the fix."""


class DlccError(Exception):
    """Base class of every error dlcc raises on purpose."""


class ParameterError(DlccError, ValueError):
    """A robot, motor, task or option parameter is non-physical or malformed."""


class TaskError(DlccError, ValueError):
    """The task cannot be followed at all: unreachable start, inconsistent start configuration, singular start."""


class ConfigError(DlccError, ValueError):
    """A configuration file is malformed, or a case it describes cannot be evaluated; the message names the key."""


class StudyError(DlccError, ValueError):
    """A design study is malformed: a bad --vary range, a sweep that cannot resume, an unreachable scheduler."""


class CodegenError(DlccError):
    """Generating, compiling or loading the C library failed."""


class PlotError(DlccError):
    """Drawing the figures failed outside the figure code: a worker process died or hung."""
