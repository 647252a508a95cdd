"""mocapnav's two YAML loaders (mocapnav/config.py): ``LibyamlLoader`` (libyaml's C scanner and
parser under PyYAML's composer, the loader wherever PyYAML carries libyaml) and
``PurePythonLoader`` (PyYAML's own, the fallback).

* Every YAML file of the repository reads to the same values (types included: 1, 1.0 and True
  differ).
* On the start of the fuzz suite's mission and config streams: where both accept, the same
  values; where both refuse, both name the file, and where neither refusal is a parser's
  complaint (a duplicate key, nesting, an oversized integer, a constructor's error) the message
  is the same word for word. Where one accepts and the other refuses, the refusal is a
  scanner's or parser's ("not valid YAML (line L, column C)") and such inputs are few: the
  places where libyaml and PyYAML read YAML differently (docs/configuration.md), pinned one
  by one below."""

from __future__ import annotations

import math
from pathlib import Path

import mutate as M
import pytest
import targets as T
import yaml

from mocapnav import config as C
from mocapnav.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted(p for d in ("missions", "configs", "tests", "docs")
               for p in (ROOT / d).rglob("*.yaml"))
STREAM_INPUTS = 600          # per target; the pure-Python loader takes some 4 ms an input

pytestmark = pytest.mark.skipif(not yaml.__with_libyaml__, reason="PyYAML without libyaml")


def _same(a: object, b: object, seen: set[tuple[int, int]] | None = None) -> bool:
    """Equal values of equal types, NaN equal to NaN; aliases may make a document cyclic."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if not isinstance(a, (dict, list)):
        return a == b
    seen = set() if seen is None else seen
    if (id(a), id(b)) in seen:
        return True
    seen.add((id(a), id(b)))
    if isinstance(a, dict):
        return (list(a) == list(b) and all(_same(ka, kb, seen) for ka, kb in zip(a, b))
                and all(_same(a[k], b[k], seen) for k in a))
    return len(a) == len(b) and all(_same(x, y, seen) for x, y in zip(a, b))


def _read(path: Path, loader: type) -> tuple[str, object]:
    try:
        return "value", C.read_yaml(path, loader)
    except ConfigError as e:
        return "error", str(e)


def _parser_complaint(path: Path, message: str) -> bool:
    return message.startswith(f"{path}: not valid YAML (line ")


def _compare(path: Path) -> tuple[str, str]:
    """("same" | "differ" | "read apart", what): ``read apart`` is one loader refusing with a
    parser's complaint what the other accepts."""
    (kind_c, c), (kind_p, p) = _read(path, C.LibyamlLoader), _read(path, C.PurePythonLoader)
    if kind_c == kind_p == "value":
        return (("same", "") if _same(c, p) else
                ("differ", f"values: libyaml {c!r:.200}; pure {p!r:.200}"))
    if kind_c == kind_p == "error":
        assert isinstance(c, str) and isinstance(p, str)
        if not (c.startswith(f"{path}: ") and p.startswith(f"{path}: ")):
            return "differ", f"an error not naming the file: {c!r} / {p!r}"
        if not (_parser_complaint(path, c) or _parser_complaint(path, p)) and c != p:
            return "differ", f"messages: {c!r} / {p!r}"
        return "same", ""
    refusal = c if kind_c == "error" else p
    assert isinstance(refusal, str)
    if not _parser_complaint(path, refusal):
        return "differ", f"libyaml: {kind_c} {c!r:.200}; pure: {kind_p} {p!r:.200}"
    return "read apart", f"{'pure' if kind_c == 'value' else 'libyaml'} refuses: {refusal}"


def test_read_yaml_uses_libyaml_when_pyyaml_has_it() -> None:
    assert C.LOADER is C.LibyamlLoader


@pytest.mark.parametrize("path", FILES, ids=[str(p.relative_to(ROOT)) for p in FILES])
def test_every_yaml_file_of_the_repository_reads_the_same(path: Path) -> None:
    kind, what = _compare(path)
    assert kind == "same", what


def test_the_comparison_tells_values_apart() -> None:
    """True, 1 and 1.0 are three values, NaN is NaN, key order counts."""
    assert _same({"a": [1, 2.5, math.nan]}, {"a": [1, 2.5, math.nan]})
    assert not _same({"a": 1}, {"a": 1.0}) and not _same([True], [1]) and not _same(1, "1")
    assert not _same({"a": 1, "b": 2}, {"b": 2, "a": 1})


@pytest.mark.parametrize("name", ["mission", "config"])
def test_the_fuzz_streams_read_the_same(name: str, tmp_path: Path) -> None:
    target = T.BY_NAME[name]
    corpus, mutators, first = target.corpus(), target.mutators(), target.first()
    rng = M.target_rng(target.name, M.SEED)       # the fuzz suite's own stream, from its start
    differ: list[str] = []
    apart = refused = 0
    for case in range(STREAM_INPUTS):
        data, s, chain = M.mutate(rng, corpus, mutators, target.weights, first)
        if target.fixup is not None and rng.random() < 0.5:
            data = target.fixup(data)
        path = tmp_path / f"case{case}.yaml"
        path.write_bytes(data)
        kind, what = _compare(path)
        refused += _read(path, C.LibyamlLoader)[0] == "error"
        apart += kind == "read apart"
        if kind == "differ":
            differ.append(f"case {case} ({s.name} + {'+'.join(chain)}): {what}\n"
                          f"    input: {data[:200]!r}")
        path.unlink()
    assert not differ, f"{len(differ)} of {STREAM_INPUTS} inputs:\n" + "\n".join(differ[:8])
    assert apart <= 0.04 * STREAM_INPUTS, f"{apart} of {STREAM_INPUTS} read apart"
    assert 0.2 * STREAM_INPUTS < refused < 0.95 * STREAM_INPUTS   # both kinds were compared


# Where the two parsers read the same text apart (docs/configuration.md, "How YAML is read"):
# (text, libyaml's value or None for a refusal, PurePythonLoader's value or None)
APART = [
    # a tab after a value: libyaml takes it into the plain scalar, PyYAML's scanner refuses it
    ("z_m: 1.0\t# note\n", {"z_m": 1.0}, None),
    ("{z_m: 1.0\t, a: 2}\n", {"z_m": 1.0, "a": 2}, None),
    # an escaped lone surrogate: libyaml refuses it, PyYAML makes a string that is not
    # valid Unicode (which no later check of a name would expect)
    ('name: "\\ud800"\n', None, {"name": "\ud800"}),
    # '?' inside a flow mapping's plain value: libyaml reads it as text, PyYAML refuses
    ("{z: -?1.0}\n", {"z": "-?1.0"}, None),
]


@pytest.mark.parametrize("text,libyaml,pure", APART)
def test_where_the_two_parsers_read_apart(text: str, libyaml: object, pure: object,
                                          tmp_path: Path) -> None:
    path = tmp_path / "apart.yaml"
    path.write_text(text, encoding="utf-8")
    for loader, want in ((C.LibyamlLoader, libyaml), (C.PurePythonLoader, pure)):
        kind, got = _read(path, loader)
        if want is None:
            assert kind == "error" and _parser_complaint(path, str(got)), (loader, got)
        else:
            assert kind == "value" and _same(got, want), (loader, got)


@pytest.mark.parametrize("loader", [C.LibyamlLoader, C.PurePythonLoader],
                         ids=["libyaml", "pure"])
def test_a_control_character_is_refused_at_its_line_and_column(loader: type,
                                                               tmp_path: Path) -> None:
    """libyaml counts bytes of UTF-8, PyYAML characters: both said as the character's line
    and column (the é before it is two bytes)."""
    path = tmp_path / "nul.yaml"
    path.write_bytes("name: hé\n  x: a\x01b\n".encode())
    kind, message = _read(path, loader)
    assert kind == "error"
    assert message.startswith(f"{path}: not valid YAML (line 2, column 7): "
                              "unacceptable character #x0001: "), message
    assert "\n" not in message
