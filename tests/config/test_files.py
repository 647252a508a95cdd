"""Reading a config, mission or navigation-list file: every bad file is a ConfigError that names
it, from load_config, load_mission (YAML and .txt) and the helper alike."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

from mocapnav.config import load_config
from mocapnav.errors import ConfigError
from mocapnav.files import MAX_FILE_BYTES, read_text_file
from mocapnav.mission import load_mission

LOADERS: dict[str, Callable[[Path], object]] = {
    "helper": read_text_file,
    "config": load_config,
    "mission": load_mission,
}


def _refused(load: Callable[[Path], object], path: Path) -> str:
    with pytest.raises(ConfigError) as e:
        load(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: "), msg
    return msg


@pytest.mark.parametrize("loader", LOADERS)
@pytest.mark.parametrize("suffix", [".yaml", ".txt"])
def test_missing_file(tmp_path: Path, loader: str, suffix: str) -> None:
    msg = _refused(LOADERS[loader], tmp_path / f"nope{suffix}")
    assert msg.endswith(": file not found")


@pytest.mark.parametrize("loader", LOADERS)
def test_directory(tmp_path: Path, loader: str) -> None:
    d = tmp_path / "dir.yaml"
    d.mkdir()
    assert _refused(LOADERS[loader], d).endswith(": expected a file, got a directory")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs POSIX permissions and a user root's reads do not obey")
@pytest.mark.parametrize("loader", LOADERS)
def test_unreadable(tmp_path: Path, loader: str) -> None:
    p = tmp_path / "secret.yaml"
    p.write_text("name: t\n")
    p.chmod(0)
    try:
        assert _refused(LOADERS[loader], p).endswith(": cannot read: permission denied")
    finally:
        p.chmod(0o600)


@pytest.mark.parametrize("loader", LOADERS)
@pytest.mark.parametrize("suffix", [".yaml", ".txt"])
def test_not_utf8_names_byte_and_line(tmp_path: Path, loader: str, suffix: str) -> None:
    p = tmp_path / f"latin1{suffix}"
    p.write_bytes("name: t\n# caf\u00e9\n".encode("latin-1"))
    msg = _refused(LOADERS[loader], p)
    assert msg.endswith(": expected UTF-8 text, got byte 0xe9 (line 2, offset 13)"), msg


@pytest.mark.parametrize("loader", LOADERS)
def test_too_large(tmp_path: Path, loader: str) -> None:
    p = tmp_path / "huge.yaml"
    p.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    msg = _refused(LOADERS[loader], p)
    assert msg.endswith(f": expected at most {MAX_FILE_BYTES} bytes, got {MAX_FILE_BYTES + 1}")


def test_at_the_cap_is_read(tmp_path: Path) -> None:
    p = tmp_path / "big.yaml"
    p.write_bytes(b"#" * MAX_FILE_BYTES)
    assert len(read_text_file(p)) == MAX_FILE_BYTES
    assert load_config(p) is not None


def test_newlines_normalised_and_bom_kept_for_yaml(tmp_path: Path) -> None:
    p = tmp_path / "crlf.yaml"
    p.write_bytes(b"\xef\xbb\xbfdrone:\r\n  rigid_body: quad\r\n")
    assert read_text_file(p) == "\ufeffdrone:\n  rigid_body: quad\n"
    assert load_config(p).drone.rigid_body == "quad"


def test_navigation_list_named_by_mission_is_read_the_same_way(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text("name: t\nnavigation_list: wps\n")
    (tmp_path / "wps").mkdir()
    with pytest.raises(ConfigError) as e:
        load_mission(tmp_path / "m.yaml")
    msg = str(e.value)
    assert msg == f"{tmp_path / 'wps'}: expected a file, got a directory"


def test_a_signing_key_file_is_read_as_hex_or_raw_and_refused_otherwise(tmp_path) -> None:
    from mocapnav.errors import ConfigError
    from mocapnav.files import read_signing_key

    key = bytes(range(32))
    (tmp_path / "hex").write_text(key.hex().upper() + "\n")
    (tmp_path / "raw").write_bytes(key)
    (tmp_path / "short").write_text("abcd\n")
    assert read_signing_key(tmp_path / "hex", "k") == key
    assert read_signing_key(tmp_path / "raw", "k") == key
    for name, said in (("short", "got 5 bytes"), ("none", "file not found"),
                       (".", "expected a file")):
        with pytest.raises(ConfigError) as e:
            read_signing_key(tmp_path / name, "link.mavlink.signing_key_file")
        assert str(e.value).startswith("link.mavlink.signing_key_file: ") and said in str(e.value)
        if name == "short":
            assert "expected a 32-byte MAVLink signing key (32 raw bytes or 64 hex digits)" \
                in str(e.value)
