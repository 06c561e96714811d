"""Collision meshes every loader can read.

MuJoCo (the IK's model) reads STL, OBJ and MSH meshes, not COLLADA, which many URDFs use for
their collision geometry (example-robot-data's Kinova does). A collision mesh in another
format trimesh reads (COLLADA ``.dae``, ``.ply``, ``.off``, ``.glb``) is converted once to a
binary STL in the cache (``~/.cache/nvp/urdf/meshes/``, keyed by the file's path, size and
modification time; COLLADA's ``<unit meter=…>`` applied), and the resolved URDF points every
loader (MuJoCo, pybullet, Pinocchio) at the STL, so all of them collide with the same geometry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from nvp.errors import ConfigError
from nvp.io import config_hash
from nvp.paths import cache_dir

READABLE = (".stl", ".obj", ".msh")  # what MuJoCo reads as it is
CONVERTIBLE = (".dae", ".ply", ".off", ".glb", ".gltf")  # what is converted to STL first


def _unit_scale(path: Path) -> float:
    """COLLADA's ``<asset><unit meter=…>`` (1 for other formats or when absent)."""
    if path.suffix.lower() != ".dae":
        return 1.0
    import collada  # pycollada, trimesh's COLLADA reader: only for .dae files

    unit = collada.Collada(str(path), ignore=[collada.common.DaeUnsupportedError]).assetInfo.unitmeter
    return float(unit) if unit else 1.0


def mujoco_mesh(path: Path, where: str) -> Path:
    """``path`` if MuJoCo reads it, else its STL conversion (written once, atomically).

    Args:
        path: A collision mesh file (absolute).
        where: What names the mesh in an error (e.g. the profile and link).
    """
    suffix = path.suffix.lower()
    if suffix in READABLE:
        return path
    if suffix not in CONVERTIBLE:
        raise ConfigError(
            f"{where}: collision mesh {path.name} is not a format MuJoCo reads ({', '.join(READABLE)}) "
            f"or one that can be converted ({', '.join(CONVERTIBLE)})"
        )
    if not path.is_file():
        raise ConfigError(f"{where}: collision mesh {path} does not exist")
    st = path.stat()
    out = cache_dir("urdf") / "meshes" / f"{path.stem}_{config_hash(str(path), st.st_size, st.st_mtime_ns)}.stl"
    if out.exists():
        return out
    try:
        mesh = trimesh.load(str(path), force="mesh")
        scale = _unit_scale(path)
    except Exception as exc:  # trimesh and pycollada raise many kinds on a broken file
        raise ConfigError(f"{where}: collision mesh {path.name} cannot be read ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ConfigError(f"{where}: collision mesh {path.name} holds no triangles")
    if not np.isclose(scale, 1.0):  # trimesh records COLLADA's unit but does not apply it
        mesh.apply_scale(scale)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.stl")
    mesh.export(str(tmp), file_type="stl")
    tmp.replace(out)
    return out
