"""The flight's latency compensation (core/latency.py) at its link: when a command leaves and
what the controller should act on.

A link that can say when a command put now leaves (``next_send_s``: the AR.Drone link's next
30 Hz cycle; the in-memory simulator link's "now") is a tilt-commanded vehicle the compensator
models; any other link (MAVLink: velocity setpoints, the vehicle's own loops) gets none.
"""

from __future__ import annotations

from mocapnav.config import Config
from mocapnav.core.latency import LatencyCompensator
from mocapnav.core.types import Estimate, LinkCommand
from mocapnav.interfaces import DroneLink


class CommandLead:
    """:meth:`before` each control step (the estimate predicted to when its command acts, or
    None without compensation), :meth:`after` it with the command the step put out."""

    def __init__(self, cfg: Config, link: DroneLink) -> None:
        self.link = link
        self.compensator = (LatencyCompensator(cfg.latency, cfg.velocity_loop)
                            if cfg.latency.enabled and hasattr(link, "next_send_s") else None)
        self._send_s = 0.0

    def before(self, est: Estimate | None, now_s: float) -> Estimate | None:
        comp = self.compensator
        if comp is None:
            return None
        self._send_s = self.link.next_send_s(now_s)  # type: ignore[attr-defined]
        return comp.predict(est, comp.act_time_s(self._send_s))

    def after(self, command: LinkCommand) -> None:
        if self.compensator is not None:
            self.compensator.sent(command, self._send_s)
