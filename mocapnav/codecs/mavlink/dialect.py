"""The MAVLink messages the codec reads and writes beyond pymavlink's common dialect.

pymavlink's common dialect (the one every endpoint parses with) lacks messages the vehicles
send: the events protocol of MAVLink's common.xml (EVENT 410, CURRENT_EVENT_SEQUENCE 411,
REQUEST_EVENT 412, RESPONSE_EVENT_ERROR 413, marked work-in-progress there and not yet in the
pymavlink release we use), which PX4 uses for its arming-check reports; the standard modes'
CURRENT_MODE 436 and AVAILABLE_MODES_MONITOR 437, which PX4 broadcasts; and ArduPilot's
EKF_STATUS_REPORT 193 (ardupilotmega.xml). Without them a frame of these ids is "unknown" and
its CRC cannot be checked. Each is declared here as the generator would declare it: the fields
in wire order (MAVLink 2 sorts them by element size, largest first, stably), and the CRC extra
computed from them as pymavlink's ``mavparse.message_checksum`` does (the message name, then
each base field's type, name and array length). :func:`decode_extra` verifies and unpacks such
a frame (a MAVLink 2 payload may be truncated of trailing zeros: zero-padded back);
:class:`ExtraMessage` packs one through any pymavlink ``MAVLink`` object (its sequence
number, ids and signing). The byte layouts are tested against pymavlink's generator fed the
same XML definitions (tests/codecs/test_mavlink_dialect.py).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

from pymavlink.dialects.v20 import common as mavcommon
from pymavlink.generator.mavcrc import x25crc

_FORMATS: Final = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h",
                   "uint32_t": "I", "int32_t": "i", "uint64_t": "Q", "int64_t": "q",
                   "float": "f", "double": "d"}


@dataclass(frozen=True, slots=True)
class ExtraSpec:
    """One message: id, name, and ``fields`` as (type, name, array length 0) in wire order;
    ``extensions`` (MAVLink 2 extension fields) follow them and are not in the CRC extra."""

    msg_id: int
    name: str
    fields: tuple[tuple[str, str, int], ...]
    extensions: tuple[tuple[str, str, int], ...] = ()

    @property
    def crc_extra(self) -> int:
        crc = x25crc()
        crc.accumulate_str(self.name + " ")
        for ftype, fname, n in self.fields:
            crc.accumulate_str(ftype + " ")
            crc.accumulate_str(fname + " ")
            if n:
                crc.accumulate([n])
        return (crc.crc & 0xFF) ^ (crc.crc >> 8)

    @property
    def struct(self) -> struct.Struct:
        parts = ["<"]
        for ftype, _, n in (*self.fields, *self.extensions):
            parts.append(f"{n}s" if n and ftype in ("uint8_t", "char") else
                         f"{n or ''}{_FORMATS[ftype]}")
        return struct.Struct("".join(parts))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f[1] for f in (*self.fields, *self.extensions))


EVENT = ExtraSpec(410, "EVENT", (
    ("uint32_t", "id", 0), ("uint32_t", "event_time_boot_ms", 0), ("uint16_t", "sequence", 0),
    ("uint8_t", "destination_component", 0), ("uint8_t", "destination_system", 0),
    ("uint8_t", "log_levels", 0), ("uint8_t", "arguments", 40)))
CURRENT_EVENT_SEQUENCE = ExtraSpec(411, "CURRENT_EVENT_SEQUENCE", (
    ("uint16_t", "sequence", 0), ("uint8_t", "flags", 0)))
REQUEST_EVENT = ExtraSpec(412, "REQUEST_EVENT", (
    ("uint16_t", "first_sequence", 0), ("uint16_t", "last_sequence", 0),
    ("uint8_t", "target_system", 0), ("uint8_t", "target_component", 0)))
RESPONSE_EVENT_ERROR = ExtraSpec(413, "RESPONSE_EVENT_ERROR", (
    ("uint16_t", "sequence", 0), ("uint16_t", "sequence_oldest_available", 0),
    ("uint8_t", "target_system", 0), ("uint8_t", "target_component", 0),
    ("uint8_t", "reason", 0)))
CURRENT_MODE = ExtraSpec(436, "CURRENT_MODE", (
    ("uint32_t", "custom_mode", 0), ("uint32_t", "intended_custom_mode", 0),
    ("uint8_t", "standard_mode", 0)))
AVAILABLE_MODES_MONITOR = ExtraSpec(437, "AVAILABLE_MODES_MONITOR", (("uint8_t", "seq", 0),))
"""PX4 (main) broadcasts these (standard modes protocol, common.xml): CURRENT_MODE at 0.5 Hz
and on every mode change; known here so they are read (and skipped), not counted unknown."""
EKF_STATUS_REPORT = ExtraSpec(193, "EKF_STATUS_REPORT", (
    ("float", "velocity_variance", 0), ("float", "pos_horiz_variance", 0),
    ("float", "pos_vert_variance", 0), ("float", "compass_variance", 0),
    ("float", "terrain_alt_variance", 0), ("uint16_t", "flags", 0)),
    extensions=(("float", "airspeed_variance", 0),))

SPECS: Mapping[int, ExtraSpec] = MappingProxyType({s.msg_id: s for s in (
    EVENT, CURRENT_EVENT_SEQUENCE, REQUEST_EVENT, RESPONSE_EVENT_ERROR, CURRENT_MODE,
    AVAILABLE_MODES_MONITOR, EKF_STATUS_REPORT)})
"""The extra messages by id."""

MAV_EVENT_ERROR_REASON_UNAVAILABLE = 0
MAV_EVENT_CURRENT_SEQUENCE_FLAGS_RESET = 1


class ExtraMessage(mavcommon.MAVLink_message):
    """A message of :data:`SPECS` with its field values as attributes; packs like a generated
    pymavlink message (``MAVLink.send`` takes it)."""

    def __init__(self, spec: ExtraSpec, **values: object) -> None:
        super().__init__(spec.msg_id, spec.name)
        self.spec = spec
        self._fieldnames = list(spec.names)
        self._instance_field = None
        for name in spec.names:
            setattr(self, name, values.get(name, b"" if name == "arguments" else 0))

    def pack(self, mav: mavcommon.MAVLink, force_mavlink1: bool = False) -> bytes:
        payload = self.spec.struct.pack(*(getattr(self, n) for n in self.spec.names))
        return self._pack(mav, self.spec.crc_extra, payload, force_mavlink1=force_mavlink1)


class BadExtraFrame(ValueError):
    """A frame of a known extra id whose CRC or length is wrong."""


_HEADER: Final = struct.Struct("<BBBBBBBHB")


def decode_extra(frame: bytes) -> ExtraMessage | None:
    """The message in one complete MAVLink 2 ``frame`` of an id in :data:`SPECS` (None for
    any other id, or a MAVLink 1 frame); BadExtraFrame when its CRC does not match."""
    if len(frame) < _HEADER.size + 2 or frame[0] != mavcommon.PROTOCOL_MARKER_V2:
        return None
    _, mlen, incompat, _, seq, sys_id, comp_id, lo, hi = _HEADER.unpack_from(frame)
    spec = SPECS.get(lo | (hi << 16))
    if spec is None:
        return None
    sig = mavcommon.MAVLINK_SIGNATURE_BLOCK_LEN if incompat & mavcommon.MAVLINK_IFLAG_SIGNED else 0
    end = _HEADER.size + mlen
    if len(frame) != end + 2 + sig:
        raise BadExtraFrame(f"{spec.name}: {len(frame)} bytes for a {mlen}-byte payload")
    (crc,) = struct.unpack_from("<H", frame, end)
    check = x25crc(bytearray(frame[1:end]) + bytearray([spec.crc_extra]))
    if crc != check.crc:
        raise BadExtraFrame(f"{spec.name}: CRC 0x{crc:04x}, expected 0x{check.crc:04x}")
    layout = spec.struct
    payload = bytes(frame[_HEADER.size:end]).ljust(layout.size, b"\0")[:layout.size]
    msg = ExtraMessage(spec, **dict(zip(spec.names, layout.unpack(payload))))
    msg._header = mavcommon.MAVLink_header(spec.msg_id, incompat_flags=incompat, mlen=mlen,
                                           seq=seq, srcSystem=sys_id, srcComponent=comp_id)
    return msg
