"""What the supervisor records: the flight's phases and its events (for the log, the summary
and the dashboard)."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Phase(enum.Enum):
    WAIT_POSE = "wait_pose"
    TAKEOFF = "takeoff"
    MISSION = "mission"
    HOLD = "hold"            # mission finished with on_finish: hover
    LANDING = "landing"
    DONE = "done"


class OnFinish(enum.Enum):
    """What the drone does once the last waypoint is reached (a mission's ``on_finish``; here
    rather than in core/supervisor.py so that reading a mission does not import the
    supervisor)."""

    LAND = "land"
    HOVER = "hover"


class EventKind(enum.Enum):
    PHASE = "phase"                          # entered ``Event.phase``
    WAYPOINT_REACHED = "waypoint_reached"    # detail: the waypoint's index
    TRACKING_LOST = "tracking_lost"
    TRACKING_REGAINED = "tracking_regained"
    TIMEOUT = "timeout"
    WARNING = "warning"
    VEHICLE_MODE = "vehicle_mode"            # detail: the link's new DroneMode
    LINK_LOST = "link_lost"                  # the vehicle stopped answering
    LINK_REGAINED = "link_regained"
    CONTROL_MODE = "control_mode"            # detail: "manual" or "autonomous"
    OPERATOR = "operator"                    # a pilot's request, and what was done with it
    GEOFENCE = "geofence"                    # the drone broke through a virtual wall


@dataclass(frozen=True, slots=True)
class Event:
    t_s: float
    kind: EventKind
    detail: str = ""
    phase: Phase | None = None    # for EventKind.PHASE

    @property
    def label(self) -> str:
        """The name the log and the summary give it: ``phase:<phase>`` or the kind."""
        return f"phase:{self.phase.value}" if self.phase is not None else self.kind.value
