"""Capped exponential back-off for reconnecting to a peer that is not there yet."""

from __future__ import annotations

from dataclasses import dataclass

# The first retry comes soon (a server started a moment after the daemon is found at once);
# the cap keeps a long outage quiet on the wire and its end noticed within a few seconds.
BACKOFF_START_S = 0.5
BACKOFF_MAX_S = 8.0


@dataclass
class Backoff:
    """Delays of ``start_s``, doubling up to ``max_s``; ``reset()`` after a good exchange."""

    start_s: float = BACKOFF_START_S
    max_s: float = BACKOFF_MAX_S

    def __post_init__(self) -> None:
        self._next_s = self.start_s

    def next_delay_s(self) -> float:
        """The delay before the next attempt (and double the one after it, up to the cap)."""
        d = self._next_s
        self._next_s = min(2.0 * d, self.max_s)
        return d

    def reset(self) -> None:
        self._next_s = self.start_s
