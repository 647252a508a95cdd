"""The flight log: every channel round-trips, a log cut at any byte still reads as a prefix
(in both layouts: zstd chunks, the default, and top-level records), a chunk is decompressed
only within bounds, the CSV export is exact, the file is readable while open and after kill
-9, and the schemas describe the payloads. These tests are about mocapnav's own channels, so
they open logs without the Foxglove channels (tests/runtime/test_foxglove_log.py has those)."""

from __future__ import annotations

import base64
import csv
import itertools
import json
import math
import os
import random
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from mocapnav.config import Config
from mocapnav.core.supervisor import Phase
from mocapnav.core.types import (
    BodyPose,
    DroneMode,
    Estimate,
    LinkAction,
    LinkCommand,
    MocapFrame,
    Setpoint,
    VehicleSample,
    VelocityCommand,
)
from mocapnav.errors import MocapnavError
from mocapnav.flightlog import writer as fl
from mocapnav.flightlog.reader import (
    LogReader,
    LogRecord,
    csv_name,
    export_csv,
    flatten,
    log_header,
    read_log,
    vehicle_sample_of,
)
from mocapnav.flightlog.writer import (
    CHANNELS,
    FLUSH_PERIOD_S,
    FlightLog,
    FlightLogError,
    NotAFlightLog,
    to_jsonable,
)
from mocapnav.sim.model.simulator import TruthSample

REPO = Path(__file__).resolve().parents[2]
FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
NATNET_FRAME = FIXTURES / "natnet-motive-2.1" / "mocapframe_packet_v3.bin"
NAVDATA = FIXTURES / "node-ar-drone-0.3.3" / "navdata.bin"
MCAP_MAGIC = b"\x89MCAP0\r\n"


# -- sample data --------------------------------------------------------------------------------

def _estimate(t_s: float, x: float = 1.0) -> Estimate:
    return Estimate(t_s, (x, -2.5, 1.25), 0.1 + 0.2, (0.01, 1e-300, -0.0), 1 / 3,
                    (1e-4, 2e-4, 3e-4), 5e-324, (1e-3, 2e-3, 3e-3), 0.7, False)


def _frame(t_s: float, n_bodies: int = 2) -> MocapFrame:
    bodies = [BodyPose("drone", (0.5, 1.5, 1.0), (0.0, 0.0, 0.0998, 0.995), 0.2),
              BodyPose("box", (2.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), 0.0, False)]
    return MocapFrame(t_s, 1234 + int(t_s * 100), tuple(bodies[:n_bodies]))


COMMAND = LinkCommand(LinkAction.FLY, VelocityCommand((0.25, -0.125, 0.05), -0.3),
                      (0.2, 0.01, 0.0), 1.5707963267948966)
SETPOINT = Setpoint((1.0, 2.0, 1.2), -3.141592653589793)
TRUTH = TruthSample(0.0, (0.49, 1.51, 0.99), 0.19, DroneMode.FLYING, False)


def _packets() -> list[tuple[str, bytes, dict[str, Any]]]:
    return [("/mocap/raw", NATNET_FRAME.read_bytes(),
             {"protocol": "natnet", "peer": ("192.168.0.10", 1511)}),
            ("/link/tx", b"AT*PCMD=5,1,0,0,0,0\r", {"protocol": "ardrone-at",
                                                     "peer": "192.168.1.1:5556"}),
            ("/link/rx", NAVDATA.read_bytes(), {"protocol": "ardrone-navdata",
                                                "peer": "192.168.1.1:5554"}),
            ("/mocap/raw", bytes(range(256)) + b"\x00\xff", {"protocol": "vrpn",
                                                             "direction": "rx"})]


def _write_every_channel(log: FlightLog, t0_s: float = 10.0, n: int = 12) -> list[LogRecord]:
    """Writes every channel (but /summary) n times; returns what read_log must give back."""
    expected: list[LogRecord] = []

    def put(channel: str, t_s: float, payload: dict[str, Any]) -> None:
        expected.append(LogRecord(channel, round(t_s * 1e9) / 1e9, to_jsonable(payload)))

    for i in range(n):
        t = t0_s + 0.1 * i + 1e-10 * i  # off the nanosecond grid on purpose
        for channel, data, meta in _packets():
            log.write_bytes(channel, t, data, meta)
            put(channel, t, fl.packet_payload(channel, data, meta, t))
        frame = _frame(t, 1 + i % 2)
        log.frame(frame)
        put("/mocap/frame", frame.t_s, fl.frame_payload(frame))
        est = _estimate(t, x=i * 0.1)
        log.estimate(est)
        put("/estimate", est.t_s, fl.estimate_payload(est))
        log.setpoint(t, SETPOINT, waypoint_index=i % 3)
        put("/setpoint", t, fl.setpoint_payload(SETPOINT, i % 3))
        log.command(t, COMMAND)
        put("/command", t, fl.command_payload(COMMAND))
        sample = VehicleSample(t, (0.01, -0.02, 1.5), None if i % 2 else (0.1, 0.0, -0.1),
                               None, (0.2, math.nan, 0.0), 0.9, 4.25 + i)
        log.vehicle_sample(sample)
        put("/vehicle/sample", t, fl.vehicle_sample_payload(sample))
        got = vehicle_sample_of(LogRecord("/vehicle/sample", t,
                                          to_jsonable(fl.vehicle_sample_payload(sample))))
        assert got.t_s == t and got.v_b_flu_mps[0] == 0.2 and math.isnan(got.v_b_flu_mps[1])
        assert got.specific_force_b_flu_mps2 is None and got.t_vehicle_s == 4.25 + i
        log.truth(TRUTH, v_w_mps=(0.1, 0.0, math.nan), min_clearance_m=math.inf)
        put("/truth", TRUTH.t_s, fl.truth_payload(TRUTH, (0.1, 0.0, math.nan), math.inf))
        if i % 4 == 0:
            log.event(t, f"phase:{Phase.MISSION.value}", str(i))
            put("/event", t, {"kind": "phase:mission", "detail": str(i)})
    return expected


def _open(path: Path, **kw: Any) -> FlightLog:
    kw.setdefault("foxglove", False)
    return FlightLog.open(path, config=Config(), mission={"name": "square", "waypoints": 4},
                          meta={"argv": ["mocapnav", "fly", "--sim"], "simulated": True}, **kw)


@pytest.fixture(params=["zstd-chunks", "records"])
def full_log(tmp_path: Path, request: pytest.FixtureRequest) -> tuple[Path, list[LogRecord]]:
    path = tmp_path / "logs" / "deep" / "flight.mcap"
    log = _open(path, fsync=False, chunked=request.param == "zstd-chunks")
    expected = _write_every_channel(log)
    summary = {"completed": True, "events": [{"t_s": 1.0, "kind": "phase:done"}]}
    log.close(summary)
    stats = {"messages": {ch: sum(1 for r in expected if r.channel == ch)
                          for ch in dict.fromkeys(r.channel for r in expected)},
             "raw_bytes": sum(len(base64.b64decode(r.payload["data"])) for r in expected
                              if r.channel in fl.RAW_CHANNELS),
             "raw_dropped": 0, "io_error": None}
    t_end = max(r.t_s for r in expected)
    expected.append(LogRecord("/summary", t_end, {"flight": summary, "log": stats}))
    return path, expected


# -- round trip ---------------------------------------------------------------------------------

def test_every_channel_reads_back_equal(full_log: tuple[Path, list[LogRecord]]) -> None:
    path, expected = full_log
    reader = LogReader(path)
    got = list(reader)
    assert {r.channel for r in got} == set(CHANNELS)
    assert got == expected
    assert reader.finished and reader.truncated_at is None and reader.skipped == 0
    # tuples became lists, NaN/inf null, enums their values, bytes base64 of the real packet
    est = next(r for r in got if r.channel == "/estimate")
    assert est.payload["v_w_mps"] == [0.01, 1e-300, -0.0]
    assert math.copysign(1.0, est.payload["v_w_mps"][2]) == -1.0
    assert est.payload["var_yaw_rad2"] == 5e-324
    truth = next(r for r in got if r.channel == "/truth")
    assert truth.payload["v_w_mps"] == [0.1, 0.0, None] and truth.payload["mode"] == "flying"
    assert truth.payload["min_clearance_m"] is None
    raw = next(r for r in got if r.channel == "/mocap/raw")
    assert base64.b64decode(raw.payload["data"]) == NATNET_FRAME.read_bytes()
    assert raw.payload["size_bytes"] == NATNET_FRAME.stat().st_size
    assert raw.payload["peer"] == "192.168.0.10:1511" and raw.payload["direction"] == "rx"
    tx = next(r for r in got if r.channel == "/link/tx")
    assert tx.payload["direction"] == "tx"


def test_log_time_is_the_given_time_in_nanoseconds(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    with _open(path, fsync=False) as log:
        for t in (0.0, 1e-9, 123.456789012, 86400.000000001, -1.0, math.nan):
            log.event(t, "warning", repr(t))
    with open(path, "rb") as f:
        times = [m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=False)]
    # negative times clamp to 0; a NaN time reuses the last good one rather than losing data
    assert times[:6] == [0, 1, 123456789012, 86400000000001, 0, 0]


def test_header_holds_config_mission_meta(full_log: tuple[Path, list[LogRecord]]) -> None:
    path, _ = full_log
    h = log_header(path)
    assert h["format"] == fl.FORMAT
    assert h["config"] == to_jsonable(Config())
    assert h["config"]["controller"]["x"]["kp_per_s"] == Config().controller.x.kp_per_s
    assert h["mission"] == {"name": "square", "waypoints": 4}
    assert h["meta"]["argv"] == ["mocapnav", "fly", "--sim"]


def test_the_mcap_library_reads_the_log_as_foxglove_would(
        full_log: tuple[Path, list[LogRecord]]) -> None:
    path, expected = full_log
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == len(expected)
        got = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            spec = CHANNELS[channel.topic]
            assert schema.name == spec.schema_name
            assert json.loads(schema.data) == spec.schema
            got.append((channel.topic, json.loads(message.data)))
        assert [md.name for md in reader.iter_metadata()] == [fl.HEADER_NAME]
    assert got == [(r.channel, r.payload) for r in expected]
    # one schema per schema name: the three packet channels share RawPacket
    assert len(summary.schemas) == len({s.schema_name for s in CHANNELS.values()})


# -- truncation ---------------------------------------------------------------------------------

def _record_ends(data: bytes) -> list[tuple[int, int]]:
    """(opcode, end offset) of each top-level record up to DataEnd (an independent framer)."""
    ends, pos = [], len(MCAP_MAGIC)
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        pos += 9 + length
        ends.append((opcode, pos))
        if opcode == 0x0F:  # DataEnd: the summary section follows
            break
    return ends


def _message_units(data: bytes) -> list[tuple[int, int, int]]:
    """(start, end, messages held) of each top-level Message or Chunk record, in order; a
    chunk's messages are counted by the ``mcap`` library, not by the reader under test."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    units, start = [], len(MCAP_MAGIC)
    for opcode, end in _record_ends(data):
        if opcode == 0x05:
            units.append((start, end, 1))
        elif opcode == 0x06:
            import io

            chunk = Chunk.read(ReadDataStream(io.BytesIO(data[start + 9:end])))
            units.append((start, end, sum(isinstance(r, Message)
                                          for r in breakup_chunk(chunk))))
        start = end
    return units


def test_the_default_log_is_zstd_chunks_closed_at_every_flush(tmp_path: Path) -> None:
    path = tmp_path / "c.mcap"
    log = _open(path, fsync=False)
    for i in range(400):   # 4 s of estimates at 100 Hz: a chunk per flush period
        log.estimate(_estimate(0.01 * i))
    log.event(4.0, "warning", "x")     # an event closes the chunk at once
    flushes = log.flushes
    log.close()
    data = path.read_bytes()
    opcodes = [op for op, _ in _record_ends(data)]
    assert 0x05 not in opcodes         # no message outside a chunk
    units = _message_units(data)
    assert len(units) == flushes + 1   # + the chunk holding /summary, closed at the end
    assert sum(n for _, _, n in units) == 402
    assert all(n <= FLUSH_PERIOD_S / 0.01 + 1 for _, _, n in units)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert len(summary.chunk_indexes) == len(units)
        assert sum(1 for _ in reader.iter_messages()) == 402


def test_a_log_cut_at_any_byte_reads_as_its_complete_prefix(
        full_log: tuple[Path, list[LogRecord]], tmp_path: Path) -> None:
    path, expected = full_log
    data = path.read_bytes()
    records = _record_ends(data)
    units = _message_units(data)
    ends = [end for _, end, _ in units]
    data_end = next(end for opcode, end in records if opcode == 0x0F)
    boundaries = {len(MCAP_MAGIC)} | {end for _, end in records}
    assert sum(n for _, _, n in units) == len(expected)
    rng = random.Random(20240611)
    cuts = {0, 1, 7, 8, 9, 16, 17, len(data) - 1, len(data), ends[0] - 1, ends[0], ends[-1]}
    cuts |= {rng.randrange(len(data) + 1) for _ in range(200)}
    cuts |= {rng.randrange(s + 1, e) for s, e, _ in units}   # inside every chunk or record
    cut_path = tmp_path / "cut.mcap"
    for cut in sorted(cuts):
        cut_path.write_bytes(data[:cut])
        reader = LogReader(cut_path)
        got = list(reader)
        n_complete = sum(n for _, e, n in units if e <= cut)
        assert got == expected[:n_complete], cut
        assert reader.skipped == 0
        if cut >= data_end:
            assert reader.finished
        else:
            assert not reader.finished
        if cut in boundaries:
            assert reader.truncated_at is None, cut
        elif len(MCAP_MAGIC) < cut < ends[-1]:
            assert reader.truncated_at is not None and reader.truncated_at < cut, cut
            assert max(b for b in boundaries if b < cut) == reader.truncated_at


def test_a_garbled_length_is_a_cut_not_an_allocation(
        full_log: tuple[Path, list[LogRecord]], tmp_path: Path) -> None:
    path, expected = full_log
    data = path.read_bytes()
    units = _message_units(data)
    assert len(units) >= 4
    start, opcode = units[2][0], data[units[2][0]]
    before = sum(n for _, _, n in units[:2])
    bad = tmp_path / "garbled.mcap"
    for length in (2 ** 62, 2 ** 64 - 1, len(data)):
        bad.write_bytes(data[:start] + struct.pack("<BQ", opcode, length) + data[start + 9:])
        reader = LogReader(bad)
        assert list(reader) == expected[:before]
        assert reader.truncated_at == start


def test_a_cut_log_still_exports(full_log: tuple[Path, list[LogRecord]],
                                 tmp_path: Path) -> None:
    path, expected = full_log
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    cut_path.write_bytes(data[:len(data) // 2])
    files = export_csv(cut_path, tmp_path / "csv")
    rows = sum(len(p.read_text().splitlines()) - 1 for p in files)
    assert 0 < rows == len(list(read_log(cut_path))) < len(expected)
    assert log_header(cut_path)["mission"]["name"] == "square"


def test_a_chunked_copy_reads_the_same(full_log: tuple[Path, list[LogRecord]],
                                       tmp_path: Path) -> None:
    """Other MCAP tools (mcap compress, Foxglove) may re-write a log in compressed chunks."""
    path, expected = full_log
    copy = tmp_path / "chunked.mcap"
    with open(path, "rb") as f, open(copy, "wb") as out:
        reader = make_reader(f)
        w = Writer(out, chunk_size=4096, compression=CompressionType.ZSTD)
        w.start()
        md = next(iter(reader.iter_metadata()))
        w.add_metadata(md.name, md.metadata)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(channel.topic, "json",
                                                          schemas[schema.id])
            w.add_message(channels[channel.id], message.log_time, message.data,
                          message.publish_time, message.sequence)
        w.finish()
    assert list(read_log(copy)) == expected
    assert log_header(copy)["mission"]["name"] == "square"
    data = copy.read_bytes()
    for cut in range(0, len(data), max(1, len(data) // 37)):
        copy.write_bytes(data[:cut])
        got = list(read_log(copy))
        assert got == expected[:len(got)]


# -- CSV ----------------------------------------------------------------------------------------

def _parse_cell(cell: str, like: Any) -> Any:
    """Parse a CSV cell as the type the payload had (a string "3" stays a string)."""
    if like is None:
        assert cell == ""
        return None
    if isinstance(like, bool):
        assert cell in ("true", "false")
        return cell == "true"
    if isinstance(like, int):
        return int(cell)
    if isinstance(like, float):
        return float(cell)
    return cell


def test_csv_export_round_trips_every_number(full_log: tuple[Path, list[LogRecord]],
                                             tmp_path: Path) -> None:
    path, expected = full_log
    out = tmp_path / "out" / "csv"
    files = export_csv(path, out)
    by_channel: dict[str, list[LogRecord]] = {}
    for r in expected:
        by_channel.setdefault(r.channel, []).append(r)
    assert [p.name for p in files] == [csv_name(ch) for ch in by_channel]
    assert (out / "mocap_frame.csv") in files
    n_floats = 0
    for p, (channel, records) in zip(files, by_channel.items()):
        with open(p, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
        header, body = rows[0], rows[1:]
        assert header[0] == "t_s" and len(body) == len(records)
        for row, rec in zip(body, records):
            assert float(row[0]) == rec.t_s
            cells = dict(zip(header[1:], row[1:]))
            flat = flatten(rec.payload)
            assert set(flat) <= set(cells)
            for key, cell in cells.items():
                if key not in flat:
                    assert cell == ""  # e.g. the second body of a one-body frame
                    continue
                value = _parse_cell(cell, flat[key])
                assert value == flat[key] and type(value) is type(flat[key]), (p.name, key)
                if isinstance(value, float):
                    n_floats += 1
                    assert math.copysign(1.0, value) == math.copysign(1.0, flat[key])
    assert n_floats > 500
    frame_cols = (out / "mocap_frame.csv").read_text().splitlines()[0].split(",")
    assert frame_cols[:4] == ["t_s", "frame", "bodies_0.name", "bodies_0.p_w_m_0"]
    assert "bodies_1.q_wb_xyzw_3" in frame_cols


def test_csv_renames_a_payload_t_s_and_keeps_hard_floats(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    hard = [0.1 + 0.2, 1 / 3, 5e-324, 1.7976931348623157e308, -0.0, 2.0 ** -1074 * 3, 1e22,
            123456789.12345679]
    with _open(path, fsync=False) as log:
        log.write("/event", 1.0, {"kind": "warning", "detail": "a,b\n\"c\"", "t_s": 0.75,
                                  "hard": hard})
    files = export_csv(path, tmp_path / "csv")
    assert [f.name for f in files] == ["event.csv", "summary.csv"]
    with open(files[0], newline="") as f:
        header, row = list(csv.reader(f))
    cells = dict(zip(header, row))
    assert cells["t_s"] == "1.0" and cells["payload_t_s"] == "0.75"
    assert cells["detail"] == "a,b\n\"c\""
    assert [float(cells[f"hard_{i}"]) for i in range(len(hard))] == hard


# -- durability ---------------------------------------------------------------------------------

def test_the_log_is_readable_while_open(tmp_path: Path) -> None:
    assert FLUSH_PERIOD_S <= 0.5  # the documented bound on what a crash may lose
    path = tmp_path / "open.mcap"
    log = _open(path)
    log.event(math.nan, "phase:wait_pose")  # the first message, with a broken time: on file
    assert [r.payload["kind"] for r in read_log(path)] == ["phase:wait_pose"]
    written: list[float] = [0.0]
    for i in range(300):
        t = 5.0 + 0.01 * i
        log.estimate(_estimate(t))
        written.append(round(t * 1e9) / 1e9)
        if i % 50 == 49:
            got = [r.t_s for r in read_log(path)]
            assert got == written[:len(got)]  # a prefix of what was written
            assert all(w in got for w in written if w <= t - FLUSH_PERIOD_S)
            assert len(got) < len(written)   # buffered, not written through per message
    # an event is on the file at once, with everything before it
    log.event(t, "warning", "battery low")
    got = list(read_log(path))
    assert len(got) == len(written) + 1 and got[-1].payload["detail"] == "battery low"
    assert got[0].payload["kind"] == "phase:wait_pose" and got[0].t_s == 0.0
    reader = LogReader(path)
    assert len(list(reader)) == len(got) and not reader.finished
    log.flush()
    log.close()
    reader = LogReader(path)
    assert len(list(reader)) == len(got) + 1 and reader.finished


KILL_SCRIPT = """
import os, signal, sys
from mocapnav.flightlog.writer import FlightLog
log = FlightLog.open(sys.argv[1], config={}, mission={}, meta={})
for i in range(3001):
    log.write("/estimate", i * 0.001, {"i": i})
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_the_log_survives_kill_9(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = subprocess.run([sys.executable, "-c", KILL_SCRIPT, str(path)], check=False, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True,
                          timeout=60)
    assert proc.returncode == -9, proc.stderr.decode()
    reader = LogReader(path)
    got = [r.payload["i"] for r in reader]
    assert not reader.finished
    # everything older than one flush period before the last write (t = 3.0 s) survived
    assert got == list(range(len(got))) and len(got) >= 2501
    assert log_header(path)["config"] == {}


def test_fsync_runs_off_the_calling_thread(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    real_fsync = os.fsync
    threads: list[str] = []

    def spy(fd: int) -> None:
        threads.append(threading.current_thread().name)
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", spy)
    log = _open(tmp_path / "s.mcap")
    assert threads == ["MainThread"]  # the header, before the flight starts
    for i in range(400):
        log.write("/estimate", 0.01 * i, {"i": i})
    deadline = time.monotonic() + 5.0
    while log._syncer is not None and log._syncer.count == 0 and time.monotonic() < deadline:
        time.sleep(0.001)  # waiting for the worker thread, not for simulated time
    assert "flightlog-fsync" in threads
    assert threads.count("MainThread") == 1
    assert log.flushes >= int(4.0 / FLUSH_PERIOD_S) - 1
    log.close()
    assert threads[-1] == "MainThread"  # the last sync is the caller's, after the footer


def test_flushes_follow_the_latest_log_time(tmp_path: Path) -> None:
    """Channels stamped with older times (an estimate at its measurement time) do not make
    the log flush per message; a clock that goes backwards does not stop the flushing
    forever either (it resumes once time passes the latest stamp)."""
    log = _open(tmp_path / "f.mcap", fsync=False)
    for i in range(2000):
        t = 10.0 + 0.001 * i
        log.command(t, COMMAND)
        log.estimate(_estimate(t - 0.7 if i % 2 else 10.0))
    assert 2.0 / FLUSH_PERIOD_S - 1 <= log.flushes <= 2.0 / FLUSH_PERIOD_S + 1
    log.close()


def test_an_io_error_stops_logging_but_never_raises(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    log = _open(tmp_path / "full.mcap", fsync=False)
    log.event(1.0, "phase:takeoff")

    def disk_full(*a: object, **k: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(log._writer, "add_message", disk_full)
    log.estimate(_estimate(1.1))  # does not raise: the flight goes on
    assert isinstance(log.error, OSError)
    log.estimate(_estimate(1.2))
    log.close({"completed": True})
    got = list(read_log(tmp_path / "full.mcap"))
    assert [r.channel for r in got] == ["/event"]


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_a_log_that_cannot_be_written_fails_at_open() -> None:
    with pytest.raises(FlightLogError, match="cannot write"):
        FlightLog.open(Path("/dev/full"), config={}, mission={}, meta={}, overwrite=True,
                       fsync=False)


# -- errors and misuse --------------------------------------------------------------------------

@pytest.mark.parametrize("content", [
    b"this is not an mcap file at all",
    b"\x89PNG\r\n\x1a\n" + bytes(100),
    b"abc",
    b"\x89MCAX",
    MCAP_MAGIC + b"\x05" + bytes(30),  # the magic, then no Header
    bytes(np.random.default_rng(7).integers(0, 256, 4096, dtype=np.uint8)),
])
def test_a_file_that_is_not_mcap_raises_a_clear_error(tmp_path: Path, content: bytes) -> None:
    p = tmp_path / "junk.mcap"
    p.write_bytes(content)
    with pytest.raises(NotAFlightLog, match="not an MCAP file") as info:
        read_log(p)
    assert isinstance(info.value, MocapnavError) and str(p) in str(info.value)
    with pytest.raises(NotAFlightLog):
        export_csv(p, tmp_path / "csv")
    assert not (tmp_path / "csv").exists()


def test_an_mcap_that_is_not_a_flight_log_raises(tmp_path: Path) -> None:
    p = tmp_path / "ros.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start(profile="ros1")
        sid = w.register_schema("std_msgs/String", "ros1msg", b"string data")
        cid = w.register_channel("/chatter", "ros1", sid)
        w.add_message(cid, 1, b"\x02\x00\x00\x00hi", 1)
        w.finish()
    with pytest.raises(NotAFlightLog, match="encoding 'ros1'"):
        list(read_log(p))
    with pytest.raises(NotAFlightLog, match="not a mocapnav flight log"):
        log_header(p)


def test_empty_and_missing_files(tmp_path: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert list(read_log(empty)) == []  # a log cut at byte 0
    with pytest.raises(FlightLogError, match="file not found"):
        read_log(tmp_path / "nope.mcap")


def test_misuse_raises_flight_log_error(tmp_path: Path) -> None:
    path = tmp_path / "m.mcap"
    log = _open(path, fsync=False)
    with pytest.raises(FlightLogError, match="unknown log channel '/estimates'"):
        log.write("/estimates", 0.0, {})
    with pytest.raises(FlightLogError, match="not a raw-packet channel"):
        log.write_bytes("/estimate", 0.0, b"x", {"protocol": "natnet"})
    with pytest.raises(FlightLogError, match="unknown packet meta"):
        log.write_bytes("/mocap/raw", 0.0, b"x", {"protocol": "natnet", "port": 1})
    with pytest.raises(FlightLogError, match="needs 'protocol'"):
        log.write_bytes("/mocap/raw", 0.0, b"x", {"peer": "a:1"})
    with pytest.raises(FlightLogError, match="direction"):
        log.write_bytes("/link/tx", 0.0, b"x", {"protocol": "mavlink", "direction": "out"})
    with pytest.raises(FlightLogError, match="cannot log"):
        log.write("/event", 0.0, {"kind": "x", "detail": object()})
    with pytest.raises(FlightLogError, match="cannot log"):
        log.close({"bad": object()})  # raises, but only after finishing the file
    log.close()  # idempotent
    with pytest.raises(FlightLogError, match="after close"):
        log.event(1.0, "late")
    with pytest.raises(FlightLogError, match="already exists"):
        _open(path)
    reader = LogReader(path)
    assert list(reader) == [] and reader.finished


def test_to_jsonable() -> None:
    assert to_jsonable({"a": (1, 2.5, math.nan), "b": LinkAction.LAND, 3: [math.inf, -math.inf],
                        "c": b"\x00\xff", "d": np.array([1.5, 2.0]), "e": np.float32(0.5),
                        "f": np.int64(7), "g": COMMAND.twist_b, "h": None, "i": True}) == {
        "a": [1, 2.5, None], "b": "land", "3": [None, None], "c": "AP8=", "d": [1.5, 2.0],
        "e": 0.5, "f": 7, "g": {"v_b_mps": [0.25, -0.125, 0.05], "yaw_rate_radps": -0.3},
        "h": None, "i": True}
    assert fl.encode_payload({"x": math.nan, "y": (1.0,)}) == b'{"x":null,"y":[1.0]}'
    assert fl.encode_payload({"x": 0.1}) == b'{"x":0.1}'


# -- schemas ------------------------------------------------------------------------------------

SUPPORTED_KEYWORDS = {"title", "description", "type", "properties", "required",
                      "additionalProperties", "items", "minItems", "maxItems", "enum", "minimum",
                      "contentEncoding"}
_TYPES = {"number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
          "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
          "string": lambda v: isinstance(v, str), "boolean": lambda v: isinstance(v, bool),
          "object": lambda v: isinstance(v, dict), "array": lambda v: isinstance(v, list),
          "null": lambda v: v is None}


def schema_errors(value: Any, schema: dict[str, Any], where: str = "$") -> list[str]:
    """A small JSON Schema validator for the keywords the flight log uses (jsonschema is not a
    dependency); test_schemas_use_only_supported_keywords keeps it sufficient."""
    t = schema.get("type")
    if t is not None:
        types = t if isinstance(t, list) else [t]
        if not any(_TYPES[x](value) for x in types):
            return [f"{where}: expected {t}, got {value!r}"]
    errors = []
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{where}: {value!r} not in {schema['enum']}")
    if "minimum" in schema and _TYPES["number"](value) and value < schema["minimum"]:
        errors.append(f"{where}: {value} < {schema['minimum']}")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        errors += [f"{where}: missing {k!r}" for k in schema.get("required", ())
                   if k not in value]
        for k, v in value.items():
            extra = schema.get("additionalProperties", True)
            if k in props:
                errors += schema_errors(v, props[k], f"{where}.{k}")
            elif extra is False:
                errors.append(f"{where}: unexpected {k!r}")
            elif isinstance(extra, dict):
                errors += schema_errors(v, extra, f"{where}.{k}")
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0) or len(value) > schema.get("maxItems",
                                                                             math.inf):
            errors.append(f"{where}: {len(value)} items")
        if "items" in schema:
            for i, v in enumerate(value):
                errors += schema_errors(v, schema["items"], f"{where}[{i}]")
    return errors


def _keywords(schema: Any) -> set[str]:
    if not isinstance(schema, dict):
        return set()
    out = set(schema)
    for k, v in schema.items():
        if k == "properties":
            for sub in v.values():
                out |= _keywords(sub)
        elif k in ("items", "additionalProperties"):
            out |= _keywords(v)
    return out


def test_schemas_use_only_supported_keywords() -> None:
    for spec in CHANNELS.values():
        assert _keywords(spec.schema) <= SUPPORTED_KEYWORDS, spec.topic
        json.dumps(spec.schema)


def test_the_schemas_validate_the_payloads(full_log: tuple[Path, list[LogRecord]]) -> None:
    path, expected = full_log
    seen = set()
    for rec in read_log(path):
        assert schema_errors(rec.payload, dict(CHANNELS[rec.channel].schema)) == [], rec
        seen.add(rec.channel)
    assert seen == set(CHANNELS)
    try:
        import jsonschema
    except ImportError:
        return
    for rec in expected:
        jsonschema.validate(rec.payload, CHANNELS[rec.channel].schema)


@pytest.mark.parametrize(("channel", "payload", "error"), [
    ("/estimate", {**to_jsonable(fl.estimate_payload(_estimate(0.0))), "p_w_m": [1.0, 2.0]},
     "2 items"),
    ("/estimate", {k: v for k, v in to_jsonable(fl.estimate_payload(_estimate(0.0))).items()
                   if k != "coasting"}, "missing 'coasting'"),
    ("/command", {**to_jsonable(fl.command_payload(COMMAND)), "action": "loop"}, "not in"),
    ("/command", {**to_jsonable(fl.command_payload(COMMAND)), "yaw_rate_radps": "fast"},
     "expected"),
    ("/event", {"kind": "warning", "detail": "x", "extra": 1}, "unexpected 'extra'"),
    ("/mocap/raw", {**fl.packet_payload("/mocap/raw", b"x", {"protocol": "natnet"}),
                    "size_bytes": -1}, "< 0"),
    ("/mocap/frame", {"frame": 1, "bodies": [{"name": "d"}]}, "missing 'p_w_m'"),
    ("/summary", {"flight": None, "log": {"messages": {"/event": 1.5}, "io_error": None}},
     "expected integer"),
])
def test_the_schemas_reject_wrong_payloads(channel: str, payload: dict[str, Any],
                                           error: str) -> None:
    errors = schema_errors(payload, dict(CHANNELS[channel].schema))
    assert any(error in e for e in errors), errors


# -- a real flight ------------------------------------------------------------------------------

def test_a_simulated_flight_logs_and_reads_back(tmp_path: Path) -> None:
    from mocapnav.mission import load_mission
    from mocapnav.runtime.assembly import fly_simulated

    path = tmp_path / "flight.mcap"
    cfg = Config()
    mission = load_mission(REPO / "missions" / "hover.yaml", cfg)
    log = FlightLog.open(path, config=cfg, mission=mission, meta={"fast": True}, fsync=False)
    logged_events = 0

    def on_snapshot(snap: Any) -> None:
        nonlocal logged_events
        if snap.estimate is not None:
            log.estimate(snap.estimate)
        if snap.setpoint is not None:
            log.setpoint(snap.t_s, snap.setpoint, snap.waypoint_index)
        if snap.command is not None:
            log.command(snap.t_s, snap.command)
        for ev in snap.events[logged_events:]:
            log.event(ev.t_s, ev.label, ev.detail)
        logged_events = len(snap.events)

    result = fly_simulated(cfg, mission, fast=True, seed=3, on_snapshot=on_snapshot)
    for sample in result.sim.truth if result.sim else ():
        log.truth(sample)
    log.close(result.summary())
    records = list(read_log(path))
    kinds = [r.payload["kind"] for r in records if r.channel == "/event"]
    phases = [k for k in kinds if k.startswith("phase:")]
    assert phases[0] == "phase:takeoff" and phases[-1] == "phase:done"
    assert "vehicle_mode" in kinds                 # the vehicle's own mode changes are events
    assert records[-1].channel == "/summary"
    assert records[-1].payload["flight"]["mission"] == mission.name
    # the Foxglove channels are derived beside them (test_foxglove_log.py checks them)
    assert {r.channel for r in records if r.channel.startswith("/foxglove/")} == {
        "/foxglove/tf/estimate", "/foxglove/tf/truth", "/foxglove/scene", "/foxglove/log"}
    records = [r for r in records if not r.channel.startswith("/foxglove/")]
    sample = records[::17] + [r for r in records if r.channel in ("/event", "/summary")]
    assert {r.channel for r in sample} == {"/estimate", "/setpoint", "/command", "/event",
                                           "/truth", "/summary"}
    for rec in sample:
        assert schema_errors(rec.payload, dict(CHANNELS[rec.channel].schema)) == [], rec
    est = [r for r in records if r.channel == "/estimate"]
    assert len(est) > 100 and all(a.t_s <= b.t_s for a, b in itertools.pairwise(est))
    assert log_header(path)["mission"]["name"] == mission.name


# -- damaged and hostile payloads (tests/fuzz found some of these) ------------------------------

def _raw_log(path: Path, messages: list[tuple[str, bytes]],
             header: dict[str, str] | None = None) -> Path:
    """A log as the writer lays it out, with message payloads given as raw JSON text (the
    writer itself would refuse what these tests need)."""
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=False, compression=CompressionType.NONE)
        w.start(profile="", library="test")
        w.add_metadata(fl.HEADER_NAME, header or {"format": fl.FORMAT, "config": "{}",
                                                  "mission": "{}", "meta": "{}"})
        cids: dict[str, int] = {}
        for i, (topic, data) in enumerate(messages):
            if topic not in cids:
                sid = w.register_schema(topic, fl.SCHEMA_ENCODING, b"{}")
                cids[topic] = w.register_channel(topic, fl.MESSAGE_ENCODING, sid)
            w.add_message(cids[topic], 1000 + i, data, 1000 + i, i)
        w.finish()
    return path


@pytest.mark.parametrize("depth", [40, 950, 100_000])
def test_a_deeply_nested_payload_is_a_flight_log_error(tmp_path: Path, capsys,
                                                       depth: int) -> None:
    """100 000 levels: json.loads raised RecursionError; 950: the export's flatten did."""
    from mocapnav.cli import main

    deep = b'{"kind": "x", "detail": ' + b"[" * depth + b"]" * depth + b"}"
    path = _raw_log(tmp_path / "deep.mcap", [("/event", b'{"kind": "a", "detail": ""}'),
                                             ("/event", deep)])
    with pytest.raises(FlightLogError, match=r"deep\.mcap: the /event message at byte \d+: "
                                             r"its JSON payload nests deeper than 32 levels"):
        list(read_log(path))
    with pytest.raises(FlightLogError, match="nests deeper"):
        export_csv(path, tmp_path / "csv")
    assert main(["log", "export", str(path), "--csv", str(tmp_path / "csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: {path}: the /event message") and "Traceback" not in err


def test_flatten_takes_any_depth() -> None:
    deep: dict[str, Any] = {"v": 1.5}
    for _ in range(5000):
        deep = {"a": deep}
    assert flatten(deep) == {"a." * 5000 + "v": 1.5}
    assert flatten({"p": [1, [2, {"q": 3}]], "z": None}) == {"p_0": 1, "p_1_0": 2,
                                                              "p_1_1.q": 3, "z": None}


@pytest.mark.parametrize("number", [b"NaN", b"Infinity", b"-Infinity", b"1e999", b"-1E+400"])
def test_a_non_finite_number_makes_a_record_damaged(tmp_path: Path, number: bytes) -> None:
    """JSON has no NaN and the writer logs non-finite floats as null: Python's json would
    have handed these on as floats."""
    good = b'{"kind": "a", "detail": "", "x": 1e300}'
    path = _raw_log(tmp_path / "nan.mcap", [("/event", good),
                                            ("/event", b'{"kind": "b", "x": ' + number + b"}"),
                                            ("/event", good)])
    reader = LogReader(path)
    records = list(reader)
    assert [r.payload["kind"] for r in records] == ["a", "a"] and reader.skipped == 1
    header = {"format": fl.FORMAT, "config": '{"x": ' + number.decode() + "}", "mission": "{}",
              "meta": "{}"}
    with pytest.raises(NotAFlightLog, match="header field 'config' is not JSON"):
        log_header(_raw_log(tmp_path / "nan-header.mcap", [], header))


def test_a_header_nested_too_deep_is_not_a_flight_log(tmp_path: Path) -> None:
    header = {"format": fl.FORMAT, "config": "{}", "mission": "[" * 100_000 + "]" * 100_000,
              "meta": "{}"}
    with pytest.raises(NotAFlightLog, match="header field 'mission' nests too deep"):
        log_header(_raw_log(tmp_path / "deep-header.mcap", [], header))


def test_raw_traffic_past_the_budget_is_counted_not_stored(tmp_path: Path) -> None:
    """A flood cannot fill the disk: past the budget raw datagrams are counted, one warning
    event says so, and the decoded channels are still written."""
    log = FlightLog.open(tmp_path / "f.mcap", config={}, mission={}, meta={}, fsync=False)
    log.raw_budget_bytes = 10_000
    for i in range(100):
        log.write_bytes("/mocap/raw", 0.01 * i, bytes(500),
                        {"protocol": "natnet", "peer": ("127.0.0.1", 1510), "direction": "rx"})
    log.event(1.0, "phase:done")
    log.close({"completed": True})
    records = list(read_log(tmp_path / "f.mcap"))
    raw = [r for r in records if r.channel == "/mocap/raw"]
    assert len(raw) == 20 and log.raw_dropped == 80 and log.raw_bytes == 10_000
    warnings = [r for r in records if r.channel == "/event" and r.payload["kind"] == "warning"]
    assert len(warnings) == 1 and "budget" in warnings[0].payload["detail"]
    summary = records[-1].payload["log"]
    assert summary["raw_dropped"] == 80 and summary["raw_bytes"] == 10_000


def test_csv_export_names_are_plain_and_distinct() -> None:
    from mocapnav.flightlog.reader import csv_names

    names = csv_names(["/a/b", "/a_b", "/A_B", "/../../etc/x", "/", "/mocap/frame"])
    assert names == {"/a/b": "a_b.csv", "/a_b": "a_b-2.csv", "/A_B": "A_B-3.csv",
                     "/../../etc/x": "_.._etc_x.csv", "/": "channel.csv",
                     "/mocap/frame": "mocap_frame.csv"}
    assert all("/" not in n and not n.startswith(".") for n in names.values())
