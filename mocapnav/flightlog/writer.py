"""The flight log: one MCAP file per run, JSON messages on documented channels.

Every message carries ``log_time`` = the time given to :meth:`FlightLog.write` on the daemon's
clock (``Clock.now_s()``, seconds) in nanoseconds; ``publish_time`` is the same and ``sequence``
counts the messages of each channel from 0. Each channel has a JSON schema (encoding
``jsonschema``): mocapnav's own ``mocapnav.*`` schemas (:data:`CHANNELS`), and beside them
channels in Foxglove's well-known schemas (:data:`FOXGLOVE_CHANNELS`, derived by
:mod:`mocapnav.flightlog.foxglove`) that Foxglove's 3-D and Log panels draw. The run's config,
mission and metadata are an MCAP Metadata record named :data:`HEADER_NAME`, written first.

The file survives a crash. Messages go into zstd-compressed MCAP chunks, and a chunk is closed
and handed to the operating system at least every :data:`FLUSH_PERIOD_S` of log time and on
every ``/event`` (enough for ``kill -9``); a worker thread then ``fsync``s the file, so a power
loss costs about the same and the event loop never waits for the disk. A file cut at any byte
is a valid prefix: the reader in :mod:`mocapnav.flightlog.reader` stops at the last complete
chunk, so a cut loses at most the chunk being written, one flush period. ``chunked=False``
writes the older layout (every message a top-level record, uncompressed), which the reader reads
as well. See docs/flight-log.md.
"""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import enum
import json
import math
import os
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import IO, Any, Protocol, Self

from mcap.writer import CompressionType, IndexType, Writer

from mocapnav import __version__
from mocapnav.core.types import Estimate, LinkCommand, MocapFrame, Setpoint, VehicleSample
from mocapnav.errors import ConfigError, MocapnavError
from mocapnav.flightlog import foxglove
from mocapnav.flightlog.foxglove import FoxgloveView, SceneSpec

FLUSH_PERIOD_S = 0.5          # at most this much log time is lost on a crash
BUFFER_BYTES = 1 << 20        # >> one flush period at ~1000 msg/s * ~300 B: one write(2) each
CHUNK_BYTES = 4 << 20         # a chunk closes at a flush; this only caps one (uncompressed)
HEADER_NAME = "mocapnav.header"
FORMAT = "mocapnav-flightlog/1"
PROFILE = ""                  # MCAP's "custom" profile: no ROS conventions apply
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"


class FlightLogError(MocapnavError):
    """A flight log could not be created or read, or was used wrongly (unknown channel, write
    after close, a value that has no JSON form)."""


class FlightLogOpenError(FlightLogError, ConfigError):
    """The log could not be created or its header written (a path that cannot be written, a
    full disk): bad input, refused before anything flies (exit 2)."""


class LogReadError(FlightLogError, ConfigError):
    """A log given to read (``replay``, ``log export``, ``log plot``) is missing, unreadable or
    damaged, or an export cannot be written where asked: bad input, exit 2 from the CLI."""


class NotAFlightLog(LogReadError, ValueError):
    """The file is not MCAP, or not an MCAP file mocapnav can read (e.g. non-JSON channels)."""


# -- JSON schemas -------------------------------------------------------------------------------
# Floats may be null: NaN and infinities have no JSON form and are logged as null.

def _num(desc: str) -> dict[str, Any]:
    return {"type": ["number", "null"], "description": desc}


def _vec(n: int, desc: str) -> dict[str, Any]:
    return {"type": "array", "items": {"type": ["number", "null"]}, "minItems": n,
            "maxItems": n, "description": desc}


def _obj(title: str, props: dict[str, Any], optional: tuple[str, ...] = (),
         extra: bool = False) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props,
            "required": [k for k in props if k not in optional],
            "additionalProperties": extra}


RAW_PACKET_SCHEMA = _obj("mocapnav.RawPacket", {
    "direction": {"type": "string", "enum": ["rx", "tx"],
                  "description": "rx: received by the daemon, tx: sent by it"},
    "protocol": {"type": "string",
                 "description": "natnet, vrpn, ardrone-at, ardrone-navdata, mavlink, sim, ..."},
    "peer": {"type": "string", "description": "the other end, host:port ('' when unknown)"},
    "size_bytes": {"type": "integer", "minimum": 0, "description": "length of data, bytes"},
    "data": {"type": "string", "contentEncoding": "base64",
             "description": "the datagram exactly as on the wire, base64"},
    "t_wire_s": {"type": "number",
                 "description": "when it crossed, daemon clock, s, at full float precision "
                                "(the log time is rounded to ns); replay delivers it then"},
}, optional=("t_wire_s",))

BODY_SCHEMA = _obj("mocapnav.BodyPose", {
    "name": {"type": "string", "description": "rigid-body name"},
    "p_w_m": _vec(3, "position, world frame (ENU, z up), m"),
    "q_wb_xyzw": _vec(4, "attitude, body to world, quaternion x y z w"),
    "yaw_w_rad": _num("yaw about world z, rad, (-pi, pi]"),
    "tracking_valid": {"type": "boolean", "description": "false: the mocap flags it untracked"},
})

MOCAP_FRAME_SCHEMA = _obj("mocapnav.MocapFrame", {
    "frame": {"type": "integer", "description": "mocap frame number"},
    "bodies": {"type": "array", "items": BODY_SCHEMA, "description": "bodies seen"},
})

ESTIMATE_SCHEMA = _obj("mocapnav.Estimate", {
    "p_w_m": _vec(3, "position, world, m"),
    "yaw_w_rad": _num("yaw, world, rad"),
    "v_w_mps": _vec(3, "velocity, world, m/s"),
    "yaw_rate_radps": _num("yaw rate, rad/s"),
    "var_p_m2": _vec(3, "position variance (covariance diagonal), m^2"),
    "var_yaw_rad2": _num("yaw variance, rad^2"),
    "var_v_m2ps2": _vec(3, "velocity variance, (m/s)^2"),
    "var_yaw_rate_rad2ps2": _num("yaw-rate variance, (rad/s)^2"),
    "coasting": {"type": "boolean", "description": "a prediction: no measurement fused"},
})

SETPOINT_SCHEMA = _obj("mocapnav.Setpoint", {
    "p_w_m": _vec(3, "desired position, world, m"),
    "yaw_w_rad": _num("desired yaw, world, rad"),
    "waypoint_index": {"type": ["integer", "null"],
                       "description": "0-based index of the waypoint being flown to"},
}, optional=("waypoint_index",))

COMMAND_SCHEMA = _obj("mocapnav.LinkCommand", {
    "action": {"type": "string", "enum": ["idle", "takeoff", "fly", "hover", "land",
                                          "emergency"]},
    "v_b_mps": _vec(3, "velocity demand, body frame (x fwd, y left, z up), m/s"),
    "yaw_rate_radps": _num("yaw-rate demand, + counter-clockwise, rad/s"),
    "v_b_est_mps": _vec(3, "estimated velocity, body frame, m/s (for tilt-input vehicles)"),
    "yaw_w_rad": _num("estimated yaw, world, rad"),
})

EVENT_SCHEMA = _obj("mocapnav.Event", {
    "kind": {"type": "string",
             "description": "phase:<phase>, waypoint_reached, tracking_lost, tracking_regained, "
                            "timeout, warning, mode, failsafe, ..."},
    "detail": {"type": "string", "description": "free text, e.g. the waypoint index"},
})

def _opt_vec(n: int, desc: str) -> dict[str, Any]:
    return {**_vec(n, desc), "type": ["array", "null"]}


VEHICLE_SAMPLE_SCHEMA = _obj("mocapnav.VehicleSample", {
    "t_rx_s": _num("when it was received, daemon clock, s, at full float precision"),
    "roll_pitch_yaw_rad": _opt_vec(3, "attitude, ZYX Euler of the FLU body in the vehicle's "
                                      "level frame (roll + right down, pitch + nose down, yaw + "
                                      "counter-clockwise), rad; null: not in this message"),
    "rates_b_flu_radps": _opt_vec(3, "body rates about x fwd, y left, z up, rad/s"),
    "specific_force_b_flu_mps2": _opt_vec(3, "accelerometers, body FLU, m/s^2 (+9.81 z at rest)"),
    "v_b_flu_mps": _opt_vec(3, "the vehicle's velocity (x fwd, y left, z up), m/s"),
    "altitude_m": _num("height above what is below (AR.Drone ultrasound), m"),
    "t_vehicle_s": _num("the vehicle's own timestamp, s on its clock"),
})

TRUTH_SCHEMA = _obj("mocapnav.Truth", {
    "p_w_m": _vec(3, "true position, world, m"),
    "yaw_w_rad": _num("true yaw, world, rad"),
    "mode": {"type": "string", "description": "simulated vehicle mode (DroneMode value)"},
    "occluded": {"type": "boolean", "description": "the mocap did not see the drone"},
    "v_w_mps": _vec(3, "true velocity, world, m/s"),
    "min_clearance_m": _num("smallest hull-to-obstacle clearance so far, m"),
}, optional=("v_w_mps", "min_clearance_m"))

SUMMARY_SCHEMA = _obj("mocapnav.Summary", {
    "flight": {"type": ["object", "null"],
               "description": "the flight summary (as --summary-json), null if none"},
    "log": _obj("mocapnav.LogStats", {
        "messages": {"type": "object", "additionalProperties": {"type": "integer"},
                     "description": "messages written per channel (this one excluded)"},
        "raw_bytes": {"type": "integer", "description": "raw datagram bytes stored"},
        "raw_dropped": {"type": "integer",
                        "description": "raw datagrams not stored: the log budget was spent"},
        "io_error": {"type": ["string", "null"],
                     "description": "an fsync that failed (the writes themselves worked)"},
    }),
})


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    """One documented channel: its topic, the name of its schema and the JSON schema;
    ``schema_data`` the bytes of the Schema record (None: ``schema`` as compact JSON)."""

    topic: str
    schema_name: str
    schema: Mapping[str, Any]
    description: str
    schema_data: bytes | None = None

    def data(self) -> bytes:
        if self.schema_data is not None:
            return self.schema_data
        return json.dumps(self.schema, separators=(",", ":")).encode()


def _spec(topic: str, schema: dict[str, Any], description: str) -> ChannelSpec:
    return ChannelSpec(topic, schema["title"], schema, description)


CHANNELS: Mapping[str, ChannelSpec] = MappingProxyType({s.topic: s for s in (
    _spec("/mocap/raw", RAW_PACKET_SCHEMA, "each mocap datagram as received"),
    _spec("/link/tx", RAW_PACKET_SCHEMA, "each datagram sent to the vehicle"),
    _spec("/link/rx", RAW_PACKET_SCHEMA, "each datagram received from the vehicle"),
    _spec("/mocap/frame", MOCAP_FRAME_SCHEMA, "decoded bodies, world frame, at capture time"),
    _spec("/estimate", ESTIMATE_SCHEMA, "filtered drone state at its own time"),
    _spec("/setpoint", SETPOINT_SCHEMA, "the navigator's desired pose"),
    _spec("/command", COMMAND_SCHEMA, "the LinkCommand the control task published"),
    _spec("/event", EVENT_SCHEMA, "phase changes, waypoints, failsafes, warnings"),
    _spec("/vehicle/sample", VEHICLE_SAMPLE_SCHEMA,
          "what the vehicle's own sensors reported, one message each (VehicleSample)"),
    _spec("/truth", TRUTH_SCHEMA, "simulator ground truth (simulated flights only)"),
    _spec("/summary", SUMMARY_SCHEMA, "written once, at close"),
)})
RAW_CHANNELS = frozenset(t for t, s in CHANNELS.items() if s.schema is RAW_PACKET_SCHEMA)


def _foxglove_spec(topic: str, schema_name: str, description: str) -> ChannelSpec:
    data = foxglove.schema_bytes(schema_name)
    return ChannelSpec(topic, schema_name, json.loads(data), description, data)


FOXGLOVE_CHANNELS: Mapping[str, ChannelSpec] = MappingProxyType({
    t: _foxglove_spec(t, name, desc) for t, (name, desc) in foxglove.TOPICS.items()})
"""The channels in Foxglove's well-known schemas; their schema data is the vendored file."""
ALL_CHANNELS: Mapping[str, ChannelSpec] = MappingProxyType({**CHANNELS, **FOXGLOVE_CHANNELS})
FLUSH_CHANNELS = frozenset({"/event", "/summary"})
_RAW_DIRECTION = {"/mocap/raw": "rx", "/link/rx": "rx", "/link/tx": "tx"}
_RAW_META_KEYS = frozenset({"protocol", "peer", "direction"})


# -- values -> JSON -----------------------------------------------------------------------------

def _default(o: Any) -> Any:
    """What ``json`` cannot encode by itself (its C encoder calls this)."""
    if isinstance(o, enum.Enum):
        return o.value
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return {f.name: getattr(o, f.name) for f in dataclasses.fields(o)}
    if isinstance(o, (bytes, bytearray, memoryview)):
        return base64.b64encode(o).decode("ascii")
    if isinstance(o, os.PathLike):
        return os.fspath(o)
    if isinstance(o, (set, frozenset)):
        return sorted(o, key=repr)
    if hasattr(o, "tolist"):  # numpy arrays and scalars, without importing numpy
        return o.tolist()
    raise TypeError(f"cannot log a value of type {type(o).__name__}")


def to_jsonable(o: Any) -> Any:
    """``o`` as plain JSON values: dataclasses and mappings become dicts, tuples lists, enums
    their value, bytes base64 text, and NaN/inf None (JSON has no form for them)."""
    if o is None or isinstance(o, (bool, str)):
        return o
    if isinstance(o, int):
        return int(o)
    if isinstance(o, float):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, Mapping):
        return {str(k): to_jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [to_jsonable(v) for v in o]
    return to_jsonable(_default(o))


_ENCODER = json.JSONEncoder(allow_nan=False, separators=(",", ":"), default=_default)


def encode_payload(payload: Any) -> bytes:
    """Compact JSON, floats as ``repr`` (exact). The fast path is the C encoder; only a payload
    holding NaN/inf or odd keys takes the slow, converting path."""
    try:
        return _ENCODER.encode(payload).encode("utf-8")
    except (ValueError, TypeError):
        pass
    try:
        return _ENCODER.encode(to_jsonable(payload)).encode("utf-8")
    except (ValueError, TypeError) as e:
        raise FlightLogError(f"cannot log payload: {e}") from None


# -- payloads of the core types -----------------------------------------------------------------

def frame_payload(frame: MocapFrame) -> dict[str, Any]:
    return {"frame": frame.frame_number, "bodies": [
        {"name": b.name, "p_w_m": b.p_w_m, "q_wb_xyzw": b.q_wb_xyzw, "yaw_w_rad": b.yaw_w_rad,
         "tracking_valid": b.tracking_valid} for b in frame.bodies]}


def estimate_payload(est: Estimate) -> dict[str, Any]:
    return {"p_w_m": est.p_w_m, "yaw_w_rad": est.yaw_w_rad, "v_w_mps": est.v_w_mps,
            "yaw_rate_radps": est.yaw_rate_radps, "var_p_m2": est.var_p_m2,
            "var_yaw_rad2": est.var_yaw_rad2, "var_v_m2ps2": est.var_v_m2ps2,
            "var_yaw_rate_rad2ps2": est.var_yaw_rate_rad2ps2, "coasting": est.coasting}


def vehicle_sample_payload(s: VehicleSample) -> dict[str, Any]:
    return {"t_rx_s": s.t_s, "roll_pitch_yaw_rad": s.roll_pitch_yaw_rad,
            "rates_b_flu_radps": s.rates_b_flu_radps,
            "specific_force_b_flu_mps2": s.specific_force_b_flu_mps2,
            "v_b_flu_mps": s.v_b_flu_mps, "altitude_m": s.altitude_m,
            "t_vehicle_s": s.t_vehicle_s}


def setpoint_payload(sp: Setpoint, waypoint_index: int | None = None) -> dict[str, Any]:
    return {"p_w_m": sp.p_w_m, "yaw_w_rad": sp.yaw_w_rad, "waypoint_index": waypoint_index}


def command_payload(cmd: LinkCommand) -> dict[str, Any]:
    return {"action": cmd.action.value, "v_b_mps": cmd.twist_b.v_b_mps,
            "yaw_rate_radps": cmd.twist_b.yaw_rate_radps, "v_b_est_mps": cmd.v_b_est_mps,
            "yaw_w_rad": cmd.yaw_w_rad}


class TruthLike(Protocol):
    """What the simulator records per mocap frame (``sim.model.simulator.TruthSample``)."""

    t_s: float
    p_w_m: tuple[float, float, float]
    yaw_w_rad: float
    mode: enum.Enum
    occluded: bool


def truth_payload(sample: TruthLike, v_w_mps: tuple[float, float, float] | None = None,
                  min_clearance_m: float | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"p_w_m": sample.p_w_m, "yaw_w_rad": sample.yaw_w_rad,
                           "mode": sample.mode.value, "occluded": sample.occluded}
    if v_w_mps is not None:
        out["v_w_mps"] = v_w_mps
    if min_clearance_m is not None:
        out["min_clearance_m"] = min_clearance_m
    return out


def packet_payload(channel: str, data: bytes, meta: Mapping[str, Any],
                   t_s: float | None = None) -> dict[str, Any]:
    """The /mocap/raw, /link/tx or /link/rx payload of one datagram. ``meta``: ``protocol``
    (required), ``peer`` (``"host:port"`` or a ``(host, port)`` tuple), ``direction``
    (``"rx"``/``"tx"``; default from the channel); ``t_s`` the crossing time at full
    precision."""
    unknown = set(meta) - _RAW_META_KEYS
    if unknown:
        raise FlightLogError(f"{channel}: unknown packet meta {sorted(unknown)}; expected "
                             f"{sorted(_RAW_META_KEYS)}")
    if "protocol" not in meta:
        raise FlightLogError(f"{channel}: packet meta needs 'protocol'")
    peer = meta.get("peer", "")
    if isinstance(peer, tuple):
        peer = ":".join(str(p) for p in peer[:2])
    direction = meta.get("direction", _RAW_DIRECTION.get(channel, "rx"))
    if direction not in ("rx", "tx"):
        raise FlightLogError(f"{channel}: direction must be 'rx' or 'tx', got {direction!r}")
    out = {"direction": direction, "protocol": str(meta["protocol"]), "peer": str(peer),
           "size_bytes": len(data), "data": base64.b64encode(data).decode("ascii")}
    if t_s is not None:
        out["t_wire_s"] = t_s
    return out


# -- the writer ---------------------------------------------------------------------------------

class _Syncer:
    """``fsync`` on a worker thread: the event loop never waits for the disk. Requests made
    while one is running coalesce into one more."""

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._wanted = threading.Event()
        self._stop = False
        self.error: OSError | None = None
        self.count = 0
        self._thread = threading.Thread(target=self._run, name="flightlog-fsync", daemon=True)
        self._thread.start()

    def request(self) -> None:
        self._wanted.set()

    def _run(self) -> None:
        while True:
            self._wanted.wait()
            self._wanted.clear()
            if self._stop:
                return
            try:
                os.fsync(self._fd)
                self.count += 1
            except OSError as e:
                self.error = e

    def stop(self) -> None:
        self._stop = True
        self._wanted.set()
        self._thread.join()


RAW_BUDGET_BYTES = 128 * 1024 * 1024
"""Raw datagrams a flight may store (about an hour of NatNet at 120 Hz with AR.Drone traffic);
past it raw traffic is counted, not stored, and one /event says so. A flood cannot fill the
disk, and every decoded channel (frames, estimates, commands, events) is still written."""


class FlightLog:
    """Writes one run's log. Create with :meth:`open`; use as a context manager or call
    :meth:`close`.

    Logging must never bring a flight down: after the first ``OSError`` (disk full, ...) the
    log stops writing, keeps the error in :attr:`error` and every later call is a no-op.
    Misuse (an unknown channel, an unloggable value, writing after close) raises
    :class:`FlightLogError`. Not thread-safe: call it from the event loop's thread."""

    def __init__(self, path: Path, file: IO[bytes], writer: Writer,
                 syncer: _Syncer | None, scene: SceneSpec | None = None,
                 chunked: bool = False) -> None:
        self.path = path
        self._file = file
        self._writer = writer
        self._syncer = syncer
        self._chunked = chunked
        self._fox = None if scene is None else FoxgloveView(scene, self.write)
        self._channel_ids: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self.messages: dict[str, int] = {}
        self.error: OSError | None = None
        self.closed = False
        self.flushes = 0
        self._t_flush_s: float | None = None
        self._t_last_s = 0.0
        self._t_max_s = -math.inf
        self._ns_last = 0
        self.raw_budget_bytes = RAW_BUDGET_BYTES
        self.raw_bytes = 0
        self.raw_dropped = 0

    @classmethod
    def open(cls, path: Path | str, *, config: Any, mission: Any, meta: Mapping[str, Any],
             fsync: bool = True, overwrite: bool = False, foxglove: bool = True,
             chunked: bool = True) -> FlightLog:
        """Create the log at ``path`` (and its parent folders) and write the header: ``config``,
        ``mission`` and ``meta`` as JSON (dicts or dataclasses). An existing file is an error
        unless ``overwrite``. ``fsync=False`` skips the disk syncs (tests, ``--fast``).
        ``foxglove``: also write the Foxglove channels (the scene comes from ``config`` and
        ``mission``: fence, waypoints, obstacle sizes). ``chunked``: zstd chunks closed at
        every flush (False: every message a top-level record, uncompressed)."""
        path = Path(path)
        if chunked and not hasattr(Writer, "flush"):
            raise FlightLogError("chunked flight logs need mcap >= 1.5 (Writer.flush)")
        header = {"format": FORMAT, "config": encode_payload(config).decode(),
                  "mission": encode_payload(mission).decode(),
                  "meta": encode_payload(meta).decode()}
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            # owned by the FlightLog until close()
            file = open(path, "wb" if overwrite else "xb", buffering=BUFFER_BYTES)  # noqa: SIM115
        except FileExistsError:
            raise FlightLogError(f"{path}: already exists (refusing to overwrite a log)") from None
        except OSError as e:
            raise FlightLogOpenError(f"{path}: cannot create the flight log: {e}") from None
        try:
            if chunked:
                writer = Writer(file, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD,
                                index_types=IndexType.ALL)
            else:
                writer = Writer(file, use_chunking=False, compression=CompressionType.NONE,
                                index_types=IndexType.METADATA)
            writer.start(profile=PROFILE, library=f"mocapnav {__version__}")
            writer.add_metadata(HEADER_NAME, header)
            file.flush()
            if fsync:
                os.fsync(file.fileno())
        except OSError as e:
            with contextlib.suppress(OSError):  # closing flushes the same unwritable bytes
                file.close()
            raise FlightLogOpenError(f"{path}: cannot write the flight log: {e}") from None
        scene = None
        if foxglove:
            scene = SceneSpec.from_header(json.loads(header["config"]),
                                          json.loads(header["mission"]))
        return cls(path, file, writer, _Syncer(file.fileno()) if fsync else None, scene,
                   chunked)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _channel(self, channel: str) -> int:
        cid = self._channel_ids.get(channel)
        if cid is not None:
            return cid
        spec = ALL_CHANNELS.get(channel)
        if spec is None:
            raise FlightLogError(f"unknown log channel {channel!r}; the channels are "
                                 f"{', '.join(ALL_CHANNELS)}")
        sid = self._schema_ids.get(spec.schema_name)
        if sid is None:
            sid = self._writer.register_schema(spec.schema_name, SCHEMA_ENCODING, spec.data())
            self._schema_ids[spec.schema_name] = sid
        cid = self._writer.register_channel(channel, MESSAGE_ENCODING, sid)
        self._channel_ids[channel] = cid
        self.messages[channel] = 0
        return cid

    def write(self, channel: str, t_s: float, payload: Any) -> None:
        """Log ``payload`` (a dict of JSON values, tuples, enums, dataclasses; NaN/inf become
        null) on ``channel`` at ``t_s`` (daemon clock, s; nanosecond resolution)."""
        if self.closed:
            raise FlightLogError(f"{self.path}: write to {channel} after close")
        if self.error is not None:
            return
        cid = self._channel(channel)
        data = encode_payload(payload)
        if math.isfinite(t_s):
            ns = max(0, round(t_s * 1e9))
            self._ns_last, self._t_last_s = ns, t_s
        else:
            ns = self._ns_last  # a broken timestamp must not lose the record
        # the flush clock is the latest log time seen: channels stamped with slightly older
        # times (an estimate's measurement time) must not make it jitter
        self._t_max_s = max(self._t_max_s, self._t_last_s)
        seq = self.messages[channel]
        self.messages[channel] = seq + 1
        if self._t_flush_s is None:
            self._t_flush_s = self._t_max_s
        try:
            self._writer.add_message(cid, ns, data, ns, seq)
            if channel in FLUSH_CHANNELS or self._t_max_s - self._t_flush_s >= FLUSH_PERIOD_S:
                self._flush()
        except OSError as e:
            self.error = e

    def write_bytes(self, channel: str, t_s: float, data: bytes,
                    meta: Mapping[str, Any]) -> None:
        """Log one raw datagram (see :func:`packet_payload` for ``meta``) on /mocap/raw,
        /link/tx or /link/rx; ``t_s`` is when it was received or sent."""
        if channel not in RAW_CHANNELS:
            raise FlightLogError(f"{channel} is not a raw-packet channel "
                                 f"({', '.join(sorted(RAW_CHANNELS))})")
        if self.raw_bytes + len(data) > self.raw_budget_bytes:
            if self.raw_dropped == 0:
                self.event(t_s, "warning", f"log budget of {self.raw_budget_bytes} raw bytes "
                           f"reached: raw traffic is counted from here, not stored")
            self.raw_dropped += 1
            return
        self.raw_bytes += len(data)
        self.write(channel, t_s, packet_payload(channel, data, meta, t_s))

    # typed conveniences: each logs at the value's own time where it has one, and feeds the
    # Foxglove channels (which decimate: most calls write nothing more)
    def frame(self, frame: MocapFrame) -> None:
        self.write("/mocap/frame", frame.t_s, frame_payload(frame))
        if self._fox is not None and self.error is None:
            self._fox.frame(frame.t_s, frame.bodies)

    def estimate(self, est: Estimate) -> None:
        self.write("/estimate", est.t_s, estimate_payload(est))
        if self._fox is not None and self.error is None:
            self._fox.estimate(est.t_s, est.p_w_m, est.yaw_w_rad)

    def vehicle_sample(self, sample: VehicleSample) -> None:
        self.write("/vehicle/sample", sample.t_s, vehicle_sample_payload(sample))

    def setpoint(self, t_s: float, sp: Setpoint, waypoint_index: int | None = None) -> None:
        self.write("/setpoint", t_s, setpoint_payload(sp, waypoint_index))

    def command(self, t_s: float, cmd: LinkCommand) -> None:
        self.write("/command", t_s, command_payload(cmd))

    def event(self, t_s: float, kind: str, detail: str = "") -> None:
        if self._fox is not None and self.error is None and not self.closed:
            self._fox.event(t_s, kind, detail)  # first: the /event's flush takes it along
        self.write("/event", t_s, {"kind": kind, "detail": detail})

    def truth(self, sample: TruthLike, v_w_mps: tuple[float, float, float] | None = None,
              min_clearance_m: float | None = None) -> None:
        self.write("/truth", sample.t_s, truth_payload(sample, v_w_mps, min_clearance_m))
        if self._fox is not None and self.error is None:
            self._fox.truth(sample.t_s, sample.p_w_m, sample.yaw_w_rad)

    def _flush(self) -> None:
        if self._chunked:
            self._writer.flush()  # closes the chunk (compressed), then flushes the file
        else:
            self._file.flush()
        self._t_flush_s = self._t_max_s
        self.flushes += 1
        if self._syncer is not None:
            self._syncer.request()

    def flush(self) -> None:
        """Hand everything written so far to the OS now (and ask for an fsync)."""
        if self.closed or self.error is not None:
            return
        try:
            self._flush()
        except OSError as e:
            self.error = e

    def close(self, summary: Mapping[str, Any] | None = None, t_s: float | None = None) -> None:
        """Write ``/summary`` (``summary`` and the log's own counts) at ``t_s`` (default: the
        latest log time), the MCAP summary section and footer; sync and close. Idempotent."""
        if self.closed:
            return
        misuse: FlightLogError | None = None
        try:
            if self.error is None:
                sync_error = self._syncer.error if self._syncer is not None else None
                stats = {"messages": dict(self.messages), "raw_bytes": self.raw_bytes,
                         "raw_dropped": self.raw_dropped,
                         "io_error": None if sync_error is None else str(sync_error)}
                if t_s is None:
                    t_s = self._t_max_s if math.isfinite(self._t_max_s) else 0.0
                if self._fox is not None:
                    self._fox.finish(t_s)  # the last scene: the whole path
                    stats["messages"] = dict(self.messages)
                try:
                    self.write("/summary", t_s, {"flight": summary, "log": stats})
                except FlightLogError as e:
                    misuse = e  # an unloggable summary: still finish the file, then raise
            if self.error is None:
                self._writer.finish()
                self._file.flush()
        except OSError as e:
            self.error = e
        finally:
            self.closed = True
            if self._syncer is not None:
                self._syncer.stop()
                self.error = self.error or self._syncer.error
            try:
                if self.error is None and self._syncer is not None:
                    os.fsync(self._file.fileno())
            except OSError as e:
                self.error = e
            try:
                self._file.close()
            except OSError as e:
                self.error = self.error or e
        if misuse is not None:
            raise misuse
