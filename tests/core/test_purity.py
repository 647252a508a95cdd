"""The pure layers (``mocapnav/core``, ``mocapnav/codecs``) import no I/O, clock or UI module.

Checked statically with ``ast`` so that an import hidden in a function body is caught too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import mocapnav

BANNED = frozenset({"asyncio", "socket", "time", "yaml", "rich", "selectors", "select",
                    "threading"})
PACKAGE_DIR = Path(mocapnav.__file__).resolve().parent
PURE_DIRS = ("core", "codecs")


def banned_imports(source: str, filename: str = "<src>") -> list[str]:
    """``module (line N)`` for every import of a banned top-level module in ``source``."""
    found: list[str] = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:          # relative: inside the package
                continue
            names = [node.module or ""]
        else:
            continue
        for name in names:
            if name.split(".", 1)[0] in BANNED:
                found.append(f"{name} (line {node.lineno})")
    return found


def pure_modules() -> list[Path]:
    return sorted(p for d in PURE_DIRS for p in (PACKAGE_DIR / d).rglob("*.py"))


def test_the_pure_modules_are_found() -> None:
    names = {p.relative_to(PACKAGE_DIR).as_posix() for p in pure_modules()}
    for expected in ("core/estimator.py", "core/pid.py", "core/navigator.py",
                     "core/avoidance.py", "core/frames.py", "core/supervisor.py"):
        assert expected in names
    assert any(n.startswith("codecs/") for n in names)
    assert "codecs/natnet/session.py" in names   # a codec package's every module is read
    assert "codecs/mavlink/session.py" in names   # the MAVLink vehicle session is pure too


@pytest.mark.parametrize("path", pure_modules(),
                         ids=lambda p: p.relative_to(PACKAGE_DIR).as_posix())
def test_pure_module_imports_no_io(path: Path) -> None:
    bad = banned_imports(path.read_text(encoding="utf-8"), str(path))
    assert not bad, f"{path.relative_to(PACKAGE_DIR)} imports {', '.join(bad)}"


@pytest.mark.parametrize("source", [
    "import time",
    "import os, socket",
    "import asyncio.events",
    "from asyncio import sleep",
    "from rich.console import Console",
    "import yaml as y",
    "from threading import Lock",
    "import selectors",
    "def f():\n    import time\n    return time.monotonic()",
    "try:\n    import socket\nexcept ImportError:\n    pass",
])
def test_checker_catches_banned_imports(source: str) -> None:
    assert banned_imports(source)


@pytest.mark.parametrize("source", [
    "import timeit",
    "import datetime",
    "from . import time",
    "from .time import x",
    "from mocapnav.core import frames",
    "import numpy as np",
    "x = 'import time'",
])
def test_checker_ignores_allowed_imports(source: str) -> None:
    assert banned_imports(source) == []
