"""The fuzz targets, what each may raise, what an accepted input must decode to, the known
defects of code this suite does not own, and the loop both the tests and the bench run.

A target is one decoder or reader entry point. For every input the loop checks three things:

* only the target's documented error escapes (anything else is an ``error`` failure);
* the call takes at most :data:`mutate.BUDGET_S` by ``time.perf_counter``. An input over it
  is run once more at the end of its target's run (after a garbage collection, or a burst of
  load, has passed) and is a ``slow`` failure if it is over again, unless that run's CPU time
  on this thread (``time.thread_time``) is within the budget: the time then went to other
  processes holding the CPU (several test runs share two cores), not to this input;
* what it returns is well-formed (a ``malformed`` failure otherwise): floats finite where the
  format or codec says so (AR.Drone navdata and AT commands, Motive CSV, flight-log payloads,
  missions and configs); raw wire values where the codec passes them on (NatNet's float32 and
  VRPN's float64 poses may be NaN: the codec returns what Motive sent, and the adapters drop
  non-finite poses; MAVLink uses NaN for "not set", e.g. COMMAND_LONG params), but then still
  of the wire's type and shape, with buffers bounded.
"""

from __future__ import annotations

import csv
import math
import os
import re
import shutil
import struct
import tempfile
import time
import traceback
import zlib
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import formats as F
import mutate as M
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs import mavlink as mv
from mocapnav.codecs import natnet as N
from mocapnav.codecs import vrpn as V
from mocapnav.codecs.ardrone import (
    ArdroneError,
    AtCommand,
    AtDecoder,
    ControlState,
    NavdataPacket,
    decode_navdata,
)
from mocapnav.codecs.motive_csv import (
    QUAT_NORM_TOLERANCE,
    UNITS_PER_M,
    MotiveCsvError,
    Take,
    parse_take_bytes,
)
from mocapnav.config import Config, load_config
from mocapnav.errors import ConfigError
from mocapnav.flightlog.reader import (
    MAX_PAYLOAD_DEPTH,
    FlightLogError,
    LogRecord,
    _logged_meta,
    export_csv,
    log_header,
    read_log,
)
from mocapnav.mission import Mission, load_mission
from mocapnav.runtime.replay import ReplayError, _addr, _split

UINT32 = 2**32
FLOAT32_MAX = 3.4028234663852886e38


def _well(ok: bool, message: str) -> None:
    if not ok:
        raise AssertionError(message)


def _float32(x: object, what: str) -> None:
    """A float32 as the wire carries it (NaN and inf included): exactly representable."""
    _well(isinstance(x, float), f"{what}: {x!r} is not a float")
    _well(math.isnan(x) or struct.unpack("<f", struct.pack("<f", x))[0] == x,  # type: ignore
          f"{what}: {x!r} is not a float32 value")


def _all_finite(value: object, what: str) -> None:
    bad = next(F.finite_floats(value, what), None)
    _well(bad is None, f"{bad[0] if bad else ''} is {bad[1] if bad else ''}: not finite")


# -- NatNet -------------------------------------------------------------------------------------

def _natnet_run(args: tuple[bytes, tuple[int, int] | None]) -> Any:
    return N.decode(*args)


def _natnet_check(event: Any) -> None:
    _well(isinstance(event, N.NatNetEvent.__args__), f"{type(event).__name__} is not an event")
    if isinstance(event, N.Frame):
        _well(-(2**31) <= event.frame_number < 2**31, "frame number outside int32")
        _well(event.n_labeled_markers >= 0 and event.n_unlabeled_markers >= 0,
              "negative marker count")
        for ticks in (event.mid_exposure_ticks, event.data_received_ticks, event.transmit_ticks):
            _well(0 <= ticks < 2**64, f"tick stamp {ticks} outside uint64")
        _well(0 <= event.params <= 0xFFFF, f"frame params {event.params}")
        for i, b in enumerate(event.rigid_bodies):
            _well(isinstance(b, N.RigidBody), f"rigid body {i} is {type(b).__name__}")
            _well(len(b.p_mc_m) == 3 and len(b.q_mc_xyzw) == 4, f"rigid body {i} shape")
            for k, x in enumerate((*b.p_mc_m, *b.q_mc_xyzw, b.mean_error_m)):
                _float32(x, f"rigid body {i} value {k}")
            _well(0 <= b.params <= 0xFFFF, f"rigid body {i} params {b.params}")
    elif isinstance(event, N.ModelDef):
        for d in event.datasets:
            _well(isinstance(d, N.Description.__args__), f"dataset {type(d).__name__}")
            if isinstance(d, N.RigidBodyDescription):
                _well(len(d.marker_labels) == len(d.marker_offsets_m), "marker labels/offsets")


# -- VRPN ---------------------------------------------------------------------------------------

_VRPN_EVENTS = V.VrpnEvent.__args__


def _vrpn_events(events: Sequence[object]) -> None:
    for e in events:
        _well(isinstance(e, _VRPN_EVENTS), f"{type(e).__name__} is not a VRPN event")
        if hasattr(e, "seq"):
            _well(0 <= e.seq < UINT32, f"sequence {e.seq} outside uint32")
            _well(math.isfinite(e.t_s) and 0.0 <= e.t_s < UINT32, f"time {e.t_s}")
        if isinstance(e, V.TrackerPose):
            _well(len(e.p_mc_m) == 3 and len(e.q_mc_xyzw) == 4, "pose shape")
            _well(all(isinstance(x, float) for x in (*e.p_mc_m, *e.q_mc_xyzw)), "pose types")
        if isinstance(e, (V.SenderDescription, V.TypeDescription)):
            _well(bool(e.name) and len(e.name) <= V.MAX_NAME_PAYLOAD_BYTES, f"name {e.name!r}")


def _vrpn_stream_prepare(data: bytes, seed: M.Seed, work: Path) -> tuple:
    conn = V.VrpnClient(["Spin0", "Fly0"]) if seed.kind == "client" else V.VrpnConnection()
    return conn, M.data_cuts(data)


def _vrpn_stream_run(args: tuple) -> Any:
    conn, pieces = args
    events = []
    for piece in pieces:
        events += conn.feed(piece, now_s=1.0)
    out = conn.data_to_send()
    pending = conn.pending_bytes
    conn.feed_eof()
    return events, out, pending


def _vrpn_stream_check(result: tuple) -> None:
    events, out, pending = result
    _vrpn_events(events)
    _well(pending < V.MAX_MESSAGE_BYTES, f"{pending} bytes buffered")
    _well(len(out) <= V.MAX_OUTGOING_BYTES + V.MAX_MESSAGE_BYTES, f"{len(out)} bytes to send")


def _vrpn_datagram_prepare(data: bytes, seed: M.Seed, work: Path) -> tuple:
    if seed.kind == "lob":
        return None, data
    conn = V.VrpnConnection()
    conn.feed(F.vrpn_server_descriptions())
    return conn, data


def _vrpn_datagram_run(args: tuple) -> Any:
    conn, data = args
    return V.decode_lob_request(data) if conn is None else conn.decode_datagram(data, 1.0)


def _vrpn_datagram_check(result: Any) -> None:
    if isinstance(result, V.LobRequest):
        _well(0 < result.port < 65536 and bool(result.host), f"LOB request {result}")
    else:
        _vrpn_events(result)


# -- AR.Drone -----------------------------------------------------------------------------------

def _navdata_check(p: NavdataPacket) -> None:
    _well(isinstance(p, NavdataPacket), f"{type(p).__name__}")
    for x in (p.drone_state, p.sequence, p.vision_flag):
        _well(0 <= x < UINT32, f"header word {x} outside uint32")
    if p.demo is not None:
        _well(isinstance(p.demo.ctrl_state, ControlState), "control state")
        _all_finite(p.demo, "demo")   # the codec refuses non-finite demo values
    for option in p.options:          # and non-finite values in the full-navdata options
        _all_finite(option, type(option).__name__)


def _at_run(data: bytes) -> Any:
    return AtDecoder().feed(data)


def _at_check(events: list) -> None:
    for e in events:
        _well(isinstance(e, AtCommand), f"{type(e).__name__} is not an AT command")
        _well(0 <= e.seq < UINT32, f"sequence {e.seq}")
        _all_finite(e, type(e).__name__)  # "finite, possibly out of [-1, 1]"


# -- MAVLink ------------------------------------------------------------------------------------

_MAV_EVENTS = mv.MavlinkEvent.__args__


def _mavlink_events(events: Sequence[object]) -> None:
    for e in events:
        if not isinstance(e, _MAV_EVENTS):
            _well(isinstance(e, mavcommon.MAVLink_message) and not isinstance(
                e, (mavcommon.MAVLink_bad_data, mavcommon.MAVLink_unknown)),
                f"{type(e).__name__} is neither an event nor a valid common message")
            continue
        _well(0 <= e.sys_id <= 255 and 0 <= e.comp_id <= 255, "ids outside uint8")
        yaw = getattr(e, "yaw_w_rad", 0.0)   # wrapped to (-pi, pi], NaN when not finite
        _well(math.isnan(yaw) or -math.pi <= yaw <= math.pi, f"yaw_w_rad {yaw}")
        for name in ("p_w_m", "v_w_mps", "v_b_mps", "omega_b_radps", "q_wb_xyzw", "params"):
            v = getattr(e, name, None)
            if v is not None:
                _well(all(isinstance(x, float) for x in v), f"{name} {v!r}")


def _mavlink_stream_prepare(data: bytes, seed: M.Seed, work: Path) -> tuple:
    # which side reads it follows from the bytes, so a saved input reproduces alone
    ep = mv.VehicleEndpoint() if zlib.crc32(data) & 0x80 else mv.CompanionEndpoint()
    return ep, M.data_cuts(data)


def _mavlink_stream_run(args: tuple) -> Any:
    ep, pieces = args
    events = []
    for piece in pieces:
        events += ep.feed(piece)
    return events, ep.buffered_bytes


def _mavlink_stream_check(result: tuple) -> None:
    events, buffered = result
    _mavlink_events(events)
    _well(buffered < mv.MAX_FRAME_BYTES, f"{buffered} bytes buffered")


def _mavlink_datagram_run(data: bytes) -> Any:
    return mv.DatagramParser().feed(data)


def _mavlink_datagram_check(result: tuple) -> None:
    events, junk = result
    _mavlink_events(events)
    _well(isinstance(junk, bool), "junk flag")


# -- Motive CSV ---------------------------------------------------------------------------------

CSV_SOURCE = "fuzz.csv"


def _csv_run(data: bytes) -> Take:
    return parse_take_bytes(data, CSV_SOURCE)


def _csv_check(take: Take) -> None:
    _well(bool(take.frames) and bool(take.rigid_bodies), "a take without frames or bodies")
    _well(math.isfinite(take.frame_rate_hz) and take.frame_rate_hz > 0, "frame rate")
    _well(take.units_per_m in UNITS_PER_M.values(), f"units {take.units_per_m}")
    last = -math.inf
    for f in take.frames:
        _well(f.frame >= 0 and f.t_take_s >= last, f"frame {f.frame} at {f.t_take_s}")
        last = f.t_take_s
        _well(len(f.poses) == len(take.rigid_bodies), "poses per frame")
        for p in f.poses:
            if p is None:
                continue
            _all_finite(p, f"frame {f.frame}")
            norm = math.sqrt(sum(q * q for q in p.q_mc_xyzw))
            _well(abs(norm - 1.0) <= QUAT_NORM_TOLERANCE, f"quaternion norm {norm}")


def _csv_error(e: BaseException) -> None:
    _well(str(e).startswith(CSV_SOURCE), f"message does not name the source: {e}")


# -- flight log ---------------------------------------------------------------------------------

def _log_prepare(data: bytes, seed: M.Seed, work: Path) -> Path:
    path = work / "fuzz.mcap"
    path.write_bytes(data)
    shutil.rmtree(work / "csv", ignore_errors=True)
    return path


_LOG_ERRORS = (FlightLogError,)


def _log_run(path: Path) -> dict[str, Any]:
    """read_log, export_csv, log_header: accepted when all three are (the header last: a
    damaged header leaves the records readable and exportable)."""
    return {"records": list(read_log(path)), "csv": export_csv(path, path.parent / "csv"),
            "header": log_header(path)}


def _payload_check(payload: object, what: str) -> None:
    _well(isinstance(payload, dict), f"{what}: payload {type(payload).__name__}")
    _all_finite(payload, what)   # JSON has no NaN: the writer logs null
    depth, stack = 0, [(payload, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list)):
            depth = max(depth, d)
            stack.extend((x, d + 1) for x in (v.values() if isinstance(v, dict) else v))
    _well(depth <= MAX_PAYLOAD_DEPTH, f"{what}: payload nested {depth} deep")


def _log_check(result: dict[str, Any]) -> None:
    for i, r in enumerate(result.get("records", ())):
        _well(isinstance(r, LogRecord) and isinstance(r.channel, str), f"record {i}")
        _well(math.isfinite(r.t_s) and r.t_s >= 0.0, f"record {i} time {r.t_s}")
        _payload_check(r.payload, f"record {i}")
    if "header" in result:
        h = result["header"]
        _well(set(h) == {"format", "config", "mission", "meta"}, f"header keys {sorted(h)}")
        _all_finite(h, "header")
    for p in result.get("csv", ()):
        with open(p, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
        _well(bool(rows) and rows[0][0] == "t_s", f"{p.name}: no t_s column")
        _well(all(len(r) == len(rows[0]) for r in rows), f"{p.name}: ragged rows")


def _log_error(e: BaseException) -> None:
    _well("fuzz.mcap" in str(e), f"message does not name the log: {e}")


# -- replay's reading of a log ------------------------------------------------------------------

_REPLAY_ERRORS = (ReplayError, FlightLogError)


def _replay_run(path: Path) -> tuple:
    """What ``mocapnav replay`` reads from a log before it flies: the header's meta as
    ``logged_run`` checks it, the records split per peer, every peer address parsed. Not the
    rebuilding of the logged config and mission: that is the config and mission loaders'
    work (the targets below), and at about 8 ms alone it would leave no room in the budget."""
    meta = _logged_meta(path, log_header(path).get("meta") or {})
    split = _split(list(read_log(path)), path)
    for per_peer in split[:2]:
        for addr in per_peer:
            _addr(addr)
    return meta, split


def _replay_check(result: tuple) -> None:
    meta, (mocap_rx, link_rx, tx_peers, commands) = result
    _well(isinstance(meta, dict), "meta")
    for per_peer in (mocap_rx, link_rx):
        for peer, items in per_peer.items():
            for t, data, sent in items:
                _well(math.isfinite(t) and isinstance(data, bytes) and sent >= 0,
                      f"{peer}: ({t!r}, {type(data).__name__}, {sent})")
    _well(all(isinstance(p, str) for peers in tx_peers.values() for p in peers), "tx peers")
    _well(all(r.channel == "/command" for r in commands), "commands")


def _replay_error(e: BaseException) -> None:
    _well("fuzz.mcap" in str(e), f"message does not name the log: {e}")


# -- missions and configs -----------------------------------------------------------------------

def _yaml_prepare(data: bytes, seed: M.Seed, work: Path) -> Path:
    path = work / "fuzz.yaml"
    path.write_bytes(data)
    return path


def _mission_check(m: Mission) -> None:
    _well(isinstance(m, Mission) and bool(m.waypoints), "a mission without waypoints")
    _all_finite(m, "mission")


def _config_check(c: Config) -> None:
    _well(isinstance(c, Config), f"{type(c).__name__}")
    _all_finite(c, "config")


def _yaml_error(e: BaseException) -> None:
    _well("fuzz.yaml" in str(e), f"message does not name the file: {e}")


# -- the targets --------------------------------------------------------------------------------

def _plain(data: bytes, seed: M.Seed, work: Path) -> bytes:
    return data


@dataclass(frozen=True)
class Target:
    """One entry point. ``prepare`` (untimed) builds the call's argument: a fresh decoder, a
    file; ``run`` (timed) is the call; ``check`` judges what it returned, ``check_error`` the
    allowed error it raised."""

    name: str
    errors: tuple[type[BaseException], ...]
    corpus: Callable[[], list[M.Seed]]
    run: Callable[[Any], Any]
    check: Callable[[Any], None]
    prepare: Callable[[bytes, M.Seed, Path], Any] = _plain
    fixup: Callable[[bytes], bytes] | None = None
    alphabet: tuple[bytes, ...] = ()
    extra: Callable[[], dict[str, M.Mutator]] = dict
    weights: dict[str, float] = field(default_factory=dict)
    check_error: Callable[[BaseException], None] | None = None
    max_token: int | None = None   # see mutate.length_field

    def mutators(self) -> dict[str, M.Mutator]:
        return {**M.byte_mutators(self.alphabet, self.max_token), **self.extra()}

    def first(self) -> frozenset[str]:
        return M.FIELD_MUTATORS | frozenset(self.extra())


def _yaml_mutators() -> dict[str, M.Mutator]:
    return {"yaml_value": F.yaml_value, "yaml_nest": F.yaml_nest}


TARGETS: tuple[Target, ...] = (
    Target("natnet", (N.NatNetError,), F.natnet_seeds, _natnet_run, _natnet_check,
           prepare=lambda d, s, w: (d, F.natnet_version(s.kind)), fixup=F.natnet_fixup),
    Target("vrpn-stream", (V.VrpnError,), F.vrpn_stream_seeds, _vrpn_stream_run,
           _vrpn_stream_check, prepare=_vrpn_stream_prepare),
    Target("vrpn-datagram", (V.VrpnError,), F.vrpn_datagram_seeds, _vrpn_datagram_run,
           _vrpn_datagram_check, prepare=_vrpn_datagram_prepare),
    Target("navdata", (ArdroneError,), F.navdata_seeds, decode_navdata, _navdata_check,
           fixup=F.navdata_fixup),
    Target("at", (ArdroneError,), F.at_seeds, _at_run, _at_check, alphabet=F.AT_ALPHABET),
    Target("mavlink-stream", (mv.MavlinkCodecError,), F.mavlink_seeds, _mavlink_stream_run,
           _mavlink_stream_check, prepare=_mavlink_stream_prepare, fixup=F.mavlink_fixup),
    Target("mavlink-datagram", (mv.MavlinkCodecError,), F.mavlink_seeds,
           _mavlink_datagram_run, _mavlink_datagram_check, fixup=F.mavlink_fixup),
    Target("motive-csv", (MotiveCsvError,), F.motive_csv_seeds, _csv_run, _csv_check,
           alphabet=F.CSV_ALPHABET, check_error=_csv_error),
    Target("flightlog", _LOG_ERRORS, F.flight_log_seeds, _log_run, _log_check,
           prepare=_log_prepare, extra=F.flight_log_mutators,
           weights={"json": 4.0, "header": 1.0, "packet": 1.0}, check_error=_log_error),
    Target("replay-log", _REPLAY_ERRORS, F.flight_log_seeds, _replay_run, _replay_check,
           prepare=_log_prepare, extra=F.flight_log_mutators,
           weights={"json": 5.0, "header": 3.0, "packet": 2.0}, check_error=_replay_error),
    # the loader is libyaml's parser under PyYAML's composer (mocapnav/config.py; PyYAML's
    # own parser, the fallback, is held to it by test_yaml_loaders.py); PyYAML's composer and
    # constructors are Python: the 4301-digit token would time them, not find a pathology
    Target("mission", (ConfigError,), F.mission_seeds, load_mission, _mission_check,
           prepare=_yaml_prepare, alphabet=F.YAML_ALPHABET, extra=_yaml_mutators,
           weights={"yaml_value": 2.0, "yaml_nest": 0.5}, check_error=_yaml_error,
           max_token=64),
    Target("config", (ConfigError,), F.config_seeds, load_config, _config_check,
           prepare=_yaml_prepare, alphabet=F.YAML_ALPHABET, extra=_yaml_mutators,
           weights={"yaml_value": 2.0, "yaml_nest": 0.5}, check_error=_yaml_error,
           max_token=64),
)
BY_NAME = {t.name: t for t in TARGETS}


# -- known defects in code this suite does not own ----------------------------------------------

@dataclass(frozen=True)
class Known:
    """A defect the fuzzing found in a file another engineer owns. ``test_fuzz.py`` pins
    ``reproducer`` with a strict xfail, so the entry has to go once the owner fixes it. While
    it stands, an outcome of ``target`` with this ``problem`` whose description matches
    ``pattern`` counts as known, not as a failure (``pattern`` None: the mutators cannot
    produce it, so nothing is excused)."""

    target: str
    problem: str            # "error", "slow" or "malformed"
    pattern: str | None     # a regex over "ExceptionType: message @ file:line in function"
    #                         (the innermost frame) or the check's message
    owner: str
    reproducer: bytes
    summary: str


_MISSION = b"name: fuzz\nwaypoints:\n  - {x_m: 0.0, y_m: 0.0, z_m: 1.0}\n"
REGRESSIONS: tuple[Known, ...] = (   # found by fuzzing, fixed: each must now pass
    *(Known(t, "error", r"^ReaderError: unacceptable character", "mocapnav/config.py", repro,
            "read_yaml builds its _Loader outside the try: PyYAML's Reader checks the text "
            "for unprintable characters (NUL, DEL, most C0 controls) in its constructor, "
            "and the ReaderError escapes")
      for t, repro in (("mission", _MISSION.replace(b"fuzz", b"fu\x00zz")),
                       ("config", b"drone: {rigid_body: \x07}\n"))),
    *(Known(t, "error", r"^(IndexError|KeyError|AttributeError): .* @ constructor\.py:",
            "mocapnav/config.py", repro,
            "read_yaml catches only ValueError and OverflowError from PyYAML's constructors: "
            "an explicit tag on a value it cannot read escapes as IndexError (!!float or "
            "!!int on an empty value), KeyError (!!bool x) or AttributeError (!!timestamp x)")
      for t, repro in (("mission", _MISSION.replace(b"1.0}", b"!!bool x }")),
                       ("config", b"sim:\n  seed: !!float\n"))),
    *(Known(t, "slow", None, "mocapnav/config.py", repro,
            "read_yaml: PyYAML's scanner is quadratic in the nesting of flow collections: "
            "2000 levels take about 0.3 s before the composer refuses depth 33")
      for t, repro in (("mission", _MISSION + b"sim: " + b"[" * 2000 + b"]" * 2000),
                       ("config", b"drone: " + b"[" * 2000 + b"]" * 2000))),
)

KNOWN: tuple[Known, ...] = ()       # open defects in other files (none)


def known(target: str, problem: str, description: str) -> Known | None:
    for k in KNOWN:
        if (k.target == target and k.problem == problem and k.pattern is not None
                and re.search(k.pattern, description)):
            return k
    return None


# -- the loop -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Failure:
    target: str
    case: int
    problem: str         # "error", "slow" or "malformed"
    detail: str
    where: str           # the innermost frame of an unexpected exception's traceback
    data: bytes
    seed: str
    mutators: tuple[str, ...]

    def __str__(self) -> str:
        where = f" at {self.where}" if self.where else ""
        return (f"{self.target} case {self.case} ({self.seed!r} + {'+'.join(self.mutators)}): "
                f"{self.problem}: {self.detail}{where}")


@dataclass
class Report:
    target: str
    cases: int = 0
    accepted: int = 0
    rejected: int = 0
    run_s: float = 0.0               # time inside the target calls only
    slowest_s: float = 0.0
    n_failures: int = 0
    reruns: int = 0                  # inputs over the budget once, run again
    contended: int = 0               # of those, over again in wall time only (see fuzz)
    failures: list[Failure] = field(default_factory=list)   # the first few
    known: Counter = field(default_factory=Counter)
    mutators: Counter = field(default_factory=Counter)

    @property
    def inputs_per_s(self) -> float:
        return self.cases / self.run_s if self.run_s > 0 else math.nan


def _where(e: BaseException) -> str:
    tb = traceback.extract_tb(e.__traceback__)
    if not tb:
        return ""
    frame = tb[-1]
    return f"{Path(frame.filename).name}:{frame.lineno} in {frame.name}"


def _timed(target: Target, data: bytes, seed: M.Seed, work: Path
           ) -> tuple[float, float, Any, Any]:
    """(perf_counter seconds, this thread's CPU seconds, result, exception) of one call."""
    arg = target.prepare(data, seed, work)
    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        result, exc = target.run(arg), None
    except Exception as e:  # noqa: BLE001 - judging what escapes is the point
        result, exc = None, e
    return time.perf_counter() - t0, time.thread_time() - c0, result, exc


@dataclass(frozen=True)
class Outcome:
    problem: str          # "", "error", "slow" or "malformed"
    detail: str
    where: str
    seconds: float        # time.perf_counter around the call
    accepted: bool        # returned a value (rather than raising an allowed error)
    cpu_seconds: float = 0.0   # this thread's CPU time in the call


def run_input(target: Target, data: bytes, seed: M.Seed, work: Path,
              budget_s: float = M.BUDGET_S) -> Outcome:
    """One input, judged. An input over the budget is "slow" here; :func:`fuzz` runs those
    once more at the end of the target's run (a burst of load on a shared machine lasts
    longer than one call) and keeps the faster run."""
    dt, cpu, result, exc = _timed(target, data, seed, work)
    if exc is not None and not isinstance(exc, target.errors):
        return Outcome("error", f"{type(exc).__name__}: {exc}"[:300], _where(exc), dt, False,
                       cpu)
    try:
        if exc is not None:
            if target.check_error is not None:
                target.check_error(exc)
        else:
            target.check(result)
    except AssertionError as e:
        return Outcome("malformed", str(e)[:300], "", dt, exc is None, cpu)
    if dt > budget_s:
        return Outcome("slow", f"{dt * 1e3:.1f} ms ({cpu * 1e3:.1f} ms of CPU), twice over "
                               f"{budget_s * 1e3:.0f} ms", "", dt, exc is None, cpu)
    return Outcome("", "", "", dt, exc is None, cpu)


def fuzz(target: Target, cases: int, work: Path, seed: int = M.SEED,
         budget_s: float = M.BUDGET_S, keep: int = 20,
         progress: Callable[[int], None] | None = None) -> Report:
    """Run ``cases`` inputs of ``target``'s stream for ``seed``; keep the first ``keep``
    failures (all are counted)."""
    work.mkdir(parents=True, exist_ok=True)
    corpus = target.corpus()
    mutators, first = target.mutators(), target.first()
    rng = M.target_rng(target.name, seed)
    report = Report(target.name)
    for s in corpus:  # warm up (imports, caches) and make sure every seed is as meant
        o = run_input(target, s.data, s, work, math.inf)
        if o.problem or o.accepted != s.valid:
            raise AssertionError(f"{target.name}: seed {s.name!r}: "
                                 f"{o.problem or ('accepted' if o.accepted else 'rejected')} "
                                 f"{o.detail} {o.where}")
    slow: list[tuple[int, bytes, M.Seed, tuple[str, ...], Outcome]] = []

    def record(case: int, data: bytes, s: M.Seed, chain: tuple[str, ...], o: Outcome) -> None:
        if not o.problem:
            return
        k = known(target.name, o.problem, f"{o.detail} @ {o.where}")
        if k is not None:
            report.known[k.summary] += 1
            return
        report.n_failures += 1
        if len(report.failures) < keep:
            report.failures.append(Failure(target.name, case, o.problem, o.detail, o.where,
                                           data, s.name, chain))

    for case in range(cases):
        data, s, chain = M.mutate(rng, corpus, mutators, target.weights, first)
        if target.fixup is not None and rng.random() < 0.5:
            data = target.fixup(data)
            chain = (*chain, "fixup")
        report.mutators.update(chain)
        o = run_input(target, data, s, work, budget_s)
        report.cases += 1
        report.run_s += o.seconds
        report.accepted += o.accepted
        report.rejected += not o.accepted and o.problem in ("", "slow")
        if o.problem == "slow":
            slow.append((case, data, s, chain, o))
        else:
            report.slowest_s = max(report.slowest_s, o.seconds)
            record(case, data, s, chain, o)
        if progress is not None:
            progress(case)
    for case, data, s, chain, first_try in slow:   # once more, after the load that was
        o = run_input(target, data, s, work, budget_s)
        o = o if o.seconds < first_try.seconds else first_try
        report.reruns += 1
        if o.problem == "slow" and o.cpu_seconds <= budget_s:
            # over in wall time, but the thread was not running for the difference: other
            # processes had the CPU (two cores shared by several test runs), not this input
            report.contended += 1
            o = replace(o, problem="")
        report.slowest_s = max(report.slowest_s, o.seconds)
        record(case, data, s, chain, o)
    return report


def scratch() -> tempfile.TemporaryDirectory:
    """A scratch folder for the targets that read files, in memory where the system has one
    (the budget is for the reader, not for a disk journal on a shared machine)."""
    shm = Path("/dev/shm")
    where = shm if shm.is_dir() and os.access(shm, os.W_OK) else None
    return tempfile.TemporaryDirectory(prefix="mocapnav-fuzz-", dir=where)


def replay_input(target: Target, data: bytes, kind: str = "") -> Outcome:
    """A saved input again (``kind``: its seed's, e.g. the NatNet version "3.0"). Judged as
    :func:`fuzz` judges its inputs: one over the budget is run once more and the faster run
    kept (a test worker's collector once took 127 ms of CPU inside a 1 ms load of a saved
    mission); over the budget in wall time but not in this thread's CPU time is the
    machine's load (other processes had the CPU), not the input."""
    seed = M.Seed("saved input", data, kind)
    with scratch() as d:
        o = run_input(target, data, seed, Path(d))
        if o.problem == "slow":
            again = run_input(target, data, seed, Path(d))
            o = again if again.seconds < o.seconds else o
    if o.problem == "slow" and o.cpu_seconds <= M.BUDGET_S:
        o = replace(o, problem="")
    return o
