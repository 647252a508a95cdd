"""What the flight makes of the link's reports at each control step: the vehicle's mode
changes as events, when the vehicle last spoke (for ``failsafe.link_timeout_s``), a silence
and a link error told to the supervisor (the take-off's reset watch), and the link's warnings
and errors joined to the flight's events. Times are the daemon's clock, in seconds."""

from __future__ import annotations

from mocapnav.core.events import Event, EventKind
from mocapnav.core.supervisor import Supervisor
from mocapnav.core.types import DroneMode
from mocapnav.interfaces import DroneLink, VehicleStatus


def link_warnings(link: DroneLink, events: list[Event], seen: int) -> int:
    """The link's warnings and errors after the first ``seen`` of its events (e.g. the
    vehicle's reason for refusing to arm) join the flight's ``events``, which the dashboard
    and the summary show; returns how many of the link's events are seen now."""
    link_events = getattr(link, "events", ())
    for e in link_events[seen:]:
        if e.kind in ("warning", "error"):
            events.append(Event(e.t_s, EventKind.WARNING, f"link: {e.detail}"))
    return len(link_events)


class LinkReports:
    """Fed each control step (:meth:`step`); ``seen_s`` is when the vehicle last spoke
    (None: never yet)."""

    def __init__(self, link: DroneLink, link_timeout_s: float) -> None:
        self.link = link
        self.link_timeout_s = link_timeout_s
        self.last_mode: DroneMode | None = None
        self.seen_s: float | None = None
        self._events_seen = 0

    def step(self, now_s: float, status: VehicleStatus, sup: Supervisor) -> bool:
        """Take ``status`` at ``now_s``; tell ``sup`` what it must know. Returns link_up: the
        vehicle spoke within ``link_timeout_s`` (or has not been heard yet)."""
        if status.mode is not self.last_mode:
            sup.events.append(Event(now_s, EventKind.VEHICLE_MODE, status.mode.value))
            self.last_mode = status.mode
        if status.connected:
            # the report's own time (an AR.Drone's last navdata; its session calls the drone
            # disconnected 0.5 s after it): lost link_timeout_s after the vehicle's last word
            self.seen_s = min(now_s, status.t_s) if status.t_s > 0.0 else now_s
        elif self.seen_s is not None:   # heard, then silent: in the take-off, a reset
            sup.vehicle_silent()         # cannot be ruled out
        seen = self._events_seen
        self._events_seen = link_warnings(self.link, sup.events, seen)
        if any(e.kind == "error" for e in getattr(self.link, "events", ())[seen:]):
            sup.link_failed()            # e.g. arming refused: a failed take-off
        return self.seen_s is None or now_s - self.seen_s <= self.link_timeout_s
