"""The house's rules that no linter checks: function-local imports carry their reason.

Imports inside a function hide a module's real dependencies, so they are kept for optional or
heavy dependencies (rclpy, ray, open3d, matplotlib, OMPL, the CLI's start-up time) and each says
why in a comment on its line or directly above its block of imports (CONVENTIONS.md, "Layout").
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("nvp", "robot", "perception", "planning", "launch_scripts")


def function_local_imports(path: Path) -> list[tuple[int, str, bool]]:
    """(line, imported module, has a reason comment) for every import inside a function of ``path``."""
    lines = path.read_text().split("\n")
    out = []
    for node in ast.walk(ast.parse("\n".join(lines))):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for sub in ast.walk(node):
            if not isinstance(sub, (ast.Import, ast.ImportFrom)):
                continue
            module = (sub.module or "") if isinstance(sub, ast.ImportFrom) else sub.names[0].name
            k = sub.lineno - 1
            reason = "#" in lines[k]
            # a comment above the block of imports (groups split by blank lines) this one belongs to
            j = k - 1
            while j >= 0 and (lines[j].strip().startswith(("import ", "from ")) or not lines[j].strip()):
                reason = reason or "#" in lines[j]
                j -= 1
            reason = reason or (j >= 0 and lines[j].strip().startswith("#"))
            out.append((sub.lineno, module, reason))
    return out


def _modules() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def test_the_scanner_finds_local_imports_and_their_reasons(tmp_path):
    src = tmp_path / "m.py"
    src.write_text(
        "import os\n\n"
        "def f():\n    import json\n    return json\n\n"
        "def g():\n    # heavy: only for figures\n    import matplotlib\n    import numpy\n"
        "    return matplotlib, numpy\n\n"
        "def h():\n    from pathlib import Path  # cheap, but kept here for a reason\n    return Path\n\n"
        "def k():\n    # heavy: groups of imports below one comment\n    import numpy\n\n    from nvp import errors\n"
        "    x = 1\n    import json\n    return numpy, errors, json, x\n"
    )
    assert function_local_imports(src) == [
        (4, "json", False),
        (9, "matplotlib", True),
        (10, "numpy", True),
        (14, "pathlib", True),
        (19, "numpy", True),
        (21, "nvp", True),
        (23, "json", False),
    ]


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_function_local_imports_say_why(path):
    missing = [
        f"{path.relative_to(ROOT)}:{line} imports {mod}" for line, mod, ok in function_local_imports(path) if not ok
    ]
    assert not missing, "function-local imports without a reason comment: " + "; ".join(missing)
