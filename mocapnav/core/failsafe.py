"""The watches of the supervisor, pure: the lost link, the battery and the mocap tracking.

Each keeps its own clock readings and appends its events to the supervisor's list; the
supervisor decides what a finding does to the flight (hover, land, end). Times are seconds on
the caller's clock (``t_s``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mocapnav.core.estimation import velocity_measured
from mocapnav.core.events import Event, EventKind
from mocapnav.core.types import Estimate, LinkAction


@dataclass
class LinkWatch:
    """Since when the vehicle has been silent, and since when a land or emergency stop has
    waited for it to answer. ``end_s``: silent this long and the flight lands (the LAND is
    queued); ``retry_s``: a queued command is kept this long before the flight gives up."""

    end_s: float
    retry_s: float
    events: list[Event] = field(default_factory=list)
    lost_s: float | None = None      # when the link was lost (None: up)
    queued_s: float | None = None    # when a land / emergency was first queued on it

    @property
    def lost(self) -> bool:
        return self.lost_s is not None

    def silent(self, t_s: float) -> bool:
        """The link is down at ``t_s``; True once it has been down longer than ``end_s``."""
        if self.lost_s is None:
            self.lost_s = t_s
            self.events.append(Event(t_s, EventKind.LINK_LOST,
                                     "no navdata or heartbeat: the vehicle's own failsafe "
                                     "holds it; commands resume when it answers"))
        return t_s - self.lost_s > self.end_s

    def command(self, t_s: float, emergency: bool, landing: bool) -> tuple[LinkAction,
                                                                           str | None]:
        """What goes out while the link is down, and the problem to end with (else None): an
        emergency stop or a landing, when asked, is queued (the link sends it the moment the
        vehicle answers) until it has waited longer than ``retry_s``; else a hover."""
        if emergency:
            return LinkAction.EMERGENCY, self.queue(t_s, "emergency stop")
        if landing:
            return LinkAction.LAND, self.queue(t_s, "landing")
        return LinkAction.HOVER, None

    def queue(self, t_s: float, what: str) -> str | None:
        """``what`` (the landing, the emergency stop) waits for the link; the problem to end
        with once it has waited longer than ``retry_s``, else None."""
        assert self.lost_s is not None
        if self.queued_s is None:
            self.queued_s = t_s
            self.events.append(Event(t_s, EventKind.WARNING, f"{what} queued: it goes out "
                                     f"the moment the vehicle answers"))
        elif t_s - self.queued_s > self.retry_s:
            return (f"the {what} could not be confirmed: the vehicle has not answered for "
                    f"{t_s - self.lost_s:.1f} s (it may still be in the air)")
        return None

    def regained(self, t_s: float) -> None:
        assert self.lost_s is not None
        self.events.append(Event(t_s, EventKind.LINK_REGAINED,
                                 f"after {t_s - self.lost_s:.1f} s"))
        self.lost_s = self.queued_s = None


@dataclass
class BatteryWatch:
    """One warning below ``warn_pct``; :meth:`check` says land below ``land_pct`` (None:
    never)."""

    warn_pct: float | None
    land_pct: float | None
    events: list[Event] = field(default_factory=list)
    warned: bool = False

    def check(self, t_s: float, pct: float) -> bool:
        """The battery at ``pct`` %: True when the drone must land."""
        if self.warn_pct is not None and pct < self.warn_pct and not self.warned:
            self.warned = True
            self.events.append(Event(t_s, EventKind.WARNING, f"battery low: {pct:.0f} %"))
        if self.land_pct is not None and pct < self.land_pct:
            self.events.append(Event(t_s, EventKind.WARNING,
                                     f"battery at {pct:.0f} % (< {self.land_pct:.0f} %): "
                                     f"landing"))
            return True
        return False


@dataclass
class TrackingWatch:
    """Whether the drone flies blind: no estimate, one older than ``max_coast_s`` since its
    last pose (``measured_coast_s`` while the prediction's velocity is measured, the vehicle's
    own fused: ``core/estimation.velocity_measured``), or a prediction whose horizontal sigma
    passed ``coast_sigma_max_m``. Events on the way in (tracking lost: the drone hovers
    onboard) and out (regained)."""

    max_coast_s: float
    coast_sigma_max_m: float
    events: list[Event] = field(default_factory=list)
    blind: bool = False
    t_blind_s: float = 0.0     # the last pose's time when it went blind
    measured_coast_s: float = 0.0   # at most max_coast_s less than this counts as max_coast_s

    def blind_s(self, t_s: float, est: Estimate | None) -> float | None:
        """Seconds without a usable pose at ``t_s`` (None: tracked)."""
        t_pose = None if est is None else (est.t_s if est.t_pose_s is None else est.t_pose_s)
        coast_s = self.max_coast_s
        if (est is not None and est.coasting and self.measured_coast_s > coast_s
                and velocity_measured(est)):
            coast_s = self.measured_coast_s
        if (est is None or t_pose is None or t_s - t_pose > coast_s
                or (est.coasting and max(est.var_p_m2[0], est.var_p_m2[1])
                    > self.coast_sigma_max_m ** 2)):
            if not self.blind:
                self.blind = True
                self.t_blind_s = t_s if t_pose is None else t_pose
                self.events.append(Event(t_s, EventKind.TRACKING_LOST,
                                         "drone left to hover onboard"))
            return t_s - self.t_blind_s
        return None

    def regained(self, t_s: float) -> bool:
        """Called with a usable pose: True the first time after being blind."""
        if not self.blind:
            return False
        self.blind = False
        self.events.append(Event(t_s, EventKind.TRACKING_REGAINED))
        return True
