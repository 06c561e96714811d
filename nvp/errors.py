"""The project's one exception hierarchy.

Every error a user can cause (bad input, a missing file, an unreachable pose) is an
:class:`NvpError` subclass whose message says what was wrong and what to do about it.
The CLI prints such errors as one line and exits with status 2.
"""

from __future__ import annotations


class NvpError(Exception):
    """Base class of every error the nvp stack raises on purpose."""


class ConfigError(NvpError, ValueError):
    """A configuration value is invalid (NaN, out of range, inconsistent)."""


class InputError(NvpError, ValueError):
    """User input is invalid: an unknown name, a bad option, a malformed file."""


class MissingDependencyError(NvpError, ImportError):
    """A package or system library the requested feature needs is not installed."""


class RobotModelError(NvpError):
    """The robot description cannot be built or does not have a requested joint or frame."""


class ReachabilityError(NvpError):
    """A requested pose or viewpoint is out of reach of the arm."""


class MotionPlanningError(NvpError):
    """Arm motion planning failed in a way the caller asked to be raised."""


class PerceptionError(NvpError):
    """A perception component was used with invalid data (meshes, clouds, models)."""


class ModelFileError(NvpError):
    """A model or problem file (.pomdp, .pomdpx, .npz, .json) is malformed.

    Attributes:
        path: The file, when known.
        line: The 1-based line number of the problem, when known.
    """

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        elif line is not None:
            where = f"line {line}: "
        super().__init__(where + message)
        self.path = path
        self.line = line


class CacheError(NvpError):
    """A cached artefact is unusable (corrupt, wrong version); callers usually rebuild it."""
