"""What the vehicle reported, and what the session may assume until it reports again.

:class:`VehicleView` is updated from the vehicle's messages (and from accepted commands, whose
effect the next heartbeat confirms) and answers questions about it; it sends nothing, reports
no events and decides nothing. Values that cannot be true (NaN, an absurd altitude, a battery
outside 0-100 %) are ignored and counted in ``stats.implausible``.
"""

from __future__ import annotations

import enum
import math

from mocapnav.codecs.mavlink.constants import (
    COPTER_MODE_LAND,
    AutopilotFlavour,
    LandedState,
)
from mocapnav.codecs.mavlink.deadlines import reached
from mocapnav.codecs.mavlink.events import (
    BatteryStatus,
    GpsGlobalOrigin,
    Heartbeat,
    LandedStateReport,
    LocalPosition,
    is_offboard_or_guided,
)
from mocapnav.codecs.mavlink.session_events import SessionStats

CONNECTED_TIMEOUT_S = 3.0
"""Three heartbeat periods without one: the vehicle is gone (MAVLink's usual rule)."""

GROUND_ALT_M = 0.1
"""An armed vehicle higher than this above where its takeoff started is in the air, whatever
the (slower) landed state still says; without EXTENDED_SYS_STATE, lower is on the ground."""

MAX_ALTITUDE_M = 1000.0
"""A local altitude beyond this (either way) is a broken message, not a position indoors."""

MAV_AUTOPILOT_INVALID = 8
"""What ground stations and companions (like us) announce in their heartbeats."""


class HeartbeatNews(enum.Enum):
    """What a heartbeat meant to the view."""

    FOREIGN = "foreign"    # another companion, or another system than the target: ignored
    FIRST = "first"        # the first vehicle heard: now the target
    AGAIN = "again"        # the target, once more


class VehicleView:
    """The vehicle as last reported: its ids (from the first heartbeat), heartbeat (mode,
    armed), landed state, local altitude (m, z up), battery (%), whether the EKF origin is
    known; counts ``heartbeats``, ``foreign`` and ``implausible`` into ``stats``."""

    def __init__(self, stats: SessionStats) -> None:
        self._stats = stats
        self.target: tuple[int, int] | None = None
        self.heartbeat: Heartbeat | None = None
        self.heartbeat_t_s: float | None = None
        self.landed = LandedState.UNDEFINED
        self.battery_pct: float | None = None
        self.origin_known = False
        self._local_z_m: float | None = None
        self._pose_z_m: float | None = None
        self._z_ground_m = 0.0
        self._armed_by_ack: bool | None = None     # until the next heartbeat confirms it
        self._guided_by_ack: bool | None = None

    # -- updates ----------------------------------------------------------------------------
    def on_heartbeat(self, hb: Heartbeat, now_s: float) -> HeartbeatNews:
        if hb.autopilot_id == MAV_AUTOPILOT_INVALID:
            self._stats.foreign += 1
            return HeartbeatNews.FOREIGN
        news = HeartbeatNews.AGAIN
        if self.target is None:
            self.target = (hb.sys_id, hb.comp_id)
            news = HeartbeatNews.FIRST
        elif hb.sys_id != self.target[0]:
            self._stats.foreign += 1
            return HeartbeatNews.FOREIGN
        self._stats.heartbeats += 1
        self.heartbeat = hb
        self.heartbeat_t_s = now_s
        self._armed_by_ack = None
        self._guided_by_ack = None
        return news

    def is_target(self, sys_id: int) -> bool:
        return self.target is not None and sys_id == self.target[0]

    def on_telemetry(self, msg: object) -> None:
        """A message of the target system (other than HEARTBEAT and COMMAND_ACK)."""
        if isinstance(msg, LocalPosition):
            z = msg.p_w_m[2]
            if math.isfinite(z) and abs(z) <= MAX_ALTITUDE_M:   # NaN would end a climb at once
                self._local_z_m = z
            else:
                self._stats.implausible += 1
        elif isinstance(msg, LandedStateReport):
            self.landed = msg.landed_state
        elif isinstance(msg, GpsGlobalOrigin):
            self.origin_known = True
        elif isinstance(msg, BatteryStatus) and msg.remaining_pct is not None:
            pct = float(msg.remaining_pct)
            if math.isfinite(pct) and 0.0 <= pct <= 100.0:
                self.battery_pct = pct
            else:
                self._stats.implausible += 1

    def on_pose_height(self, z_m: float) -> None:
        """The mocap's height of the vehicle: the altitude until LOCAL_POSITION_NED says."""
        self._pose_z_m = z_m

    def assume_armed(self, armed: bool) -> None:
        """An accepted (dis)arm: believed until the next heartbeat says."""
        self._armed_by_ack = armed

    def assume_guided(self) -> None:
        """An accepted switch to OFFBOARD / GUIDED: believed until the next heartbeat says."""
        self._guided_by_ack = True

    def set_ground_here(self) -> None:
        """The current altitude is the ground (heights count from here)."""
        self._z_ground_m = self._altitude_raw_m() or 0.0

    # -- questions --------------------------------------------------------------------------
    def connected(self, now_s: float) -> bool:
        t = self.heartbeat_t_s
        return t is not None and not reached(now_s, t + CONNECTED_TIMEOUT_S)

    def armed(self) -> bool:
        if self._armed_by_ack is not None:
            return self._armed_by_ack
        return self.heartbeat is not None and self.heartbeat.armed

    def guided(self) -> bool:
        """In OFFBOARD (PX4) or GUIDED (ArduPilot): following our setpoints."""
        if self._guided_by_ack is not None:
            return self._guided_by_ack
        return self.heartbeat is not None and is_offboard_or_guided(self.heartbeat)

    def landing_mode(self) -> bool:
        """In AUTO.LAND (PX4) or LAND (ArduCopter)."""
        hb = self.heartbeat
        if hb is None or not hb.custom_mode_enabled:
            return False
        if hb.flavour is AutopilotFlavour.PX4:
            return (hb.px4_main_mode, hb.px4_sub_mode) == (4, 6)   # AUTO.LAND
        return hb.flavour is AutopilotFlavour.ARDUPILOT and hb.custom_mode == COPTER_MODE_LAND

    def altitude_m(self) -> float:
        """Height above where the takeoff started, m (0 while nothing reports one)."""
        z = self._altitude_raw_m()
        return 0.0 if z is None else z - self._z_ground_m

    def on_ground(self) -> bool:
        if self.armed() and self.altitude_m() >= GROUND_ALT_M:
            return False   # LOCAL_POSITION (30 Hz) is fresher than the landed state (a few Hz)
        if self.landed is LandedState.ON_GROUND:
            return True
        if self.landed is not LandedState.UNDEFINED:
            return False
        return not self.armed() or self.altitude_m() < GROUND_ALT_M

    def _altitude_raw_m(self) -> float | None:
        return self._local_z_m if self._local_z_m is not None else self._pose_z_m
