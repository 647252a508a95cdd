"""Our side of VRPN: our sender and type names, their ids, and the bytes of each message we send."""

from __future__ import annotations

import operator
from collections.abc import Sequence
from types import MappingProxyType

from mocapnav.codecs.vrpn.constants import (
    _LOG_LENGTHS,
    _POS_QUAT,
    _VECTOR_QUAT_DT,
    ACCELERATION,
    CONTROL_SENDER,
    DISCONNECT,
    LOG_DESCRIPTION,
    MAX_IDS,
    PING,
    PONG,
    POS_QUAT,
    SENDER_DESCRIPTION,
    STANDARD_TYPES,
    TYPE_DESCRIPTION,
    UDP_DESCRIPTION,
    VELOCITY,
    VrpnError,
)
from mocapnav.codecs.vrpn.wire import (
    _HEADER,
    _cbytes,
    _padded,
    _split_time,
    encode_cookie,
    encode_message,
    encode_name,
)

__all__ = ["VrpnEncoder"]


def _unique(names: Sequence[str]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(names))


def _vec(values: Sequence[float], n: int, what: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise VrpnError(f"{what}: {exc}") from None
    if len(out) != n:
        raise VrpnError(f"{what}: expected {n} numbers, got {len(out)}")
    return out


class VrpnEncoder:
    """Our senders and types with their ids, and the bytes of each message we send.

    Pure: times and sequence numbers are arguments. Sender id 0 is always "VRPN Control" and
    types start with :data:`STANDARD_TYPES`, in the order a stock VRPN program uses.
    """

    def __init__(
        self, senders: Sequence[str], extra_types: Sequence[str] = (), *, log_mode: int = 0
    ) -> None:
        if isinstance(senders, str) or isinstance(extra_types, str):
            raise VrpnError("senders and extra_types are sequences of names, not one string")
        self.senders = _unique((CONTROL_SENDER, *senders))
        self.types = _unique((*STANDARD_TYPES, *extra_types))
        # (system type, id, padded payload, header length field) of every description
        self._descriptions = [
            (kind, i, payload + b"\0" * (_padded(len(payload)) - len(payload)), 24 + len(payload))
            for kind, names in ((SENDER_DESCRIPTION, self.senders), (TYPE_DESCRIPTION, self.types))
            for i, payload in enumerate(_name_payload(name) for name in names)
        ]
        if len(self.senders) > MAX_IDS or len(self.types) > MAX_IDS:
            raise VrpnError(f"at most {MAX_IDS} senders and types")
        self._cookie = encode_cookie(log_mode)
        self._sender_ids = {name: i for i, name in enumerate(self.senders)}
        self._type_ids = {name: i for i, name in enumerate(self.types)}

    @property
    def description_count(self) -> int:
        """How many messages :meth:`descriptions` returns."""
        return len(self.senders) + len(self.types)

    def sender_id(self, name: str) -> int:
        """Our id for sender ``name``."""
        try:
            return self._sender_ids[name]
        except KeyError:
            raise VrpnError(f"sender {name!r} is not one of ours: {self.senders}") from None

    def type_id(self, name: str) -> int:
        """Our id for message type ``name``."""
        try:
            return self._type_ids[name]
        except KeyError:
            raise VrpnError(f"message type {name!r} is not one of ours") from None

    def cookie(self) -> bytes:
        """Our 24-byte cookie."""
        return self._cookie

    def descriptions(self, t_s: float, first_seq: int) -> bytes:
        """Every sender description, then every type description, numbered from first_seq."""
        sec, usec = _split_time(t_s)
        if not 0 <= first_seq <= 2**32 - len(self._descriptions):
            raise VrpnError(f"sequence numbers from {first_seq} do not fit uint32")
        return b"".join(
            _HEADER.pack(length, sec, usec, ident, kind, first_seq + k) + payload
            for k, (kind, ident, payload, length) in enumerate(self._descriptions)
        )

    def message(self, sender: str, type_name: str, payload: bytes, t_s: float, seq: int) -> bytes:
        """Any user message, by names."""
        return encode_message(self.type_id(type_name), self.sender_id(sender), payload, t_s, seq)

    def pos_quat(
        self,
        sender: str,
        sensor: int,
        p_mc_m: Sequence[float],
        q_mc_xyzw: Sequence[float],
        t_s: float,
        seq: int,
    ) -> bytes:
        """``vrpn_Tracker Pos_Quat``: position in metres, quaternion xyzw."""
        sensor = _sensor(sensor)
        p = _vec(p_mc_m, 3, "position")
        q = _vec(q_mc_xyzw, 4, "quaternion")
        return self.message(sender, POS_QUAT, _POS_QUAT.pack(sensor, sensor, *p, *q), t_s, seq)

    def velocity(
        self,
        sender: str,
        sensor: int,
        v_mc_mps: Sequence[float],
        dq_mc_xyzw: Sequence[float],
        dt_s: float,
        t_s: float,
        seq: int,
    ) -> bytes:
        """``vrpn_Tracker Velocity``: m/s, and the rotation made over ``dt_s`` seconds."""
        return self.message(sender, VELOCITY, _vqdt(sensor, v_mc_mps, dq_mc_xyzw, dt_s), t_s, seq)

    def acceleration(
        self,
        sender: str,
        sensor: int,
        a_mc_mps2: Sequence[float],
        dq_mc_xyzw: Sequence[float],
        dt_s: float,
        t_s: float,
        seq: int,
    ) -> bytes:
        """``vrpn_Tracker Acceleration``: m/s^2, and a rotation over ``dt_s`` seconds."""
        payload = _vqdt(sensor, a_mc_mps2, dq_mc_xyzw, dt_s)
        return self.message(sender, ACCELERATION, payload, t_s, seq)

    def ping(self, sender: str, t_s: float, seq: int) -> bytes:
        """Ask the peer's device ``sender`` whether it is alive."""
        return self.message(sender, PING, b"", t_s, seq)

    def pong(self, sender: str, t_s: float, seq: int) -> bytes:
        """Answer a ping for our device ``sender``."""
        return self.message(sender, PONG, b"", t_s, seq)

    def udp_description(self, port: int, host: str, t_s: float, seq: int) -> bytes:
        """Tell the peer to send its unreliable messages to UDP ``host``:``port``."""
        if not 0 < port < 65536:
            raise VrpnError(f"UDP port {port} out of range")
        return encode_message(UDP_DESCRIPTION, port, _cbytes(host), t_s, seq)

    def log_description(
        self, log_mode: int, in_name: str, out_name: str, t_s: float, seq: int
    ) -> bytes:
        """Ask the peer to log (1 incoming, 2 outgoing, 3 both) into the named files."""
        if not 0 <= log_mode <= 3:
            raise VrpnError(f"log mode must be 0..3, got {log_mode}")
        a, b = _cbytes(in_name, allow_empty=True), _cbytes(out_name, allow_empty=True)
        payload = _LOG_LENGTHS.pack(len(a) - 1, len(b) - 1) + a + b
        return encode_message(LOG_DESCRIPTION, log_mode, payload, t_s, seq)

    def disconnect(self, t_s: float, seq: int) -> bytes:
        """Say we are going away."""
        return encode_message(DISCONNECT, 0, b"", t_s, seq)


def _name_payload(name: str) -> bytes:
    # Every connection describes the standard names; encode those once.
    payload = _STANDARD_NAME_PAYLOADS.get(name)
    return payload if payload is not None else encode_name(name)


def _sensor(sensor: int) -> int:
    try:
        value = operator.index(sensor)  # numpy integers too, but not 1.0
    except TypeError:
        raise VrpnError(f"sensor must be an integer, got {sensor!r}") from None
    if not -(2**31) <= value < 2**31:
        raise VrpnError(f"sensor {value} does not fit int32")
    return value


def _vqdt(sensor: int, vec: Sequence[float], dq: Sequence[float], dt_s: float) -> bytes:
    sensor = _sensor(sensor)
    v = _vec(vec, 3, "vector")
    q = _vec(dq, 4, "quaternion")
    (dt,) = _vec((dt_s,), 1, "dt_s")
    return _VECTOR_QUAT_DT.pack(sensor, sensor, *v, *q, dt)


_STANDARD_NAME_PAYLOADS = MappingProxyType(
    {name: encode_name(name) for name in (CONTROL_SENDER, *STANDARD_TYPES)}
)
