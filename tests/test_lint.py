"""The house style: ``ruff check`` (pyproject.toml's [tool.ruff.lint]: pycodestyle errors and
warnings and pyflakes, lines of at most 100 columns) finds nothing in mocapnav, tests and
bench."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(importlib.util.find_spec("ruff") is None,
                    reason="ruff is not installed (it is in the 'test' extra: "
                           "pip install '.[test]')")
def test_ruff_finds_nothing() -> None:
    done = subprocess.run([sys.executable, "-m", "ruff", "check", "mocapnav", "tests", "bench"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"ruff check failed:\n{done.stdout}{done.stderr}"
