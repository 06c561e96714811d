"""Silencing of C-level output from pybullet (build banner, URDF importer warnings)."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from types import ModuleType


@contextlib.contextmanager
def quiet_c_output() -> Iterator[None]:
    """Redirects the process's stdout and stderr file descriptors to /dev/null for the block."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(1), os.dup(2)]
    except (OSError, ValueError):  # no real file descriptors (embedded interpreters)
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def import_pybullet() -> ModuleType:
    """Imports pybullet without its build-time banner."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    with quiet_c_output():
        import pybullet  # here, not at the top: its banner goes to the C stdout at import
    return pybullet
