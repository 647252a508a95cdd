"""The dataclasses' code cache (mocapnav/dataclass_code.py) makes the same classes: the same
code for every generated method, whether compiled now or read back from the file; other
packages' classes untouched; the file written only as a ``.pyc`` would be, and a damaged one
ignored."""

from __future__ import annotations

import dataclasses
import marshal
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

import mocapnav  # noqa: F401 - installs the cache
from mocapnav import dataclass_code as dc

ROOT = Path(__file__).resolve().parents[1]

SOURCE = '''
from __future__ import annotations
import dataclasses
from mocapnav.core.checked import Checked, num

@dataclasses.dataclass(frozen=True, slots=True)
class Params(Checked):
    gain: float = num(1.5, ge=0.0, le=10.0)
    name: str = "x"
    tags: tuple[str, ...] = ()

@dataclasses.dataclass(order=True)
class Loose:
    a: int
    b: list = dataclasses.field(default_factory=list)
'''

METHODS = ("__init__", "__repr__", "__eq__", "__hash__", "__setattr__", "__delattr__",
           "__lt__", "__le__", "__gt__", "__ge__")


def _make(module: str) -> dict:
    """SOURCE run as the module MODULE (dataclasses looks the class's module up)."""
    mod = types.ModuleType(module)
    sys.modules[module] = mod
    try:
        exec(compile(SOURCE, f"<{module}>", "exec"), mod.__dict__)
    finally:
        del sys.modules[module]
    return mod.__dict__


def _codes(ns: dict) -> dict[str, bytes]:
    out = {}
    for cls in ("Params", "Loose"):
        for name in METHODS:
            fn = ns[cls].__dict__.get(name)
            fn = getattr(fn, "__wrapped__", fn)      # __repr__ is wrapped by _recursive_repr
            if fn is not None and hasattr(fn, "__code__"):
                out[f"{cls}.{name}"] = marshal.dumps(fn.__code__)
    return out


@pytest.fixture()
def isolated(monkeypatch) -> None:
    """The cache's tables of this process set aside: the probes' classes are not saved."""
    monkeypatch.setattr(dc, "_tables", {})
    monkeypatch.setattr(dc, "_stored", {})
    monkeypatch.setattr(dc, "_used", {})
    monkeypatch.setattr(dc, "_missed", set())


def test_the_cache_is_installed() -> None:
    assert dataclasses.exec is dc.cached_exec


def test_cached_code_is_the_code_exec_compiles(monkeypatch, isolated) -> None:
    monkeypatch.setattr(dataclasses, "exec", dc._exec)          # the builtin, as without us
    plain = _codes(_make("mocapnav.probe_plain"))
    monkeypatch.setattr(dataclasses, "exec", dc.cached_exec)
    first = _codes(_make("mocapnav.probe"))                       # compiled, kept
    assert "mocapnav.probe" in dc._missed
    dc._stored["mocapnav.probe"] = marshal.dumps(dc._tables.pop("mocapnav.probe"))
    dc._missed.clear()
    again = _codes(_make("mocapnav.probe"))                       # read back from the table
    assert not dc._missed
    assert plain == first == again
    assert len(plain) >= 12


def test_classes_behave_alike(isolated) -> None:
    ns = _make("mocapnav.probe_behaviour")
    p = ns["Params"](gain=2.0)
    assert repr(p) == "Params(gain=2.0, name='x', tags=())"
    assert p == ns["Params"](2.0) and hash(p) == hash(ns["Params"](2.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.gain = 3.0
    with pytest.raises(Exception, match="gain"):
        ns["Params"](gain=11.0)
    assert ns["Loose"](1) < ns["Loose"](2)
    assert ns["Params"].__init__.__annotations__ == {"gain": "float", "name": "str",
                                                     "tags": "tuple[str, ...]",
                                                     "return": None}


def test_other_modules_go_to_the_builtin(isolated) -> None:
    ns = _make("tests.probe_outside")
    assert ns["Loose"](1) == ns["Loose"](1)
    assert not dc._missed and not dc._tables and not dc._used


X = 41


def test_exec_without_namespaces_uses_the_callers() -> None:
    out: dict = {}
    y = 1  # noqa: F841 - read by the text exec runs
    dc.cached_exec("out['v'] = X + y")       # like exec(text): this frame's namespaces
    assert out == {"v": 42}


def _run(code: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120, check=True)


@pytest.fixture()
def prefix_env(tmp_path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(tmp_path / "pyc")
    env["PYTHONPATH"] = str(ROOT)
    return env


PROBE = ("import mocapnav.config, mocapnav.dataclass_code as dc; "
         "print(dc.cache_path()); print(sorted(dc._missed))")


def test_written_like_a_pyc_and_read_back(prefix_env) -> None:
    env_b = dict(prefix_env, PYTHONDONTWRITEBYTECODE="1")
    out = _run(PROBE, env_b).stdout.split("\n")
    path = Path(out[0])
    assert str(path).startswith(prefix_env["PYTHONPYCACHEPREFIX"])
    assert "mocapnav.config" in out[1]
    assert not path.exists()                         # PYTHONDONTWRITEBYTECODE: nothing written
    _run(PROBE, prefix_env)
    assert path.read_bytes().startswith(dc.FORMAT)
    assert _run(PROBE, prefix_env).stdout.split("\n")[1] == "[]"   # all read back
    path.write_bytes(dc.FORMAT + b"garbage")
    out = _run(PROBE, prefix_env).stdout.split("\n")
    assert "mocapnav.config" in out[1]               # damaged: compiled afresh ...
    assert _run(PROBE, prefix_env).stdout.split("\n")[1] == "[]"   # ... and written again
