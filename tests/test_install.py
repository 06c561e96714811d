"""A non-editable ``pip install .`` is a working nvp: it carries the robot profiles and their derived
descriptions (package data of ``robot``) and every other file it needs, and runs ``nvp episode --quick`` from
another directory.

The fresh virtual environment takes its dependencies from the running environment's
site-packages through a plain path line in a ``.pth`` file: that environment's own ``.pth``
files — among them the editable finder of this checkout — are not processed, so nothing can be
imported from the source tree.
"""

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.slow

SOURCE = Path(__file__).resolve().parents[1]
# What the installed distribution is built from (the rest is the developer's: tests, caches ...).
SKIP = shutil.ignore_patterns(
    ".venv", ".git", "runs", "build", "*.egg-info", "__pycache__", ".*_cache", "tests", "bench", "docs"
)


def _run(cmd: list[str], **kw: Any) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert proc.returncode == 0, f"{cmd} exited {proc.returncode}:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    return proc


def test_installed_package_runs_an_episode_from_another_directory(tmp_path: Path) -> None:
    src = tmp_path / "src"
    shutil.copytree(SOURCE, src, ignore=SKIP)  # so the build leaves nothing in the checkout
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    python = venv / "bin" / "python"
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
    deps = Path(sysconfig.get_paths()["purelib"])
    lines = [deps, *deps.glob("cmeel.prefix/lib/python*/site-packages")]  # pinocchio's libraries (cmeel)
    (site / "nvp_dependencies.pth").write_text("".join(f"{p}\n" for p in lines))

    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-input", "-q", str(src)])
    shutil.rmtree(src)  # the installed package must not need its source

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    found = _run(
        [
            str(python),
            "-c",
            "import robot, robot.profile as p, robot.description as d\n"
            "print(robot.__file__)\n"
            "for n in p.SHIPPED:\n"
            "    print(p.PROFILE_DIR / f'{n}.toml'); print(d.derived_urdf_path(p.load_profile(n)))",
        ],
        cwd=elsewhere,
        env=env,
    ).stdout.split()
    assert all(Path(p).is_relative_to(site) for p in found), found
    assert len(found) == 7 and all(Path(p).is_file() for p in found[1:]), found  # 3 profiles + their URDFs

    out = tmp_path / "run"
    # NVP_CACHE_DIR: the test session's cache (conftest), so models trained by other tests are reused.
    _run([str(venv / "bin" / "nvp"), "episode", "--quick", "--free-camera", "--out", str(out)], cwd=elsewhere, env=env)
    assert (out / "episode.json").is_file()
