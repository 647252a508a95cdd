"""Is the mocap stream to be trusted, judged on every frame the flight reads: the pure checks
of core/consistency.py (frame order, re-anchoring) and core/stream_rate.py (declared against
observed rate) fed from the source, each finding a ``mocap_conflict`` sentence for the flight
to land on (docs/safety.md, "Faults during a flight")."""

from __future__ import annotations

from mocapnav.core.consistency import MocapConsistency
from mocapnav.core.stream_rate import FrameRateWatch
from mocapnav.core.types import MocapFrame
from mocapnav.interfaces import MocapSource


class MocapTrust:
    """The checks on ``source``'s stream; ``expected_rate_hz`` the configured rate
    (``mocap.expected_rate_hz``; 0: the server's declared rate, else the one measured)."""

    def __init__(self, source: MocapSource, expected_rate_hz: float = 0.0) -> None:
        self.source = source
        self.order = MocapConsistency()
        self.rate = FrameRateWatch()
        self.rate.declare(expected_rate_hz)

    def frame(self, raw: MocapFrame, now_s: float) -> str | None:
        """One frame as the source delivered it, read at ``now_s`` (the daemon's clock): the
        conflict it shows, or None."""
        self.rate.declare(getattr(self.source, "declared_rate_hz", None))
        order = self.order.frame(raw.t_s, raw.frame_number)
        rate = self.rate.sample(now_s, self.source.stats.frames)
        return order or rate

    def reanchored(self, t_s: float, refused: int) -> str:
        """The estimator started over at a pose ``refused`` poses in a row disagreed with."""
        return self.order.reanchored(t_s, refused)
