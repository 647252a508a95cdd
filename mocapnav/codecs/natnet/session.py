"""The NatNet client session, sans-I/O: datagrams and time in, events and datagrams out.

:class:`NatNetClientSession` is the protocol half of the daemon's NatNet source (the asyncio
half, :mod:`mocapnav.adapters.natnet`, owns the sockets and the clock). In the style of
aioquic: every call that depends on time takes ``now_s`` (seconds on the caller's clock), and
the session says when it next wants :meth:`~NatNetClientSession.handle_timer`::

    session.start(now_s)
    loop:
        send every (datagram, address) of session.datagrams_to_send()
        wait for a datagram or until session.next_deadline_s()
        events = session.receive_datagram(data, sender, now_s)   # or
        events = session.handle_timer(now_s)

Handshake. CONNECT goes to the server's command address (port 1510) in the NatNet 3 layout
(what NatNetLib 3.0 sends, the real capture's client); SERVERINFO answers with the stream's
version, the tick rate of its frame timestamps and its data port; then REQUEST_MODELDEF, whose
MODELDEF names the rigid-body ids frames carry. When SERVERINFO says 4.x we CONNECT again in
the 4.x layout, asking for the server's own bitstream version, and while unicast send KEEPALIVE
every ``KEEPALIVE_PERIOD_S`` (Motive drops silent unicast clients). No SERVERINFO, or no
MODELDEF after it, within the retry delay: CONNECT again, the delay doubling from
``retry_start_s`` up to ``retry_max_s``; it starts over once streaming.

Senders. Command-channel datagrams must come from the server's command address or from its
data port (SERVERINFO) on the same host; multicast data (``multicast=True`` on
:meth:`~NatNetClientSession.receive_datagram`) from the server's host. Anything else is ignored
and counted in ``stats.foreign``; undecodable datagrams in ``stats.malformed``.

Model. A frame names bodies only by id. A frame whose params say the tracked-model list changed,
or that carries an id the MODELDEF did not describe, makes us ask for MODELDEF again (at most
once per ``MODELDEF_RETRY_S`` until it arrives); frames keep flowing with the old names
meanwhile. Frames before the first MODELDEF cannot be named and are counted in
``stats.early``.

Silence. No datagram from the server for ``SERVER_SILENCE_S`` while streaming (Motive closed or
restarted; an occlusion does not stop frames) restarts the handshake. The watchdog is armed
lazily: frames do not move :meth:`~NatNetClientSession.next_deadline_s`; when it comes while
frames still flow, :meth:`~NatNetClientSession.handle_timer` only arms it again.

Frames come out as :class:`FrameReceived` in the wire's mocap frame with their receive time;
turning them into world poses (axes, latency from the ticks) is the caller's business.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from mocapnav.codecs.natnet.decoder import decode
from mocapnav.codecs.natnet.encoder import encode
from mocapnav.codecs.natnet.events import (
    Connect,
    DisconnectByTimeout,
    Frame,
    KeepAlive,
    ModelDef,
    Request,
    RequestModelDef,
    Response,
    ServerInfo,
)
from mocapnav.codecs.natnet.wire import NatNetError, Version4
from mocapnav.core.records import fast_new

__all__ = [
    "KEEPALIVE_PERIOD_S",
    "MODELDEF_RETRY_S",
    "MODELDEF_TYPE_MASK",
    "SERVER_SILENCE_S",
    "FrameReceived",
    "ModelDefReceived",
    "NatNetClientSession",
    "ProblemKind",
    "ServerInfoReceived",
    "ServerProblem",
    "SessionEvent",
    "SessionState",
    "SessionStats",
    "StateChanged",
]

Address = tuple[str, int]
"""(IPv4 dotted quad, UDP port)."""

CLIENT_NAME = "mocapnav"
CLIENT_APP_VERSION: Version4 = (0, 1, 0, 0)
# NatNetLib 3.0 sends this in its CONNECT (the real capture); every Motive since 2.x accepts it.
CONNECT_NATNET_VERSION: Version4 = (3, 0, 0, 0)
# Motive 3.1 (NatNet 4.x) wants REQUEST_MODELDEF to carry a dataset type mask; older servers
# are asked with the empty payload they answered in the real capture.
MODELDEF_TYPE_MASK = 3
# NatNet 4.x unicast: the SDK keeps its subscription with a KEEPALIVE about once a second;
# Motive drops a unicast client it has not heard from for a few seconds.
KEEPALIVE_PERIOD_S = 1.0
# Motive streams continuously (occluded bodies are flagged or left out, the frame still comes),
# so this much silence means the server is gone; longer than a Motive hiccup, shorter than the
# estimator's coasting limit.
SERVER_SILENCE_S = 2.0
# A re-requested MODELDEF is asked again at most this often: a body Motive streams but never
# describes must not turn every frame into a request.
MODELDEF_RETRY_S = 1.0
# Datagrams of these ids cannot even be decoded before SERVERINFO names the stream's version.
_VERSIONED_IDS = (b"\x07\x00", b"\x05\x00")  # FRAMEOFDATA, MODELDEF


class SessionState(enum.Enum):
    """Where the session is."""

    IDLE = "idle"              # not started (or stopped)
    CONNECTING = "connecting"  # CONNECT sent, waiting for SERVERINFO
    DESCRIBING = "describing"  # SERVERINFO known, waiting for MODELDEF
    STREAMING = "streaming"    # frames are named and delivered


class ProblemKind(enum.Enum):
    """What went wrong on the server's side (every problem here is the remote's doing)."""

    MALFORMED = "malformed"            # a datagram from the server that does not decode
    SILENT = "silent"                  # nothing for SERVER_SILENCE_S while streaming
    DROPPED = "dropped"                # the server sent DISCONNECTBYTIMEOUT
    MULTICAST_ONLY = "multicast_only"  # it streams to a group and we listen unicast


@dataclass(frozen=True, slots=True)
class StateChanged:
    """The session went from ``old`` to ``new`` at ``t_s``."""

    old: SessionState
    new: SessionState
    t_s: float


@dataclass(frozen=True, slots=True)
class ServerInfoReceived:
    """A SERVERINFO from the server, received at ``t_s``."""

    info: ServerInfo
    t_s: float


@dataclass(frozen=True, slots=True)
class ModelDefReceived:
    """A MODELDEF from the server, received at ``t_s``; it replaces the body names."""

    model: ModelDef
    t_s: float


@dataclass(frozen=True, slots=True)
class FrameReceived:
    """A FRAMEOFDATA that can be named: ``body_names`` maps its rigid-body ids to names (the
    last MODELDEF's; ids it did not describe are missing), ``t_rx_s`` is the receive time and
    ``clock_hz`` the tick rate of the frame's ``*_ticks`` (SERVERINFO; None if unknown)."""

    frame: Frame
    body_names: Mapping[int, str]
    t_rx_s: float
    clock_hz: int | None


_new_frame_received = fast_new(FrameReceived)   # one a frame


@dataclass(frozen=True, slots=True)
class ServerProblem:
    """The server misbehaved or went away: ``message`` says how (also in ``last_error``)."""

    kind: ProblemKind
    message: str
    t_s: float


SessionEvent = StateChanged | ServerInfoReceived | ModelDefReceived | FrameReceived | ServerProblem


@dataclass
class SessionStats:
    """The session's counters (the adapter shows them with its own)."""

    connects: int = 0           # CONNECT messages sent
    sessions: int = 0           # handshakes completed (SERVERINFO then MODELDEF)
    timeouts: int = 0           # streaming sessions given up after SERVER_SILENCE_S
    modeldefs: int = 0          # MODELDEF messages received
    modeldef_requests: int = 0  # REQUEST_MODELDEF messages sent
    early: int = 0              # frames before the first SERVERINFO/MODELDEF (cannot be named)
    frames: int = 0             # frames delivered as FrameReceived
    malformed: int = 0          # datagrams from the server that did not decode
    foreign: int = 0            # datagrams from anyone else, ignored


class NatNetClientSession:
    """A NatNet client's session with the server whose command socket is ``server``.

    ``multicast``: frames come to a multicast group the caller listens to (no KEEPALIVE;
    feed those datagrams with ``multicast=True``); False (default) for unicast, where frames
    come to the socket that sent CONNECT. ``retry_start_s``/``retry_max_s``: the handshake's
    capped exponential back-off (s). ``stats``: the counters to count into (default: new
    ones; a caller may pass a subclass of :class:`SessionStats` with counters of its own).

    Public state: :attr:`state`, :attr:`server_info`, :attr:`model`, :attr:`body_names`,
    :attr:`last_error`, :attr:`stats`.
    """

    def __init__(self, server: Address, *, multicast: bool = False,
                 retry_start_s: float = 0.5, retry_max_s: float = 8.0,
                 client_name: str = CLIENT_NAME,
                 client_app_version: Version4 = CLIENT_APP_VERSION,
                 stats: SessionStats | None = None) -> None:
        if not 0.0 < retry_start_s <= retry_max_s < math.inf:
            raise ValueError(f"need 0 < retry_start_s <= retry_max_s < inf, got "
                             f"{retry_start_s} and {retry_max_s}")
        self.server: Address = (server[0], int(server[1]))
        self.multicast = multicast
        self.retry_start_s = float(retry_start_s)
        self.retry_max_s = float(retry_max_s)
        self.client_name = client_name
        self.client_app_version = client_app_version
        self.stats = stats if stats is not None else SessionStats()
        self.server_info: ServerInfo | None = None
        self._version: tuple[int, int] | None = None   # server_info.version (_on_serverinfo)
        self.model: ModelDef | None = None
        self.declared_rate_hz: float | None = None   # Motive's answer to "FrameRate" (Hz)
        self.last_error: str | None = None
        self._state = SessionState.IDLE
        self._names: Mapping[int, str] | None = None
        self._server_data: Address | None = None
        self._connect_layout: tuple[int, int] | None = None  # version of the last CONNECT
        self._last_rx_s = -math.inf
        self._modeldef_wanted = False
        self._modeldef_asked_s = -math.inf
        self._rate_asked = False                # a "FrameRate" request awaits its answer
        self._next_keepalive_s = -math.inf
        self._retry_s = self.retry_start_s      # the handshake's current back-off delay
        self._timer_s = math.inf                # when handle_timer is next due
        self._armed_in = SessionState.IDLE      # the state the timer was armed in
        self._out: list[tuple[bytes, Address]] = []
        self._events: list[SessionEvent] = []

    # -- what the caller reads -------------------------------------------------------------
    @property
    def state(self) -> SessionState:
        return self._state

    @property
    def version(self) -> tuple[int, int] | None:
        """The stream's NatNet (major, minor), once SERVERINFO arrived (``server_info``'s,
        kept as it arrives: read with every frame)."""
        return self._version

    @property
    def body_names(self) -> Mapping[int, str] | None:
        """Rigid-body id -> name from the last MODELDEF (read-only); None before one."""
        return self._names

    def next_deadline_s(self) -> float:
        """When :meth:`handle_timer` is next due (``math.inf``: never, while IDLE). Read it
        again after every call: a datagram that changes the state moves it."""
        return self._timer_s

    def datagrams_to_send(self) -> list[tuple[bytes, Address]]:
        """Every datagram queued since the last call, in order, with its destination."""
        out, self._out = self._out, []
        return out

    # -- what the caller does --------------------------------------------------------------
    def start(self, now_s: float) -> list[SessionEvent]:
        """Begin the handshake (queues the first CONNECT). What earlier sessions learnt
        (server info, body names) is kept until the server says otherwise."""
        if self._state is not SessionState.IDLE:
            raise RuntimeError(f"start() on a session already {self._state.value}")
        self._retry_s = self.retry_start_s
        self._armed_in = SessionState.IDLE
        self._set_state(SessionState.CONNECTING, now_s)
        self._wake(now_s)
        return self._take_events()

    def stop(self, now_s: float) -> list[SessionEvent]:
        """Back to IDLE: no timer; queued datagrams are dropped (the socket is gone)."""
        self._set_state(SessionState.IDLE, now_s)
        self._armed_in = SessionState.IDLE
        self._timer_s = math.inf
        self._out.clear()
        return self._take_events()

    def handle_timer(self, now_s: float) -> list[SessionEvent]:
        """Do what is due at ``now_s``: a CONNECT retry, a KEEPALIVE, a MODELDEF re-request,
        the silence watchdog. Calling it early does nothing. (A caller whose timer fired
        passes ``max(clock, deadline)``, as aioquic does, so a rounding error in its sleep
        cannot make it find the deadline not quite reached.)"""
        if self._state is not SessionState.IDLE and now_s >= self._timer_s:
            self._wake(now_s)
        return self._take_events()

    def receive_datagram(self, data: bytes, sender: Address, now_s: float, *,
                         multicast: bool = False) -> list[SessionEvent]:
        """One datagram from ``sender``, received at ``now_s`` on the command socket (or, with
        ``multicast``, on the multicast data socket). Never raises on its content. While IDLE
        it is checked, decoded and counted, but moves no state."""
        if not self.from_server(sender, multicast):
            self.stats.foreign += 1
            return []
        if self.server_info is None and data[:2] in _VERSIONED_IDS:
            self.stats.early += 1
            self._last_rx_s = now_s
            return []
        try:
            event = decode(data, self._version)
        except NatNetError as exc:
            self.stats.malformed += 1
            self._problem(ProblemKind.MALFORMED, f"{self._where()}: {exc}", now_s)
            return self._take_events()
        self._last_rx_s = now_s
        if isinstance(event, Frame):
            self._on_frame(event, now_s)
        elif isinstance(event, ServerInfo):
            self._on_serverinfo(event, now_s)
        elif isinstance(event, ModelDef):
            self._on_modeldef(event, now_s)
        elif isinstance(event, Response) and self._rate_asked:
            self._rate_asked = False            # the only request we send: its answer
            rate = event.float_value
            self.declared_rate_hz = rate if rate is not None and math.isfinite(rate) else None
        elif isinstance(event, DisconnectByTimeout):
            self._problem(ProblemKind.DROPPED, f"{self._where()} dropped us (timeout)", now_s)
            self._enter(SessionState.CONNECTING, now_s)
        # anything else (responses, echoes, message strings) needs no answer
        return self._take_events()

    # -- the timer: one pass of "wait, look at the state, act, wait again" -------------------
    def _enter(self, state: SessionState, now_s: float) -> None:
        """Change state and react at once, as when the timer fires (not while IDLE: only
        :meth:`start` leaves IDLE)."""
        if self._state is SessionState.IDLE:
            return
        self._set_state(state, now_s)
        self._wake(now_s)

    def _wake(self, now_s: float) -> None:
        """The wait armed in ``_armed_in`` ended (timer due, or a state was entered)."""
        was, state = self._armed_in, self._state
        if was is state is SessionState.CONNECTING:
            self._back_off()                                 # no SERVERINFO in time
        elif was is state is SessionState.DESCRIBING:
            # no MODELDEF: the server may be gone since its SERVERINFO; start over
            self._back_off()
            self._set_state(SessionState.CONNECTING, now_s)
        elif (was is state is SessionState.STREAMING
              and now_s >= self._last_rx_s + SERVER_SILENCE_S):
            self.stats.timeouts += 1
            self._problem(ProblemKind.SILENT,
                          f"nothing from {self._where()} for {SERVER_SILENCE_S} s", now_s)
            self._set_state(SessionState.CONNECTING, now_s)
        self._arm(now_s)

    def _arm(self, now_s: float) -> None:
        """Act for the current state and set the next deadline."""
        state = self._state
        self._armed_in = state
        if state is SessionState.CONNECTING:
            self._send_connect()
            self._timer_s = now_s + self._retry_s
        elif state is SessionState.DESCRIBING:
            self._timer_s = now_s + self._retry_s
        elif state is SessionState.STREAMING:
            self._retry_s = self.retry_start_s
            self._timer_s = self._stream_tick(now_s)
        else:
            self._timer_s = math.inf

    def _stream_tick(self, now_s: float) -> float:
        """KEEPALIVE and MODELDEF re-request if due; returns the next deadline."""
        keepalive = self._keepalive_needed()
        if keepalive and self._next_keepalive_s <= now_s:
            self._send(KeepAlive())
            self._next_keepalive_s = now_s + KEEPALIVE_PERIOD_S
        if self._modeldef_wanted and now_s >= self._modeldef_asked_s + MODELDEF_RETRY_S:
            self._request_modeldef(now_s)
        deadline = self._last_rx_s + SERVER_SILENCE_S
        if keepalive:
            deadline = min(deadline, self._next_keepalive_s)
        if self._modeldef_wanted:
            deadline = min(deadline, self._modeldef_asked_s + MODELDEF_RETRY_S)
        return deadline

    def _back_off(self) -> None:
        self._retry_s = min(2.0 * self._retry_s, self.retry_max_s)

    def _set_state(self, state: SessionState, now_s: float) -> None:
        old, self._state = self._state, state
        if old is not state:
            self._events.append(StateChanged(old, state, now_s))

    def _problem(self, kind: ProblemKind, message: str, now_s: float) -> None:
        self.last_error = message
        self._events.append(ServerProblem(kind, message, now_s))

    def _take_events(self) -> list[SessionEvent]:
        events, self._events = self._events, []
        return events

    def _keepalive_needed(self) -> bool:
        v = self.version
        return not self.multicast and v is not None and v[0] >= 4

    def _where(self) -> str:
        return f"NatNet server {self.server[0]}:{self.server[1]}"

    # -- sending -----------------------------------------------------------------------------
    def _send(self, message: object) -> None:
        self._out.append((encode(message), self.server))  # type: ignore[arg-type]

    def _send_connect(self) -> None:
        info = self.server_info
        if info is not None and info.version[0] >= 4:
            self._send_connect_4x(info)
            return
        self._send(Connect(self.client_name, self.client_app_version, CONNECT_NATNET_VERSION))
        self._connect_layout = (3, 0)
        self.stats.connects += 1

    def _send_connect_4x(self, info: ServerInfo) -> None:
        self._send(Connect(self.client_name, self.client_app_version, info.natnet_version,
                           subscribed_only=False, bitstream_version=info.natnet_version))
        self._connect_layout = info.version
        self.stats.connects += 1

    def _request_modeldef(self, now_s: float) -> None:
        v = self.version
        if v is None:
            return
        self._send(RequestModelDef(MODELDEF_TYPE_MASK if v[0] >= 4 else None))
        self._modeldef_asked_s = now_s
        self.stats.modeldef_requests += 1

    def _want_modeldef(self, now_s: float) -> None:
        self._modeldef_wanted = True
        if now_s >= self._modeldef_asked_s + MODELDEF_RETRY_S:
            self._request_modeldef(now_s)

    # -- receiving ---------------------------------------------------------------------------
    def from_server(self, sender: Address, multicast: bool) -> bool:
        """Whether a datagram from ``sender`` is the server's: its command or data endpoint
        (with ``multicast``, on the group's socket: its host); anyone else's is foreign."""
        if multicast:
            return sender[0] == self.server[0]
        return sender == self.server or sender == self._server_data

    def _on_serverinfo(self, info: ServerInfo, now_s: float) -> None:
        old = self._version
        self.server_info = info
        self._version = info.version
        self._events.append(ServerInfoReceived(info, now_s))
        if info.is_multicast and not self.multicast:
            # Motive still answers commands, but its frames go to the group, not to us
            self._problem(ProblemKind.MULTICAST_ONLY,
                          f"{self._where()} streams multicast to {info.multicast_group}:"
                          f"{info.data_port}; set multicast_group to receive frames", now_s)
        if info.data_port:
            self._server_data = (self.server[0], info.data_port)
        v = info.version
        if old is not None and old != v:
            self._names = None  # another stream layout: its ids must be described again
        if self._state is SessionState.CONNECTING or (old is not None and old != v):
            if v[0] >= 4 and self._connect_layout != v:
                self._send_connect_4x(info)
            self._request_modeldef(now_s)
            self._enter(SessionState.DESCRIBING, now_s)

    def _on_modeldef(self, model: ModelDef, now_s: float) -> None:
        self.stats.modeldefs += 1
        self.model = model
        self._names = MappingProxyType({rb.id: rb.name for rb in model.rigid_bodies})
        self._modeldef_wanted = False
        self._events.append(ModelDefReceived(model, now_s))
        if self._state is SessionState.DESCRIBING:
            self.stats.sessions += 1
            self._send(Request("FrameRate"))    # the rate Motive streams at (the SDK asks so)
            self._rate_asked = True
            self._enter(SessionState.STREAMING, now_s)

    def _on_frame(self, frame: Frame, now_s: float) -> None:
        names = self._names
        if names is None:
            self.stats.early += 1
            return
        if frame.tracked_models_changed:
            self._want_modeldef(now_s)
        for rb in frame.rigid_bodies:
            if rb.id not in names:
                self._want_modeldef(now_s)
                break
        self.stats.frames += 1
        info = self.server_info
        self._events.append(_new_frame_received(frame, names, now_s,
                                                None if info is None else info.clock_hz))
