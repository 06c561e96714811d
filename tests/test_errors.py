"""nvp.errors: one hierarchy, and file errors that say where."""

import pytest

from nvp.errors import (
    CacheError,
    ConfigError,
    InputError,
    MissingDependencyError,
    ModelFileError,
    MotionPlanningError,
    NvpError,
    PerceptionError,
    ReachabilityError,
    RobotModelError,
)


@pytest.mark.parametrize(
    "cls",
    [
        CacheError,
        ConfigError,
        InputError,
        MissingDependencyError,
        ModelFileError,
        MotionPlanningError,
        PerceptionError,
        ReachabilityError,
        RobotModelError,
    ],
)
def test_every_error_is_an_nvp_error(cls: type[NvpError]) -> None:
    assert issubclass(cls, NvpError)


def test_errors_callers_may_catch_by_their_builtin_kind() -> None:
    assert issubclass(ConfigError, ValueError) and issubclass(InputError, ValueError)
    assert issubclass(MissingDependencyError, ImportError)


def test_model_file_error_names_file_and_line() -> None:
    e = ModelFileError("bad number 'x'", "m.pomdp", 12)
    assert str(e) == "m.pomdp:12: bad number 'x'" and (e.path, e.line) == ("m.pomdp", 12)
    assert str(ModelFileError("truncated", "m.npz")) == "m.npz: truncated"
    assert str(ModelFileError("no preamble", line=3)) == "line 3: no preamble"
    e = ModelFileError("empty")
    assert str(e) == "empty" and e.path is None and e.line is None
