"""Where the project keeps caches and run outputs.

* Caches (trained detectors, observation models, solved policies): ``$NVP_CACHE_DIR``,
  else ``$XDG_CACHE_HOME/nvp``, else ``~/.cache/nvp``.
* Run outputs: ``runs/`` under the current directory unless a command says otherwise.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parent.parent


def cache_dir(*parts: str) -> Path:
    """The cache directory (created), optionally a subdirectory of it."""
    base = os.environ.get("NVP_CACHE_DIR")
    if base:
        root = Path(base)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = (Path(xdg) if xdg else Path.home() / ".cache") / "nvp"
    path = root.joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def runs_dir() -> Path:
    """The run-output directory: ``$NVP_RUNS_DIR`` or ``./runs``."""
    return Path(os.environ.get("NVP_RUNS_DIR", "runs"))
