"""Is the mocap stream to be trusted, judged on every frame the flight reads: the pure checks
of core/consistency.py (frame order, re-anchoring), core/stream_rate.py (declared against
observed rate) and core/stream_clock.py (the frames' own time stamps) fed from the source.
A finding is a ``mocap_conflict`` sentence for the flight to land on; a frame whose stamp went
back or jumped is refused and counted (``pose:clock``); a re-anchoring is a warning in the
event log, never silent (docs/safety.md, "Faults during a flight")."""

from __future__ import annotations

from collections import Counter

from mocapnav.config import Config
from mocapnav.core.consistency import MocapConsistency
from mocapnav.core.events import Event, EventKind
from mocapnav.core.stream_clock import SourceClock
from mocapnav.core.stream_rate import FrameRateWatch
from mocapnav.core.types import MocapFrame
from mocapnav.interfaces import MocapSource


class MocapTrust:
    """The checks on ``source``'s stream of the drone's body (``cfg.drone.rigid_body``) at the
    configured rate (``mocap.expected_rate_hz``; 0: the server's declared rate, else the one
    measured); refusals counted in ``rejected``, warnings appended to ``events``."""

    def __init__(self, source: MocapSource, cfg: Config, rejected: Counter[str],
                 events: list[Event]) -> None:
        self.source, self.body = source, cfg.drone.rigid_body
        self.rejected, self.events = rejected, events
        self.reset_after = cfg.estimator.reset_after_rejections
        self.order = MocapConsistency()
        self.rate = FrameRateWatch()
        self.rate.declare(cfg.mocap.expected_rate_hz)
        self.clock = SourceClock()
        self.refused = False    # the last frame's stamp went back or jumped: not to be fused

    def frame(self, raw: MocapFrame, now_s: float) -> str | None:
        """One frame as the source delivered it, read at ``now_s`` (the daemon's clock): the
        conflict it shows, or None. Sets :attr:`refused`."""
        self.rate.declare(getattr(self.source, "declared_rate_hz", None))
        order = self.order.frame(raw.t_s, raw.frame_number)
        rate = self.rate.sample(now_s, self.source.stats.frames)
        self.refused, clock = False, None
        # the drone's own stamps (a VRPN frame is one body's report, on that body's clock)
        if raw.t_source_s is not None and raw.body(self.body) is not None:
            verdict = self.clock.frame(now_s, raw.t_source_s)
            if verdict.refused:
                self.refused, clock = True, verdict.conflict
                self.rejected["pose:clock"] += 1
            if verdict.note is not None:
                self.events.append(Event(raw.t_s, EventKind.WARNING, verdict.note))
        return order or rate or clock

    def reanchored(self, in_air: bool) -> tuple[str, bool]:
        """The estimator started over at a pose its last ``reset_after_rejections`` poses
        disagreed with: what to say, and whether to land (in the air: a conflict; on the
        ground a warning, never silent)."""
        return self.order.reanchored(self.reset_after, in_air), in_air
