"""The stateful side of VRPN: a connection that resolves the peer's ids to names, and its two
roles, :class:`VrpnClient` and :class:`VrpnServer`."""

from __future__ import annotations

import enum
import struct
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType

from mocapnav.codecs.vrpn.constants import (
    _LOG_LENGTHS,
    _POS_QUAT,
    _VECTOR_QUAT_DT,
    ACCELERATION,
    MAX_IDS,
    MAX_OUTGOING_BYTES,
    PING,
    PONG,
    PONG_BACKLOG_BYTES,
    POS_QUAT,
    SENDER_DESCRIPTION,
    VELOCITY,
    VrpnError,
)
from mocapnav.codecs.vrpn.encoder import VrpnEncoder, _unique
from mocapnav.codecs.vrpn.events import (
    Cookie,
    Disconnect,
    LogDescription,
    Message,
    Ping,
    Pong,
    RawMessage,
    SenderDescription,
    TrackerAcceleration,
    TrackerPose,
    TrackerVelocity,
    TypeDescription,
    UdpDescription,
    VrpnEvent,
)
from mocapnav.codecs.vrpn.wire import MessageFramer, _cstring, decode_name, split_datagram

__all__ = ["ConnectionState", "VrpnClient", "VrpnConnection", "VrpnServer"]


class ConnectionState(enum.Enum):
    """Lifecycle of a :class:`VrpnConnection`."""

    AWAIT_COOKIE = "await_cookie"
    CONNECTED = "connected"
    CLOSED = "closed"  # the peer sent a disconnect message
    FAILED = "failed"  # the peer sent bytes we could not decode; the stream is unusable


class VrpnConnection:
    """One side of a VRPN connection, either role (sans-I/O, like h11).

    Write :meth:`initial_bytes` first; :meth:`feed` the peer's TCP bytes and
    :meth:`decode_datagram` its UDP datagrams; send what :meth:`data_to_send` returns. On the
    peer's cookie we queue our sender/type descriptions, as stock VRPN does on both sides; a
    peer's ping for one of our senders is answered with a pong while the output is not backed up.
    ``now_s`` stamps the messages we queue in reply (VRPN ignores those stamps).
    """

    def __init__(
        self,
        senders: Sequence[str] = (),
        extra_types: Sequence[str] = (),
        *,
        log_mode: int = 0,
        answer_pings: bool = True,
    ) -> None:
        self.encoder = VrpnEncoder(senders, extra_types, log_mode=log_mode)
        self.answer_pings = answer_pings
        self.peer_cookie: Cookie | None = None
        self._framer = MessageFramer(expect_cookie=True)
        self._remote_senders: dict[int, str] = {}
        self._remote_types: dict[int, str] = {}
        self._out = bytearray()
        self._seq = 0
        self._state = ConnectionState.AWAIT_COOKIE

    @property
    def state(self) -> ConnectionState:
        """Where the connection is in its lifecycle."""
        return self._state

    @property
    def remote_senders(self) -> Mapping[int, str]:
        """The peer's sender ids and names described so far (read-only view)."""
        return MappingProxyType(self._remote_senders)

    @property
    def remote_types(self) -> Mapping[int, str]:
        """The peer's type ids and names described so far (read-only view)."""
        return MappingProxyType(self._remote_types)

    @property
    def pending_bytes(self) -> int:
        """Received stream bytes not yet forming a whole cookie or message."""
        return self._framer.pending_bytes

    def initial_bytes(self) -> bytes:
        """Our cookie: write it as soon as the TCP connection is up."""
        return self.encoder.cookie()

    def data_to_send(self) -> bytes:
        """Everything queued for the TCP stream since the last call."""
        data = bytes(self._out)
        self._out.clear()
        return data

    def feed(self, data: bytes, now_s: float = 0.0) -> list[VrpnEvent]:
        """Decode the peer's TCP bytes; return the events they complete.

        Raises :class:`VrpnError` on bytes no VRPN peer sends; the connection is then FAILED
        and every later call raises too (close the socket).
        """
        if self._state is ConnectionState.FAILED:
            raise VrpnError("connection already failed on earlier bytes from the peer")
        try:
            events: list[VrpnEvent] = []
            if self._state is ConnectionState.CLOSED and data:
                end = self._framer.offset + self._framer.pending_bytes
                raise VrpnError(f"bytes at offset {end} after the peer closed")
            for item in self._framer.feed(data):
                if self._state is ConnectionState.CLOSED:
                    where = item.offset if isinstance(item, RawMessage) else 0
                    raise VrpnError(f"message at offset {where} after the peer closed")
                if isinstance(item, Cookie):
                    self._on_cookie(item, now_s)
                    events.append(item)
                    continue
                event = self._interpret(item)
                self._react(event, now_s)
                if self._wanted(event):
                    events.append(event)
            if self._state is ConnectionState.CLOSED and self._framer.pending_bytes:
                raise VrpnError(f"bytes at offset {self._framer.offset} after the peer closed")
            return events
        except VrpnError:
            self._state = ConnectionState.FAILED
            raise

    def feed_eof(self) -> None:
        """The peer closed the stream: raise :class:`VrpnError` if it stopped mid-message."""
        if self._framer.pending_bytes:
            self._state = ConnectionState.FAILED
            raise VrpnError(
                f"stream ended with {self._framer.pending_bytes} bytes of an incomplete "
                f"{'cookie' if self.peer_cookie is None else 'message'} at offset "
                f"{self._framer.offset}"
            )
        if self._state is not ConnectionState.FAILED:
            self._state = ConnectionState.CLOSED

    def decode_datagram(self, data: bytes, now_s: float = 0.0) -> list[VrpnEvent]:
        """Decode one UDP datagram of whole messages with the ids the peer described on TCP.

        A bad datagram raises :class:`VrpnError` but leaves the connection usable (drop it).
        """
        events: list[VrpnEvent] = []
        for raw in split_datagram(data):
            event = self._interpret(raw)
            self._react(event, now_s)
            if self._wanted(event):
                events.append(event)
        return events

    def send_ping(self, sender: str, t_s: float) -> bool:
        """Queue a ping to the peer's device ``sender`` (must be one of our senders too)."""
        return self._queue(lambda seq: self.encoder.ping(sender, t_s, seq))

    # -- internals ---------------------------------------------------------------------------

    def _queue(self, build: Callable[[int], bytes]) -> bool:
        if self._state is not ConnectionState.CONNECTED:
            return False
        if len(self._out) > MAX_OUTGOING_BYTES:
            raise VrpnError(f"over {MAX_OUTGOING_BYTES} bytes queued: call data_to_send()")
        self._out += build(self._seq)
        self._seq = (self._seq + 1) % 2**32  # uint32 on the wire; VRPN lets it wrap too
        return True

    def _on_cookie(self, cookie: Cookie, now_s: float) -> None:
        self.peer_cookie = cookie
        self._state = ConnectionState.CONNECTED
        self._out += self.encoder.descriptions(now_s, self._seq)
        self._seq += self.encoder.description_count

    def _wanted(self, event: VrpnEvent) -> bool:
        return True

    def _react(self, event: VrpnEvent, now_s: float) -> None:
        if isinstance(event, Disconnect):
            self._state = ConnectionState.CLOSED
        elif (
            isinstance(event, Ping)
            and self.answer_pings
            and event.sender in self.encoder.senders
            and len(self._out) < PONG_BACKLOG_BYTES
        ):
            self._queue(lambda seq: self.encoder.pong(event.sender, now_s, seq))

    def _interpret(self, raw: RawMessage) -> VrpnEvent:
        if raw.type_id < 0:
            return self._system(raw)
        sender = self._remote_senders.get(raw.sender_id)
        type_name = self._remote_types.get(raw.type_id)
        if sender is not None:
            if type_name == POS_QUAT:
                sensor, _, *pq = _unpack(_POS_QUAT, raw)
                return TrackerPose(sender, sensor, tuple(pq[:3]), tuple(pq[3:]), raw.t_s, raw.seq)
            if type_name in (VELOCITY, ACCELERATION):
                sensor, _, *vq, dt = _unpack(_VECTOR_QUAT_DT, raw)
                cls = TrackerVelocity if type_name == VELOCITY else TrackerAcceleration
                return cls(sender, sensor, tuple(vq[:3]), tuple(vq[3:]), dt, raw.t_s, raw.seq)
            if type_name == PING:
                return Ping(sender, raw.t_s, raw.seq)
            if type_name == PONG:
                return Pong(sender, raw.t_s, raw.seq)
        return Message(sender, type_name, raw.sender_id, raw.type_id, raw.payload, raw.t_s, raw.seq)

    def _system(self, raw: RawMessage) -> VrpnEvent:
        where = f"offset {raw.offset}"
        match raw.type_id:
            case -1 | -2:
                if not 0 <= raw.sender_id < MAX_IDS:
                    raise VrpnError(f"description at {where}: id {raw.sender_id} not 0..1999")
                name = decode_name(raw.payload, raw.offset)
                if raw.type_id == SENDER_DESCRIPTION:
                    self._remote_senders[raw.sender_id] = name
                    return SenderDescription(raw.sender_id, name, raw.t_s, raw.seq)
                self._remote_types[raw.sender_id] = name
                return TypeDescription(raw.sender_id, name, raw.t_s, raw.seq)
            case -3:
                if not 0 < raw.sender_id < 65536:
                    raise VrpnError(f"UDP description at {where}: port {raw.sender_id}")
                host = _cstring(raw.payload)
                if not host:
                    raise VrpnError(f"UDP description at {where}: empty host")
                return UdpDescription(raw.sender_id, host, raw.t_s, raw.seq)
            case -4:
                return _log_description(raw)
            case -5:
                return Disconnect(raw.t_s, raw.seq)
        raise VrpnError(f"message at {where}: unknown system type {raw.type_id}")


def _unpack(layout: struct.Struct, raw: RawMessage) -> tuple:
    if len(raw.payload) != layout.size:
        raise VrpnError(
            f"tracker report at offset {raw.offset}: payload of {len(raw.payload)} bytes, "
            f"expected {layout.size}"
        )
    return layout.unpack(raw.payload)


def _log_description(raw: RawMessage) -> LogDescription:
    where = f"log description at offset {raw.offset}"
    p = raw.payload
    if not 0 <= raw.sender_id <= 3:
        raise VrpnError(f"{where}: log mode {raw.sender_id} not 0..3")
    if len(p) < _LOG_LENGTHS.size + 2:
        raise VrpnError(f"{where}: payload of {len(p)} bytes")
    n_in, n_out = _LOG_LENGTHS.unpack_from(p, 0)
    start = _LOG_LENGTHS.size
    if n_in < 0 or n_out < 0 or start + n_in + n_out + 2 > len(p):
        raise VrpnError(f"{where}: name lengths {n_in}, {n_out} in {len(p)}-byte payload")
    mid = start + n_in
    if p[mid] != 0 or p[mid + 1 + n_out] != 0:
        raise VrpnError(f"{where}: file names not NUL-terminated")
    in_name = p[start:mid].decode("utf-8", "surrogateescape")
    out_name = p[mid + 1 : mid + 1 + n_out].decode("utf-8", "surrogateescape")
    return LogDescription(raw.sender_id, in_name, out_name, raw.t_s, raw.seq)


# ---------------------------------------------------------------------------------------------
# The two roles


class VrpnClient(VrpnConnection):
    """A tracker client for ``devices`` (names without ``@host``), TCP-only mode.

    Describes "VRPN Control", the devices and :data:`STANDARD_TYPES`, as vrpn_print_devices
    does. Tracker reports of other devices (a server sends every device to every client) are
    dropped; descriptions, pings, pongs and other messages are all returned.
    """

    def __init__(self, devices: Sequence[str], *, answer_pings: bool = True) -> None:
        if isinstance(devices, str) or not devices:
            raise VrpnError("a VRPN client needs a sequence of one or more device names")
        super().__init__(senders=devices, answer_pings=answer_pings)
        self.devices = _unique(devices)

    def ping(self, device: str, now_s: float) -> bool:
        """Queue a ping for ``device``; the server answers with a :class:`Pong`."""
        return self.send_ping(device, now_s)

    def _wanted(self, event: VrpnEvent) -> bool:
        if isinstance(event, TrackerPose | TrackerVelocity | TrackerAcceleration):
            return event.sender in self.devices
        return True


class VrpnServer(VrpnConnection):
    """Our simulator's end of one client connection: describes ``devices``, answers pings and
    queues tracker reports on TCP. For UDP reports use ``self.encoder`` with your own
    sequence numbers and send the bytes to the client's :class:`UdpDescription`."""

    def __init__(self, devices: Sequence[str], extra_types: Sequence[str] = ()) -> None:
        if isinstance(devices, str) or not devices:
            raise VrpnError("a VRPN server needs a sequence of one or more device names")
        super().__init__(senders=devices, extra_types=extra_types)

    def send_pose(
        self,
        device: str,
        sensor: int,
        p_mc_m: Sequence[float],
        q_mc_xyzw: Sequence[float],
        t_s: float,
    ) -> bool:
        """Queue a Pos_Quat report; False before the client's cookie arrived."""
        return self._queue(
            lambda seq: self.encoder.pos_quat(device, sensor, p_mc_m, q_mc_xyzw, t_s, seq)
        )

    def send_velocity(
        self,
        device: str,
        sensor: int,
        v_mc_mps: Sequence[float],
        dq_mc_xyzw: Sequence[float],
        dt_s: float,
        t_s: float,
    ) -> bool:
        """Queue a Velocity report; False before the client's cookie arrived."""
        return self._queue(
            lambda seq: self.encoder.velocity(device, sensor, v_mc_mps, dq_mc_xyzw, dt_s, t_s, seq)
        )
