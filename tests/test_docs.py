"""Every document the code and the docs cite is in the repository, every cited section of it
exists, and no path of a developer's machine has leaked into what users and packagers see."""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

# Where citations are read: the package, the docs, the README, the benches, the tests (their
# docstrings cite the docs too), and the files a user edits.
SCANNED_DIRS = ("mocapnav", "docs", "bench", "tests", "configs", "missions")
SCANNED_FILES = ("README.md", "pyproject.toml")
TEXT_SUFFIXES = {".py", ".md", ".toml", ".yaml", ".txt", ".json"}
SKIPPED = {"tests/fixtures", "tests/data"}   # captured third-party bytes, recorded logs

# Names ending in .md that are not documents of this repository: files the code writes.
GENERATED = {"report.md", "campaign.md"}   # written by experiments and campaign

DOC_PATH = re.compile(r"(?<![\w/.-])docs/([\w.-]+\.md)\b")
BARE_MD = re.compile(r"(?<![\w/.-])([\w-]+\.md)\b")
SECTION = re.compile(r"docs/([\w.-]+\.md)\s+section\s+(\d+)")
QUOTED = re.compile(r'docs/([\w.-]+\.md),?\s+\(?"([A-Z][^"\n]*)"')
MACHINE_PATHS = ("/work/", "../shared", "shared/docs", "/home/", "/Users/", "C:\\")


@functools.cache
def _texts() -> list[tuple[str, str]]:
    """Every scanned text file (path relative to the root, text), read once, by the first test
    that asks (not at collection, in every worker)."""
    paths = [ROOT / f for f in SCANNED_FILES]
    for d in SCANNED_DIRS:
        paths += [p for p in (ROOT / d).rglob("*") if p.is_file()]
    out = []
    for p in sorted(paths):
        rel = p.relative_to(ROOT).as_posix()
        if p.suffix not in TEXT_SUFFIXES or "__pycache__" in rel or rel == "tests/test_docs.py":
            continue
        if any(rel.startswith(s + "/") for s in SKIPPED):
            continue
        out.append((rel, p.read_text(encoding="utf-8")))
    return out


def _headings(doc: str) -> list[str]:
    return [line.lstrip("#").strip() for line in (DOCS / doc).read_text(encoding="utf-8")
            .splitlines() if line.startswith("#")]


def test_the_scan_reads_the_citing_files() -> None:
    names = {rel for rel, _ in _texts()}
    assert {"README.md", "mocapnav/codecs/natnet/__init__.py", "docs/experiments.md",
            "docs/protocols.md", "tests/codecs/test_ardrone.py"} <= names


def test_every_cited_doc_exists() -> None:
    missing = [f"{rel}: docs/{name}" for rel, text in _texts() for name in DOC_PATH.findall(text)
               if not (DOCS / name).is_file()]
    assert not missing, "cited documents not in docs/:\n" + "\n".join(missing)


def test_every_bare_md_name_resolves() -> None:
    """A bare ``x.md`` (a relative Markdown link, or a citation without ``docs/``) must be a
    file next to the citing file, at the root, or in docs/ — so "protocols.md" is not left
    naming a file only some developer has."""
    bad = []
    for rel, text in _texts():
        here = (ROOT / rel).parent
        for name in BARE_MD.findall(text):
            if name in GENERATED:
                continue
            if not any((d / name).is_file() for d in (here, ROOT, DOCS)):
                bad.append(f"{rel}: {name}")
    assert not bad, "names of .md files that are not in the repository:\n" + "\n".join(bad)


def test_cited_sections_exist() -> None:
    bad = []
    for rel, text in _texts():
        for doc, number in SECTION.findall(text):
            if not (DOCS / doc).is_file() or not any(
                    h.startswith(f"{number}.") for h in _headings(doc)):
                bad.append(f"{rel}: docs/{doc} section {number}")
        for doc, title in QUOTED.findall(text):
            if not (DOCS / doc).is_file() or not any(
                    h.lower().startswith(title.lower()) for h in _headings(doc)):
                bad.append(f'{rel}: docs/{doc} "{title}"')
    assert not bad, "cited sections that do not exist:\n" + "\n".join(bad)


def test_the_protocol_notes_have_the_four_numbered_sections() -> None:
    numbered = [h for h in _headings("protocols.md") if re.match(r"\d+\. ", h)]
    assert [h.split(" ")[1] for h in numbered] == ["NatNet", "VRPN", "Parrot", "MAVLink"]


@pytest.mark.parametrize("fragment", MACHINE_PATHS)
def test_no_path_of_a_developer_machine(fragment: str) -> None:
    found = [rel for rel, text in _texts() if fragment in text]
    assert not found, f"{fragment!r} appears in {found}"


def test_the_checker_catches_a_bad_citation() -> None:
    """The patterns themselves: a wrong document, section and title are all seen."""
    text = 'see docs/nope.md and docs/protocols.md section 9, docs/simulator.md "Nothing"'
    assert DOC_PATH.findall(text) == ["nope.md", "protocols.md", "simulator.md"]
    assert SECTION.findall(text) == [("protocols.md", "9")]
    assert QUOTED.findall(text) == [("simulator.md", "Nothing")]
    assert not any(h.startswith("9.") for h in _headings("protocols.md"))


# -- docs/architecture.md: every part it names exists, every module is on it -------------------

ARCHITECTURE = DOCS / "architecture.md"
PKG = ROOT / "mocapnav"
FENCE = re.compile(r"^```.*?^```", re.M | re.S)
BACKTICKED = re.compile(r"`([^`\n]+)`")
# a path (lowercase first part, so "I/O" and "ENU/NED" are prose) or a bare module file
PATH = re.compile(r"(?<![\w./<>-])([a-z_][a-z0-9_]*/(?:[a-z0-9_]+/)*[\w.-]*)(?![\w<>/-])")
BARE_PY = re.compile(r"(?<![\w./<>-])([a-z_][a-z0-9_]*\.py)\b")
CAPITALISED = re.compile(r"(?<![\w.])([A-Z][a-z0-9]\w*)\b")
CAMEL = re.compile(r"(?<![\w.])([A-Z][a-z0-9]+(?:[A-Z][a-z0-9]*)+)\b")
DOTTED = re.compile(r"(?<![\w.])([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+)")
# capitalised words in the drawings that are not classes: names of things outside the code
NOT_CLASSES = {"NatNet", "ArduCopter", "ArduPilot", "OptiTrack", "AR.Drone"}
PLACEHOLDER = re.compile(r"\S*<\w+>\S*")   # `<Name>LinkConfig`, `codecs/<name>/`
EXTERNAL_MODULES = {"asyncio", "numpy", "pymavlink", "rich", "yaml", "mcap"}


def _code_spans(text: str) -> tuple[list[str], list[str]]:
    """(the drawings: fenced blocks, the backticked spans of the prose)."""
    fences = FENCE.findall(text)
    prose = FENCE.sub("", text)
    return fences, BACKTICKED.findall(prose)


@functools.cache
def _class_index() -> dict[str, list[tuple[str, ast.ClassDef]]]:
    """Class name -> (its file, its definition), top level only: mocapnav's classes and the
    shared test helpers' (the checklists name ``SimProcess``). Parsed once, when first asked."""
    index: dict[str, list[tuple[str, ast.ClassDef]]] = {}
    for p in [*sorted(PKG.rglob("*.py")), ROOT / "tests" / "helpers.py"]:
        for node in ast.parse(p.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.ClassDef):
                index.setdefault(node.name, []).append((p.relative_to(ROOT).as_posix(), node))
    return index



def _members(cls: ast.ClassDef, seen: frozenset[str] = frozenset()) -> set[str]:
    """What a class has: methods, class attributes, fields, ``self.x`` assigned in its methods,
    and the same of its bases that are mocapnav classes."""
    names: set[str] = set()
    for node in cls.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    for node in ast.walk(cls):
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) else [])
        names.update(t.attr for t in targets if isinstance(t, ast.Attribute)
                     and isinstance(t.value, ast.Name) and t.value.id == "self")
    for base in cls.bases:
        name = base.id if isinstance(base, ast.Name) else getattr(base, "attr", None)
        if name in _class_index() and name not in seen:
            for _, b in _class_index()[name]:
                names |= _members(b, seen | {cls.name})
    return names


def _module_file(dotted: list[str]) -> Path | None:
    parts = dotted[1:] if dotted[0] == "mocapnav" else dotted
    for candidate in (PKG.joinpath(*parts).with_suffix(".py"),
                      PKG.joinpath(*parts, "__init__.py")):
        if candidate.is_file():
            return candidate
    return None


def _top_level_names(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return names


def path_problems(text: str) -> list[str]:
    """Every path in the drawings and backticks (relative to the repository or to mocapnav/)
    and every bare ``x.py`` (a module of mocapnav/) must exist."""
    fences, spans = _code_spans(text)
    bad = []
    for chunk in [*fences, *spans]:
        for found in PATH.findall(chunk):
            rel = found.rstrip(".")
            if not ((ROOT / rel).exists() or (PKG / rel).exists()):
                bad.append(rel)
        bad += [name for name in BARE_PY.findall(chunk)
                if not ((PKG / name).is_file() or (ROOT / name).is_file())]
    return sorted(set(bad))


def class_problems(text: str) -> list[str]:
    """Every class a backtick or a drawing names (``Class``, ``Class.member``,
    ``package.module.Class``) must be a class of mocapnav that has that member."""
    import builtins

    fences, spans = _code_spans(text)
    bad = []

    def check_class(name: str, member: str | None) -> None:
        if name in NOT_CLASSES or hasattr(builtins, name):
            return
        if name not in _class_index():
            bad.append(name)
        elif member is not None and not any(member in _members(c) for _, c in _class_index()[name]):
            bad.append(f"{name}.{member}")

    for chunk, words in [*((f, CAMEL) for f in fences), *((s, CAPITALISED) for s in spans)]:
        chunk = PLACEHOLDER.sub("", chunk)
        dotted_spans = []
        for m in DOTTED.finditer(chunk):
            parts = m.group(1).split(".")
            if m.group(1).startswith(tuple(NOT_CLASSES)):
                dotted_spans.append(m.span())
                continue
            caps = [i for i, part in enumerate(parts) if part[:1].isupper()]
            if not caps or parts[0] in EXTERNAL_MODULES:
                dotted_spans.append(m.span())
                continue
            k = caps[0]
            dotted_spans.append(m.span())
            if k > 0:
                module = _module_file(parts[:k])
                if module is None or parts[k] not in _top_level_names(module):
                    bad.append(".".join(parts[:k + 1]))
                    continue
            check_class(parts[k], parts[k + 1] if k + 1 < len(parts) else None)
        for m in words.finditer(chunk):
            if not any(a <= m.start() < b for a, b in dotted_spans):
                check_class(m.group(1), None)
    return sorted(set(bad))


def test_every_path_the_architecture_names_exists() -> None:
    bad = path_problems(ARCHITECTURE.read_text(encoding="utf-8"))
    assert not bad, "docs/architecture.md names paths that do not exist: " + ", ".join(bad)


def test_every_mocapnav_path_the_docs_name_exists() -> None:
    """The other documents and the README: every ``mocapnav/...`` path and every path into one
    of mocapnav's packages (``core/estimator.py``)."""
    packages = {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    bad = []
    for rel, text in _texts():
        if not (rel.startswith("docs/") or rel == "README.md") or not rel.endswith(".md"):
            continue
        for found in re.findall(r"(?<![\w/.<-])((?:[a-z_]+/)+[a-z0-9_]+\.py)\b", text):
            first = found.split("/")[0]
            if first == "mocapnav":
                ok = (ROOT / found).is_file()
            elif first in packages:
                ok = (PKG / found).is_file()
            else:
                continue
            if not ok:
                bad.append(f"{rel}: {found}")
    assert not bad, "paths of modules that do not exist:\n" + "\n".join(bad)


def test_every_class_the_architecture_names_exists() -> None:
    bad = class_problems(ARCHITECTURE.read_text(encoding="utf-8"))
    assert not bad, ("docs/architecture.md names classes or members mocapnav does not have: "
                     + ", ".join(bad))


def test_every_module_is_on_the_architecture_page() -> None:
    """Each module's one job is written there; a new module gets its line (package
    ``__init__.py`` files re-export and are not listed)."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    named = set(BACKTICKED.findall(FENCE.sub("", text)))
    missing = [rel for p in sorted(PKG.rglob("*.py"))
               if (rel := p.relative_to(PKG).as_posix()) not in named
               and not (p.name == "__init__.py" and p.parent != PKG)]
    assert not missing, ("modules without a line in docs/architecture.md, \"Modules, one job "
                         "each\" (add `path`: its job): " + ", ".join(missing))


def _documented_layers() -> dict[str, set[str]]:
    text = ARCHITECTURE.read_text(encoding="utf-8")
    section = text.split("## Layers", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `([\w.]+)` \|([^|\n]*)\|$", section, re.M)
    return {layer: {x.strip() for x in allowed.split(",") if x.strip()} for layer, allowed in rows}


def test_the_layer_table_is_the_layer_tests() -> None:
    from test_layers import ALLOWED

    assert _documented_layers() == ALLOWED


def test_the_architecture_checks_catch_what_is_gone() -> None:
    """The checkers themselves, on a page naming parts that do not exist."""
    text = ("see `runtime/session.py` and `codecs/natnet/frames.py`, `adapters/natnet.py`,\n"
            "`ArdroneLink.run`, `ArdroneLink.nothing`, `PcmdCommand`, `aio.net.Nowhere`,\n"
            "`sim.servers.natnet.NatNetServerEndpoint`, `asyncio.TaskGroup`, `ExceptionGroup`,\n"
            "`<Name>LinkConfig`, `adapters/<name>.py`, `SimProcess`\n"
            "```\n adapters/natnet.py NatNetSource, sim/endpoints/mavlink.py VehicleSessionX\n"
            " I/O, ENU/NED, NatNet, sans-I/O, vehicle.py\n```\n")
    assert path_problems(text) == ["codecs/natnet/frames.py", "runtime/session.py",
                                   "sim/endpoints/mavlink.py", "vehicle.py"]
    assert class_problems(text) == ["ArdroneLink.nothing", "PcmdCommand", "VehicleSessionX",
                                    "aio.net.Nowhere"]
    assert _documented_layers()["core"] == {"errors"}


XREF = re.compile(r":(?:class|mod|func|meth|attr|data|exc):`~?(mocapnav(?:\.\w+)+)`")


def xref_problems(text: str) -> list[str]:
    """The ``mocapnav.``-qualified cross-references (``:class:`~mocapnav.x.Y```) that name no
    module, or nothing in it (a member a class sets in ``__init__`` counts)."""
    import importlib

    bad = []
    for name in XREF.findall(text):
        parts = name.split(".")
        for k in range(len(parts), 0, -1):
            try:
                obj: object = importlib.import_module(".".join(parts[:k]))
                break
            except ImportError:
                continue
        for i, part in enumerate(parts[k:], k):
            found = getattr(obj, part, None)
            if found is None and isinstance(obj, type) and obj.__name__ in _class_index():
                if any(part in _members(c) for _, c in _class_index()[obj.__name__]):
                    break   # an instance attribute: nothing further to look into
            if found is None:
                bad.append(name)
                break
            obj = found
    return bad


def test_every_qualified_cross_reference_resolves() -> None:
    bad = [f"{rel}: {name}" for rel, text in _texts() if rel.startswith("mocapnav/")
           for name in xref_problems(text)]
    assert not bad, "cross-references to nothing:\n" + "\n".join(bad)


def test_the_shared_notes_are_not_cited() -> None:
    """The notes the project was started from are not in the repository: the code cites
    docs/ instead (docs/simulator.md for the simulator's model)."""
    found = [rel for rel, text in _texts() for note in ("simulator-model", "house-style")
             if note in text]
    assert not found, f"the shared notes are cited in {found}"


def test_the_cross_reference_check_sees_a_gone_name() -> None:
    text = (":class:`~mocapnav.sim.model.ardrone.Vehicle`, :mod:`mocapnav.sim.endpoints`, "
            ":class:`~mocapnav.sim.model.ardrone.ArdroneVehicle`, "
            ":attr:`mocapnav.interfaces.DroneLink.status`")
    assert xref_problems(text) == ["mocapnav.sim.model.ardrone.Vehicle", "mocapnav.sim.endpoints"]


def test_every_document_is_listed_in_the_readme() -> None:
    """A user finds the docs from the README's "Documentation" list."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    listed = readme.split("## Documentation", 1)[1].split("\n## ", 1)[0]
    missing = [p.name for p in sorted(DOCS.glob("*.md")) if f"(docs/{p.name})" not in listed]
    assert not missing, f"docs not in the README's Documentation list: {missing}"
