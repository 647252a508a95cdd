"""The NatNet client session (sans-I/O) without an event loop: the real Motive 2.1 session
(tests/fixtures/natnet-motive-2.1/traffic.pcapng) replayed at its captured times, CONNECT
back-off, the 4.x re-CONNECT and keep-alives, MODELDEF re-requests, the sender checks,
malformed and early datagrams, and the silence watchdog. Time is a float we pass in."""

from __future__ import annotations

import ast
import math
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mocapnav
from mocapnav.aio.backoff import BACKOFF_MAX_S, BACKOFF_START_S
from mocapnav.codecs import natnet as N
from mocapnav.codecs.natnet import (
    FrameReceived,
    ModelDefReceived,
    NatNetClientSession,
    ProblemKind,
    ServerInfoReceived,
    ServerProblem,
    SessionState,
    StateChanged,
)

from helpers import pcapng

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "natnet-motive-2.1"
SERVERINFO = (FIXTURES / "serverinfo_packet_v3.bin").read_bytes()
MODELDEF = (FIXTURES / "modeldef_packet_v3.bin").read_bytes()
CAPTURED_CONNECT = (FIXTURES / "connect_packet_v3.bin").read_bytes()
CAPTURED_REQUEST_MODELDEF = (FIXTURES / "requestmodeldef_packet_v3.bin").read_bytes()
MOTIVE_CLOCK_HZ = 3312787
# NatNetLib's "FrameRate" request and Motive's float32 answer, as in traffic.pcapng
CAPTURED_FRAMERATE_REQUEST = b"\x02\x00\n\x00FrameRate\x00"
CAPTURED_FRAMERATE_ANSWER = b"\x03\x00\x04\x00\x00\x00\xf0B"

HOST = "10.0.0.5"
SERVER = (HOST, 1510)      # Motive's command socket
SERVER_DATA = (HOST, 1511)  # its data socket (the real SERVERINFO's data port)

IDLE, CONNECTING, DESCRIBING, STREAMING = (SessionState.IDLE, SessionState.CONNECTING,
                                           SessionState.DESCRIBING, SessionState.STREAMING)


TRAFFIC = list(pcapng().read_udp(FIXTURES / "traffic.pcapng"))
FRAMES = [d.payload for d in TRAFFIC if d.payload[:2] == b"\x07\x00"]  # 162734..163251

RACEQUAD = N.RigidBody(2, (0.1, 1.2, -0.3), (0.0, 0.0, 0.0, 1.0))
STRANGER = N.RigidBody(9, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
MODEL_2 = N.encode(N.ModelDef((N.RigidBodyDescription("RaceQuad", 2),
                               N.RigidBodyDescription("Stranger", 9))), (3, 0))
INFO_41 = N.encode(N.ServerInfo("Motive", (3, 1, 0, 0), (4, 1, 0, 0), 10_000_000, 1511,
                                False, "239.255.42.99"))
MODEL_41 = N.encode(N.ModelDef((N.RigidBodyDescription("RaceQuad", 2),)), (4, 1))
PERIOD_S = 1 / 128   # a frame period exact in binary: sums of it are exact too


def frame_bytes(number: int, bodies: tuple[N.RigidBody, ...] = (RACEQUAD,), params: int = 0,
                version: tuple[int, int] = (3, 0)) -> bytes:
    return N.encode(N.Frame(number, bodies, params=params), version)


class Wire:
    """Drives a session as the asyncio adapter does, on a clock we set: the session's timer
    runs whenever it is due before the next datagram. Records what the session emits and
    sends (every datagram must go to the server's command address)."""

    def __init__(self, session: NatNetClientSession) -> None:
        self.session = session
        self.now_s = 0.0
        self.events: list[object] = []
        self.sent: list[tuple[float, bytes]] = []

    def _took(self, t_s: float, events: list) -> list:
        self.events.extend(events)
        for data, addr in self.session.datagrams_to_send():
            assert addr == self.session.server
            self.sent.append((t_s, data))
        return events

    def start(self, t_s: float = 0.0) -> list:
        self.now_s = t_s
        return self._took(t_s, self.session.start(t_s))

    def advance(self, t_s: float) -> None:
        """Run the timer at every deadline up to ``t_s``, then stand at ``t_s``."""
        for _ in range(100_000):
            deadline = self.session.next_deadline_s()
            if deadline > t_s:
                break
            self.now_s = max(self.now_s, deadline)
            self._took(self.now_s, self.session.handle_timer(self.now_s))
        else:
            raise AssertionError("the session's deadline does not advance")
        self.now_s = t_s

    def rx(self, t_s: float, data: bytes, sender: tuple[str, int] = SERVER,
           multicast: bool = False) -> list:
        self.advance(t_s)
        return self._took(t_s, self.session.receive_datagram(data, sender, t_s,
                                                             multicast=multicast))

    def messages(self, cls: type | None = None) -> list[tuple[float, object]]:
        """What was sent, decoded (CONNECT, REQUEST_MODELDEF, KEEPALIVE need no version)."""
        out = [(t, N.decode(d)) for t, d in self.sent]
        return [(t, m) for t, m in out if cls is None or isinstance(m, cls)]

    def times(self, cls: type) -> list[float]:
        return [t for t, _ in self.messages(cls)]

    def of(self, cls: type) -> list:
        return [e for e in self.events if isinstance(e, cls)]


def streaming(multicast: bool = False, t_s: float = 0.0) -> Wire:
    """A session that did the real 3.0 handshake at ``t_s`` (+1 ms SERVERINFO, +2 ms MODELDEF)."""
    w = Wire(NatNetClientSession(SERVER, multicast=multicast))
    w.start(t_s)
    w.rx(t_s + 0.001, SERVERINFO)
    w.rx(t_s + 0.002, MODELDEF)
    assert w.session.state is STREAMING
    return w


def stream(w: Wire, first_s: float, duration_s: float, bodies=(RACEQUAD,), number: int = 0,
           version: tuple[int, int] = (3, 0), sender=SERVER, multicast=False) -> float:
    """Frames at 128 Hz from ``first_s`` for ``duration_s``; returns the last one's time."""
    n = round(duration_s / PERIOD_S)
    for k in range(n):
        w.rx(first_s + k * PERIOD_S, frame_bytes(number + k, bodies, version=version),
             sender, multicast)
    return first_s + (n - 1) * PERIOD_S


# --------------------------------------------------------------------------- real Motive 2.1


@pytest.mark.parametrize("multicast", [True, False], ids=["multicast", "unicast"])
def test_the_real_motive_session_at_its_captured_times(multicast: bool) -> None:
    """Our CONNECT at the capture's CONNECT time, then every datagram the server sent, at its
    time: SERVERINFO, the answers to NatNetLib's other requests, MODELDEF, 518 frames (sent
    from the data port 1511; to the group, or in unicast to us)."""
    t0 = next(d.t_s for d in TRAFFIC if N.decode(d.payload).__class__ is N.Connect)
    w = Wire(NatNetClientSession(SERVER, multicast=multicast))
    assert w.start(0.0) == [StateChanged(IDLE, CONNECTING, 0.0)]
    # our CONNECT has the capture's layout (NatNetLib 3.0's): same header, same version
    (_, connect), = w.sent
    assert connect[:4] == CAPTURED_CONNECT[:4] and len(connect) == len(CAPTURED_CONNECT) == 268
    assert N.decode(connect) == N.Connect("mocapnav", (0, 1, 0, 0), (3, 0, 0, 0))
    assert N.decode(CAPTURED_CONNECT).natnet_version == (3, 0, 0, 0)
    assert w.session.next_deadline_s() == 0.5

    fed = []
    for d in TRAFFIC:
        if d.src_port == 1510 and d.t_s >= t0:           # the command socket, to the client
            w.rx(d.t_s - t0, d.payload, SERVER)
        elif d.src_port == 1511:                         # frames from the data socket
            w.rx(d.t_s - t0, d.payload, SERVER_DATA, multicast)
        else:
            continue
        fed.append((d.t_s - t0, d.payload))
    t_info = next(t for t, p in fed if p == SERVERINFO)
    t_model = next(t for t, p in fed if p == MODELDEF)
    assert 0 < t_info < 0.001 < 0.04 < t_model < 0.05

    # what we sent: CONNECT, then at SERVERINFO the very REQUEST_MODELDEF NatNetLib sent, and
    # at MODELDEF the very "FrameRate" request it sent (Motive answered 120.0 in the capture)
    assert w.sent == [(0.0, connect), (t_info, CAPTURED_REQUEST_MODELDEF),
                      (t_model, CAPTURED_FRAMERATE_REQUEST)]
    assert N.decode(CAPTURED_FRAMERATE_ANSWER).float_value == 120.0
    info = N.decode(SERVERINFO)
    expected = [StateChanged(IDLE, CONNECTING, 0.0), ServerInfoReceived(info, t_info)]
    if not multicast:  # the server says it streams to a group; the frames came to us anyway
        expected.append(ServerProblem(
            ProblemKind.MULTICAST_ONLY, f"NatNet server {HOST}:1510 streams multicast to "
            "239.255.42.99:1511; set multicast_group to receive frames", t_info))
    expected += [StateChanged(CONNECTING, DESCRIBING, t_info),
                 ModelDefReceived(N.decode(MODELDEF, (3, 0)), t_model),
                 StateChanged(DESCRIBING, STREAMING, t_model)]
    frames = w.of(FrameReceived)
    assert [e for e in w.events if not isinstance(e, FrameReceived)] == expected

    # five frames came between SERVERINFO and MODELDEF: decodable, not nameable
    early = [(t, p) for t, p in fed if p[:2] == b"\x07\x00" and t < t_model]
    assert len(early) == 5
    st = w.session.stats
    assert (st.early, st.frames, st.malformed, st.foreign) == (5, 513, 0, 0)
    assert (st.connects, st.sessions, st.modeldefs, st.modeldef_requests) == (1, 1, 1, 1)
    assert [e.frame.frame_number for e in frames] == list(range(162739, 163252))
    assert [e.t_rx_s for e in frames] == [t for t, p in fed if p[:2] == b"\x07\x00"][5:]
    assert all(dict(e.body_names) == {2: "RaceQuad"} and e.clock_hz == MOTIVE_CLOCK_HZ
               for e in frames)
    assert frames[0].frame == N.decode(FRAMES[5], (3, 0))
    assert w.session.body_names == {2: "RaceQuad"} and w.session.version == (3, 0)
    assert w.session.state is STREAMING and w.session.stats.timeouts == 0

    # then Motive stops: SERVER_SILENCE_S after its last datagram we start over
    t_last = fed[-1][0]
    w.advance(t_last + N.SERVER_SILENCE_S + 1.0)
    assert w.session.stats.timeouts == 1
    silent = w.of(ServerProblem)[-1]
    assert silent.kind is ProblemKind.SILENT and silent.t_s == t_last + N.SERVER_SILENCE_S
    assert w.events[-1] == StateChanged(STREAMING, CONNECTING, t_last + N.SERVER_SILENCE_S)
    assert w.times(N.Connect)[1:] == [t_last + N.SERVER_SILENCE_S,
                                      t_last + N.SERVER_SILENCE_S + 0.5]


# --------------------------------------------------------------------------- handshake


def test_connect_is_retried_with_capped_back_off_until_answered() -> None:
    w = Wire(NatNetClientSession(SERVER))
    w.start(0.0)
    w.advance(40.0)                                      # nobody answers
    times = w.times(N.Connect)
    assert times == [0.0, 0.5, 1.5, 3.5, 7.5, 15.5, 23.5, 31.5, 39.5]
    assert [b - a for a, b in zip(times, times[1:])] == [0.5, 1, 2, 4, 8, 8, 8, 8]
    assert w.session.stats.connects == 9 and w.session.state is CONNECTING
    assert w.session.next_deadline_s() == 47.5
    assert w.events == [StateChanged(IDLE, CONNECTING, 0.0)]    # retries change no state
    w.rx(41.0, SERVERINFO)
    w.rx(41.001, MODELDEF)
    assert w.session.state is STREAMING and w.session.stats.sessions == 1
    assert w.session.stats.connects == 9


def test_the_back_off_is_the_adapters_and_can_be_chosen() -> None:
    s = NatNetClientSession(SERVER)
    assert (s.retry_start_s, s.retry_max_s) == (BACKOFF_START_S, BACKOFF_MAX_S) == (0.5, 8.0)
    w = Wire(NatNetClientSession(SERVER, retry_start_s=0.25, retry_max_s=1.0))
    w.start(10.0)
    w.advance(14.0)
    assert w.times(N.Connect) == [10.0, 10.25, 10.75, 11.75, 12.75, 13.75]
    for start, cap in [(0.0, 1.0), (2.0, 1.0), (0.5, math.inf), (-1.0, 1.0)]:
        with pytest.raises(ValueError, match="retry_start_s"):
            NatNetClientSession(SERVER, retry_start_s=start, retry_max_s=cap)


def test_no_modeldef_after_serverinfo_starts_over_with_a_longer_delay() -> None:
    w = Wire(NatNetClientSession(SERVER))
    w.start(0.0)
    w.rx(0.25, SERVERINFO)                               # then the server goes quiet
    w.advance(2.0)
    assert [(t, type(m)) for t, m in w.messages()] == [
        (0.0, N.Connect), (0.25, N.RequestModelDef), (0.75, N.Connect), (1.75, N.Connect)]
    assert [e for e in w.events if isinstance(e, StateChanged)] == [
        StateChanged(IDLE, CONNECTING, 0.0), StateChanged(CONNECTING, DESCRIBING, 0.25),
        StateChanged(DESCRIBING, CONNECTING, 0.75)]
    assert w.session.stats.sessions == 0


def test_a_4x_server_gets_a_4x_connect_and_a_keepalive_every_second() -> None:
    w = Wire(NatNetClientSession(SERVER))
    w.start(0.0)
    w.rx(0.001, INFO_41)
    # at once: CONNECT again in the 4.x layout for the server's bitstream, MODELDEF with a mask
    assert w.messages() == [
        (0.0, N.Connect("mocapnav", (0, 1, 0, 0), (3, 0, 0, 0))),
        (0.001, N.Connect("mocapnav", (0, 1, 0, 0), (4, 1, 0, 0), subscribed_only=False,
                          bitstream_version=(4, 1, 0, 0))),
        (0.001, N.RequestModelDef(N.MODELDEF_TYPE_MASK))]
    assert N.MODELDEF_TYPE_MASK == 3 and w.session.stats.connects == 2
    w.rx(0.002, MODEL_41)
    assert w.session.state is STREAMING and w.times(N.KeepAlive) == [0.002]
    last = stream(w, 0.01, 5.0, version=(4, 1))
    w.advance(last + 0.5)
    expected = [0.002]
    while expected[-1] + N.KEEPALIVE_PERIOD_S <= last + 0.5:
        expected.append(expected[-1] + N.KEEPALIVE_PERIOD_S)
    assert N.KEEPALIVE_PERIOD_S == 1.0 and len(expected) == 6
    assert w.times(N.KeepAlive) == expected
    assert w.session.stats.frames == 640 and w.session.stats.malformed == 0
    # the same SERVERINFO again changes nothing (no third CONNECT)
    w.rx(last + 0.6, INFO_41)
    assert w.session.stats.connects == 2 and w.session.state is STREAMING


def test_no_keepalive_for_multicast_or_before_4x() -> None:
    for multicast, info, model, version in [(True, INFO_41, MODEL_41, (4, 1)),
                                            (False, SERVERINFO, MODELDEF, (3, 0))]:
        w = Wire(NatNetClientSession(SERVER, multicast=multicast))
        w.start(0.0)
        w.rx(0.001, info)
        w.rx(0.002, model)
        stream(w, 0.01, 3.0, version=version, multicast=multicast)
        assert w.session.stats.frames == 384 and w.times(N.KeepAlive) == []


def test_a_new_stream_version_is_described_again() -> None:
    w = streaming()
    w.rx(0.5, INFO_41)                                   # Motive upgraded, same address
    assert w.session.state is DESCRIBING and w.session.body_names is None
    assert [type(m) for _, m in w.messages()][-2:] == [N.Connect, N.RequestModelDef]
    w.rx(0.51, frame_bytes(1, version=(4, 1)))           # cannot be named yet
    assert w.session.stats.early == 1
    w.rx(0.52, MODEL_41)
    w.rx(0.53, frame_bytes(2, version=(4, 1)))
    assert w.session.state is STREAMING and w.session.stats.sessions == 2
    assert [e.frame.frame_number for e in w.of(FrameReceived)] == [2]


def test_disconnect_by_timeout_reconnects_at_once() -> None:
    w = streaming()
    w.rx(1.0, N.encode(N.DisconnectByTimeout()))
    assert w.events[-2:] == [
        ServerProblem(ProblemKind.DROPPED, f"NatNet server {HOST}:1510 dropped us (timeout)",
                      1.0),
        StateChanged(STREAMING, CONNECTING, 1.0)]
    assert w.times(N.Connect) == [0.0, 1.0] and w.session.stats.timeouts == 0
    assert w.session.next_deadline_s() == 1.5              # the back-off started over
    assert w.session.last_error == f"NatNet server {HOST}:1510 dropped us (timeout)"


# --------------------------------------------------------------------------- MODELDEF


def test_an_unknown_id_asks_for_modeldef_at_most_once_per_retry_period() -> None:
    w = streaming()
    stream(w, 0.5, 1.0)                                   # described bodies only: no request
    assert w.session.stats.modeldef_requests == 1
    last = stream(w, 1.5, 5.0, (RACEQUAD, STRANGER), number=200)
    assert N.MODELDEF_RETRY_S == 1.0
    # the first at once (the handshake's was over a period ago), then once per period
    assert w.times(N.RequestModelDef) == [0.001, 1.5, 2.5, 3.5, 4.5, 5.5]
    frames = w.of(FrameReceived)
    assert len(frames) == 128 + 640 and w.session.stats.timeouts == 0
    assert all(9 not in e.body_names for e in frames)    # delivered with the old names
    w.rx(last + 0.001, MODEL_2)                           # Motive describes it at last
    assert w.session.body_names == {2: "RaceQuad", 9: "Stranger"}
    stream(w, last + 0.01, 3.0, (RACEQUAD, STRANGER), number=1000)
    assert w.session.stats.modeldef_requests == 6 and w.session.stats.sessions == 1


def test_a_changed_model_list_asks_for_modeldef_once() -> None:
    w = streaming()
    w.rx(0.5, frame_bytes(0, params=0x02))                # within a period of the first ask
    assert w.times(N.RequestModelDef) == [0.001]
    for k in range(10):                                   # ten flagged frames in a row
        w.rx(1.5 + k * PERIOD_S, frame_bytes(1 + k, params=0x02))
    assert w.times(N.RequestModelDef) == [0.001, 1.5]
    w.rx(1.6, MODEL_2)
    stream(w, 1.7, 2.0, number=20)
    assert w.times(N.RequestModelDef) == [0.001, 1.5]
    assert w.session.stats.modeldefs == 2 and w.session.state is STREAMING


def test_an_unanswered_rerequest_is_repeated_by_the_timer_too() -> None:
    """A 4.x session wakes every second for KEEPALIVE: a wanted MODELDEF is asked again then,
    though no frame asks for it (the one unknown id came within a period of the first ask)."""
    w = Wire(NatNetClientSession(SERVER))
    w.start(0.0)
    w.rx(0.001, INFO_41)
    w.rx(0.002, MODEL_41)
    w.rx(0.5, frame_bytes(1, (RACEQUAD, STRANGER), version=(4, 1)))
    for k in range(1, 4):                                 # a frame every 0.6 s keeps it alive
        w.rx(0.5 + 0.6 * k, frame_bytes(1 + k, (RACEQUAD,), version=(4, 1)))
    w.advance(2.5)
    assert w.times(N.RequestModelDef) == [0.001, 1.002, 2.002]
    assert w.times(N.KeepAlive) == [0.002, 1.002, 2.002]


# --------------------------------------------------------------------------- senders, input


def test_datagrams_from_anyone_but_the_server_are_counted_and_ignored() -> None:
    w = Wire(NatNetClientSession(SERVER))
    w.start(0.0)
    w.rx(0.001, SERVERINFO, SERVER_DATA)                  # data port unknown before SERVERINFO
    w.rx(0.002, SERVERINFO, ("10.0.0.6", 1510))           # another host
    assert w.session.state is CONNECTING and w.session.server_info is None
    w.rx(0.003, SERVERINFO)
    w.rx(0.004, MODELDEF, ("10.0.0.6", 1510))
    w.rx(0.005, MODELDEF)
    before = (list(w.events), list(w.sent))
    intruders = [(HOST, 49467), ("10.0.0.6", 1511), ("10.0.0.55", 1510), (HOST, 0)]
    for k, sender in enumerate(intruders):
        w.rx(0.1 + k * 0.5, FRAMES[0], sender)
        w.rx(0.1 + k * 0.5, N.encode(N.DisconnectByTimeout()), sender)
    w.rx(0.2, FRAMES[0], ("10.0.0.6", 1511), multicast=True)  # the group, another host
    assert w.session.stats.foreign == 3 + 2 * len(intruders) + 1
    assert (w.events, w.sent) == before                   # no event, no state, no answer
    # they are not the server either for the watchdog: silence since 0.005
    w.advance(3.0)
    assert w.session.stats.timeouts == 1 and w.of(ServerProblem)[-1].t_s == 0.005 + 2.0
    # accepted: the server's command address, its data port, its host on the group
    w2 = streaming(multicast=True)
    w2.rx(0.01, FRAMES[0])
    w2.rx(0.02, FRAMES[1], SERVER_DATA)
    w2.rx(0.03, FRAMES[2], (HOST, 40000), multicast=True)
    assert [e.frame.frame_number for e in w2.of(FrameReceived)] == [162734, 162735, 162736]
    assert w2.session.stats.foreign == 0


def test_the_frame_rate_the_server_declares_is_kept() -> None:
    """Streaming starts with the "FrameRate" request NatNetLib sends; Motive's float32
    answer (120 Hz in the capture) is the declared rate; a reply nobody asked for is not."""
    w = streaming()
    assert w.sent[-1][1] == CAPTURED_FRAMERATE_REQUEST and w.session.declared_rate_hz is None
    w.rx(0.1, CAPTURED_FRAMERATE_ANSWER)
    assert w.session.declared_rate_hz == 120.0
    w.rx(0.2, N.encode(N.Response.from_float(500.0)))       # unasked: ignored
    assert w.session.declared_rate_hz == 120.0


def test_malformed_datagrams_are_counted_and_reported() -> None:
    frame = FRAMES[0]
    longer = struct.pack("<HH", 7, len(frame) - 4 + 10) + frame[4:]       # header overstates
    junk = [b"\x07", b"\x07\x00\x00", frame[:-1], frame[:100], longer, MODELDEF[:60],
            SERVERINFO[:50], b"\x01\x00\xff\xff" + bytes(8), b""]
    w = streaming()
    for k, d in enumerate(junk):
        assert w.rx(0.1 + k * 0.01, d) == [w.of(ServerProblem)[-1]]
    problems = w.of(ServerProblem)
    assert [p.kind for p in problems] == [ProblemKind.MULTICAST_ONLY] + [
        ProblemKind.MALFORMED] * len(junk)
    assert all(p.message.startswith(f"NatNet server {HOST}:1510: ") for p in problems[1:])
    assert w.session.last_error == problems[-1].message
    st = w.session.stats
    assert (st.malformed, st.frames, st.foreign) == (len(junk), 0, 0)
    # sent: CONNECT, REQUEST_MODELDEF, "FrameRate"; nothing for the junk
    assert w.session.state is STREAMING and w.sent[3:] == []
    # trailing bytes after the declared payload are ignored, as by Motive's own clients
    (event,) = w.rx(0.5, frame + b"\xde\xad")
    assert event.frame == N.decode(frame, (3, 0)) and st.malformed == len(junk)


def test_every_truncation_of_the_real_datagrams_is_counted_never_raised() -> None:
    w = streaming()
    n = 0
    for d in (SERVERINFO, MODELDEF, FRAMES[0], FRAMES[100]):
        for cut in range(len(d)):
            w.rx(0.01, d[:cut])
            n += 1
    st = w.session.stats
    assert (st.malformed, st.frames, st.early) == (n, 0, 0)
    assert w.session.state is STREAMING


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400), st.booleans())
def test_any_bytes_from_the_server_only_count_or_decode(data: bytes, multicast: bool) -> None:
    w = streaming()
    before = w.session.stats.malformed
    events = w.rx(0.01, data, SERVER_DATA if multicast else SERVER, multicast)
    assert all(isinstance(e, (FrameReceived, ServerProblem, ServerInfoReceived, StateChanged,
                              ModelDefReceived)) for e in events)
    if w.session.stats.malformed > before:
        assert [e.kind for e in events] == [ProblemKind.MALFORMED]


def test_frames_before_the_handshake_are_early() -> None:
    w = Wire(NatNetClientSession(SERVER))
    w.rx(0.0, FRAMES[0])                   # even before start(): counted, no state moves
    assert w.session.state is IDLE and w.session.stats.early == 1
    assert w.session.next_deadline_s() == math.inf
    w.start(0.1)
    w.rx(0.2, FRAMES[1])                   # before SERVERINFO: not even decodable
    w.rx(0.3, SERVERINFO)
    w.rx(0.4, FRAMES[2])                   # before MODELDEF: cannot be named
    w.rx(0.5, MODELDEF)
    w.rx(0.6, FRAMES[3])
    st = w.session.stats
    assert (st.early, st.frames, st.malformed) == (3, 1, 0)
    assert [e.frame.frame_number for e in w.of(FrameReceived)] == [162737]


# --------------------------------------------------------------------------- silence, lifecycle


def test_the_silence_watchdog_restarts_the_handshake() -> None:
    w = streaming()
    last = stream(w, 0.01, 3.0)
    # frames do not move the deadline (lazy watchdog): it comes early and is armed again
    assert w.session.next_deadline_s() <= last + N.SERVER_SILENCE_S
    w.advance(last + N.SERVER_SILENCE_S - 0.001)
    assert w.session.stats.timeouts == 0 and w.session.state is STREAMING
    w.advance(last + N.SERVER_SILENCE_S)
    t_out = last + N.SERVER_SILENCE_S
    assert w.session.stats.timeouts == 1 and w.session.state is CONNECTING
    assert w.events[-2:] == [
        ServerProblem(ProblemKind.SILENT, f"nothing from NatNet server {HOST}:1510 for 2.0 s",
                      t_out),
        StateChanged(STREAMING, CONNECTING, t_out)]
    w.advance(t_out + 3.6)
    assert w.times(N.Connect) == [0.0, t_out, t_out + 0.5, t_out + 1.5, t_out + 3.5]
    w.rx(t_out + 4.0, SERVERINFO)                          # Motive is back
    w.rx(t_out + 4.001, MODELDEF)
    w.rx(t_out + 4.01, FRAMES[0])
    assert w.session.state is STREAMING and w.session.stats.sessions == 2
    assert w.of(FrameReceived)[-1].t_rx_s == t_out + 4.01


def test_early_and_repeated_timer_calls_do_nothing() -> None:
    w = Wire(NatNetClientSession(SERVER))
    w.start(0.0)
    s = w.session
    assert s.handle_timer(0.25) == [] and s.datagrams_to_send() == []
    assert s.next_deadline_s() == 0.5
    assert s.handle_timer(0.5) == [] and len(s.datagrams_to_send()) == 1
    assert s.handle_timer(0.5) == [] and s.datagrams_to_send() == []
    assert s.next_deadline_s() == 1.5 and s.stats.connects == 2


def test_start_and_stop() -> None:
    w = streaming()
    with pytest.raises(RuntimeError, match="already streaming"):
        w.session.start(1.0)
    w.rx(1.0, N.encode(N.DisconnectByTimeout()))
    w.session.datagrams_to_send()
    assert w.session.stop(1.5) == [StateChanged(CONNECTING, IDLE, 1.5)]
    assert w.session.next_deadline_s() == math.inf and w.session.handle_timer(99.0) == []
    # what it learnt stays: started again, it still knows the server and the names
    w.sent.clear()
    w.start(2.0)
    assert w.session.body_names == {2: "RaceQuad"} and len(w.messages(N.Connect)) == 1


def test_the_session_module_is_pure() -> None:
    """Imports of the session: stdlib without I/O, and of mocapnav only codecs, core, errors."""
    path = Path(mocapnav.__file__).resolve().parent / "codecs" / "natnet" / "session.py"
    imported = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            imported += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0
            imported.append(node.module or "")
    ours = [m for m in imported if m.split(".")[0] == "mocapnav"]
    assert ours and all(m.split(".")[1] in ("codecs", "core", "errors") for m in ours)
    others = {m.split(".")[0] for m in imported} - {"mocapnav"}
    assert others <= {"__future__", "enum", "math", "collections", "dataclasses", "types"}
