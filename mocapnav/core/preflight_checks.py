"""The preflight's gate and its two checks in the air as the supervisor runs them through a
flight (pure): the gate on the ground with the readings it judges (the link, the battery, the
vehicle's readiness, each step's latest), the climb during the take-off, the heading in flight.
Without :class:`~mocapnav.core.preflight.PreflightParams` (or with ``enabled`` off) each
passes: the take-off waits for the first pose only.
"""

from __future__ import annotations

from mocapnav.core.geofence import Geofence
from mocapnav.core.preflight import ClimbCheck, HeadingCheck, Preflight, PreflightParams
from mocapnav.core.response import Response
from mocapnav.core.types import Estimate, LinkCommand


class PreflightChecks:
    """The checks of ``params`` (None, or not ``enabled``: none) for one flight."""

    def __init__(self, params: PreflightParams | None, first_pose_s: float) -> None:
        on = params is not None and params.enabled
        self.params = params
        self.first_pose_s = first_pose_s    # the wait for the first pose (Timeouts)
        self.gate = Preflight(params) if on else None  # type: ignore[arg-type]
        self.climb = ClimbCheck(params) if on else None  # type: ignore[arg-type]
        self.heading = HeadingCheck(params) if on else None  # type: ignore[arg-type]
        self.link_up = True
        self.battery_pct: float | None = None
        self.vehicle: tuple[bool, str | None] = (True, None)  # ready to arm, the latest refusal

    def heard(self, link_up: bool, battery_pct: float | None,
              vehicle: tuple[bool, str | None]) -> None:
        """The latest readings (a supervisor's step), for the gate."""
        self.link_up, self.battery_pct, self.vehicle = link_up, battery_pct, vehicle

    def ground(self, t_s: float, waited_s: float, est: Estimate | None,
               fence: Geofence | None) -> tuple[bool, str | None]:
        """On the ground at ``t_s``, ``waited_s`` into the wait, with ``est`` the latest
        estimate (None: no pose yet, not judged): (ready to take off, the problem to end with:
        a check failed, or still not ready past ``first_pose_s`` and the gate's window; None
        else)."""
        gate, p = self.gate, self.params
        if est is None or gate is None or p is None:
            return True, None
        if not est.coasting:
            gate.add(est.t_s if est.t_pose_s is None else est.t_pose_s, est.p_w_m)
        crossing = None if fence is None else fence.crossing(est.p_w_m[:2])
        armable, refusal = self.vehicle
        ready, problems = gate.verdict(t_s, self.link_up, self.battery_pct, crossing, armable)
        if problems:
            return False, "preflight: " + "; ".join(problems)
        if not ready and waited_s > self.first_pose_s + p.window_s:
            return False, "preflight: " + gate.waited_for(self.link_up, armable, refusal)
        return ready, None

    def climb_problem(self, est: Estimate) -> str | None:
        """During the take-off: the climb seen off +z (a wrong up axis), else None."""
        if est.coasting or self.climb is None:
            return None
        return self.climb.problem(est.p_w_m)

    def heading_problem(self, est: Estimate, lc: LinkCommand, *, steered: bool,
                        rearm: bool, response: Response | None = None) -> str | None:
        """In flight: the drone moving off the way ``lc``, the command sent, commands
        (HeadingCheck), else None. With the vehicle's ``response`` (core/response.py) the
        check judges what the command makes the vehicle do, momentum and all; without, the
        command's velocity from rest across it, while steady and not ``steered``."""
        if self.heading is None:
            return None
        if response is not None:
            if self.heading.done and not rearm:
                # judged, and nothing reads the window again before a re-arm clears it: the
                # command's setpoint (a tilt mapping, two tangents) is not worked out for it
                return None
            return self.heading.response_problem(est.t_s, est.p_w_m, est.v_w_mps,
                                                 est.yaw_w_rad, response.setpoint_b(lc),
                                                 response, rearm=rearm)
        return self.heading.problem(est.p_w_m, est.yaw_w_rad, lc.twist_b.v_b_mps, est.v_w_mps,
                                    steered=steered, rearm=rearm)

    def rearm_heading(self) -> None:
        """Judge the first move after a mode change afresh."""
        if self.heading is not None:
            self.heading.rearm()
