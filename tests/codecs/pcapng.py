"""A tiny pcapng reader for tests: UDP payloads out of a capture file.

Only what the fixtures need: Section Header, Interface Description and Enhanced Packet Blocks
(other block types are skipped by their length), Ethernet link type, optional 802.1Q tags,
IPv4 without fragmentation, UDP. Format reference: the pcapng draft (IETF opsawg).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

_SHB = 0x0A0D0D0A
_IDB = 0x00000001
_EPB = 0x00000006
_BYTE_ORDER_MAGIC = 0x1A2B3C4D
_LINKTYPE_ETHERNET = 1
_IF_TSRESOL = 9
_ETHERTYPE_IPV4 = 0x0800
_ETHERTYPE_VLAN = (0x8100, 0x88A8)
_IPPROTO_UDP = 17


class UdpDatagram(NamedTuple):
    """One captured UDP datagram: capture time in seconds since the epoch, ports, payload."""

    t_s: float
    src_port: int
    dst_port: int
    payload: bytes


def _tsresol_s(options: bytes, endian: str) -> float:
    """Seconds per timestamp unit from an IDB's options (default microseconds)."""
    offset = 0
    while offset + 4 <= len(options):
        code, length = struct.unpack_from(endian + "HH", options, offset)
        if code == 0:
            break
        if code == _IF_TSRESOL and length >= 1:
            value = options[offset + 4]
            return 2.0 ** -(value & 0x7F) if value & 0x80 else 10.0**-value
        offset += 4 + ((length + 3) & ~3)
    return 1e-6


def _udp_from_ethernet(frame: bytes) -> tuple[int, int, bytes] | None:
    """(src port, dst port, payload) of an Ethernet frame carrying IPv4/UDP, else None."""
    if len(frame) < 14:
        return None
    offset = 12
    (ethertype,) = struct.unpack_from("!H", frame, offset)
    while ethertype in _ETHERTYPE_VLAN and len(frame) >= offset + 6:
        offset += 4
        (ethertype,) = struct.unpack_from("!H", frame, offset)
    offset += 2
    if ethertype != _ETHERTYPE_IPV4 or len(frame) < offset + 20:
        return None
    version_ihl, _, total_length = struct.unpack_from("!BBH", frame, offset)
    (flags_fragment,) = struct.unpack_from("!H", frame, offset + 6)
    protocol = frame[offset + 9]
    if version_ihl >> 4 != 4 or protocol != _IPPROTO_UDP or flags_fragment & 0x3FFF:
        return None
    ip_end = offset + total_length
    offset += (version_ihl & 0x0F) * 4
    if len(frame) < ip_end or ip_end < offset + 8:
        return None
    src_port, dst_port, udp_length = struct.unpack_from("!HHH", frame, offset)
    if udp_length < 8 or offset + udp_length > ip_end:
        return None
    return src_port, dst_port, bytes(frame[offset + 8 : offset + udp_length])


def read_udp(path: Path) -> Iterator[UdpDatagram]:
    """Yield every IPv4/UDP datagram of a pcapng file in capture order.

    Raises ValueError on a malformed block structure (a broken fixture should fail loudly).
    """
    data = path.read_bytes()
    endian = "<"
    interfaces: list[tuple[int, float]] = []
    offset = 0
    while offset + 12 <= len(data):
        (block_type,) = struct.unpack_from(endian + "I", data, offset)
        if block_type == _SHB:
            (magic,) = struct.unpack_from("<I", data, offset + 8)
            endian = "<" if magic == _BYTE_ORDER_MAGIC else ">"
            interfaces = []
        (length,) = struct.unpack_from(endian + "I", data, offset + 4)
        if length < 12 or length % 4 or offset + length > len(data):
            raise ValueError(f"{path.name}: bad block length {length} at offset {offset}")
        body = data[offset + 8 : offset + length - 4]
        if block_type == _IDB:
            (linktype,) = struct.unpack_from(endian + "H", body, 0)
            interfaces.append((linktype, _tsresol_s(body[8:], endian)))
        elif block_type == _EPB:
            iface, ts_high, ts_low, captured, _ = struct.unpack_from(endian + "5I", body, 0)
            linktype, resolution_s = interfaces[iface]
            if linktype == _LINKTYPE_ETHERNET:
                udp = _udp_from_ethernet(body[20 : 20 + captured])
                if udp is not None:
                    t_s = ((ts_high << 32) | ts_low) * resolution_s
                    yield UdpDatagram(t_s, *udp)
        offset += length
    if offset != len(data):
        raise ValueError(f"{path.name}: {len(data) - offset} trailing bytes after last block")
