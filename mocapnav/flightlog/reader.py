"""Read and export flight logs (see docs/flight-log.md); the CLI's ``mocapnav log`` uses these.

The reader walks the file's top-level MCAP records itself, checking each record's length
against the bytes that are really there before handing it to the ``mcap`` library's record
parsers. So a log cut at any byte (a crash, a power loss, a copy of a log still being
written) yields every record that is complete and then stops, without an exception and
without ever allocating what a garbled length asks for. The writer's logs are zstd chunks
(older ones, and ``chunked=False``, top-level messages): a cut inside a chunk loses that chunk
and nothing before it. A chunk is decompressed only if the size it declares is at most
:data:`MAX_CHUNK_BYTES`, and never into more than that size: the declared size (and a zstd
frame's own content size) is checked, not trusted, so a hostile file cannot make the reader
allocate without bound.

Whatever the bytes, the reader raises only :class:`LogReadError` (a :class:`FlightLogError` and a
:class:`ConfigError`: bad input, exit 2 from the CLI; and its subclass
:class:`NotAFlightLog`). Payloads are JSON as RFC 8259 has it, into finite doubles: the
``NaN`` and ``Infinity`` that Python's ``json`` would accept, and numbers like ``1e999``,
make a record damaged (the writer logs non-finite floats as null). A payload nested deeper
than :data:`MAX_PAYLOAD_DEPTH` levels is refused with an error, rather than left to exhaust
the interpreter's recursion limit in whatever walks it next.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import math
import os
import re
import struct
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata
from mcap.stream_reader import breakup_chunk

from mocapnav.core.types import VehicleSample
from mocapnav.flightlog.foxglove import TOPIC_PREFIX
from mocapnav.flightlog.writer import (
    HEADER_NAME,
    MESSAGE_ENCODING,
    FlightLogError,
    LogReadError,
    NotAFlightLog,
)

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")         # opcode, body length
_MESSAGE_HEAD = struct.Struct("<HIQQ")      # channel id, sequence, log time, publish time
T_S_COLUMN = "t_s"
PAYLOAD_T_S_COLUMN = "payload_t_s"           # a payload's own "t_s" field, renamed in CSVs
MAX_PAYLOAD_DEPTH = 32   # the writer's payloads nest 4 deep; Python's recursion limit is ~1000
MAX_CHUNK_BYTES = 64 << 20   # uncompressed; the writer's are <= 4 MiB, `mcap` tools' 4-8 MiB
_READ_STEP = 1 << 20
_OPEN_BRACKETS = (b"[", b"{")

__all__ = ["FlightLogError", "LogReadError", "LogReader", "LogRecord", "NotAFlightLog", "csv_name",
           "csv_names", "export_csv", "flatten", "log_header", "read_log"]


def _not_json(constant: str) -> Any:
    raise ValueError(f"{constant} is not JSON")


def _finite_float(text: str) -> float:
    x = float(text)
    if x - x != 0.0:  # inf (1e999 is JSON, but no double) or NaN
        raise ValueError(f"{text[:20]} is out of a double's range")
    return x


# RFC 8259 JSON, into finite doubles: json.loads alone turns NaN, Infinity and 1e999 into
# non-finite floats
_JSON = json.JSONDecoder(parse_constant=_not_json, parse_float=_finite_float)


def _loads(data: bytes | str) -> Any:
    """``data`` as JSON; ValueError if it is not JSON (or not UTF-8), RecursionError if it
    nests deeper than the C scanner can go."""
    if isinstance(data, bytes):
        data = data.decode("utf-8")  # UnicodeDecodeError is a ValueError
    return _JSON.decode(data)


class _Damaged(ValueError):
    """A chunk that cannot be decoded within the limits (counted as skipped, not raised)."""


def decompress_chunk(compression: str, data: bytes, uncompressed_size: int,
                     limit: int = MAX_CHUNK_BYTES) -> bytes:
    """A chunk's records: ``data`` decompressed into exactly ``uncompressed_size`` bytes.
    Raises ValueError if that size is over ``limit``, if the data holds less or more than it
    declares, or if it is not valid zstd/lz4; never allocates much more than ``limit``."""
    if uncompressed_size > limit:
        raise _Damaged(f"chunk of {uncompressed_size} bytes uncompressed, over the limit of "
                       f"{limit}")
    if compression == "":
        out = data
    elif compression == "zstd":
        import zstandard

        # streaming with a read limit: one-shot decompress() would allocate whatever the
        # frame header claims as its content size
        dctx = zstandard.ZstdDecompressor(max_window_size=1 << max(10, (limit - 1).bit_length()))
        parts: list[bytes] = []
        got = 0
        try:
            with dctx.stream_reader(data, read_across_frames=True) as r:
                while got <= uncompressed_size:
                    part = r.read(min(_READ_STEP, uncompressed_size + 1 - got))
                    if not part:
                        break
                    parts.append(part)
                    got += len(part)
        except zstandard.ZstdError as e:
            raise _Damaged(f"zstd: {e}") from None
        out = b"".join(parts)
    elif compression == "lz4":
        import lz4.frame

        try:
            out = lz4.frame.LZ4FrameDecompressor().decompress(data,
                                                             max_length=uncompressed_size + 1)
        except RuntimeError as e:
            raise _Damaged(f"lz4: {e}") from None
    else:
        raise _Damaged(f"unknown chunk compression {compression[:20]!r}")
    if len(out) != uncompressed_size:
        raise _Damaged(f"chunk declares {uncompressed_size} bytes, holds "
                       f"{'more' if len(out) > uncompressed_size else len(out)}")
    return out


def _depth_over(value: Any, limit: int) -> bool:
    """Whether ``value`` nests lists and dicts more than ``limit`` deep (iterative)."""
    stack = [(value, 1)]
    while stack:
        v, depth = stack.pop()
        if isinstance(v, dict):
            v = list(v.values())
        elif not isinstance(v, list):
            continue
        if depth > limit:
            return True
        stack.extend((x, depth + 1) for x in v if isinstance(x, (dict, list)))
    return False


@dataclass(frozen=True, slots=True)
class LogRecord:
    """One logged message: its channel, its log time (daemon clock, s) and the JSON payload."""

    channel: str
    t_s: float
    payload: dict[str, Any]


class LogReader:
    """Iterates a flight log's messages in file order.

    Constructing it checks the file is MCAP (raises :class:`NotAFlightLog` if not, or
    :class:`FlightLogError` if it cannot be read). After iterating: :attr:`finished` is true
    when the writer closed the log properly, :attr:`truncated_at` is the byte offset of the
    incomplete record the file ends with (None if it ends on a record boundary), and
    :attr:`skipped` counts complete records that could not be decoded (damage, not a cut)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.finished = False
        self.truncated_at: int | None = None
        self.skipped = 0
        with self._open() as f:
            head = f.read(len(MAGIC) + _RECORD_HEAD.size)
        self._check_start(head)

    def _open(self) -> IO[bytes]:
        try:
            return open(self.path, "rb")
        except FileNotFoundError:
            raise LogReadError(f"{self.path}: file not found") from None
        except OSError as e:
            raise LogReadError(f"{self.path}: cannot read: {e}") from None

    def _check_start(self, head: bytes) -> None:
        magic = head[:len(MAGIC)]
        # a log cut inside its first bytes is an empty log, not a foreign file
        if magic != MAGIC[:len(magic)]:
            raise NotAFlightLog(f"{self.path}: not an MCAP file (expected the MCAP magic "
                                f"{MAGIC!r} at offset 0, got {magic!r})")
        rest = head[len(MAGIC):]
        if len(rest) >= 1 and rest[0] != Opcode.HEADER:
            raise NotAFlightLog(f"{self.path}: not an MCAP file (the record at offset 8 has "
                                f"opcode {rest[0]:#04x}, expected a Header)")

    def _records(self) -> Iterator[tuple[int, bytes, int]]:
        """The complete top-level records, (opcode, body, offset), up to the end or the cut."""
        with self._open() as f:
            size = os.fstat(f.fileno()).st_size  # a file still growing is read to here
            f.seek(len(MAGIC))
            pos = len(MAGIC)
            while True:
                head = f.read(_RECORD_HEAD.size)
                if len(head) < _RECORD_HEAD.size:
                    if head and pos < size:
                        self.truncated_at = pos
                    return
                opcode, length = _RECORD_HEAD.unpack(head)
                if length > size - pos - _RECORD_HEAD.size:
                    self.truncated_at = pos
                    return
                body = f.read(length)
                if len(body) < length:
                    self.truncated_at = pos
                    return
                yield opcode, body, pos
                pos += _RECORD_HEAD.size + length

    def __iter__(self) -> Iterator[LogRecord]:
        channels: dict[int, str] = {}
        for opcode, body, pos in self._records():
            if opcode == Opcode.MESSAGE:
                if len(body) < _MESSAGE_HEAD.size:
                    self.skipped += 1
                    continue
                cid, _, log_time, _ = _MESSAGE_HEAD.unpack_from(body)
                record = self._message(channels, cid, log_time, body[_MESSAGE_HEAD.size:], pos)
                if record is not None:
                    yield record
            elif opcode == Opcode.CHANNEL:
                self._channel(channels, body)
            elif opcode == Opcode.CHUNK:
                # the writer's default; older logs and chunked=False have none
                yield from self._chunk(channels, body, pos)
            elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
                self.finished = True
                return

    def _channel(self, channels: dict[int, str], body: bytes) -> None:
        try:
            ch = Channel.read(ReadDataStream(io.BytesIO(body)))
        except Exception:  # noqa: BLE001 - any parse failure of a complete record is damage
            self.skipped += 1
            return
        if ch.message_encoding != MESSAGE_ENCODING:
            raise NotAFlightLog(f"{self.path}: channel {ch.topic!r} has message encoding "
                                f"{ch.message_encoding!r}; a flight log has only "
                                f"{MESSAGE_ENCODING!r} channels")
        channels[ch.id] = ch.topic

    def _message(self, channels: dict[int, str], cid: int, log_time_ns: int,
                 data: bytes, pos: int) -> LogRecord | None:
        topic = channels.get(cid)
        if topic is None:
            self.skipped += 1
            return None
        try:
            payload = _loads(data)
            too_deep = (sum(map(data.count, _OPEN_BRACKETS)) > MAX_PAYLOAD_DEPTH
                        and _depth_over(payload, MAX_PAYLOAD_DEPTH))
        except ValueError:  # JSONDecodeError, UnicodeDecodeError, NaN/Infinity
            self.skipped += 1
            return None
        except RecursionError:  # deeper than the C scanner goes
            too_deep = True
        if too_deep:
            raise LogReadError(f"{self.path}: the {topic} message at byte {pos}: its JSON "
                               f"payload nests deeper than {MAX_PAYLOAD_DEPTH} levels; "
                               "no flight log's does")
        if not isinstance(payload, dict):
            self.skipped += 1
            return None
        return LogRecord(topic, log_time_ns / 1e9, payload)

    def _chunk(self, channels: dict[int, str], body: bytes, pos: int) -> Iterator[LogRecord]:
        try:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
            raw = decompress_chunk(chunk.compression, chunk.data, chunk.uncompressed_size)
            chunk = Chunk(compression="", data=raw, message_end_time=chunk.message_end_time,
                          message_start_time=chunk.message_start_time,
                          uncompressed_crc=chunk.uncompressed_crc,
                          uncompressed_size=chunk.uncompressed_size)
            inner = breakup_chunk(chunk, validate_crc=True)
        except Exception:  # noqa: BLE001 - CRC, decompression or parse failure: damage
            self.skipped += 1
            return
        for rec in inner:
            if isinstance(rec, Channel):
                if rec.message_encoding != MESSAGE_ENCODING:
                    raise NotAFlightLog(f"{self.path}: channel {rec.topic!r} has message "
                                        f"encoding {rec.message_encoding!r}")
                channels[rec.id] = rec.topic
            elif isinstance(rec, Message):
                record = self._message(channels, rec.channel_id, rec.log_time, rec.data, pos)
                if record is not None:
                    yield record

    def header(self) -> dict[str, Any]:
        """The header record: ``format``, ``config``, ``mission``, ``meta``."""
        for opcode, body, _ in self._records():
            if opcode == Opcode.METADATA:
                try:
                    md = Metadata.read(ReadDataStream(io.BytesIO(body)))
                except Exception:  # noqa: BLE001 - damage; the header may still follow
                    self.skipped += 1
                    continue
                if md.name != HEADER_NAME:
                    continue
                out: dict[str, Any] = {"format": md.metadata.get("format")}
                for key in ("config", "mission", "meta"):
                    try:
                        out[key] = _loads(md.metadata.get(key, "null"))
                    except ValueError:
                        raise NotAFlightLog(f"{self.path}: header field {key!r} is not "
                                            "JSON") from None
                    except RecursionError:
                        raise NotAFlightLog(f"{self.path}: header field {key!r} nests too "
                                            "deep to read") from None
                return out
            if opcode in (Opcode.MESSAGE, Opcode.CHUNK, Opcode.DATA_END, Opcode.FOOTER):
                break
        where = f" (the file is cut at byte {self.truncated_at})" if self.truncated_at else ""
        raise NotAFlightLog(f"{self.path}: no {HEADER_NAME!r} record before the first "
                            f"message: not a mocapnav flight log{where}")


def read_log(path: Path | str) -> Iterator[LogRecord]:
    """Every complete message of the log at ``path``, in order (see :class:`LogReader`)."""
    return iter(LogReader(path))


def log_header(path: Path | str) -> dict[str, Any]:
    """The run's ``config``, ``mission`` and ``meta`` (and the ``format`` tag)."""
    return LogReader(path).header()


@dataclass(frozen=True)
class LoggedRun:
    """What a log says about its own flight: the config it flew with, its mission file (re-read
    from the text the log carries) and the run's meta."""

    config: Any            # mocapnav.config.Config
    mission: Any           # mocapnav.mission.Mission
    meta: dict[str, Any]


_META_TYPES: Mapping[str, tuple[str, tuple[type, ...]]] = {
    # the header's meta keys that replay and plot read: what the daemon writes for each
    "mission_text": ("text", (str,)),
    "mission_file": ("text or null", (str, type(None))),
    "mocap": ("text or null", (str, type(None))),
    "link": ("text or null", (str, type(None))),
    "timeouts_hold_s": ("a number >= 0 or null", (int, float, type(None))),
}
_JSON_NAMES = {dict: "an object", list: "a list", str: "text", bool: "a boolean",
               int: "a number", float: "a number", type(None): "null"}


def _logged_meta(path: Path | str, meta: Any) -> dict[str, Any]:
    """The header's meta, checked to hold what the daemon writes where replay reads it."""
    if not isinstance(meta, dict):
        raise LogReadError(f"{path}: the header's meta is {_JSON_NAMES.get(type(meta))}, "
                           "expected an object")
    for key, (expected, types) in _META_TYPES.items():
        value = meta.get(key)
        if key in meta and (not isinstance(value, types) or isinstance(value, bool)):
            raise LogReadError(f"{path}: the header's meta.{key} is "
                               f"{_JSON_NAMES.get(type(value))}, expected {expected}")
    hold = meta.get("timeouts_hold_s")
    try:
        bad = hold is not None and not (math.isfinite(hold) and hold >= 0.0)
    except OverflowError:   # an integer no double holds
        bad = True
    if bad:
        raise LogReadError(f"{path}: the header's meta.timeouts_hold_s is "
                           f"{repr(hold)[:40]}, expected a number >= 0 or null")
    return meta


def logged_run(path: Path | str, config: Any = None) -> LoggedRun:
    """Rebuild the config and the mission a flight log was recorded with (``config``: use this
    config instead of the logged one); FlightLogError when the log does not carry them (a log
    written by something other than ``mocapnav fly``) or carries them damaged, ConfigError
    (naming ``LOG:config`` or ``LOG:mission``) when they do not validate."""
    import tempfile

    from mocapnav.config import Config
    from mocapnav.errors import ConfigError
    from mocapnav.mission import NAV_LIST_SUFFIXES, load_mission
    from mocapnav.yaml_binding import Builder

    header = log_header(path)
    meta = _logged_meta(path, header.get("meta") or {})
    if not header.get("config") or not meta.get("mission_text"):
        raise LogReadError(f"{path}: the log carries no config or mission file")
    cfg = config if config is not None else Builder(f"{path}:config").build(Config,
                                                                             header["config"])
    if config is None and isinstance(header["config"], dict) and "latency" not in header["config"]:
        # written before the latency compensation existed: the flight had none
        cfg = dataclasses.replace(cfg, latency=dataclasses.replace(cfg.latency, enabled=False))
    suffix = Path(meta.get("mission_file") or "m.yaml").suffix.lower()
    with tempfile.TemporaryDirectory() as d:
        # only the suffix of the logged name is used: it says YAML or navigation list
        mp = Path(d) / f"mission{suffix if suffix in NAV_LIST_SUFFIXES else '.yaml'}"
        mp.write_text(meta["mission_text"], encoding="utf-8", errors="surrogatepass")
        try:
            mission = load_mission(mp, cfg)
        except ConfigError as e:
            raise ConfigError(str(e).replace(str(mp), f"{path}:mission")) from None
        except (RecursionError, ValueError) as e:
            # the YAML loader lets these out on some texts (deep nesting, a 5000-digit int)
            raise LogReadError(f"{path}: the logged mission file cannot be read: "
                               f"{type(e).__name__}: {e}") from None
    return LoggedRun(cfg, mission, meta)


# -- typed records ------------------------------------------------------------------------------

def _vec3_or_none(v: Any) -> tuple[float, float, float] | None:
    if v is None:
        return None
    if not (isinstance(v, list) and len(v) == 3):
        raise NotAFlightLog(f"expected 3 numbers or null, got {repr(v)[:40]}")
    return tuple(math.nan if c is None else float(c) for c in v)  # type: ignore[return-value]


def vehicle_sample_of(record: LogRecord) -> VehicleSample:
    """A ``/vehicle/sample`` record as the :class:`VehicleSample` the flight received (its
    ``t_s`` at full precision; a value logged as null, NaN); NotAFlightLog when it is not one."""
    p = record.payload
    if record.channel != "/vehicle/sample" or not isinstance(p, Mapping):
        raise NotAFlightLog(f"not a /vehicle/sample record: {record.channel}")
    try:
        t = p.get("t_rx_s", record.t_s)
        alt, tv = p.get("altitude_m"), p.get("t_vehicle_s")
        return VehicleSample(
            float(record.t_s if t is None else t),
            _vec3_or_none(p.get("roll_pitch_yaw_rad")), _vec3_or_none(p.get("rates_b_flu_radps")),
            _vec3_or_none(p.get("specific_force_b_flu_mps2")), _vec3_or_none(p.get("v_b_flu_mps")),
            None if alt is None else float(alt), None if tv is None else float(tv))
    except (TypeError, ValueError) as e:
        raise NotAFlightLog(f"/vehicle/sample at {record.t_s:.6f} s: {e}") from None


def vehicle_samples(path: Path | str) -> list[VehicleSample]:
    """Every vehicle sample of the log at ``path``, in the order the flight received them."""
    return [vehicle_sample_of(r) for r in read_log(path) if r.channel == "/vehicle/sample"]


# -- CSV ----------------------------------------------------------------------------------------

def flatten(payload: Mapping[str, Any]) -> dict[str, Any]:
    """Nested values as columns: ``{"p_w_m": [1, 2, 3]}`` -> ``p_w_m_0, p_w_m_1, p_w_m_2``;
    nested objects join with a dot: ``bodies_0.name``. Iterative, so any depth is fine."""
    out: dict[str, Any] = {}
    stack: list[tuple[str, Any]] = [("", payload)]
    while stack:
        prefix, value = stack.pop()
        if value is None or isinstance(value, (str, int, float)):
            out[prefix] = value
            continue
        if isinstance(value, list):
            items = [(f"{prefix}_{i}", v) for i, v in enumerate(value)]
        elif isinstance(value, Mapping):
            items = [(f"{prefix}.{k}" if prefix else str(k), v) for k, v in value.items()]
        else:
            out[prefix] = value
            continue
        stack.extend(reversed(items))  # depth first, in order: the columns keep their order
    return out


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if v is True:
        return "true"
    if v is False:
        return "false"
    if isinstance(v, float):
        return repr(v)  # the shortest text that parses back to the same float
    return str(v)


def csv_name(channel: str) -> str:
    """``/mocap/frame`` -> ``mocap_frame.csv``: a plain file name (letters, digits, ``_.-``;
    never a path, never hidden)."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", channel.strip("/").replace("/", "_")).lstrip(".")
    return (stem[:100] or "channel") + ".csv"


def csv_names(channels: Iterable[str]) -> dict[str, str]:
    """A distinct file name per channel: ``/a/b`` and ``/a_b`` would both be ``a_b.csv``, so
    the second becomes ``a_b-2.csv`` (first come, first served)."""
    out: dict[str, str] = {}
    used: set[str] = set()
    for ch in channels:
        name, n = csv_name(ch), 1
        while name.lower() in used:
            n += 1
            name = f"{csv_name(ch)[:-4]}-{n}.csv"
        used.add(name.lower())
        out[ch] = name
    return out


def _row(rec: LogRecord) -> dict[str, Any]:
    flat = flatten(rec.payload)
    if T_S_COLUMN in flat:
        flat[PAYLOAD_T_S_COLUMN] = flat.pop(T_S_COLUMN)
    return flat


def export_csv(path: Path | str, out_dir: Path | str) -> list[Path]:
    """Write one CSV per channel into ``out_dir`` (created): a ``t_s`` column (log time, s)
    first, then the flattened payload; floats as ``repr`` (they parse back exactly), booleans
    ``true``/``false``, null as an empty cell. Returns the files, in order of first message.
    The ``/foxglove/...`` channels are left out: they are drawn from the others (a scene
    flattened would be thousands of columns)."""
    out = Path(out_dir)
    columns: dict[str, dict[str, None]] = {}
    n = 0
    for rec in read_log(path):  # pass 1: the union of columns (bodies come and go)
        n += 1
        if rec.channel.startswith(TOPIC_PREFIX):
            continue
        cols = columns.setdefault(rec.channel, {})
        for k in _row(rec):
            cols.setdefault(k, None)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise LogReadError(f"{out}: cannot create the export folder: {e}") from None
    files = {ch: out / name for ch, name in csv_names(columns).items()}
    handles: dict[str, IO[str]] = {}
    try:
        writers = {}
        for ch, p in files.items():
            handles[ch] = open(p, "w", newline="", encoding="utf-8")  # noqa: SIM115
            writers[ch] = csv.writer(handles[ch], lineterminator="\n")
            writers[ch].writerow([T_S_COLUMN, *columns[ch]])
        # pass 2: the rows; a log still being written is read only as far as pass 1 read it
        for rec in itertools.islice(read_log(path), n):
            if rec.channel.startswith(TOPIC_PREFIX):
                continue
            row = _row(rec)
            writers[rec.channel].writerow(
                [repr(rec.t_s), *(_cell(row.get(c)) for c in columns[rec.channel])])
    except OSError as e:
        raise LogReadError(f"{out}: cannot write the export: {e}") from None
    finally:
        for h in handles.values():
            h.close()
    return list(files.values())
