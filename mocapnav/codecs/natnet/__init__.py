"""OptiTrack NatNet (Motive streaming) codec: datagrams in, frozen events out, and back.

Sans-I/O: :func:`decode` turns one UDP datagram into one event; :func:`encode` turns an event
into one datagram (:func:`encode_frame_of_data`: a frame of rigid bodies from plain values,
a server's per-frame path). No sockets, no clock. Every message is ``uint16 id, uint16
payload bytes`` then the payload, little-endian and packed (see docs/protocols.md section 1).

Versions. FRAMEOFDATA and MODELDEF change layout with the NatNet version, which the server
announces in SERVERINFO (:attr:`ServerInfo.version`); pass it to :func:`decode` and
:func:`encode`. Decoding supports 2.0-2.x, 3.0, 3.1, 4.0 and 4.1 (later 4.x minors are read as
4.1); encoding supports 3.0, 3.1, 4.0 and 4.1.

NatNet 4.0 and the precision timestamp: the SDK's C++ client reads the two uint32 precision
timestamp fields only from 4.1 on, its Python sample for every 4.x. Since the frame ends with a
fixed ``int16 params, int32 end tag`` we decide a 4.0 frame by its length: 14 bytes left after
the tick timestamps means the field is there, 6 means it is not. :func:`encode` writes it for
4.0 only when :attr:`Frame.precision_timestamp` is set, so both variants round-trip.

Strictness. Variable layouts (FRAMEOFDATA, MODELDEF) must end exactly at the payload end the
header declares, because a mismatch nearly always means the wrong version. Fixed layouts
ignore bytes past their fields, as the vendor's clients do. Bytes after the declared payload
are ignored. Any malformed input raises :class:`NatNetError` and nothing else.

Markers are counted and skipped, never turned into objects: the flight daemon needs rigid
bodies only, and skipping keeps a 3.x frame decode to a few microseconds.

The package: :mod:`.wire` (the error, message ids, struct and version layouts), :mod:`.events`
(the frozen event classes), :mod:`.frame_layout` (FRAMEOFDATA decoding, the hot path),
:mod:`.decoder` (:func:`decode` and every other message), :mod:`.encoder` (:func:`encode`) and
:mod:`.session` (:class:`NatNetClientSession`, the client's handshake, keep-alive, MODELDEF
requests and silence watchdog as a sans-I/O state machine). Import the names from here; the
split into modules is not part of the API.
"""

from __future__ import annotations

from mocapnav.codecs.natnet import events, session, wire
from mocapnav.codecs.natnet.decoder import decode
from mocapnav.codecs.natnet.encoder import encode, encode_frame_of_data
from mocapnav.codecs.natnet.events import *  # noqa: F403

# Internals the tests reach for (the fast path is checked against the careful decoder):
from mocapnav.codecs.natnet.frame_layout import _decode_frame as _decode_frame
from mocapnav.codecs.natnet.frame_layout import _decode_frame_fast as _decode_frame_fast
from mocapnav.codecs.natnet.frame_layout import _new_frame as _new_frame
from mocapnav.codecs.natnet.frame_layout import _new_rigid_body as _new_rigid_body

# The client session, sans-I/O:
from mocapnav.codecs.natnet.session import *  # noqa: F403
from mocapnav.codecs.natnet.wire import *  # noqa: F403
from mocapnav.codecs.natnet.wire import _layout as _layout  # for the tests too

# Each submodule lists its public names in its own __all__; the package offers their union.
__all__ = ["decode", "encode", "encode_frame_of_data"]
__all__ += events.__all__
__all__ += session.__all__
__all__ += wire.__all__
