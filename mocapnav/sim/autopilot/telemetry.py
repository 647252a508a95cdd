"""What the simulated autopilot reports: its streams and requestable messages, encoded from the
vehicle model's state, and the global frame (origin, home) they are given in.

HEARTBEAT (quadrotor; PX4 custom mode main << 16 | sub << 24, or the ArduCopter mode number),
LOCAL_POSITION_NED and GLOBAL_POSITION_INT (only while the estimator has a position, the global
one only with a global origin), ATTITUDE, ATTITUDE_QUATERNION, SYS_STATUS (sensor
present/enabled/health bits, MAV_SYS_STATUS_PREARM_CHECK healthy when arming would pass,
battery), BATTERY_STATUS, EXTENDED_SYS_STATE, HOME_POSITION (once home is known),
GPS_GLOBAL_ORIGIN and AUTOPILOT_VERSION (on request); the estimator's report, only when asked
for: ESTIMATOR_STATUS (PX4) or EKF_STATUS_REPORT (ArduCopter, also in SRn_EXTRA3), with the
flags the firmware's estimator sets (:meth:`Telemetry.estimator_flags`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import LandedState, VehicleEndpoint, px4_custom_mode
from mocapnav.codecs.mavlink.event_wire import encode_ekf_status_report, encode_estimator_status
from mocapnav.sim.autopilot.vision_fusion import VisionFusion
from mocapnav.sim.model import ardupilot as apm
from mocapnav.sim.model.commanding import Law
from mocapnav.sim.model.multicopter import MulticopterDynamics

_M = mavcommon
MSG_HEARTBEAT = _M.MAVLINK_MSG_ID_HEARTBEAT
MSG_SYS_STATUS = _M.MAVLINK_MSG_ID_SYS_STATUS
MSG_ATTITUDE = _M.MAVLINK_MSG_ID_ATTITUDE
MSG_ATTITUDE_QUATERNION = _M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
MSG_LOCAL_POSITION_NED = _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_GLOBAL_POSITION_INT = _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
MSG_EXTENDED_SYS_STATE = _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MSG_BATTERY_STATUS = _M.MAVLINK_MSG_ID_BATTERY_STATUS
MSG_HOME_POSITION = _M.MAVLINK_MSG_ID_HOME_POSITION
MSG_GPS_GLOBAL_ORIGIN = _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
MSG_AUTOPILOT_VERSION = _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MSG_ESTIMATOR_STATUS = _M.MAVLINK_MSG_ID_ESTIMATOR_STATUS          # 230, PX4
MSG_EKF_STATUS_REPORT = 193                                        # ardupilotmega.xml

TELEMETRY_HZ = 30.0
"""LOCAL_POSITION_NED and ATTITUDE rate (PX4's onboard-link default is 30-50 Hz)."""

HEARTBEAT_HZ = 1.0
"""The MAVLink heartbeat protocol: 1 Hz."""

STATUS_HZ = 5.0
"""SYS_STATUS, EXTENDED_SYS_STATE and GLOBAL_POSITION_INT: slow state, a few Hz is enough."""

DEFAULT_RATES_HZ: dict[int, float] = {
    # PX4's onboard/offboard-API link (mavlink_main.cpp Mavlink::configure_streams_to_default,
    # MAVLINK_MODE_ONBOARD) streams these unprompted; the real rates are higher (ATTITUDE 100,
    # GLOBAL_POSITION_INT 50, EXTENDED_SYS_STATE 5, BATTERY_STATUS 0.5, HOME_POSITION 0.5 Hz)
    MSG_HEARTBEAT: HEARTBEAT_HZ,
    MSG_LOCAL_POSITION_NED: TELEMETRY_HZ,
    MSG_ATTITUDE: TELEMETRY_HZ,
    MSG_ATTITUDE_QUATERNION: 10.0,
    MSG_SYS_STATUS: STATUS_HZ,
    MSG_EXTENDED_SYS_STATE: STATUS_HZ,
    MSG_GLOBAL_POSITION_INT: STATUS_HZ,
    MSG_BATTERY_STATUS: 1.0,
    MSG_HOME_POSITION: 0.5,
}
"""PX4's streams and their default rates (Hz); SET_MESSAGE_INTERVAL may add others it can
encode."""

ARDUPILOT_DEFAULT_RATES_HZ: dict[int, float] = {MSG_HEARTBEAT: HEARTBEAT_HZ}
"""ArduCopter streams nothing but HEARTBEAT (and STATUSTEXT) until asked: every SRn_* stream
rate defaults to 0 (GCS_Common.cpp GCS_MAVLINK::var_info, ``streamRates[...]`` default 0)."""

DATA_STREAMS: dict[int, tuple[int, ...]] = {
    _M.MAV_DATA_STREAM_EXTENDED_STATUS: (MSG_SYS_STATUS,),
    _M.MAV_DATA_STREAM_POSITION: (MSG_GLOBAL_POSITION_INT, MSG_LOCAL_POSITION_NED),
    _M.MAV_DATA_STREAM_EXTRA1: (MSG_ATTITUDE,),
    _M.MAV_DATA_STREAM_EXTRA3: (MSG_BATTERY_STATUS, MSG_EKF_STATUS_REPORT),
}
"""REQUEST_DATA_STREAM as ArduCopter groups its messages (ArduCopter/GCS_Mavlink.cpp
STREAM_EXTENDED_STATUS_msgs, STREAM_POSITION_msgs, STREAM_EXTRA1_msgs, STREAM_EXTRA3_msgs),
only those the simulator encodes; MAV_DATA_STREAM_ALL is all of them. EXTENDED_SYS_STATE and
HOME_POSITION are in no group: only SET_MESSAGE_INTERVAL (or REQUEST_MESSAGE) brings them."""

REQUESTABLE = frozenset({*DEFAULT_RATES_HZ, MSG_GPS_GLOBAL_ORIGIN, MSG_AUTOPILOT_VERSION})
"""What both flavours send on request (or SET_MESSAGE_INTERVAL)."""
PX4_REQUESTABLE = REQUESTABLE | {MSG_ESTIMATOR_STATUS}
ARDUPILOT_REQUESTABLE = REQUESTABLE | {MSG_EKF_STATUS_REPORT}

# ESTIMATOR_STATUS_FLAGS / EKF_STATUS_FLAGS (the same bits)
EST_ATTITUDE, EST_VEL_HORIZ, EST_VEL_VERT = 0x01, 0x02, 0x04
EST_POS_HORIZ_REL, EST_POS_HORIZ_ABS, EST_POS_VERT_ABS = 0x08, 0x10, 0x20
EST_CONST_POS_MODE, EST_PRED_POS_HORIZ_REL, EST_PRED_POS_HORIZ_ABS = 0x80, 0x100, 0x200
EKF_UNINITIALIZED = 0x400      # ArduPilot only

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594
HOME_ALT_AMSL_M = 488.0
"""PX4 SITL's default home (Zurich); the PX4 flavour's default global origin."""
PX4_SITL_ORIGIN = (HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_AMSL_M)

EARTH_RADIUS_M = 6378137.0
"""Flat-earth conversion around the origin is exact enough for a room."""

PX4_FLIGHT_SW_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255
"""AUTOPILOT_VERSION flight_sw_version: PX4 v1.14.0, release (type byte 255)."""
ARDUCOPTER_FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255
"""ArduCopter 4.5.7, release."""

SIM_UID = 0x4D4F4341504E4156
"""AUTOPILOT_VERSION uid: "MOCAPNAV" in ASCII, so a ground station can tell the simulator."""

BATTERY_EMPTY_V, BATTERY_FULL_V = 10.5, 12.6
"""A 3S pack: the voltage follows the remaining charge linearly between these."""
HOVER_CURRENT_A = 12.0
"""What a ~1.5 kg quadrotor draws in flight; 0.5 A disarmed."""

_CAPS_COMMON = (_M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | _M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | _M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
PX4_CAPABILITIES = _CAPS_COMMON | _M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
ARDUPILOT_CAPABILITIES = _CAPS_COMMON | _M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST

_SENSORS_PRESENT = (_M.MAV_SYS_STATUS_SENSOR_3D_GYRO | _M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                    | _M.MAV_SYS_STATUS_SENSOR_3D_MAG | _M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                    | _M.MAV_SYS_STATUS_SENSOR_VISION_POSITION | _M.MAV_SYS_STATUS_AHRS
                    | _M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | _M.MAV_SYS_STATUS_SENSOR_BATTERY
                    | _M.MAV_SYS_STATUS_PREARM_CHECK)
_ALWAYS_HEALTHY = _SENSORS_PRESENT & ~(_M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
                                      | _M.MAV_SYS_STATUS_PREARM_CHECK)

_Vec3 = tuple[float, float, float]


class Telemetry:
    """Encodes ``vehicle``'s state with ``tx``; keeps the global origin (PX4: ``origin``,
    None until SET_GPS_GLOBAL_ORIGIN; ArduCopter: the EKF's, the commander's) and home."""

    def __init__(self, tx: VehicleEndpoint, vehicle: MulticopterDynamics, *, ardupilot: bool,
                 origin: _Vec3 | None) -> None:
        self.tx = tx
        self.vehicle = vehicle
        self.apm = ardupilot
        self._px4_origin = None if ardupilot else origin
        self.home: _Vec3 | None = None        # world ENU m
        self.fusion: VisionFusion | None = None
        """The estimator's errors (sim.autopilot.vision_fusion): LOCAL_POSITION_NED reports the
        truth plus them, the vehicle's own estimate (None: the truth)."""

    # -- the global frame -----------------------------------------------------------------
    @property
    def origin(self) -> _Vec3 | None:
        v = self.vehicle
        return v.origin if isinstance(v, apm.ArduCopterVehicle) else self._px4_origin

    def set_home(self) -> None:
        v = self.vehicle
        self.home = (v.x_w_m, v.y_w_m, max(0.0, v.z_w_m))

    def set_origin(self, t_s: float, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """SET_GPS_GLOBAL_ORIGIN: ArduCopter takes the first; PX4 any while disarmed. Home
        moves to where the vehicle is."""
        v = self.vehicle
        if isinstance(v, apm.ArduCopterVehicle):
            if v.set_origin(t_s, lat_deg, lon_deg, alt_m):
                self.set_home()
        elif not v.armed and all(math.isfinite(c) for c in (lat_deg, lon_deg, alt_m)):
            self._px4_origin = (lat_deg, lon_deg, alt_m)
            v.commander.global_origin = True     # type: ignore[attr-defined]
            self.set_home()

    def _latlon(self, x_w_m: float, y_w_m: float) -> tuple[float, float]:
        assert self.origin is not None
        lat0, lon0, _ = self.origin
        lat = lat0 + math.degrees(y_w_m / EARTH_RADIUS_M)
        lon = lon0 + math.degrees(x_w_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
        return lat, lon

    # -- messages -------------------------------------------------------------------------
    def available(self, msg_id: int, t_s: float) -> bool:
        v = self.vehicle
        if msg_id == MSG_LOCAL_POSITION_NED:
            return v.position_valid(t_s)
        if msg_id == MSG_GLOBAL_POSITION_INT:
            return v.position_valid(t_s) and self.origin is not None
        if msg_id == MSG_HOME_POSITION:
            return self.home is not None and self.origin is not None
        if msg_id == MSG_GPS_GLOBAL_ORIGIN:
            return self.origin is not None
        if msg_id == MSG_ESTIMATOR_STATUS:
            return not self.apm
        if msg_id == MSG_EKF_STATUS_REPORT:
            return self.apm
        return True

    def estimator_flags(self, t_s: float) -> int:
        """The estimator's status flags now.

        PX4 (ekf2 ``Ekf::get_ekf_soln_status``): attitude = tilt and yaw aligned, which with
        vision yaw (no magnetometer) is once the heading has settled; horizontal and vertical
        velocity, relative and absolute horizontal position and vertical position while
        external vision is fused (``ev_pos``, ``ev_hgt``); const_pos_mode without it.
        ArduCopter (EKF3 ``NavEKF3_core::getFilterStatus``): uninitialised while the IMUs
        settle, then attitude; with external navigation fused the velocities and the
        relative position (and the predicted one), with an EKF origin also the absolute
        position; const_pos_mode without an aiding source."""
        c = self.vehicle.commander
        fused = c.vision_fresh(t_s)  # type: ignore[attr-defined]
        if self.apm:
            if t_s < c.settle_s:  # type: ignore[attr-defined]
                return EKF_UNINITIALIZED
            flags = EST_ATTITUDE
            if not fused:
                return flags | EST_CONST_POS_MODE
            flags |= (EST_VEL_HORIZ | EST_VEL_VERT | EST_POS_HORIZ_REL | EST_POS_VERT_ABS
                      | EST_PRED_POS_HORIZ_REL)
            if self.origin is not None:
                flags |= EST_POS_HORIZ_ABS | EST_PRED_POS_HORIZ_ABS
            return flags
        flags = EST_ATTITUDE if c.heading_settled(t_s) else 0  # type: ignore[attr-defined]
        if not fused:
            return flags | EST_CONST_POS_MODE
        return flags | (EST_VEL_HORIZ | EST_VEL_VERT | EST_POS_HORIZ_REL | EST_POS_HORIZ_ABS
                        | EST_POS_VERT_ABS | EST_PRED_POS_HORIZ_REL | EST_PRED_POS_HORIZ_ABS)

    def encode(self, msg_id: int, t_s: float) -> bytes:
        """``msg_id`` at simulator time ``t_s`` (raises MavlinkCodecError for a state the
        wire cannot carry)."""
        v = self.vehicle
        tx = self.tx
        t = t_s
        encoders: dict[int, Callable[[], bytes]] = {
            MSG_HEARTBEAT: lambda: self._heartbeat(t),
            MSG_LOCAL_POSITION_NED: lambda: tx.encode_local_position_ned(t, *self.local()),
            # FLU roll is + right side down; the model's roll_left is + left side down
            MSG_ATTITUDE: lambda: tx.encode_attitude(
                t, -v.roll_left_rad, v.pitch_fwd_rad, v.yaw_w_rad, (0.0, 0.0, v.yaw_rate_radps)),
            MSG_ATTITUDE_QUATERNION: lambda: tx.encode_attitude_quaternion(
                t, -v.roll_left_rad, v.pitch_fwd_rad, v.yaw_w_rad, (0.0, 0.0, v.yaw_rate_radps)),
            MSG_SYS_STATUS: lambda: self._sys_status(t),
            MSG_BATTERY_STATUS: lambda: tx.encode_battery_status(
                round(v.battery_pct), self._volts(), self._amps()),
            MSG_EXTENDED_SYS_STATE: lambda: tx.encode_extended_sys_state(
                LandedState(int(v.landed_state))),
            MSG_GLOBAL_POSITION_INT: lambda: self._global_position(t),
            MSG_HOME_POSITION: lambda: self._home_position(t),
            MSG_GPS_GLOBAL_ORIGIN: lambda: tx.encode_gps_global_origin(
                *self.origin, t),  # type: ignore[misc]
            MSG_ESTIMATOR_STATUS: lambda: encode_estimator_status(
                tx, t, self.estimator_flags(t)),
            MSG_EKF_STATUS_REPORT: lambda: encode_ekf_status_report(
                tx, self.estimator_flags(t)),
            MSG_AUTOPILOT_VERSION: lambda: tx.encode_autopilot_version(
                ARDUCOPTER_FLIGHT_SW_VERSION if self.apm else PX4_FLIGHT_SW_VERSION, SIM_UID,
                ARDUPILOT_CAPABILITIES if self.apm else PX4_CAPABILITIES),
        }
        return encoders[msg_id]()

    def local(self) -> tuple[_Vec3, _Vec3]:
        """The estimator's local position (m) and velocity (m/s), world ENU: the vehicle's
        true state plus the vision fusion's errors (a forged vision sample its innovation gate
        refused does not move it)."""
        v = self.vehicle
        p, vel = (v.x_w_m, v.y_w_m, v.z_w_m), (v.vx_w_mps, v.vy_w_mps, v.vz_w_mps)
        f = self.fusion
        if f is None:
            return p, vel
        ep, ev = f.error_p_w_m, f.error_v_w_mps
        return ((p[0] + ep[0], p[1] + ep[1], p[2] + ep[2]),
                (vel[0] + ev[0], vel[1] + ev[1], vel[2] + ev[2]))

    def _heartbeat(self, t_s: float) -> bytes:
        v = self.vehicle
        status = (mavcommon.MAV_STATE_EMERGENCY if v.law is Law.FALL
                  else v.commander.system_status(t_s, v))  # type: ignore[attr-defined]
        if isinstance(v, apm.ArduCopterVehicle):
            # GCS_Common.cpp GCS_MAVLINK::send_heartbeat / ArduCopter GCS_Mavlink.cpp
            # base_mode: CUSTOM_MODE | STABILIZE | MANUAL_INPUT (0x51), + GUIDED in GUIDED
            # (0x59), + SAFETY_ARMED armed (0xd9)
            extra = (mavcommon.MAV_MODE_FLAG_STABILIZE_ENABLED
                     | mavcommon.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
            if v.copter_mode == apm.GUIDED:
                extra |= mavcommon.MAV_MODE_FLAG_GUIDED_ENABLED
            return self.tx.encode_heartbeat(v.copter_mode, v.armed, status,
                                            extra_base_mode=extra)
        main, sub = v.nav.value  # type: ignore[attr-defined]
        return self.tx.encode_heartbeat(px4_custom_mode(main, sub), v.armed, status)

    def _volts(self) -> float:
        pct = self.vehicle.battery_pct
        return BATTERY_EMPTY_V + (BATTERY_FULL_V - BATTERY_EMPTY_V) * pct / 100.0

    def _amps(self) -> float:
        return HOVER_CURRENT_A if self.vehicle.airborne else 0.5

    def _sys_status(self, t_s: float) -> bytes:
        v = self.vehicle
        health = _ALWAYS_HEALTHY
        if v.position_valid(t_s):
            health |= _M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        # both firmwares set PREARM_CHECK healthy when arming would pass (PX4
        # HealthAndArmingChecks::report; ArduPilot GCS_MAVLINK::send_sys_status via
        # AP_Arming::get_last_prearm_checks_result)
        if v.commander.prearm_problem(t_s, v) is None:  # type: ignore[attr-defined]
            health |= _M.MAV_SYS_STATUS_PREARM_CHECK
        return self.tx.encode_sys_status(round(v.battery_pct), self._volts(),
                                         present=_SENSORS_PRESENT, enabled=_SENSORS_PRESENT,
                                         health=health, current_a=self._amps())

    def _global_position(self, t_s: float) -> bytes:
        v = self.vehicle
        assert self.origin is not None
        lat, lon = self._latlon(v.x_w_m, v.y_w_m)
        return self.tx.encode_global_position_int(
            t_s, lat, lon, self.origin[2] + v.z_w_m,
            v.z_w_m - (self.home[2] if self.home else 0.0),
            (v.vx_w_mps, v.vy_w_mps, v.vz_w_mps), v.yaw_w_rad)

    def _home_position(self, t_s: float) -> bytes:
        assert self.home is not None and self.origin is not None
        hx, hy, hz = self.home
        lat, lon = self._latlon(hx, hy)
        return self.tx.encode_home_position(t_s, lat, lon, self.origin[2] + hz, self.home)
