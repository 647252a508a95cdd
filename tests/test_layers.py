"""The direction of imports, read from the source with ``ast``: every import of every module
(lazy ones and TYPE_CHECKING ones too) against the table of allowed layer edges, and no import
cycle between mocapnav's modules. The table is the layer picture of docs/architecture.md."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "mocapnav"

# layer -> the layers it may import (besides itself). A layer is a module or package of
# mocapnav; "sim.model" is the simulator's pure model, "sim.autopilot" the simulated autopilots'
# sans-I/O MAVLink side, "sim" its endpoints and peers.
ALLOWED: dict[str, set[str]] = {
    "errors": set(),
    "core": {"errors"},
    "codecs": {"core", "errors"},
    "aio": set(),
    "yaml_binding": {"core", "errors"},
    "files": {"errors"},
    "config": {"core", "yaml_binding", "files", "errors"},
    "mission": {"config", "core", "yaml_binding", "files", "errors"},
    "interfaces": {"aio", "core"},
    "sim.model": {"core", "errors"},      # plain parameters (core/simparams.py), no config
    "sim.autopilot": {"sim.model", "codecs", "core", "errors"},
    "sim": {"sim.autopilot", "sim.model", "aio", "codecs", "core", "config", "mission",
            "interfaces", "errors"},
    "adapters": {"aio", "codecs", "core", "interfaces", "errors"},
    "flightlog": {"version", "config", "mission", "yaml_binding", "core", "errors"},
    "operator": {"aio", "codecs", "core", "interfaces", "errors"},
    "runtime": {"adapters", "sim", "sim.model", "flightlog", "aio", "codecs", "interfaces",
                "config", "mission", "core", "errors", "operator"},
    "analysis": {"runtime", "sim", "sim.model", "flightlog", "config", "mission", "core",
                 "errors"},
    "ui": {"runtime", "mission", "core"},
    "campaign": {"runtime", "analysis", "config", "mission", "yaml_binding", "core", "errors"},
    "cli": {"version", "runtime", "analysis", "campaign", "flightlog", "ui", "aio", "config",
            "mission", "yaml_binding", "core", "errors", "operator"},
    "__main__": {"cli"},
    "version": {"dataclass_code"},
    "dataclass_code": set(),
}
PURE = {"core", "codecs", "sim.autopilot"}   # no I/O, no clock: the house style's first rule
PURE_FORBIDDEN = {"asyncio", "socket", "time", "yaml", "rich", "selectors", "threading"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


MODULES = _modules()


def layer(module: str) -> str:
    """``mocapnav.sim.model.world`` -> "sim.model"; ``mocapnav`` itself -> "version"."""
    bits = module.split(".")[1:]
    if not bits:
        return "version"
    if bits[0] == "sim" and len(bits) > 1 and bits[1] in ("model", "autopilot"):
        return f"sim.{bits[1]}"
    return bits[0]


def imports(module: str, path: Path) -> list[tuple[int, str]]:
    """(line, imported mocapnav module) for every import in ``path``; ``from pkg import sub``
    of a submodule counts as an import of the submodule."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    out: list[tuple[int, str]] = []
    others: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                (out if a.name.startswith("mocapnav") else others).append((node.lineno, a.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("mocapnav"):
                others.append((node.lineno, target))
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                out.append((node.lineno, sub if sub in MODULES else target))
    imports.others[module] = others  # type: ignore[attr-defined]
    return out


imports.others = {}  # type: ignore[attr-defined]


@functools.cache
def edges() -> dict[str, list[tuple[int, str]]]:
    """Every module's imports of mocapnav (``imports.others`` the rest), parsed once, by the
    first test that asks (not at collection, in every worker)."""
    return {m: imports(m, p) for m, p in MODULES.items()}


def test_every_module_is_in_a_layer() -> None:
    unknown = sorted({layer(m) for m in MODULES} - set(ALLOWED))
    assert not unknown, f"modules outside the layer table: {unknown}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_point_down(module: str) -> None:
    me = layer(module)
    bad = [f"line {line}: {module} imports {target} ({layer(target)})"
           for line, target in edges()[module]
           if layer(target) != me and layer(target) not in ALLOWED[me]]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", sorted(m for m in MODULES if layer(m) in PURE))
def test_pure_layers_do_no_io(module: str) -> None:
    edges()
    bad = [f"line {line}: {target}" for line, target in imports.others[module]  # type: ignore
           if target.split(".")[0] in PURE_FORBIDDEN]
    assert not bad, f"{module} imports I/O or clock modules: {bad}"


def test_no_import_cycle_between_modules() -> None:
    graph = {m: {t for _, t in edges()[m] if t != m} for m in MODULES}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for m in sorted(graph):
        if m not in index:
            visit(m)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_table_is_acyclic() -> None:
    """The layer table itself is a direction: no layer reaches itself through others."""
    def reach(start: str) -> set[str]:
        seen: set[str] = set()
        todo = list(ALLOWED[start])
        while todo:
            x = todo.pop()
            if x not in seen:
                seen.add(x)
                todo.extend(ALLOWED[x])
        return seen

    assert not [name for name in ALLOWED if name in reach(name)]


def test_a_wrong_edge_is_caught(tmp_path: Path) -> None:
    """The checker itself: a core module importing the runtime is reported."""
    bad = tmp_path / "bad.py"
    bad.write_text("from mocapnav.runtime.assembly import fly\n", encoding="utf-8")
    found = imports("mocapnav.core.bad", bad)
    assert found == [(1, "mocapnav.runtime.assembly")]
    assert layer(found[0][1]) not in ALLOWED["core"]


def _loaded_after_import(module: str) -> set[str]:
    import subprocess
    import sys
    code = f"import sys, {module}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=PKG.parent)
    return set(out.stdout.split())


MODEL_MODULES = sorted([m for m in MODULES if layer(m) == "sim.model"]
                       + ["mocapnav.core.simparams"])


def test_the_model_modules_are_found() -> None:
    assert {"mocapnav.sim.model.ardrone", "mocapnav.sim.model.simulator",
            "mocapnav.sim.model.world"} <= set(MODEL_MODULES)


@pytest.mark.parametrize("module", MODEL_MODULES)
def test_pure_model_loads_no_yaml(module: str) -> None:
    """What the table says, at run time: each of the model's modules (the AR.Drone and
    multicopter models, the simulator that assembles them, their parameters) loads neither
    YAML nor the config and mission files (a fresh interpreter, so nothing else has imported
    them first)."""
    loaded = _loaded_after_import(module)
    assert not {"yaml", "mocapnav.config", "mocapnav.mission"} & loaded
