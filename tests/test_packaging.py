"""What a wheel carries: every package-data pattern in pyproject.toml names files that exist,
and setuptools' own build step (``build_py``, whose output is the wheel's contents) copies the
vendored schemas and their licence into the package."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCHEMAS = ("FrameTransform.json", "Log.json", "SceneUpdate.json", "README.md")


def _package_data() -> dict[str, list[str]]:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    return pyproject["tool"]["setuptools"]["package-data"]


def test_every_package_data_pattern_matches_a_file() -> None:
    empty = [f"{pkg}: {pattern}" for pkg, patterns in _package_data().items()
             for pattern in patterns
             if not any(p.is_file() for p in (ROOT / pkg.replace(".", "/")).glob(pattern))]
    assert not empty, f"package-data patterns that match nothing: {empty}"


def test_the_built_package_carries_the_schemas(tmp_path: Path) -> None:
    """setuptools builds from a copy (so the worktree gets no build/ or egg-info), as pip
    would; about 3 s."""
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(ROOT / "pyproject.toml", src)
    shutil.copy(ROOT / "README.md", src)
    shutil.copytree(ROOT / "mocapnav", src / "mocapnav",
                    ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "lib"
    done = subprocess.run([sys.executable, "-c", "import setuptools; setuptools.setup()", "-q",
                           "build_py", "--build-lib", str(out)],
                          cwd=src, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    data = sorted(str(p.relative_to(out)) for p in out.rglob("*")
                  if p.is_file() and p.suffix != ".py")
    assert data == sorted(f"mocapnav/flightlog/schemas/{n}" for n in SCHEMAS)
    for name in SCHEMAS:
        built = out / "mocapnav" / "flightlog" / "schemas" / name
        assert built.read_bytes() == (ROOT / "mocapnav/flightlog/schemas" / name).read_bytes()
    assert (out / "mocapnav" / "cli.py").is_file()


def test_tests_import_each_other_as_a_fresh_install_runs_them() -> None:
    """After ``pip install '.[test]' && pytest`` the repository root is not on sys.path, so
    ``from tests.x import ...`` fails at collection (it did once, for test_safety_pins.py,
    while every run with PYTHONPATH set passed). Tests import shared code as top-level
    modules: ``helpers`` (tests/conftest.py puts tests/ on the path) or a sibling by name."""
    import re

    tests = Path(__file__).resolve().parent
    bad = [f"{p.relative_to(tests)}:{n}" for p in sorted(tests.rglob("*.py"))
           for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
           if re.match(r"\s*(from|import)\s+tests(\.|\s|$)", line)]
    assert not bad, bad
