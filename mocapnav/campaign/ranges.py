"""Command-line ranges: seed lists (``0-63``, ``0,3,5-9``) and ``A-B`` option ranges."""

from __future__ import annotations

import re

from mocapnav.core.checked import SEED_MAX
from mocapnav.errors import ConfigError

_SEED_PART = re.compile(r"^\s*(\d+)\s*(?:-\s*(\d+)\s*)?$")
_NUM = r"[+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_RANGE = re.compile(rf"^\s*({_NUM})\s*(?:-\s*({_NUM})\s*)?$")
SEEDS_MAX_COUNT = 1_000_000
"""More runs than any campaign needs: a typo such as ``0-4294967295`` is refused, not planned."""


def parse_seeds(text: str, option: str = "--seeds") -> tuple[int, ...]:
    """``"0-63"``, ``"7"``, ``"0,3,5-9"`` -> the seeds in ascending order, each once.

    Raises ConfigError naming ``option`` for anything else (a descending range, a seed outside
    0..SEED_MAX, an empty item)."""
    seeds: set[int] = set()
    for part in text.split(","):
        m = _SEED_PART.match(part)
        if m is None:
            raise ConfigError(f"{option}: expected seeds such as 0-63 or 0,3,5-9, got {text!r}")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise ConfigError(f"{option}: {part.strip()}: expected a range low-high, got "
                              f"{lo} > {hi}")
        if hi > SEED_MAX:
            raise ConfigError(f"{option}: expected seeds from 0 to {SEED_MAX}, got {hi}")
        if hi - lo + 1 + len(seeds) > SEEDS_MAX_COUNT:
            raise ConfigError(f"{option}: expected at most {SEEDS_MAX_COUNT} seeds")
        seeds.update(range(lo, hi + 1))
    return tuple(sorted(seeds))


def format_seeds(seeds: tuple[int, ...]) -> str:
    """The inverse of :func:`parse_seeds`, compact: (0, 1, 2, 5) -> ``"0-2,5"``."""
    parts: list[str] = []
    i = 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ",".join(parts)


def parse_range(text: str, option: str, integer: bool = False,
                lo_min: float = 0.0, hi_max: float | None = None) -> tuple[float, float]:
    """``"2-5"`` -> (2, 5); ``"0.4"`` -> (0.4, 0.4). Bounds inclusive; ConfigError naming
    ``option`` when malformed, descending or outside ``lo_min..hi_max``."""
    m = _RANGE.match(text)
    if m is None:
        raise ConfigError(f"{option}: expected a number or a range A-B, got {text!r}")
    lo = float(m.group(1))
    hi = float(m.group(2)) if m.group(2) is not None else lo
    if integer and (lo != int(lo) or hi != int(hi)):
        raise ConfigError(f"{option}: expected whole numbers, got {text!r}")
    if hi < lo:
        raise ConfigError(f"{option}: expected a range low-high, got {lo:g} > {hi:g}")
    if lo < lo_min or (hi_max is not None and hi > hi_max):
        top = "" if hi_max is None else f" to {hi_max:g}"
        raise ConfigError(f"{option}: expected values from {lo_min:g}{top}, got {text!r}")
    return (int(lo), int(hi)) if integer else (lo, hi)
