"""Reading a user's text file (config, mission, navigation list): the one place that decides
what a bad file is and how the error says so.

Every error is a :class:`ConfigError` whose message starts with the file's path, as the CLI
prints it: ``missions/x.yaml: file not found``.
"""

from __future__ import annotations

import os
from pathlib import Path

from mocapnav.errors import ConfigError

MAX_FILE_BYTES = 4 * 1024 * 1024
"""Largest config or mission file read: far beyond any real one (a navigation list of 10 000
waypoints is about 0.5 MB), small enough that a wrong file (a flight log, a disk image) is
refused at once instead of being parsed for minutes."""


def read_text_file(path: Path, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of ``path``, newlines normalised to ``\\n`` (as ``Path.read_text``).

    Refused with a :class:`ConfigError` naming the file: a missing file, a directory, a file
    that cannot be opened or read (permissions), more than ``max_bytes`` bytes, bytes that are
    not UTF-8."""
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: expected a file, got a directory") from None
    except PermissionError:
        raise ConfigError(f"{path}: cannot read: permission denied") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror or e}") from None
    if len(data) > max_bytes:
        raise ConfigError(f"{path}: expected at most {max_bytes} bytes, got {_size(path)}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise ConfigError(f"{path}: expected UTF-8 text, got byte 0x{data[e.start]:02x} "
                          f"(line {line}, offset {e.start})") from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _size(path: Path) -> str:
    """The file's size for the message; "more" for a pipe or device, whose size is unknown."""
    try:
        size = os.stat(path).st_size
    except OSError:
        return "more"
    return f"{size}" if size > MAX_FILE_BYTES else "more"


SIGNING_KEY_BYTES = 32


def read_signing_key(path: Path, where: str) -> bytes:
    """The MAVLink 2 signing secret in ``path``: 32 raw bytes, or 64 hex digits (surrounding
    whitespace allowed). Refused with a :class:`ConfigError` naming ``where`` (the config key
    or option), the file and what was expected."""
    try:
        with open(path, "rb") as f:
            data = f.read(4097)
    except FileNotFoundError:
        raise ConfigError(f"{where}: {path}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{where}: {path}: expected a file, got a directory") from None
    except OSError as e:
        raise ConfigError(f"{where}: {path}: cannot read: {e.strerror or e}") from None
    text = data.strip()
    if len(text) == 2 * SIGNING_KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(data) == SIGNING_KEY_BYTES:
        return data
    raise ConfigError(f"{where}: {path}: expected a 32-byte MAVLink signing key (32 raw bytes "
                      f"or 64 hex digits), got {len(data)} bytes")
