"""The simulated PX4's events protocol: its commander's events sent as EVENT with the
sequence numbers PX4 gives them, CURRENT_EVENT_SEQUENCE every 3 s, and REQUEST_EVENT answered
from a short buffer (PX4 src/modules/mavlink/mavlink_events.cpp: ``SendProtocol::update``
sends each new event once and the current sequence every ``current_sequence_interval`` 3 s,
with MAV_EVENT_CURRENT_SEQUENCE_FLAGS_RESET while nothing was sent since boot;
``handle_request_event`` resends what the buffer holds and answers RESPONSE_EVENT_ERROR
(UNAVAILABLE, with the oldest still kept) for the rest). The first sequence number follows
``events::initial_event_sequence`` 65525 (px4_platform_common/events.h), so it wraps soon.
"""

from __future__ import annotations

import math
from collections import deque

from mocapnav.codecs.mavlink import VehicleEndpoint
from mocapnav.codecs.mavlink.event_wire import (
    encode_current_event_sequence,
    encode_event,
    encode_response_event_error,
)
from mocapnav.codecs.mavlink.px4_events import ID_OF

INITIAL_SEQUENCE = 65535 - 10
CURRENT_SEQUENCE_PERIOD_S = 3.0
BUFFER_EVENTS = 20
"""Events kept for REQUEST_EVENT (PX4's mavlink EventBuffer holds a few tens)."""
MAX_RESENDS = 32
"""A REQUEST_EVENT range longer than this is answered only this far (PX4 walks it all)."""


class EventSender:
    """Encodes the commander's events with ``tx`` and keeps the latest for resends."""

    def __init__(self, tx: VehicleEndpoint) -> None:
        self.tx = tx
        self.sequence = INITIAL_SEQUENCE            # the latest event's (none yet)
        self._buffer: deque[tuple[int, int, float, int, bytes]] = deque(maxlen=BUFFER_EVENTS)
        self._current_due_s = -math.inf
        self.sent = 0

    def publish(self, t_s: float, name: str, log_levels: int, arguments: bytes) -> bytes:
        """A new event (PX4's name, simulator time ``t_s``): its EVENT frame."""
        self.sequence = (self.sequence + 1) % 65536
        entry = (self.sequence, ID_OF[name], t_s, log_levels, arguments)
        self._buffer.append(entry)
        self.sent += 1
        return self._frame(entry)

    def current_due(self, now_s: float) -> bytes | None:
        """CURRENT_EVENT_SEQUENCE when its period is up (clock seconds), else None."""
        if now_s < self._current_due_s:
            return None
        self._current_due_s = now_s + CURRENT_SEQUENCE_PERIOD_S
        return encode_current_event_sequence(self.tx, self.sequence, reset=not self._buffer)

    def resend(self, first: int, last: int, sys_id: int, comp_id: int) -> list[bytes]:
        """REQUEST_EVENT first..last (inclusive, may wrap): the events still kept, a
        RESPONSE_EVENT_ERROR for each one gone."""
        kept = {e[0]: e for e in self._buffer}
        out = []
        seq = first
        for _ in range(MAX_RESENDS):
            entry = kept.get(seq)
            if entry is not None:
                out.append(self._frame(entry))
            else:
                out.append(encode_response_event_error(self.tx, sys_id, comp_id, seq,
                                                       self._oldest_after(seq)))
            if seq == last:
                break
            seq = (seq + 1) % 65536
        return out

    def _oldest_after(self, seq: int) -> int:
        after = [e[0] for e in self._buffer if (e[0] - seq) % 65536 not in (0,)]
        return min(after, key=lambda s: (s - seq) % 65536) if after else self.sequence

    def _frame(self, entry: tuple[int, int, float, int, bytes]) -> bytes:
        seq, event_id, t_s, levels, args = entry
        return encode_event(self.tx, event_id, t_s, seq, levels, args)
