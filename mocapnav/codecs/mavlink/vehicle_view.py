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
    EstimatorReport,
    GpsGlobalOrigin,
    Heartbeat,
    LandedStateReport,
    LocalPosition,
    StatusText,
    VehicleEventMessage,
    is_offboard_or_guided,
)
from mocapnav.codecs.mavlink.px4_events import is_refusal
from mocapnav.codecs.mavlink.session_events import SessionStats

CONNECTED_TIMEOUT_S = 3.0
"""Three heartbeat periods without one: the vehicle is gone (MAVLink's usual rule)."""

GROUND_ALT_M = 0.1
"""An armed vehicle higher than this above where its takeoff started is in the air, whatever
the (slower) landed state still says. Lower is *not* on the ground by itself: only the
vehicle's landed state (or its disarm) says that."""

LINK_SILENCE_S = 0.3
"""Once the vehicle streams EXTENDED_SYS_STATE (asked at 10 Hz: two in a row less than
STREAM_GAP_S apart), this long without any message from it is a lost link (before that, and
for a vehicle that does not stream it, three missed heartbeats: CONNECTED_TIMEOUT_S)."""

STREAM_GAP_S = 0.25

MAV_STATE_BOOT = 1
MAV_STATE_STANDBY = 3
"""HEARTBEAT system_status: BOOT while the autopilot initialises (ArduCopter
GCS_MAVLINK_Copter::vehicle_system_status: ``!ap.initialised``); ArduCopter's STANDBY is
``ap.land_complete`` (its land detector), armed or not."""

REFUSAL_PREFIXES = ("PreArm:", "Arm:", "Preflight Fail", "Preflight:", "Arming denied")
"""STATUSTEXT that explain a refused arm: ArduPilot's AP_Arming::check_failed prefixes
"PreArm: " (the periodic checks) or "Arm: " (an arming attempt); PX4's commander prints
"Preflight Fail: ..." (HealthAndArmingChecks) or "Arming denied: ..."."""

GENERIC_REFUSALS = ("Arming denied: Resolve system health failures first",)
"""PX4's denial that only says some check failed (Commander.cpp Commander::arm): it follows
the failed check's own report, so it does not replace that more telling reason."""

EVENT_PREFIX = "PX4: "
"""How a refusal from PX4's EVENT messages (decoded, :mod:`.px4_events`) is shown."""

MAX_ALTITUDE_M = 1000.0
"""A local altitude beyond this (either way) is a broken message, not a position indoors."""

MAV_AUTOPILOT_INVALID = 8
"""What ground stations and companions (like us) announce in their heartbeats."""


class HeartbeatNews(enum.Enum):
    """What a heartbeat meant to the view."""

    FOREIGN = "foreign"    # another companion, or another system than the target: ignored
    COMPONENT = "component"  # another component of the target's system (camera, gimbal, ...)
    FIRST = "first"        # the first vehicle heard: now the target
    AGAIN = "again"        # the target, once more


class VehicleView:
    """The vehicle as last reported: its ids (from the first heartbeat), heartbeat (mode,
    armed), landed state, local altitude (m, z up), battery (%), whether the EKF origin is
    known; counts ``heartbeats``, ``foreign``, ``components`` and ``implausible`` into
    ``stats``."""

    def __init__(self, stats: SessionStats) -> None:
        self._stats = stats
        self.target: tuple[int, int] | None = None
        self.heartbeat: Heartbeat | None = None
        self.heartbeat_t_s: float | None = None
        self.landed = LandedState.UNDEFINED
        self.battery_pct: float | None = None
        self.origin_known = False
        self.prearm_ok: bool | None = None         # SYS_STATUS PREARM_CHECK (None: unreported)
        self.refusal: str | None = None            # the latest pre-arm / arm refusal text
        self.estimator: EstimatorReport | None = None   # ESTIMATOR_STATUS / EKF_STATUS_REPORT
        self.heard_t_s: float | None = None        # the latest message of the target
        self._streaming = False                    # EXTENDED_SYS_STATE streams: silence is loss
        self._landed_t_s: float | None = None
        self._local_z_m: float | None = None
        self._pose_z_m: float | None = None
        self.pose_xy_yaw: tuple[float, float, float] | None = None   # the mocap's x, y (m), yaw
        self.hold_xy_m: tuple[float, float] | None = None   # where the climb started (world)
        self._z_ground_m = 0.0
        self._armed_by_ack: bool | None = None     # until the next heartbeat confirms it
        self._guided_by_ack: bool | None = None

    # -- updates ----------------------------------------------------------------------------
    def on_heartbeat(self, hb: Heartbeat, now_s: float) -> HeartbeatNews:
        if self.target is not None and hb.sys_id == self.target[0] \
                and hb.comp_id != self.target[1]:
            self._stats.components += 1    # the vehicle's camera, gimbal, companion, ...
            return HeartbeatNews.COMPONENT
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
        self.heartbeat_t_s = self.heard_t_s = now_s
        self._armed_by_ack = None
        self._guided_by_ack = None
        return news

    def is_target(self, sys_id: int) -> bool:
        return self.target is not None and sys_id == self.target[0]

    def is_target_component(self, comp_id: int) -> bool:
        """The target's own component (its other components' messages are not its say)."""
        return self.target is not None and comp_id == self.target[1]

    def on_telemetry(self, msg: object, now_s: float) -> None:
        """A message of the target system (other than HEARTBEAT and COMMAND_ACK)."""
        self.heard_t_s = now_s
        if isinstance(msg, StatusText):
            if msg.text.startswith(REFUSAL_PREFIXES):
                self._refused(msg.text)
        elif isinstance(msg, VehicleEventMessage):
            if is_refusal(msg.event_id, msg.log_levels, msg.arguments):
                self._refused(EVENT_PREFIX + msg.text)
        elif isinstance(msg, EstimatorReport):
            self.estimator = msg
        elif isinstance(msg, LocalPosition):
            z = msg.p_w_m[2]
            if math.isfinite(z) and abs(z) <= MAX_ALTITUDE_M:   # NaN would end a climb at once
                self._local_z_m = z
            else:
                self._stats.implausible += 1
        elif isinstance(msg, LandedStateReport):
            self.landed = msg.landed_state
            last, self._landed_t_s = self._landed_t_s, now_s
            self._streaming = last is not None and 0.0 < now_s - last <= STREAM_GAP_S
        elif isinstance(msg, GpsGlobalOrigin):
            self.origin_known = True
        elif isinstance(msg, BatteryStatus):
            self.prearm_ok = msg.prearm_ok
            if msg.remaining_pct is None:
                return
            pct = float(msg.remaining_pct)
            if math.isfinite(pct) and 0.0 <= pct <= 100.0:
                self.battery_pct = pct
            else:
                self._stats.implausible += 1

    def _refused(self, text: str) -> None:
        generic = text.removeprefix(EVENT_PREFIX) in GENERIC_REFUSALS
        if not generic or self.refusal is None:
            self.refusal = text

    def on_pose_height(self, z_m: float) -> None:
        """The mocap's height of the vehicle: the altitude until LOCAL_POSITION_NED says."""
        self._pose_z_m = z_m

    def on_pose(self, p_w_m: tuple[float, float, float], yaw_w_rad: float) -> None:
        """The mocap's pose of the vehicle (world ENU, m; yaw about z up, rad)."""
        self.on_pose_height(p_w_m[2])
        if all(math.isfinite(c) for c in (p_w_m[0], p_w_m[1], yaw_w_rad)):
            self.pose_xy_yaw = (p_w_m[0], p_w_m[1], yaw_w_rad)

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
        if t is None or reached(now_s, t + CONNECTED_TIMEOUT_S):
            return False
        heard = self.heard_t_s
        return not (self._streaming and heard is not None
                    and reached(now_s, heard + LINK_SILENCE_S))

    def silent_until_s(self) -> float | None:
        """When :meth:`connected` turns false without another message (None: it will not)."""
        if self.heartbeat_t_s is None:
            return None
        t = self.heartbeat_t_s + CONNECTED_TIMEOUT_S
        if self._streaming and self.heard_t_s is not None:
            t = min(t, self.heard_t_s + LINK_SILENCE_S)
        return t

    def armed(self) -> bool:
        if self._armed_by_ack is not None:
            return self._armed_by_ack
        return self.reported_armed()

    def reported_armed(self) -> bool:
        """Armed as the latest heartbeat says (an accepted command not believed yet)."""
        return self.heartbeat is not None and self.heartbeat.armed

    def booting(self) -> bool:
        """The heartbeat says the autopilot is still initialising (MAV_STATE_BOOT or before)."""
        return self.heartbeat is None or self.heartbeat.system_status <= MAV_STATE_BOOT

    def ready_to_arm(self) -> bool:
        """Booted, its pre-arm checks pass as far as it reports them (SYS_STATUS
        PREARM_CHECK) and its estimator has a position (:meth:`estimator_ok`); a vehicle
        that reports neither is tried."""
        return (not self.booting() and self.prearm_ok is not False
                and self.estimator_ok() is not False)

    def estimator_ok(self) -> bool | None:
        """Whether the latest ESTIMATOR_STATUS / EKF_STATUS_REPORT flags mean a position
        the vehicle flies by (:func:`~.event_messages.estimator_position_ok`, judged for the
        armed state the heartbeat reports); None before the first."""
        est = self.estimator
        return None if est is None else est.position_ok(self.reported_armed())

    def guided(self) -> bool:
        """In OFFBOARD (PX4) or GUIDED (ArduPilot): following our setpoints."""
        if self._guided_by_ack is not None:
            return self._guided_by_ack
        return self.heartbeat is not None and is_offboard_or_guided(self.heartbeat)

    def ardupilot(self) -> bool:
        return self.heartbeat is not None and self.heartbeat.flavour is AutopilotFlavour.ARDUPILOT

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
        """On the ground as the vehicle judges it: EXTENDED_SYS_STATE's landed state (PX4's
        land_detector, ArduCopter's land_complete); without one, disarmed, or ArduCopter's
        heartbeat STANDBY (its land_complete). A low altitude alone is never landed."""
        if self.armed() and self.altitude_m() >= GROUND_ALT_M:
            return False   # LOCAL_POSITION (30 Hz) is fresher than the landed state (a few Hz)
        if self.landed is not LandedState.UNDEFINED:
            return self.landed is LandedState.ON_GROUND
        if not self.armed():
            return True
        hb = self.heartbeat
        return (hb is not None and hb.flavour is AutopilotFlavour.ARDUPILOT
                and hb.system_status == MAV_STATE_STANDBY)

    def _altitude_raw_m(self) -> float | None:
        return self._local_z_m if self._local_z_m is not None else self._pose_z_m
