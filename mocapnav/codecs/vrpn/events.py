"""VRPN events: frozen value types returned by the decoder, in the tracker's native frame."""

from __future__ import annotations

from dataclasses import dataclass, field

from mocapnav.codecs.vrpn.constants import VERSION_MINOR

__all__ = [
    "Cookie",
    "Disconnect",
    "LobRequest",
    "LogDescription",
    "Message",
    "Ping",
    "Pong",
    "RawMessage",
    "SenderDescription",
    "TrackerAcceleration",
    "TrackerPose",
    "TrackerVelocity",
    "TypeDescription",
    "UdpDescription",
    "VrpnEvent",
]


@dataclass(frozen=True, slots=True)
class Cookie:
    """The 24-byte greeting: VRPN minor version and the log mode asked of the peer (0..3)."""

    minor: int = VERSION_MINOR
    log_mode: int = 0


@dataclass(frozen=True, slots=True)
class RawMessage:
    """One framed message with ids unresolved; ``offset`` is where its header started."""

    type_id: int
    sender_id: int
    payload: bytes
    t_s: float
    seq: int
    offset: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class SenderDescription:
    """The peer names its sender (device) id ``sender_id``."""

    sender_id: int
    name: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class TypeDescription:
    """The peer names its message type id ``type_id``."""

    type_id: int
    name: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class UdpDescription:
    """The peer listens for our unreliable messages on UDP ``host``:``port``."""

    port: int
    host: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class LogDescription:
    """The peer asks us to log (mode bits: 1 incoming, 2 outgoing) into the named files."""

    log_mode: int
    in_name: str
    out_name: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class Disconnect:
    """The peer says it is going away."""

    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class TrackerPose:
    """``vrpn_Tracker Pos_Quat``: pose of one sensor of device ``sender``, tracker frame."""

    sender: str
    sensor: int
    p_mc_m: tuple[float, float, float]
    q_mc_xyzw: tuple[float, float, float, float]
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class TrackerVelocity:
    """``vrpn_Tracker Velocity``: linear velocity, and the rotation made over ``dt_s``."""

    sender: str
    sensor: int
    v_mc_mps: tuple[float, float, float]
    dq_mc_xyzw: tuple[float, float, float, float]
    dt_s: float
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class TrackerAcceleration:
    """``vrpn_Tracker Acceleration``: linear acceleration, and its rotation over ``dt_s``."""

    sender: str
    sensor: int
    a_mc_mps2: tuple[float, float, float]
    dq_mc_xyzw: tuple[float, float, float, float]
    dt_s: float
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class Ping:
    """``vrpn_Base ping_message`` for device ``sender``: the peer asks whether it is alive."""

    sender: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class Pong:
    """``vrpn_Base pong_message`` from device ``sender``: the answer to a ping."""

    sender: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class Message:
    """Any other message. Names are None while the peer has not described the id."""

    sender: str | None
    type_name: str | None
    sender_id: int
    type_id: int
    payload: bytes
    t_s: float
    seq: int


VrpnEvent = (
    Cookie
    | SenderDescription
    | TypeDescription
    | UdpDescription
    | LogDescription
    | Disconnect
    | TrackerPose
    | TrackerVelocity
    | TrackerAcceleration
    | Ping
    | Pong
    | Message
)


@dataclass(frozen=True, slots=True)
class LobRequest:
    """Default-mode connect request (UDP to server:3883): "call me back on TCP host:port"."""

    host: str
    port: int
