"""The fuzz suite's seed, slice and time budget, and its byte-level mutators.

Shared by the tests beside this file and by ``bench/fuzz.py``: the CI slice is the first
``ci_cases()`` inputs of exactly the stream the bench runs with the same seed, so a failure
found by either reproduces in the other.

An input is one :class:`Seed` (a real captured fixture, or a valid encoding made with the
codec's own encoder) changed by one to three mutators. Every mutator is a function
``(rng, data, seed, corpus) -> bytes``; randomness comes only from the numpy ``Generator``
passed in. The field mutators (``length``, ``float``) rewrite a field the seed's walker found
(a length or count, a float) and so run first, while its offsets are still true.
"""

from __future__ import annotations

import math
import os
import re
import struct
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

SEED = 20251216
"""The seed of every target's input stream (``bench/fuzz.py --seed`` changes it)."""
CI_CASES = 10_000
"""Inputs in the CI slice, over all targets together (split evenly between them)."""
CI_CASES_ENV = "MOCAPNAV_FUZZ_CASES"
"""Environment variable that overrides :data:`CI_CASES` for a longer local run."""
BENCH_INPUTS = 1_000_000
"""Inputs per target of ``bench/fuzz.py`` by default."""
BUDGET_S = 0.010
"""No single input may take longer; one over it is run once more before it counts (a garbage
collection or the scheduler can stretch any one call)."""
MAX_GROWTH = 64
"""Most bytes one insert or duplicate adds: inputs stay near their seed's size, so the time
budget measures the decoder, not the input's length."""

TEXT_INT = "text-int"        # a decimal integer in a text format
TEXT_FLOAT = "text-float"    # a decimal number in a text format
AT_FLOAT = "at-float"        # an AT command float: its float32 bits as a signed decimal int32


def ci_cases(n_targets: int) -> int:
    """Inputs per target in the CI slice."""
    total = int(os.environ.get(CI_CASES_ENV, CI_CASES))
    return max(1, total // max(1, n_targets))


def target_rng(name: str, seed: int = SEED) -> np.random.Generator:
    """The input stream of one target: independent of the other targets and of their order."""
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


@dataclass(frozen=True, slots=True)
class Field:
    """A field of a seed: ``fmt`` a struct format (``"<i"``, ``">d"``) or one of the text
    kinds above; ``size`` its length in bytes."""

    offset: int
    fmt: str
    size: int = 0

    @classmethod
    def of(cls, offset: int, fmt: str) -> Field:
        return cls(offset, fmt, struct.calcsize(fmt))


@dataclass(frozen=True, slots=True)
class Seed:
    """One valid input. ``kind`` is what the target needs besides the bytes (a NatNet
    version, "lob" for a VRPN connect request, ...). ``lengths`` are its length and count
    fields, ``floats`` its float fields, ``parts`` structural units a target's own mutators
    rewrite (MCAP records, ...)."""

    name: str
    data: bytes
    kind: str = ""
    lengths: tuple[Field, ...] = ()
    floats: tuple[Field, ...] = ()
    parts: tuple[Field, ...] = ()
    valid: bool = True      # False: a seed the target must reject (a frame read as another
    #                         version); the loop checks that too before it mutates anything


Mutator = Callable[[np.random.Generator, bytes, Seed, Sequence[Seed]], bytes]


def _int(rng: np.random.Generator, lo: int, hi: int) -> int:
    """Uniform in lo..hi-1."""
    return int(rng.integers(lo, hi))


def _pick(rng: np.random.Generator, items: Sequence):
    return items[_int(rng, 0, len(items))]


# -- byte mutators ------------------------------------------------------------------------------

def bit_flip(rng: np.random.Generator, data: bytes, seed: Seed, corpus: Sequence[Seed]) -> bytes:
    """One to eight bits flipped."""
    if not data:
        return data
    buf = bytearray(data)
    for _ in range(_int(rng, 1, 9)):
        bit = _int(rng, 0, len(buf) * 8)
        buf[bit >> 3] ^= 1 << (bit & 7)
    return bytes(buf)


def _piece(rng: np.random.Generator, alphabet: Sequence[bytes]) -> bytes:
    if alphabet and rng.random() < 0.8:
        return b"".join(_pick(rng, alphabet) for _ in range(_int(rng, 1, 4)))
    return rng.bytes(_int(rng, 1, 17))


def insert(alphabet: Sequence[bytes] = ()) -> Mutator:
    """Bytes inserted somewhere: random ones, or tokens of the format's ``alphabet``."""
    def insert(rng: np.random.Generator, data: bytes, seed: Seed,
               corpus: Sequence[Seed]) -> bytes:
        at = _int(rng, 0, len(data) + 1)
        return data[:at] + _piece(rng, alphabet)[:MAX_GROWTH] + data[at:]
    return insert


def replace(alphabet: Sequence[bytes] = ()) -> Mutator:
    """A few bytes overwritten with random ones or with tokens of the ``alphabet``."""
    def replace(rng: np.random.Generator, data: bytes, seed: Seed,
                corpus: Sequence[Seed]) -> bytes:
        piece = _piece(rng, alphabet)[:MAX_GROWTH]
        at = _int(rng, 0, len(data) + 1)
        return data[:at] + piece + data[at + len(piece):]
    return replace


def delete(rng: np.random.Generator, data: bytes, seed: Seed, corpus: Sequence[Seed]) -> bytes:
    """A span of 1..16 bytes deleted."""
    at = _int(rng, 0, len(data) + 1)
    return data[:at] + data[at + _int(rng, 1, 17):]


def duplicate(rng: np.random.Generator, data: bytes, seed: Seed,
              corpus: Sequence[Seed]) -> bytes:
    """A span of the input repeated in place (a resent or doubled record)."""
    if not data:
        return data
    at = _int(rng, 0, len(data))
    span = data[at:at + _int(rng, 1, MAX_GROWTH + 1)]
    return data[:at] + span + data[at:]


def truncate(rng: np.random.Generator, data: bytes, seed: Seed, corpus: Sequence[Seed]) -> bytes:
    """Cut at any byte (a short read, a log cut by a crash)."""
    return data[:_int(rng, 0, len(data) + 1)]


def splice(rng: np.random.Generator, data: bytes, seed: Seed, corpus: Sequence[Seed]) -> bytes:
    """The head of this input and the tail of another seed: no longer than the longer one."""
    other = _pick(rng, corpus).data
    at = _int(rng, 0, len(data) + 1)
    start = _int(rng, 0, len(other) + 1)
    return (data[:at] + other[start:])[:max(len(data), len(other))]


# -- field mutators -----------------------------------------------------------------------------

_TEXT_INTS = (b"-1", b"0", b"2147483648", b"-2147483649", b"4294967296",
              b"18446744073709551616", b"-9223372036854775809", b"9" * 30, b"9" * 4301,
              b"1e308", b"+1", b"0x10", b"1_000", b"")
_TEXT_FLOATS = (b"nan", b"NaN", b"-nan", b"inf", b"-inf", b"Infinity", b"-Infinity", b".nan",
                b".inf", b"-.inf", b"1e309", b"-1e309", b"1e-400", b"-0", b"-0.0",
                b"4.9e-324", b"1.7976931348623157e308", b"0x1p3")


def _f32_bits(x: float) -> int:
    return struct.unpack("<i", struct.pack("<f", x))[0]


_AT_FLOATS = tuple(str(v).encode() for v in (
    _f32_bits(math.nan), _f32_bits(-math.nan), _f32_bits(math.inf), _f32_bits(-math.inf),
    0x7F800001,                      # a signalling NaN
    _f32_bits(3.4028234663852886e38), 1, -(2**31), 2**31, -(2**31) - 1)) + (b"9" * 40, b"1.5")


def _struct_floats(fmt: str) -> tuple[bytes, ...]:
    end, code = fmt[0], fmt[-1]
    values = [math.nan, -math.nan, math.inf, -math.inf, -0.0, 3.4028234663852886e38]
    if code == "d":
        values += [5e-324, 1.7976931348623157e308]
        raw = [bytes.fromhex("7ff0000000000001"), bytes.fromhex("7ff8dead00000000")]
    else:
        values += [1e-45]
        raw = [bytes.fromhex("7f800001"), bytes.fromhex("ffc0dead")]
    packed = [struct.pack(fmt, v) for v in values]
    if end == "<":
        raw = [r[::-1] for r in raw]
    return tuple(packed + raw)


def _extreme_ints(fmt: str, n_data: int) -> list[int]:
    size = struct.calcsize(fmt)
    bits = 8 * size
    signed = fmt[-1].islower()
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    wanted = [0, 1, -1, 2, lo, hi, hi - 1, lo + 1, n_data, n_data + 1, n_data - 1, 0x7F, 0x80,
              0xFF, 0x100, 0x7FFF, 0x8000, 0xFFFF, 0x10000, 2**31 - 1, 2**31, 2**32 - 1, 2**63]
    out = []
    for v in wanted:
        v &= (1 << bits) - 1
        if signed and v > hi:
            v -= 1 << bits
        if lo <= v <= hi and v not in out:
            out.append(v)
    return out


def _rewrite(data: bytes, field: Field, value: bytes) -> bytes:
    return data[:field.offset] + value + data[field.offset + field.size:]


def length_field(max_token: int | None = None) -> Mutator:
    """A length or count field set to an extreme: 0, -1, the type's limits, the input's own
    length; in text also 2**64, a 4301-digit number (past Python's int() limit), ``1e308``,
    ``0x10``. ``max_token`` leaves out longer tokens (for a parser whose time is spent per
    byte, so that the budget measures pathologies, not its speed)."""
    tokens = tuple(t for t in _TEXT_INTS if max_token is None or len(t) <= max_token)

    def length(rng: np.random.Generator, data: bytes, seed: Seed,
               corpus: Sequence[Seed]) -> bytes:
        if not seed.lengths:
            return bit_flip(rng, data, seed, corpus)
        field = _pick(rng, seed.lengths)
        if field.fmt in (TEXT_INT, TEXT_FLOAT, AT_FLOAT):
            return _rewrite(data, field, _pick(rng, tokens))
        value = _pick(rng, _extreme_ints(field.fmt, len(data)))
        return _rewrite(data, field, struct.pack(field.fmt, value))
    return length


def float_field(rng: np.random.Generator, data: bytes, seed: Seed,
                corpus: Sequence[Seed]) -> bytes:
    """A float field set to NaN (quiet, signalling, negative), +-inf, -0, a denormal or the
    largest finite value."""
    if not seed.floats:
        return bit_flip(rng, data, seed, corpus)
    field = _pick(rng, seed.floats)
    if field.fmt == TEXT_FLOAT or field.fmt == TEXT_INT:
        return _rewrite(data, field, _pick(rng, _TEXT_FLOATS))
    if field.fmt == AT_FLOAT:
        return _rewrite(data, field, _pick(rng, _AT_FLOATS))
    return _rewrite(data, field, _pick(rng, _struct_floats(field.fmt)))


FIELD_MUTATORS = frozenset({"length", "float"})
"""Mutators that read the seed's field offsets: they run first, and at most one per input."""


def byte_mutators(alphabet: Sequence[bytes] = (), max_token: int | None = None
                  ) -> dict[str, Mutator]:
    """The generic mutators, by name (the fuzz report names them)."""
    return {"bit_flip": bit_flip, "insert": insert(alphabet), "replace": replace(alphabet),
            "delete": delete, "duplicate": duplicate, "truncate": truncate, "splice": splice,
            "length": length_field(max_token), "float": float_field}


def mutate(rng: np.random.Generator, corpus: Sequence[Seed], mutators: dict[str, Mutator],
           weights: dict[str, float], first: frozenset[str] = FIELD_MUTATORS
           ) -> tuple[bytes, Seed, tuple[str, ...]]:
    """One input: a seed and one (65 %), two or three of ``mutators`` drawn by ``weights``.
    Of those in ``first`` (the ones that read the seed's offsets) at most one is used, and it
    goes first. Returns the bytes, the seed and the names of the mutators applied, in order."""
    names = list(mutators)
    p = np.array([weights.get(n, 1.0) for n in names], dtype=float)
    seed = _pick(rng, corpus)
    r = rng.random()
    size = 1 + (r < 0.35) + (r < 0.1)   # mostly one: most of the input stays valid
    drawn = [names[i] for i in rng.choice(len(names), size=size, p=p / p.sum())]
    chain = tuple([n for n in drawn if n in first][:1] + [n for n in drawn if n not in first])
    data = seed.data
    for name in chain:
        data = mutators[name](rng, data, seed, corpus)
    return data, seed, chain


# -- text helpers -------------------------------------------------------------------------------

_NUMBER = re.compile(rb"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?![\w.])")


def text_numbers(data: bytes, start: int = 0) -> tuple[tuple[Field, ...], tuple[Field, ...]]:
    """(integer tokens, decimal tokens) of a text: the length and float fields of a text
    format, as spans."""
    ints, floats = [], []
    for m in _NUMBER.finditer(data, start):
        tok = m.group()
        field = Field(m.start(), TEXT_FLOAT, len(tok))
        if re.fullmatch(rb"[-+]?\d+", tok):
            ints.append(Field(m.start(), TEXT_INT, len(tok)))
        floats.append(field)
    return tuple(ints), tuple(floats)


def data_cuts(data: bytes, max_pieces: int = 3) -> list[bytes]:
    """``data`` split into 1..max_pieces pieces at points derived from its own bytes, so a
    saved input alone reproduces how a stream target was fed it."""
    h = zlib.crc32(data)
    pieces = 1 + h % max_pieces
    cuts = sorted({(h >> (8 * i + 4)) % (len(data) + 1) for i in range(pieces - 1)})
    bounds = [0, *cuts, len(data)]
    return [data[a:b] for a, b in zip(bounds, bounds[1:], strict=False)]
