"""The dashboard's view of the failsafes and the pilot's inputs, refreshed by the control
step into the flight's :class:`Snapshot` only when someone looks (docs/safety.md, "The
dashboard")."""

from __future__ import annotations

import math
from collections import Counter, deque
from typing import Any

from mocapnav.core.supervisor import ExitReason, Phase, Supervisor
from mocapnav.core.types import Estimate
from mocapnav.interfaces import VehicleStatus
from mocapnav.runtime.heard import HeardBodies

def pilot_view(snap: Any, now: float, status: VehicleStatus, link_up: bool, sup: Supervisor,
               times: deque[float], link_seen_s: float | None, operator_device: str | None,
               rejected: Counter[str], heard: HeardBodies, keys: tuple[str, ...]) -> None:
    """The dashboard's view of the failsafes and the pilot's inputs into ``snap`` (the flight's
    Snapshot): ``times``, the drone's pose capture times (the old ones trimmed here);
    ``link_seen_s``, when the vehicle was last heard."""
    while times and times[0] < now - 1.0:
        times.popleft()
    snap.mocap_rate_hz = float(len(times))
    snap.frame_age_s = now - times[-1] if times else None
    snap.link_age_s = None if link_seen_s is None else now - link_seen_s
    est = snap.estimate
    snap.sigma_p_m = (None if est is None
                      else math.sqrt(max(est.var_p_m2[0], est.var_p_m2[1])))
    snap.control_mode = "manual" if sup.manual else "autonomous"
    snap.input_device = operator_device
    snap.fence_m = (None if sup.geofence is None or est is None     # the walls, not the floor
                    else -sup.geofence.outside_m(est.p_w_m[:2]))
    snap.rejected = sum(rejected.values())
    snap.stage = failsafe_stage(sup, est, link_up, heard, status.refusal)
    snap.keys = keys


def failsafe_stage(sup: Supervisor, est: Estimate | None, link_up: bool,
                   heard: HeardBodies, refusal: str | None = None) -> str:
    """The failsafe ladder's stage, for the dashboard (docs/safety.md, "The dashboard");
    ``refusal``: the vehicle's latest reason for refusing to arm, shown while it waits."""
    if sup.reason is ExitReason.NO_POSE and sup.problem is not None:
        return sup.problem
    if sup.phase is Phase.WAIT_POSE and est is None:
        return heard.so_far()
    if sup.phase is Phase.WAIT_POSE and sup.takeoff_on_request:
        return "on the ground: the pilot takes off (button 6 held + 9)"
    if refusal and sup.phase in (Phase.WAIT_POSE, Phase.TAKEOFF) and link_up:
        return f"waiting for the vehicle to arm: it says {refusal!r}"
    if not link_up:
        if sup.phase is Phase.LANDING:
            return "link lost: landing queued, sent when the vehicle answers"
        return "link lost: the vehicle's failsafe holds it"
    if sup.reason is ExitReason.VEHICLE_FAILSAFE and sup.problem is not None:
        return sup.problem
    if sup.reason is not None and sup.phase is Phase.LANDING:
        return f"landing: {sup.reason.value}"
    if est is None or sup.tracking_lost:
        return "mocap lost: hovering onboard"
    if est.coasting:
        return "coasting on the filter"
    if sup.manual and not sup.operator_connected:
        return "pilot's device lost: hovering"
    return "ok"
