"""Lost events asked for again: the events protocol's sequence numbers (MAVLink common.xml
EVENT / CURRENT_EVENT_SEQUENCE / REQUEST_EVENT; mavlink.io "Events Interface").

Each event of the vehicle carries the next uint16 sequence number (PX4 starts at 65525 so it
wraps soon, px4_platform_common/events.h ``initial_event_sequence``), and every 3 s the
vehicle says its latest in CURRENT_EVENT_SEQUENCE (PX4 mavlink_events.cpp
``SendProtocol::update``, ``current_sequence_interval``). A sequence number that skips ahead,
or a current sequence ahead of the last event heard, means events were lost on the way (UDP);
:class:`EventGaps` returns the range to ask for with REQUEST_EVENT, which PX4 answers with
the events or RESPONSE_EVENT_ERROR (``SendProtocol::handle_request_event``). A range is asked
for once; a reset (the vehicle rebooted) starts the count again.
"""

from __future__ import annotations

MAX_GAP = 32
"""A bigger jump is not asked for piecemeal: the vehicle keeps only a few events (PX4's
buffer holds about 20), and it is more likely a reboot than a loss."""

_HALF = 1 << 15


def _ahead(a: int, b: int) -> int:
    """How far ``a`` is ahead of ``b`` on the uint16 circle (negative: behind)."""
    d = (a - b) % 65536
    return d - 65536 if d >= _HALF else d


class EventGaps:
    """The latest event sequence heard; what is missing before a newer one."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.lost = 0          # events found missing (and asked for)

    def on_event(self, sequence: int) -> tuple[int, int] | None:
        """An EVENT: the missing range before it (first, last inclusive), or None."""
        if self.last is None:
            self.last = sequence
            return None
        ahead = _ahead(sequence, self.last)
        if ahead <= 0:
            return None                     # a resend we asked for, or a duplicate
        gap = self._gap(self.last, sequence)
        self.last = sequence
        return gap

    def on_current(self, sequence: int, reset: bool) -> tuple[int, int] | None:
        """CURRENT_EVENT_SEQUENCE: the events after the last heard, up to ``sequence``."""
        if reset or self.last is None:
            self.last = sequence
            return None
        if _ahead(sequence, self.last) <= 0:
            return None
        gap = self._gap(self.last, (sequence + 1) % 65536)
        self.last = sequence
        return gap

    def _gap(self, last: int, new: int) -> tuple[int, int] | None:
        missing = _ahead(new, last) - 1
        if not 0 < missing <= MAX_GAP:
            return None
        self.lost += missing
        return (last + 1) % 65536, (new - 1) % 65536
