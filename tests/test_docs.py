"""Every document the code and the docs cite is in the repository, every cited section of it
exists, and no path of a developer's machine has leaked into what users and packagers see."""

from __future__ import annotations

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
GENERATED = {"report.md"}

DOC_PATH = re.compile(r"(?<![\w/.-])docs/([\w.-]+\.md)\b")
BARE_MD = re.compile(r"(?<![\w/.-])([\w-]+\.md)\b")
SECTION = re.compile(r"docs/([\w.-]+\.md)\s+section\s+(\d+)")
QUOTED = re.compile(r'docs/([\w.-]+\.md),?\s+\(?"([A-Z][^"\n]*)"')
MACHINE_PATHS = ("/work/", "../shared", "shared/docs", "/home/", "/Users/", "C:\\")


def _texts() -> list[tuple[str, str]]:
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


TEXTS = _texts()


def _headings(doc: str) -> list[str]:
    return [line.lstrip("#").strip() for line in (DOCS / doc).read_text(encoding="utf-8")
            .splitlines() if line.startswith("#")]


def test_the_scan_reads_the_citing_files() -> None:
    names = {rel for rel, _ in TEXTS}
    assert {"README.md", "mocapnav/codecs/natnet/__init__.py", "docs/experiments.md",
            "docs/protocols.md", "tests/codecs/test_ardrone.py"} <= names


def test_every_cited_doc_exists() -> None:
    missing = [f"{rel}: docs/{name}" for rel, text in TEXTS for name in DOC_PATH.findall(text)
               if not (DOCS / name).is_file()]
    assert not missing, "cited documents not in docs/:\n" + "\n".join(missing)


def test_every_bare_md_name_resolves() -> None:
    """A bare ``x.md`` (a relative Markdown link, or a citation without ``docs/``) must be a
    file next to the citing file, at the root, or in docs/ — so "protocols.md" is not left
    naming a file only some developer has."""
    bad = []
    for rel, text in TEXTS:
        here = (ROOT / rel).parent
        for name in BARE_MD.findall(text):
            if name in GENERATED:
                continue
            if not any((d / name).is_file() for d in (here, ROOT, DOCS)):
                bad.append(f"{rel}: {name}")
    assert not bad, "names of .md files that are not in the repository:\n" + "\n".join(bad)


def test_cited_sections_exist() -> None:
    bad = []
    for rel, text in TEXTS:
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
    found = [rel for rel, text in TEXTS if fragment in text]
    assert not found, f"{fragment!r} appears in {found}"


def test_the_checker_catches_a_bad_citation() -> None:
    """The patterns themselves: a wrong document, section and title are all seen."""
    text = 'see docs/nope.md and docs/protocols.md section 9, docs/simulator.md "Nothing"'
    assert DOC_PATH.findall(text) == ["nope.md", "protocols.md", "simulator.md"]
    assert SECTION.findall(text) == [("protocols.md", "9")]
    assert QUOTED.findall(text) == [("simulator.md", "Nothing")]
    assert not any(h.startswith("9.") for h in _headings("protocols.md"))
