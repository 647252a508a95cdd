"""VRPN codec against a real vrpn_server 07.38 / vrpn_print_devices capture.

Fixtures (tests/fixtures/vrpn-server-07.38/, see the shared fixtures README): raw TCP streams of
a TCP-only session (conn1_*) and a default-mode session (conn0_* plus udp/), and annotated.txt,
the capture tool's own decode of every message, used here as the independent expected values.
"""

from __future__ import annotations

import ast
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mocapnav.codecs import vrpn as V
from mocapnav.codecs.vrpn import VrpnError

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "vrpn-server-07.38"
SERVER_TCP = (FIXTURES / "conn1_3883to53025.bin").read_bytes()  # TCP-only mode, server -> client
CLIENT_TCP = (FIXTURES / "conn1_53025to3883.bin").read_bytes()  # TCP-only mode, client -> server
# Default mode: the server (ephemeral port 55191) connected back to the client's port 47277.
SERVER_TCP0 = (FIXTURES / "conn0_55191to47277.bin").read_bytes()
CLIENT_TCP0 = (FIXTURES / "conn0_47277to55191.bin").read_bytes()
UDP_REPORTS = sorted((FIXTURES / "udp").glob("udp_0[0-9][0-9]_51658to41742.bin"))
LOB = (FIXTURES / "udp" / "udp_000_53027to3883.bin").read_bytes()
ANNOTATED = (FIXTURES / "annotated.txt").read_text().splitlines()

SERVER_SENDERS = ("VRPN Control", "Spin0", "Null0", "Button0", "Fly0", "vrpn_Forwarder_Brain")
# The types the real server declared after STANDARD_TYPES, in its order.
SERVER_EXTRA_TYPES = (
    "vrpn_Button Change",
    "vrpn_Button States",
    "vrpn_Button Admin",
    "vrpn_Button Alert",
    "vrpn_Forwarder_Brain start_forwarding",
    "vrpn_Forwarder_Brain forward",
    "vrpn_Analog Channel",
    "vrpn_Dial update",
)

# Spin0 turns about +z at 0.25 rev/s from server start t0: q = (0, 0, sin(pi t/4), cos(pi t/4)).
# Solving each captured quaternion for t0 gives the same value to float precision, modulo 4 s
# (q(t + 4 s) = -q(t)); the latest such t0 before the first captured packet (LOB request at
# ...608.563) is ...607.559526, exactly 1 s before Button0's first toggle report (...608.559756),
# so it is the server start. Kept as integer seconds + microseconds: a float of 1.8e9 s only
# resolves 0.24 us.
SPIN_T0 = (1797263607, 559526)
# The server computed each quaternion from the same microsecond timestamp it put in the header,
# so the only disagreement is float64 rounding (~1e-15). 1e-9 leaves room for that and still
# fails if our time decoding were off by a single microsecond (pi/4 * 1e-6 = 7.9e-7).
SPIN_TOL = 1e-9


def events_of(stream: bytes, conn: V.VrpnConnection | None = None) -> list[V.VrpnEvent]:
    conn = conn if conn is not None else V.VrpnConnection()
    events = conn.feed(stream)
    conn.feed_eof()
    return events


def usec(t_s: float) -> int:
    """Whole microseconds since the epoch (exact: 1.8e15 < 2**53)."""
    return round(t_s * 1e6)


# ---------------------------------------------------------------------------------------------
# annotated.txt, the capture tool's independent decode


_LINE = re.compile(
    r"@(?P<off>\d+): len=(?P<len>\d+) \(payload \d+, padded \d+\) t=(?P<sec>\d+)\.(?P<us>\d{6}) "
    r"seq=(?P<seq>\d+) sender=(?P<sid>-?\d+)\((?P<sname>[^)]*)\) "
    r"type=(?P<tid>-?\d+)\((?P<tname>[^)]*)\) ?(?P<rest>.*)$"
)
_NUMS = re.compile(r"-?\d+\.\d+")


def annotations(prefix: str) -> list[re.Match[str]]:
    lines = [line for line in ANNOTATED if line.startswith(prefix + " @") and "COOKIE" not in line]
    out = [_LINE.search(line) for line in lines]
    assert out and all(out), prefix
    return [m for m in out if m is not None]


def check_annotated(raws: list[V.RawMessage], events: list[Any], notes: list[re.Match[str]]) -> int:
    """Compare framed messages and decoded events with the annotation lines; return the number
    of tracker reports compared value by value."""
    assert len(raws) == len(events) == len(notes)
    trackers = 0
    for raw, ev, note in zip(raws, events, notes, strict=True):
        where = note.group(0)[:40]
        assert raw.offset == int(note["off"]), where
        assert 24 + len(raw.payload) == int(note["len"]), where
        assert usec(raw.t_s) == int(note["sec"] + note["us"]), where
        assert (raw.seq, raw.sender_id, raw.type_id) == (
            int(note["seq"]),
            int(note["sid"]),
            int(note["tid"]),
        ), where
        assert (ev.t_s, ev.seq) == (raw.t_s, raw.seq)
        rest = note["rest"]
        if raw.type_id in (V.SENDER_DESCRIPTION, V.TYPE_DESCRIPTION):
            name = re.search(r"name='([^']*)'", rest)[1]
            ident = ev.sender_id if raw.type_id == V.SENDER_DESCRIPTION else ev.type_id
            assert (ident, ev.name) == (raw.sender_id, name), where
        elif raw.type_id == V.UDP_DESCRIPTION:
            assert isinstance(ev, V.UdpDescription)
            assert f"udp_port={ev.port} host='{ev.host}'" == rest, where
        else:
            assert ev.sender == note["sname"], where
            tname = note["tname"]
            kind = {
                V.POS_QUAT: V.TrackerPose,
                V.VELOCITY: V.TrackerVelocity,
                V.ACCELERATION: V.TrackerAcceleration,
                V.PING: V.Ping,
                V.PONG: V.Pong,
            }.get(tname, V.Message)
            assert type(ev) is kind, where
            if kind is V.Message:
                assert ev.type_name == tname
                assert ev.payload.hex() == rest.removeprefix("payload="), where
            if kind in (V.TrackerPose, V.TrackerVelocity, V.TrackerAcceleration):
                trackers += 1
                assert f"sensor={ev.sensor} pad={ev.sensor} " in rest, where
                printed = [float(x) for x in _NUMS.findall(rest)]
                ours = _values(ev)
                assert len(printed) == len(ours), where
                # annotated.txt prints 4 decimals
                assert np.allclose(ours, printed, rtol=0, atol=0.5e-4 + 1e-12), where
    return trackers


def _values(ev: V.TrackerPose | V.TrackerVelocity | V.TrackerAcceleration) -> list[float]:
    if isinstance(ev, V.TrackerPose):
        return [*ev.p_mc_m, *ev.q_mc_xyzw]
    vec = ev.v_mc_mps if isinstance(ev, V.TrackerVelocity) else ev.a_mc_mps2
    return [*vec, *ev.dq_mc_xyzw, ev.dt_s]


def raw_messages(stream: bytes) -> list[V.RawMessage]:
    items = V.MessageFramer().feed(stream)
    assert isinstance(items[0], V.Cookie)
    return [m for m in items[1:] if isinstance(m, V.RawMessage)]


# ---------------------------------------------------------------------------------------------
# Module rules


def test_codec_module_is_sans_io() -> None:
    root = Path(V.__file__)
    files = sorted(root.parent.rglob("*.py")) if root.name == "__init__.py" else [root]
    imported = set()
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module.split(".")[0])
    assert "struct" in imported           # the walk saw the code, not just re-exports
    assert not imported & {"asyncio", "socket", "time", "yaml", "rich"}


def test_error_is_one_codec_error() -> None:
    from mocapnav.errors import CodecError

    assert issubclass(VrpnError, CodecError) and issubclass(VrpnError, ValueError)


# ---------------------------------------------------------------------------------------------
# Cookie


def test_cookie_matches_capture_both_ways() -> None:
    assert V.encode_cookie() == SERVER_TCP[:24] == CLIENT_TCP[:24] == SERVER_TCP0[:24]
    assert SERVER_TCP[:24] == b"vrpn: ver. 07.38  0\0\0\0\0\0"
    assert V.decode_cookie(SERVER_TCP[:24]) == V.Cookie(minor=38, log_mode=0)


@pytest.mark.parametrize("minor", [0, 35, 38, 99])
@pytest.mark.parametrize("log_mode", [0, 1, 2, 3])
def test_cookie_round_trip(minor: int, log_mode: int) -> None:
    data = V.encode_cookie(log_mode, minor)
    assert len(data) == 24 and data[16:18] == b"  " and data[19:] == b"\0" * 5
    assert V.decode_cookie(data) == V.Cookie(minor=minor, log_mode=log_mode)


def test_older_minor_version_is_accepted() -> None:
    conn = V.VrpnConnection()
    assert conn.feed(b"vrpn: ver. 07.35  0\0\0\0\0\0") == [V.Cookie(minor=35, log_mode=0)]
    assert conn.state is V.ConnectionState.CONNECTED


@pytest.mark.parametrize(
    "cookie",
    [
        b"vrpn: ver. 08.38  0\0\0\0\0\0",  # other major
        b"vrpn: ver. 06.38  0\0\0\0\0\0",
        b"vrpn: ver. 07-38  0\0\0\0\0\0",
        b"VRPN: ver. 07.38  0\0\0\0\0\0",
        b"vrpn: ver. 07.3x  0\0\0\0\0\0",
        b"vrpn: ver. 07.38  4\0\0\0\0\0",  # log mode out of 0..3
        b"GET / HTTP/1.1\r\nHost: x\r\n",
    ],
)
def test_bad_cookie_is_refused(cookie: bytes) -> None:
    conn = V.VrpnConnection()
    with pytest.raises(VrpnError, match="cookie at offset"):
        conn.feed(cookie)
    assert conn.state is V.ConnectionState.FAILED
    with pytest.raises(VrpnError):
        conn.feed(b"")


def test_cookie_encoder_refuses_misuse() -> None:
    for args in [(4, 38), (-1, 38), (0, 100)]:
        with pytest.raises(VrpnError):
            V.encode_cookie(*args)
    with pytest.raises(VrpnError):
        V.decode_cookie(b"vrpn: ver. 07.38")


# ---------------------------------------------------------------------------------------------
# The real TCP-only stream, server -> client


def test_server_stream_senders_and_types() -> None:
    conn = V.VrpnConnection()
    events = events_of(SERVER_TCP, conn)
    assert events[0] == V.Cookie(38, 0)
    senders = [e for e in events if isinstance(e, V.SenderDescription)]
    types = [e for e in events if isinstance(e, V.TypeDescription)]
    assert [(e.sender_id, e.name) for e in senders] == list(enumerate(SERVER_SENDERS))
    assert len(types) == 26 and len(conn.remote_types) == 26
    assert conn.remote_types[4] == "vrpn_Tracker Pos_Quat"
    assert [conn.remote_types[i] for i in range(26)] == [*V.STANDARD_TYPES, *SERVER_EXTRA_TYPES]
    assert dict(conn.remote_senders) == dict(enumerate(SERVER_SENDERS))
    assert len(events) == 1 + 1004  # annotated.txt: 1004 messages, all bytes consumed


def test_server_stream_matches_annotation() -> None:
    # annotated.txt lists the first 400 of the 1004 messages, then the totals
    assert "c1 3883->53025: 1004 messages, 91304/91304 bytes consumed" in ANNOTATED
    notes = annotations("c1 3883->53025")
    assert len(notes) == 400
    events = events_of(SERVER_TCP)[1:]
    raws = raw_messages(SERVER_TCP)
    assert len(raws) == len(events) == 1004 and raws[-1].offset == 91304 - 96
    n = check_annotated(raws[:400], events[:400], notes)
    assert n == 366  # the Pos_Quat, Velocity and Acceleration lines among those 400


def test_hand_decoded_first_pos_quat() -> None:
    # HAND_DECODE_tcp_mode.txt: first Pos_Quat at stream offset 1848
    events = events_of(SERVER_TCP)
    first = next(e for e in events if isinstance(e, V.TrackerPose))
    assert first.sender == "Spin0" and first.sensor == 0 and first.seq == 33
    assert usec(first.t_s) == 1797263612_078920
    assert first.p_mc_m == (0.0, 0.0, 0.0)
    assert [math.copysign(1, x) for x in first.q_mc_xyzw[:2]] == [-1, -1]  # sent as -0.0
    assert first.q_mc_xyzw[2:] == pytest.approx((-0.396711, -0.917944), abs=1e-6)


def _spin_t_s(t_s: float) -> float:
    whole = math.floor(t_s)
    micro = round((t_s - whole) * 1e6)
    return (whole - SPIN_T0[0]) + (micro - SPIN_T0[1]) * 1e-6


def _assert_spin(poses: list[V.TrackerPose]) -> None:
    assert poses
    for pose in poses:
        half = math.pi * _spin_t_s(pose.t_s) / 4
        expected = np.array([0.0, 0.0, math.sin(half), math.cos(half)])
        q = np.array(pose.q_mc_xyzw)
        err = min(np.abs(q - expected).max(), np.abs(q + expected).max())
        assert err < SPIN_TOL, (pose, expected)
        assert pose.p_mc_m == (0.0, 0.0, 0.0) and pose.sensor == 0


def test_spin0_quaternions_follow_rotation_from_server_start() -> None:
    poses = [e for e in events_of(SERVER_TCP) if isinstance(e, V.TrackerPose)]
    spin = [e for e in poses if e.sender == "Spin0"]
    assert len(spin) == 231
    _assert_spin(spin)
    # The Velocity report's rotation is 0.25 rev/s over its dt_s
    vel = next(e for e in events_of(SERVER_TCP) if isinstance(e, V.TrackerVelocity))
    turn = 2 * math.atan2(vel.dq_mc_xyzw[2], vel.dq_mc_xyzw[3]) / (2 * math.pi)
    assert vel.sender == "Spin0" and turn / vel.dt_s == pytest.approx(0.25, abs=1e-12)


def test_null0_two_sensors_identity_and_fly0_moves_along_x() -> None:
    poses = [e for e in events_of(SERVER_TCP) if isinstance(e, V.TrackerPose)]
    null = [e for e in poses if e.sender == "Null0"]
    assert {e.sensor for e in null} == {0, 1} and len(null) == 50
    assert all(e.p_mc_m == (0.0, 0.0, 0.0) and e.q_mc_xyzw == (0, 0, 0, 1) for e in null)
    fly = [e for e in poses if e.sender == "Fly0"]
    xs = [e.p_mc_m[0] for e in fly]
    assert all(e.p_mc_m[1:] == (0.0, 0.0) for e in fly)
    assert xs == sorted(xs) and xs[-1] > xs[0] > 0
    rate = (xs[1] - xs[0]) / (fly[1].t_s - fly[0].t_s)  # button held: 0.1 m/s
    assert rate == pytest.approx(0.1, rel=1e-3)


# ---------------------------------------------------------------------------------------------
# The client -> server stream and the default-mode (UDP) session


def test_client_stream_decodes() -> None:
    conn = V.VrpnConnection()
    events = events_of(CLIENT_TCP, conn)
    check_annotated(raw_messages(CLIENT_TCP), events[1:], annotations("c1 53025->3883"))
    assert conn.remote_senders[1] == "Spin0"
    pings = [e for e in events if isinstance(e, V.Ping)]
    assert len(pings) == 5 and {p.sender for p in pings} == {"Spin0"}


def test_default_mode_tcp_streams_decode() -> None:
    server = events_of(SERVER_TCP0)
    client = events_of(CLIENT_TCP0)
    check_annotated(raw_messages(SERVER_TCP0), server[1:], annotations("c0 55191->47277"))
    check_annotated(raw_messages(CLIENT_TCP0), client[1:], annotations("c0 47277->55191"))
    # UDP descriptions go first, before any sender or type description
    assert server[1] == V.UdpDescription(47403, "127.0.0.1", server[1].t_s, 0)
    assert client[1] == V.UdpDescription(41742, "127.0.0.1", client[1].t_s, 0)
    assert sum(isinstance(e, V.Pong) for e in server) == 5


def test_udp_datagrams_decode_as_whole_messages() -> None:
    conn = V.VrpnConnection()
    conn.feed(SERVER_TCP0)  # the ids of the UDP messages are described on TCP
    notes = iter(annotations_udp())
    counts, poses = [], []
    for path in UDP_REPORTS:
        data = path.read_bytes()
        raws = V.split_datagram(data)
        events = conn.decode_datagram(data)
        counts.append(len(events))
        check_annotated(raws, events, [next(notes) for _ in raws])
        poses += [e for e in events if isinstance(e, V.TrackerPose) and e.sender == "Spin0"]
    assert len(UDP_REPORTS) == 10 and counts == [3, 3, 1, 3, 3, 1, 3, 3, 1, 3]
    _assert_spin(poses)  # same server, same start, 3.5 s earlier


def annotations_udp() -> list[re.Match[str]]:
    out = []
    for i in range(1, 11):
        out += annotations(f"udp#{i} 51658->41742")
    return out


def test_lob_request() -> None:
    assert V.decode_lob_request(LOB) == V.LobRequest("127.0.0.1", 47277)
    assert V.encode_lob_request("127.0.0.1", 47277) == LOB
    for bad in [b"127.0.0.1\0", b"127.0.0.1 0\0", b"127.0.0.1 99999\0", b"a b c\0", b"x"]:
        with pytest.raises(VrpnError):
            V.decode_lob_request(bad)
    with pytest.raises(VrpnError):
        V.encode_lob_request("bad host", 1)


@pytest.mark.parametrize("cut", [1, 23, 24, 87, 100, 279])
def test_truncated_datagram_is_refused(cut: int) -> None:
    data = UDP_REPORTS[0].read_bytes()
    with pytest.raises(VrpnError, match="datagram offset"):
        V.split_datagram(data[:cut])
    conn = V.VrpnConnection()
    conn.feed(SERVER_TCP0)
    with pytest.raises(VrpnError):
        conn.decode_datagram(data + b"\0" * (280 - cut))
    # a bad datagram is dropped; the connection stays usable
    assert conn.state is V.ConnectionState.CONNECTED
    assert len(conn.decode_datagram(data)) == 3


def test_undescribed_ids_pass_through_unresolved() -> None:
    conn = V.VrpnConnection()  # no TCP descriptions yet
    events = conn.decode_datagram(UDP_REPORTS[0].read_bytes())
    assert [type(e) for e in events] == [V.Message] * 3
    assert events[0].sender is None and events[0].type_name is None
    assert (events[0].sender_id, events[0].type_id, len(events[0].payload)) == (1, 4, 64)


# ---------------------------------------------------------------------------------------------
# Stream feeding: whole, byte by byte, random chunks, concatenated, trailing junk


def test_feeding_byte_by_byte_and_in_chunks_gives_the_same_events() -> None:
    whole = events_of(SERVER_TCP)
    conn = V.VrpnConnection()
    one = [e for i in range(len(SERVER_TCP)) for e in conn.feed(SERVER_TCP[i : i + 1])]
    assert one == whole
    rng = np.random.default_rng(3883)
    for _ in range(5):
        conn = V.VrpnConnection()
        cuts = np.sort(rng.integers(0, len(SERVER_TCP), size=rng.integers(1, 400)))
        pieces = np.split(np.frombuffer(SERVER_TCP, np.uint8), cuts)
        chunked = [e for piece in pieces for e in conn.feed(piece.tobytes())]
        assert chunked == whole
        assert conn.pending_bytes == 0


def test_concatenated_messages_decode_again() -> None:
    body = SERVER_TCP[24:]
    events = events_of(SERVER_TCP[:24] + body + body)
    once = events_of(SERVER_TCP)
    assert events == once + once[1:]  # re-described ids are simply described again


@pytest.mark.parametrize(
    "junk",
    [
        b"\xff\xff\xff\xff",  # length 4 294 967 295
        b"\x00\x00\x00\x17garbage",  # length 23 < header
        b"\x00\x00\xfa\x01",  # 64 001 > what any VRPN peer sends
        b"\x00\x00\x00\x18" + b"\0" * 12 + b"\xff\xff\xff\xfa" + b"\0" * 4,  # system type -6
    ],
)
def test_trailing_junk_that_cannot_be_a_message_raises(junk: bytes) -> None:
    conn = V.VrpnConnection()
    conn.feed(SERVER_TCP)
    with pytest.raises(VrpnError, match=f"offset {len(SERVER_TCP)}"):
        conn.feed(junk)
    assert conn.state is V.ConnectionState.FAILED
    with pytest.raises(VrpnError, match="already failed"):
        conn.feed(SERVER_TCP[24:112])
    with pytest.raises(VrpnError):  # also when the junk comes in the same read
        V.VrpnConnection().feed(SERVER_TCP + junk)


@pytest.mark.parametrize("junk", [b"\x00", b"\x00\x00\x00", b"\x00\x00\x00\x58" + b"\x6b" * 40])
def test_trailing_junk_that_may_start_a_message_stays_buffered(junk: bytes) -> None:
    # Shorter than a length field, or a plausible header whose message has not all arrived:
    # the stream parser cannot tell yet, so it buffers; the end of the stream reveals it.
    conn = V.VrpnConnection()
    events = conn.feed(SERVER_TCP)
    assert conn.feed(junk) == []
    assert conn.pending_bytes == len(junk)
    with pytest.raises(VrpnError, match=f"incomplete message at offset {len(SERVER_TCP)}"):
        conn.feed_eof()
    assert len(events) == 1005


def test_clean_end_of_stream() -> None:
    conn = V.VrpnConnection()
    conn.feed(SERVER_TCP)
    conn.feed_eof()
    assert conn.state is V.ConnectionState.CLOSED
    short = V.VrpnConnection()
    assert short.feed(SERVER_TCP[:10]) == []
    with pytest.raises(VrpnError, match="incomplete cookie at offset 0"):
        short.feed_eof()


def test_bytes_after_end_of_stream_raise() -> None:
    conn = V.VrpnConnection()
    conn.feed_eof()  # closed before anything arrived
    with pytest.raises(VrpnError, match="offset 0 after the peer closed"):
        conn.feed(SERVER_TCP[:24])
    conn = V.VrpnConnection()
    conn.feed(SERVER_TCP[:72])
    conn.feed_eof()
    with pytest.raises(VrpnError, match="offset 72 after the peer closed"):
        conn.feed(SERVER_TCP[72:112])


def test_buffer_is_bounded() -> None:
    framer = V.MessageFramer()
    framer.feed(SERVER_TCP[:24])
    header = V.encode_message(7, 1, b"\0" * (64000 - 24), 1.0, 0)
    assert len(header) == 64000
    assert framer.feed(header[:-1]) == [] and framer.pending_bytes == 63999
    (raw,) = framer.feed(header[-1:])
    assert len(raw.payload) == 64000 - 24 and framer.pending_bytes == 0
    with pytest.raises(VrpnError, match="length field 64001"):
        V.MessageFramer(expect_cookie=False).feed(b"\x00\x00\xfa\x01")
    with pytest.raises(VrpnError):
        V.encode_message(7, 1, b"\0" * 63977, 1.0, 0)


# ---------------------------------------------------------------------------------------------
# Malformed messages


def _conn_with_descriptions() -> V.VrpnConnection:
    conn = V.VrpnConnection()
    conn.feed(SERVER_TCP[:1848])  # cookie + all descriptions + Button0 state
    return conn


@pytest.mark.parametrize(
    ("type_id", "sender_id", "payload", "match"),
    [
        (V.SENDER_DESCRIPTION, 2000, V.encode_name("x"), "id 2000"),
        (V.SENDER_DESCRIPTION, -1, V.encode_name("x"), "id -1"),
        (V.TYPE_DESCRIPTION, 3, b"\0\0\0\x09abc\0", "name length 9"),
        (V.TYPE_DESCRIPTION, 3, b"\0\0\0\x00", "payload of 4"),
        (V.TYPE_DESCRIPTION, 3, b"\0\0\0\x02\0\0", "empty name"),
        (V.TYPE_DESCRIPTION, 3, b"\0\0\0\x65" + b"a" * 101, "payload of 105"),
        (V.UDP_DESCRIPTION, 0, b"127.0.0.1\0", "port 0"),
        (V.UDP_DESCRIPTION, 5000, b"\0", "empty host"),
        (V.LOG_DESCRIPTION, 4, b"\0" * 10, "log mode 4"),
        (V.LOG_DESCRIPTION, 1, b"\0\0\0\x05\0\0\0\x00ab\0\0", "name lengths"),
        (V.LOG_DESCRIPTION, 1, b"\0\0\0\x01\0\0\0\x00ab\0\0", "not NUL-terminated"),
        (-6, 0, b"", "unknown system type -6"),
        (4, 1, b"\0" * 63, "payload of 63 bytes, expected 64"),
        (5, 1, b"\0" * 64, "payload of 64 bytes, expected 72"),
    ],
)
def test_malformed_messages_raise(type_id: int, sender_id: int, payload: bytes, match: str) -> None:
    conn = _conn_with_descriptions()
    with pytest.raises(VrpnError, match=match):
        conn.feed(V.encode_message(type_id, sender_id, payload, 5.0, 9))


def test_sensor_comes_from_the_first_field_and_pad_is_ignored() -> None:
    conn = _conn_with_descriptions()
    payload = bytes.fromhex("00000001 00000000") + b"\0" * 56  # sensor 1, pad 0
    (pose,) = conn.feed(V.encode_message(4, 2, payload, 5.0, 9))
    assert (pose.sender, pose.sensor) == ("Null0", 1)


def test_log_description_and_disconnect() -> None:
    enc = V.VrpnEncoder([])
    conn = V.VrpnConnection()
    conn.feed(V.encode_cookie())
    data = enc.log_description(3, "in.vrpn", "", 2.5, 7) + enc.disconnect(3.0, 8)
    assert conn.feed(data) == [V.LogDescription(3, "in.vrpn", "", 2.5, 7), V.Disconnect(3.0, 8)]
    assert conn.state is V.ConnectionState.CLOSED
    with pytest.raises(VrpnError, match="after the peer closed"):
        conn.feed(enc.ping(V.CONTROL_SENDER, 4.0, 9))


def test_odd_name_bytes_survive() -> None:
    name = b"R\xe4ceQuad".decode("utf-8", "surrogateescape")  # Latin-1 'a umlaut', not UTF-8
    assert V.decode_name(V.encode_name(name)) == name
    assert V.encode_name(name) == b"\0\0\0\x09R\xe4ceQuad\0"
    for bad in ["", "a\0b", "x" * 96, "\ud800"]:
        with pytest.raises(VrpnError):
            V.encode_name(bad)


# ---------------------------------------------------------------------------------------------
# Round trips


def _server_encoder() -> V.VrpnEncoder:
    return V.VrpnEncoder(SERVER_SENDERS[1:], SERVER_EXTRA_TYPES)


def test_reencoding_the_real_stream_is_byte_exact() -> None:
    enc = _server_encoder()
    out = [SERVER_TCP[:24]]
    for ev in events_of(SERVER_TCP)[1:]:
        if isinstance(ev, V.SenderDescription):
            assert enc.sender_id(ev.name) == ev.sender_id
            out.append(V.encode_message(-1, ev.sender_id, V.encode_name(ev.name), ev.t_s, ev.seq))
        elif isinstance(ev, V.TypeDescription):
            assert enc.type_id(ev.name) == ev.type_id
            out.append(V.encode_message(-2, ev.type_id, V.encode_name(ev.name), ev.t_s, ev.seq))
        elif isinstance(ev, V.TrackerPose):
            out.append(enc.pos_quat(ev.sender, ev.sensor, ev.p_mc_m, ev.q_mc_xyzw, ev.t_s, ev.seq))
        elif isinstance(ev, V.TrackerVelocity):
            args = (ev.sender, ev.sensor, ev.v_mc_mps, ev.dq_mc_xyzw, ev.dt_s, ev.t_s, ev.seq)
            out.append(enc.velocity(*args))
        elif isinstance(ev, V.TrackerAcceleration):
            args = (ev.sender, ev.sensor, ev.a_mc_mps2, ev.dq_mc_xyzw, ev.dt_s, ev.t_s, ev.seq)
            out.append(enc.acceleration(*args))
        elif isinstance(ev, V.Pong):
            out.append(enc.pong(ev.sender, ev.t_s, ev.seq))
        else:
            assert isinstance(ev, V.Message)
            out.append(enc.message(ev.sender, ev.type_name, ev.payload, ev.t_s, ev.seq))
    assert b"".join(out) == SERVER_TCP


def test_our_server_describes_itself_like_the_real_one() -> None:
    ours = raw_messages(_server_encoder().cookie() + _server_encoder().descriptions(1.0, 0))
    real = raw_messages(SERVER_TCP)[: len(ours)]
    assert len(ours) == 32
    assert [(m.type_id, m.sender_id, m.payload, m.seq) for m in ours] == [
        (m.type_id, m.sender_id, m.payload, m.seq) for m in real
    ]


_times = st.builds(
    lambda s, us: s + us / 1_000_000,
    st.integers(0, 2**32 - 1),
    st.integers(0, 999_999),
)
_floats = st.floats(allow_nan=False, width=64)
_seq = st.integers(0, 2**32 - 1)
_sensor = st.integers(-(2**31), 2**31 - 1)


@given(_sensor, st.tuples(*[_floats] * 3), st.tuples(*[_floats] * 4), _times, _seq)
def test_pos_quat_round_trip(sensor: int, p: Vec3, q: Vec4, t_s: float, seq: int) -> None:
    enc, conn = V.VrpnEncoder(["Drone"]), V.VrpnConnection()
    conn.feed(enc.cookie() + enc.descriptions(0.0, 0))
    expected = V.TrackerPose("Drone", sensor, p, q, t_s, seq)
    assert conn.feed(enc.pos_quat("Drone", sensor, p, q, t_s, seq)) == [expected]


@given(_sensor, st.tuples(*[_floats] * 3), st.tuples(*[_floats] * 4), _floats, _times, _seq)
def test_velocity_round_trip(
    sensor: int, v: Vec3, dq: Vec4, dt: float, t_s: float, seq: int
) -> None:
    enc, conn = V.VrpnEncoder(["Drone"]), V.VrpnConnection()
    conn.feed(enc.cookie() + enc.descriptions(0.0, 0))
    data = enc.velocity("Drone", sensor, v, dq, dt, t_s, seq)
    data += enc.acceleration("Drone", sensor, v, dq, dt, t_s, seq)
    assert conn.decode_datagram(data) == [
        V.TrackerVelocity("Drone", sensor, v, dq, dt, t_s, seq),
        V.TrackerAcceleration("Drone", sensor, v, dq, dt, t_s, seq),
    ]


_names = st.text(
    st.characters(exclude_categories=("Cs",), exclude_characters="\0"), min_size=1
).filter(lambda s: len(s.encode()) <= V.MAX_NAME_BYTES)


@given(st.lists(_names, min_size=1, max_size=5, unique=True), _times, _seq)
def test_descriptions_round_trip(names: list[str], t_s: float, seq: int) -> None:
    enc = V.VrpnEncoder(names)
    conn = V.VrpnConnection()
    events = conn.feed(enc.cookie() + enc.descriptions(t_s, seq % 2**31))
    first = seq % 2**31
    senders = [V.SenderDescription(i, n, t_s, first + i) for i, n in enumerate(enc.senders)]
    k = len(senders)
    types = [V.TypeDescription(i, n, t_s, first + k + i) for i, n in enumerate(enc.types)]
    assert events == [V.Cookie(), *senders, *types]
    assert dict(conn.remote_senders) == dict(enumerate(enc.senders))


@given(st.integers(1, 65535), _names, _times, _seq)
def test_udp_description_round_trip(port: int, host: str, t_s: float, seq: int) -> None:
    data = V.VrpnEncoder([]).udp_description(port, host, t_s, seq)
    assert V.VrpnConnection().decode_datagram(data) == [V.UdpDescription(port, host, t_s, seq)]


def test_encoder_refuses_misuse() -> None:
    enc = V.VrpnEncoder(["Drone"])
    bad_calls = [
        lambda: enc.pos_quat("Other", 0, (0, 0, 0), (0, 0, 0, 1), 1.0, 0),
        lambda: enc.pos_quat("Drone", 0, (0, 0), (0, 0, 0, 1), 1.0, 0),
        lambda: enc.pos_quat("Drone", 0, (0, 0, 0), ("a", 0, 0, 1), 1.0, 0),
        lambda: enc.pos_quat("Drone", 1.5, (0, 0, 0), (0, 0, 0, 1), 1.0, 0),
        lambda: enc.pos_quat("Drone", 0, (0, 0, 0), (0, 0, 0, 1), math.nan, 0),
        lambda: enc.pos_quat("Drone", 0, (0, 0, 0), (0, 0, 0, 1), -1.0, 0),
        lambda: enc.pos_quat("Drone", 0, (0, 0, 0), (0, 0, 0, 1), 1.0, 2**32),
        lambda: enc.message("Drone", "no such type", b"", 1.0, 0),
        lambda: enc.udp_description(0, "h", 1.0, 0),
        lambda: V.VrpnEncoder("Drone"),
        lambda: V.VrpnClient([]),
        lambda: V.VrpnServer("Drone"),
    ]
    for call in bad_calls:
        with pytest.raises(VrpnError):
            call()


def test_time_is_rounded_to_microseconds() -> None:
    (raw,) = V.split_datagram(V.encode_message(7, 1, b"", 1797263612.0789204, 0))
    assert raw.t_s == 1797263612.07892
    (raw,) = V.split_datagram(V.encode_message(7, 1, b"", 10.9999996, 0))
    assert raw.t_s == 11.0


# ---------------------------------------------------------------------------------------------
# Client and server state machines


def _handshake(
    client: V.VrpnConnection, server: V.VrpnConnection
) -> tuple[list[V.VrpnEvent], list[V.VrpnEvent]]:
    to_server = server.feed(client.initial_bytes(), now_s=100.0)
    to_client = client.feed(server.initial_bytes(), now_s=100.5)
    to_server += server.feed(client.data_to_send())
    to_client += client.feed(server.data_to_send())
    return to_client, to_server


def test_client_introduces_itself_like_vrpn_print_devices() -> None:
    client = V.VrpnClient(["Spin0"])
    assert client.initial_bytes() == CLIENT_TCP[:24]
    assert client.data_to_send() == b""  # nothing before the server's cookie
    assert client.send_ping("Spin0", 1.0) is False
    assert client.feed(SERVER_TCP[:24], now_s=1797263612.070852) == [V.Cookie(38, 0)]
    ours = raw_messages(CLIENT_TCP[:24] + client.data_to_send())
    real = raw_messages(CLIENT_TCP)
    # vrpn_print_devices describes VRPN Control, its device, then 4 connection types, the 11
    # tracker types and the 3 vrpn_Base types; the rest it sent only because it also opened
    # button/analog/dial remotes and echoed the server's names back.
    assert len(ours) == 2 + 18
    assert [(m.type_id, m.sender_id, m.payload, m.seq) for m in ours] == [
        (m.type_id, m.sender_id, m.payload, m.seq) for m in real[:20]
    ]


def test_client_answers_pings_and_keeps_only_its_devices() -> None:
    client = V.VrpnClient(["Spin0"])
    events = client.feed(SERVER_TCP, now_s=5.0)
    poses = [e for e in events if isinstance(e, V.TrackerPose)]
    assert len(poses) == 231 and {e.sender for e in poses} == {"Spin0"}
    assert sum(isinstance(e, V.Pong) for e in events) == 5
    assert sum(isinstance(e, V.SenderDescription) for e in events) == 6
    client.data_to_send()
    server_ping = V.encode_message(16, 1, b"", 6.0, 1004)  # server ids: Spin0 1, ping 16
    (ping,) = client.feed(server_ping, now_s=6.5)
    assert ping == V.Ping("Spin0", 6.0, 1004)
    (pong,) = raw_messages(V.encode_cookie() + client.data_to_send())
    assert (pong.type_id, pong.sender_id, pong.payload, pong.t_s) == (17, 1, b"", 6.5)
    client.feed(V.encode_message(16, 2, b"", 6.0, 1005))  # Null0 is not ours: no answer
    assert client.data_to_send() == b""


def test_pongs_are_skipped_while_output_is_backed_up() -> None:
    client = V.VrpnClient(["Spin0"])
    client.feed(SERVER_TCP[:1848])
    pings = V.encode_message(16, 1, b"", 6.0, 0) * 5000
    assert len([e for e in client.feed(pings) if isinstance(e, V.Ping)]) == 5000
    assert V.PONG_BACKLOG_BYTES <= len(client.data_to_send()) < V.PONG_BACKLOG_BYTES + 100


def test_our_server_answers_a_stock_client_like_the_stock_server() -> None:
    server = V.VrpnServer(SERVER_SENDERS[1:], SERVER_EXTRA_TYPES)
    events = server.feed(CLIENT_TCP, now_s=7.0)
    assert sum(isinstance(e, V.Ping) for e in events) == 5
    ours = raw_messages(server.initial_bytes() + server.data_to_send())
    real = raw_messages(SERVER_TCP)
    real_pongs = [(m.type_id, m.sender_id, m.payload) for m in real if m.type_id == 17]
    assert [(m.type_id, m.sender_id, m.payload) for m in ours[32:]] == real_pongs
    assert [m.seq for m in ours] == list(range(37))


def test_our_server_to_our_client() -> None:
    server = V.VrpnServer(["Drone", "Box"])
    client = V.VrpnClient(["Drone"])
    assert server.send_pose("Drone", 0, (1, 2, 3), (0, 0, 0, 1), 1.0) is False  # no handshake
    to_client, to_server = _handshake(client, server)
    assert to_client[0] == to_server[0] == V.Cookie()
    assert client.remote_senders[1] == "Drone" and client.remote_types[4] == V.POS_QUAT
    rng = np.random.default_rng(7)
    sent = []
    for k in range(50):
        p = tuple(rng.normal(size=3))
        q = tuple(rng.normal(size=4) / 2)
        t_s = (1_700_000_000_000_000 + 8333 * k) / 1e6  # whole microseconds, as on the wire
        assert server.send_pose("Drone", 0, p, q, t_s)
        assert server.send_pose("Box", 0, p, q, t_s)
        assert server.send_velocity("Drone", 0, p, q, 1 / 120, t_s)
        sent += [(p, q, t_s)]
    events = client.feed(server.data_to_send())
    poses = [e for e in events if isinstance(e, V.TrackerPose)]
    vels = [e for e in events if isinstance(e, V.TrackerVelocity)]
    assert [(e.p_mc_m, e.q_mc_xyzw, e.t_s) for e in poses] == sent
    assert [(e.v_mc_mps, e.dq_mc_xyzw, e.dt_s) for e in vels] == [
        (p, q, 1 / 120) for p, q, _ in sent
    ]
    assert all(e.sender == "Drone" for e in poses)
    seqs = [e.seq for e in events]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert client.ping("Drone", 9.0)
    server.feed(client.data_to_send(), now_s=9.25)
    assert client.feed(server.data_to_send()) == [V.Pong("Drone", 9.25, seqs[-1] + 1)]
    # Over UDP: the encoder with the simulator's own sequence numbers
    datagram = server.encoder.pos_quat("Drone", 0, (1, 2, 3), (0, 0, 0, 1), 10.0, 0)
    assert client.decode_datagram(datagram) == [
        V.TrackerPose("Drone", 0, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), 10.0, 0)
    ]


# ---------------------------------------------------------------------------------------------
# Fuzz


def _fuzz_bases() -> tuple[list[bytes], list[bytes]]:
    raws = {m.offset: m for m in raw_messages(SERVER_TCP)}

    def take(*offsets: int) -> bytes:
        out = b""
        for off in offsets:
            m = raws[off]
            out += SERVER_TCP[off : off + ((24 + len(m.payload) + 7) // 8) * 8]
        return out

    # Short real streams reaching every decoder: descriptions, Pos_Quat, Velocity,
    # Acceleration, a button message, pongs (Spin0 1 @72, Null0 2 @112, Button0 3 @152,
    # type descriptions @560..@1392, ping/pong @1280/@1336).
    head = take(72, 112, 152, 560, 616, 672, 1280, 1336, 1392)
    reports = take(1848, 1936, 2032, 2128, 2408)
    streams = [
        SERVER_TCP[:24] + head + reports,
        SERVER_TCP[:24] + head + take(1816) + reports[:88],
        SERVER_TCP0[:24] + SERVER_TCP0[24:64] + head + SERVER_TCP0[1888:1936],
        CLIENT_TCP[:24] + CLIENT_TCP[24:112] + CLIENT_TCP[1104:1216] + CLIENT_TCP[1816:1864],
        V.encode_cookie() + V.VrpnEncoder([]).log_description(1, "a", "bc", 1.0, 0),
    ]
    datagrams = [p.read_bytes() for p in UDP_REPORTS[:3]] + [LOB]
    return streams, datagrams


def _expect_only_vrpn_error(counts: dict[str, int], fn: Callable[..., None], *args: object) -> None:
    try:
        fn(*args)
        counts["ok"] += 1
    except VrpnError:
        counts["error"] += 1


def test_fuzz_only_vrpn_error() -> None:
    rng = np.random.default_rng(20240607)
    streams, datagrams = _fuzz_bases()
    base_conn = V.VrpnConnection()
    base_conn.feed(SERVER_TCP0)
    counts = {"ok": 0, "error": 0}

    def stream_case(data: bytes, chunks: int) -> None:
        conn = V.VrpnClient(["Spin0"]) if chunks % 2 else V.VrpnConnection()
        cuts = sorted(rng.integers(0, len(data) + 1, size=chunks - 1)) if chunks > 1 else []
        for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True):
            conn.feed(data[a:b], now_s=1.0)
        conn.data_to_send()
        conn.feed_eof()

    def datagram_case(data: bytes, lob: bool) -> None:
        if lob:
            V.decode_lob_request(data)
        else:
            base_conn.decode_datagram(data)

    for i in range(100_000):
        kind = i % 5
        if kind == 0 and i % 10 == 0:  # random bytes
            data = rng.bytes(int(rng.integers(0, 120)))
            _expect_only_vrpn_error(counts, stream_case, data, 1)
        elif kind == 0:  # random messages with well-formed framing, after real descriptions
            length = int(rng.integers(0, 120))
            type_id, sender_id = (int(x) for x in rng.integers(-7, 27, size=2))
            body = V.encode_message(type_id, sender_id, rng.bytes(length), 1.0, 0)
            _expect_only_vrpn_error(counts, stream_case, streams[0] + body, 1)
        elif kind == 1:  # truncated real streams
            base = streams[int(rng.integers(len(streams)))]
            data = base[: int(rng.integers(0, len(base)))]
            _expect_only_vrpn_error(counts, stream_case, data, int(rng.integers(1, 4)))
        elif kind in (2, 3):  # bit-flipped real streams
            buf = bytearray(streams[int(rng.integers(len(streams)))])
            for _ in range(int(rng.integers(1, 6))):
                pos = int(rng.integers(len(buf)))
                if rng.random() < 0.7:
                    buf[pos] ^= 1 << int(rng.integers(8))
                else:
                    buf[pos] = int(rng.integers(256))
            data = bytes(buf)
            _expect_only_vrpn_error(counts, stream_case, data, int(rng.integers(1, 4)))
        else:  # datagrams: random, truncated or bit-flipped
            buf = bytearray(datagrams[int(rng.integers(len(datagrams)))])
            mode = i % 3
            if mode == 0:
                buf = bytearray(rng.bytes(int(rng.integers(0, 300))))
            elif mode == 1:
                del buf[int(rng.integers(0, len(buf))) :]
            else:
                buf[int(rng.integers(len(buf)))] ^= 1 << int(rng.integers(8))
            data = bytes(buf)
            lob = buf[:9] == LOB[:9]
            _expect_only_vrpn_error(counts, datagram_case, data, lob)
    assert counts["ok"] + counts["error"] == 100_000
    # both outcomes occur, so the fuzz reaches past the first check of each decoder
    assert counts["ok"] > 10_000 and counts["error"] > 10_000, counts
