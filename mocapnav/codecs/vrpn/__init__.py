"""VRPN wire codec, sans-I/O: cookie, message framing, system messages and tracker reports.

Layout (all big-endian, see docs/protocols.md section 2): each side first sends a 24-byte
cookie ``b"vrpn: ver. 07.38  0"`` + 5 NULs, then messages. A message is a 24-byte header
(uint32 length = 24 + payload, uint32 tv_sec, uint32 tv_usec, int32 sender id, int32 type id,
uint32 sequence number) and the payload, padded with zeros to a multiple of 8 bytes.

Sender and type ids are local to the side that sends them; each side names its ids with
sender/type description messages, so a :class:`VrpnConnection` keeps the peer's id -> name maps
and resolves every message to names. Our own ids live in a :class:`VrpnEncoder`.

Times are seconds since the Unix epoch (``t_s``), split on the wire into tv_sec/tv_usec; this
module has no clock: whatever we send is stamped with a time the caller passes in.
Positions are metres and quaternions are (x, y, z, w), both in the tracker's native frame.

The package is split by concern: :mod:`.constants` (the error type, wire constants),
:mod:`.events` (frozen value types), :mod:`.wire` (cookie, header, framing, names, LOB request),
:mod:`.encoder` (our ids and message bytes) and :mod:`.connection` (the state machine and its
client/server roles). Import from ``mocapnav.codecs.vrpn``; the submodules are not API.
"""

from __future__ import annotations

from mocapnav.codecs.vrpn import connection, constants, encoder, events, wire
from mocapnav.codecs.vrpn.connection import *  # noqa: F403
from mocapnav.codecs.vrpn.constants import *  # noqa: F403
from mocapnav.codecs.vrpn.encoder import *  # noqa: F403
from mocapnav.codecs.vrpn.events import *  # noqa: F403
from mocapnav.codecs.vrpn.wire import *  # noqa: F403

# Each submodule lists its public names in its own __all__; the package offers their union.
__all__ = []
__all__ += constants.__all__
__all__ += events.__all__
__all__ += wire.__all__
__all__ += encoder.__all__
__all__ += connection.__all__
