"""The two sides mocapnav speaks: :class:`CompanionEndpoint` (ground station or companion
computer) and :class:`VehicleEndpoint` (the simulator as a PX4 quadrotor).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink.constants import (
    _MODE_FLAG_ARMED,
    _MODE_FLAG_CUSTOM,
    _UINT16_MAX,
    FORCE_ARM_MAGIC,
    TYPE_MASK_VELOCITY_YAW_RATE,
    CompanionKind,
    LandedState,
    MavCmd,
    MavFrame,
    MavlinkCodecError,
    Vec3,
)
from mocapnav.codecs.mavlink.wire import (
    MavlinkEndpoint,
    _check_id,
    _covariance,
    _floats,
    _int_in,
    _unit_quat_xyzw,
    _vec3,
)
from mocapnav.codecs.mavlink.events import param_to_wire
from mocapnav.codecs.mavlink.frames import (
    enu_to_ned,
    euler_enu_to_ned,
    euler_from_quat_wxyz,
    flu_to_frd,
    quat_enu_to_ned,
    quat_wxyz_from_euler,
    yaw_enu_to_ned,
)


class CompanionEndpoint(MavlinkEndpoint):
    """Our side (ground station or companion computer) of a link to a PX4/ArduPilot vehicle.

    ``target_system``/``target_component`` address commands and setpoints; set them from the
    vehicle's heartbeat once seen. Onboard use: ``kind=ONBOARD_CONTROLLER, component_id=191``.
    """

    def __init__(
        self,
        system_id: int = 255,
        component_id: int = 190,
        *,
        kind: CompanionKind = CompanionKind.GCS,
        target_system: int = 1,
        target_component: int = 1,
    ) -> None:
        super().__init__(system_id, component_id)
        self.kind = CompanionKind(kind)
        self.target_system = _check_id("target_system", target_system, 0)
        self.target_component = _check_id("target_component", target_component, 0)

    def encode_heartbeat(self) -> bytes:
        """HEARTBEAT: type GCS (6) or onboard controller (18), autopilot invalid (8)."""
        return self._emit(
            self._tx.heartbeat_encode(
                int(self.kind), mavcommon.MAV_AUTOPILOT_INVALID, 0, 0, mavcommon.MAV_STATE_ACTIVE
            )
        )

    def encode_att_pos_mocap(
        self,
        t_s: float,
        p_w_m: Sequence[float],
        q_wb_xyzw: Sequence[float],
        covariance: Sequence[float] | None = None,
    ) -> bytes:
        """ATT_POS_MOCAP of a world-ENU/body-FLU pose; ``t_s`` becomes time_usec.

        ``covariance`` is the 21-element upper triangle in NED/FRD; None sends NaN first
        (unknown).
        """
        q_ned = quat_enu_to_ned(_unit_quat_xyzw(q_wb_xyzw, "q_wb_xyzw"))
        x, y, z = enu_to_ned(_vec3(p_w_m, "p_w_m"))
        return self._emit(
            self._tx.att_pos_mocap_encode(
                _int_in(t_s, "t_s", 0, 2**64 - 1, 1e6),
                list(q_ned),
                x,
                y,
                z,
                _covariance(covariance),
            )
        )

    def encode_vision_position_estimate(
        self,
        t_s: float,
        p_w_m: Sequence[float],
        q_wb_xyzw: Sequence[float],
        covariance: Sequence[float] | None = None,
        reset_counter: int = 0,
    ) -> bytes:
        """VISION_POSITION_ESTIMATE of a world-ENU/body-FLU pose (NED/FRD Euler on the wire)."""
        q_ned = quat_enu_to_ned(_unit_quat_xyzw(q_wb_xyzw, "q_wb_xyzw"))
        roll, pitch, yaw = euler_from_quat_wxyz(q_ned)
        x, y, z = enu_to_ned(_vec3(p_w_m, "p_w_m"))
        return self._emit(
            self._tx.vision_position_estimate_encode(
                _int_in(t_s, "t_s", 0, 2**64 - 1, 1e6),
                x,
                y,
                z,
                roll,
                pitch,
                yaw,
                _covariance(covariance),
                _int_in(reset_counter, "reset_counter", 0, 255),
            )
        )

    def encode_odometry(
        self,
        t_s: float,
        p_w_m: Sequence[float],
        q_wb_xyzw: Sequence[float],
        pose_covariance: Sequence[float] | None = None,
        reset_counter: int = 0,
        *,
        estimator_type: int = mavcommon.MAV_ESTIMATOR_TYPE_VISION,
    ) -> bytes:
        """ODOMETRY of a world-ENU/body-FLU pose as PX4 fuses it (``frame_id``
        MAV_FRAME_LOCAL_FRD, ``child_frame_id`` MAV_FRAME_BODY_FRD: the pose in the
        external frame, which mocapnav's world gives as NED), velocities unknown (NaN);
        ``pose_covariance`` the 21-element upper triangle in NED/FRD (None: unknown)."""
        q_ned = quat_enu_to_ned(_unit_quat_xyzw(q_wb_xyzw, "q_wb_xyzw"))
        x, y, z = enu_to_ned(_vec3(p_w_m, "p_w_m"))
        nan = math.nan
        return self._emit(
            self._tx.odometry_encode(
                _int_in(t_s, "t_s", 0, 2**64 - 1, 1e6),
                mavcommon.MAV_FRAME_LOCAL_FRD,
                mavcommon.MAV_FRAME_BODY_FRD,
                x, y, z, list(q_ned),
                nan, nan, nan, nan, nan, nan,
                _covariance(pose_covariance),
                _covariance(None),
                _int_in(reset_counter, "reset_counter", 0, 255),
                _int_in(estimator_type, "estimator_type", 0, 255),
                0,
            )
        )

    def encode_set_gps_global_origin(self, lat_deg: float, lon_deg: float,
                                     alt_amsl_m: float) -> bytes:
        """SET_GPS_GLOBAL_ORIGIN: where the vehicle's local NED origin is on the earth (WGS84
        degrees, metres above mean sea level); ArduPilot needs it to navigate without GPS."""
        return self._emit(
            self._tx.set_gps_global_origin_encode(
                self.target_system,
                _int_in(lat_deg, "lat_deg", -900_000_000, 900_000_000, 1e7),
                _int_in(lon_deg, "lon_deg", -1_800_000_000, 1_800_000_000, 1e7),
                _int_in(alt_amsl_m, "alt_amsl_m", -2**31, 2**31 - 1, 1e3),
                0,
            )
        )

    def _velocity_target(
        self, frame: MavFrame, v_ned: Vec3, yaw_rate_radps: float, t_boot_s: float
    ) -> bytes:
        (rate,) = _floats((yaw_rate_radps,), 1, "yaw_rate_radps")
        return self._emit(
            self._tx.set_position_target_local_ned_encode(
                _int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3),
                self.target_system,
                self.target_component,
                int(frame),
                TYPE_MASK_VELOCITY_YAW_RATE,
                0.0,
                0.0,
                0.0,
                *v_ned,
                0.0,
                0.0,
                0.0,
                0.0,
                -rate,
            )
        )

    def encode_velocity_body(
        self, v_b_mps: Sequence[float], yaw_rate_radps: float = 0.0, t_boot_s: float = 0.0
    ) -> bytes:
        """SET_POSITION_TARGET_LOCAL_NED, frame BODY_NED (8): body FLU velocity (m/s) and yaw
        rate about z up (rad/s); sent as FRD velocity and NED yaw rate, type_mask 1479."""
        return self._velocity_target(
            MavFrame.BODY_NED, flu_to_frd(_vec3(v_b_mps, "v_b_mps")), yaw_rate_radps, t_boot_s
        )

    def encode_velocity_world(
        self, v_w_mps: Sequence[float], yaw_rate_radps: float = 0.0, t_boot_s: float = 0.0
    ) -> bytes:
        """SET_POSITION_TARGET_LOCAL_NED, frame LOCAL_NED (1): world ENU velocity (m/s) and
        yaw rate about z up (rad/s); sent as NED, type_mask 1479."""
        return self._velocity_target(
            MavFrame.LOCAL_NED, enu_to_ned(_vec3(v_w_mps, "v_w_mps")), yaw_rate_radps, t_boot_s
        )

    def encode_command_long(
        self, command: int, params: Sequence[float] = (), confirmation: int = 0
    ) -> bytes:
        """COMMAND_LONG to the target; ``params`` are param1.., missing ones are 0."""
        values = _floats(params, len(params), "params", finite=False) if params else ()
        if len(values) > 7:
            raise MavlinkCodecError(f"params: at most 7, got {len(values)}")
        padded = list(values) + [0.0] * (7 - len(values))
        return self._emit(
            self._tx.command_long_encode(
                self.target_system,
                self.target_component,
                _int_in(command, "command", 0, 65535),
                _int_in(confirmation, "confirmation", 0, 255),
                *padded,
            )
        )

    def encode_request_data_stream(self, stream_id: int, rate_hz: int, start: bool = True
                                   ) -> bytes:
        """REQUEST_DATA_STREAM (deprecated, ArduPilot's SRn_* groups): ``stream_id`` a
        MAV_DATA_STREAM at ``rate_hz`` (0-65535 Hz), started or stopped."""
        return self._emit(
            self._tx.request_data_stream_encode(
                self.target_system, self.target_component,
                _int_in(stream_id, "stream_id", 0, 255), _int_in(rate_hz, "rate_hz", 0, 65535),
                1 if start else 0,
            )
        )

    def encode_timesync_answer(self, tc1_ns: int, ts1_ns: int) -> bytes:
        """TIMESYNC answering a vehicle's request: our time in ``tc1_ns`` (ns), its ``ts1_ns``
        echoed (mavlink.io, "Time Synchronization")."""
        return self._emit(
            self._tx.timesync_encode(
                _int_in(tc1_ns, "tc1_ns", -(2**63), 2**63 - 1),
                _int_in(ts1_ns, "ts1_ns", -(2**63), 2**63 - 1),
            )
        )

    def encode_timesync_request(self, ts1_ns: int) -> bytes:
        """TIMESYNC asking the vehicle's time: ``tc1`` 0, our time in ``ts1_ns`` (ns)."""
        return self._emit(self._tx.timesync_encode(0, _int_in(ts1_ns, "ts1_ns", 0, 2**63 - 1)))

    def encode_arm(self, arm: bool, *, force: bool = False) -> bytes:
        """COMPONENT_ARM_DISARM (400): param1 1 to arm, 0 to disarm; ``force`` skips checks."""
        return self.encode_command_long(
            MavCmd.COMPONENT_ARM_DISARM, (1.0 if arm else 0.0, FORCE_ARM_MAGIC if force else 0.0)
        )

    def encode_takeoff(self, altitude_m: float = math.nan) -> bytes:
        """NAV_TAKEOFF (22) with param7 = ``altitude_m``: ArduCopter reads metres above home,
        PX4 metres AMSL (NaN: its default takeoff altitude). Yaw (param4) NaN: keep heading."""
        return self.encode_command_long(
            MavCmd.NAV_TAKEOFF, (0.0, 0.0, 0.0, math.nan, math.nan, math.nan, altitude_m)
        )

    def encode_land(self) -> bytes:
        """NAV_LAND (21) where the vehicle is."""
        return self.encode_command_long(MavCmd.NAV_LAND, (0.0, 0.0, 0.0, math.nan))

    def encode_set_mode_px4(self, main_mode: int, sub_mode: int = 0) -> bytes:
        """DO_SET_MODE (176) for PX4: param1 custom-mode flag, param2 main mode (6 = OFFBOARD,
        i.e. custom_mode 6 << 16 in heartbeats), param3 sub mode."""
        return self.encode_command_long(
            MavCmd.DO_SET_MODE,
            (
                float(_MODE_FLAG_CUSTOM),
                _int_in(main_mode, "main_mode", 0, 255),
                _int_in(sub_mode, "sub_mode", 0, 255),
            ),
        )

    def encode_set_mode_ardupilot(self, custom_mode: int) -> bytes:
        """DO_SET_MODE (176) for ArduPilot: param1 custom-mode flag, param2 mode number
        (Copter GUIDED 4, LAND 9)."""
        return self.encode_command_long(
            MavCmd.DO_SET_MODE,
            (float(_MODE_FLAG_CUSTOM), _int_in(custom_mode, "custom_mode", 0, 2**24)),
        )


#: Capabilities the simulated vehicle announces in AUTOPILOT_VERSION.
SIM_CAPABILITIES: Final = (
    mavcommon.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavcommon.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavcommon.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
)


# The vehicle side's extra encoders (issue 10) need these; imported here to keep the edit
# inside this class's part of the file.


class VehicleEndpoint(MavlinkEndpoint):
    """The simulator's side: speaks as a quadrotor autopilot, PX4 unless ``autopilot`` says
    otherwise (MAV_AUTOPILOT_ARDUPILOTMEGA for the simulated ArduCopter)."""

    def __init__(
        self, system_id: int = 1, component_id: int = 1, *,
        autopilot: int = mavcommon.MAV_AUTOPILOT_PX4,
    ) -> None:
        super().__init__(system_id, component_id)
        self.autopilot = _int_in(autopilot, "autopilot", 0, 255)

    def encode_heartbeat(
        self, custom_mode: int, armed: bool, system_status: int | None = None,
        *, extra_base_mode: int = 0,
    ) -> bytes:
        """HEARTBEAT: quadrotor, our autopilot, base_mode custom-mode-enabled (+ armed, +
        ``extra_base_mode`` flags); ``system_status`` defaults to ACTIVE when armed, STANDBY
        otherwise."""
        base_mode = (_MODE_FLAG_CUSTOM | (_MODE_FLAG_ARMED if armed else 0)
                     | _int_in(extra_base_mode, "extra_base_mode", 0, 255))
        if system_status is None:
            system_status = mavcommon.MAV_STATE_ACTIVE if armed else mavcommon.MAV_STATE_STANDBY
        return self._emit(
            self._tx.heartbeat_encode(
                mavcommon.MAV_TYPE_QUADROTOR,
                self.autopilot,
                base_mode,
                _int_in(custom_mode, "custom_mode", 0, 2**32 - 1),
                system_status,
            )
        )

    def encode_local_position_ned(
        self, t_boot_s: float, p_w_m: Sequence[float], v_w_mps: Sequence[float]
    ) -> bytes:
        """LOCAL_POSITION_NED of a world-ENU position (m) and velocity (m/s)."""
        p = enu_to_ned(_vec3(p_w_m, "p_w_m"))
        v = enu_to_ned(_vec3(v_w_mps, "v_w_mps"))
        return self._emit(
            self._tx.local_position_ned_encode(
                _int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3), *p, *v
            )
        )

    def encode_attitude(
        self,
        t_boot_s: float,
        roll_rad: float,
        pitch_rad: float,
        yaw_w_rad: float,
        omega_b_radps: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> bytes:
        """ATTITUDE of ENU/FLU ZYX Euler angles (rad) and FLU body rates (rad/s)."""
        r, p, y = _floats((roll_rad, pitch_rad, yaw_w_rad), 3, "roll/pitch/yaw")
        return self._emit(
            self._tx.attitude_encode(
                _int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3),
                *euler_enu_to_ned(r, p, y),
                *flu_to_frd(_vec3(omega_b_radps, "omega_b_radps")),
            )
        )

    def encode_sys_status(
        self, remaining_pct: int | None, voltage_v: float | None = None, *,
        present: int = 0, enabled: int = 0, health: int = 0, current_a: float | None = None,
    ) -> bytes:
        """SYS_STATUS: battery remaining (%, None: -1), voltage (V, None: not sent), current
        (A, None: -1) and the MAV_SYS_STATUS_SENSOR bits present / enabled / healthy (MAVSDK
        reads ``health & MAV_SYS_STATUS_PREARM_CHECK`` as "armable")."""
        remaining = -1 if remaining_pct is None else _int_in(remaining_pct, "remaining_pct", 0, 100)
        voltage = (
            _UINT16_MAX
            if voltage_v is None
            else _int_in(voltage_v, "voltage_v", 0, _UINT16_MAX - 1, 1e3)
        )
        current = -1 if current_a is None else _int_in(current_a, "current_a", 0, 32767, 100.0)
        bits = [_int_in(b, "sensor bits", 0, 2**32 - 1) for b in (present, enabled, health)]
        return self._emit(
            self._tx.sys_status_encode(*bits, 0, voltage, current, remaining, 0, 0, 0, 0, 0, 0)
        )

    def encode_extended_sys_state(self, landed_state: LandedState) -> bytes:
        """EXTENDED_SYS_STATE with the landed state (VTOL state undefined)."""
        return self._emit(
            self._tx.extended_sys_state_encode(
                mavcommon.MAV_VTOL_STATE_UNDEFINED, _int_in(landed_state, "landed_state", 0, 255)
            )
        )

    def encode_global_position_int(
        self,
        t_boot_s: float,
        lat_deg: float,
        lon_deg: float,
        alt_amsl_m: float,
        relative_alt_m: float,
        v_w_mps: Sequence[float],
        yaw_w_rad: float | None,
    ) -> bytes:
        """GLOBAL_POSITION_INT: degrees -> degE7, m -> mm, ENU m/s -> NED cm/s, ENU yaw ->
        heading cdeg (None: unknown)."""
        vx, vy, vz = (
            _int_in(c, "v_w_mps", -32768, 32767, 100.0)
            for c in enu_to_ned(_vec3(v_w_mps, "v_w_mps"))
        )
        if yaw_w_rad is None:
            hdg = _UINT16_MAX
        else:
            yaw_ned = yaw_enu_to_ned(_floats((yaw_w_rad,), 1, "yaw_w_rad")[0])
            hdg = round(math.degrees(yaw_ned) % 360.0 * 100.0) % 36000
        return self._emit(
            self._tx.global_position_int_encode(
                _int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3),
                _int_in(lat_deg, "lat_deg", -900_000_000, 900_000_000, 1e7),
                _int_in(lon_deg, "lon_deg", -1_800_000_000, 1_800_000_000, 1e7),
                _int_in(alt_amsl_m, "alt_amsl_m", -(2**31), 2**31 - 1, 1e3),
                _int_in(relative_alt_m, "relative_alt_m", -(2**31), 2**31 - 1, 1e3),
                vx,
                vy,
                vz,
                hdg,
            )
        )

    def encode_autopilot_version(
        self, flight_sw_version: int = 0, uid: int = 0, capabilities: int = SIM_CAPABILITIES
    ) -> bytes:
        """AUTOPILOT_VERSION, which MAVSDK keeps asking for until it gets one."""
        return self._emit(
            self._tx.autopilot_version_encode(
                _int_in(capabilities, "capabilities", 0, 2**64 - 1),
                _int_in(flight_sw_version, "flight_sw_version", 0, 2**32 - 1),
                0,
                0,
                0,
                [0] * 8,
                [0] * 8,
                [0] * 8,
                0,
                0,
                _int_in(uid, "uid", 0, 2**64 - 1),
            )
        )

    # -- what a ground station asks a PX4 / ArduPilot vehicle for ---------------------------
    def encode_attitude_quaternion(
        self,
        t_boot_s: float,
        roll_rad: float,
        pitch_rad: float,
        yaw_w_rad: float,
        omega_b_radps: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> bytes:
        """ATTITUDE_QUATERNION of ENU/FLU ZYX Euler angles (rad; as :meth:`encode_attitude`),
        sent as the NED/FRD quaternion [w, x, y, z] and FRD body rates (rad/s)."""
        r, p, y = _floats((roll_rad, pitch_rad, yaw_w_rad), 3, "roll/pitch/yaw")
        q = quat_wxyz_from_euler(*euler_enu_to_ned(r, p, y))
        return self._emit(
            self._tx.attitude_quaternion_encode(
                _int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3),
                *q,
                *flu_to_frd(_vec3(omega_b_radps, "omega_b_radps")),
                [0.0, 0.0, 0.0, 0.0],
            )
        )

    def encode_battery_status(
        self, remaining_pct: int | None, voltage_v: float, current_a: float | None = None
    ) -> bytes:
        """BATTERY_STATUS of one pack: total voltage in cell 1 (V), current (A, None: -1),
        remaining (%, None: -1); temperature unknown."""
        volts = [_int_in(voltage_v, "voltage_v", 0, _UINT16_MAX - 1, 1e3)] + [_UINT16_MAX] * 9
        remaining = -1 if remaining_pct is None else _int_in(remaining_pct, "remaining_pct", 0, 100)
        current = -1 if current_a is None else _int_in(current_a, "current_a", 0, 32767, 100.0)
        return self._emit(
            self._tx.battery_status_encode(
                0, mavcommon.MAV_BATTERY_FUNCTION_ALL, mavcommon.MAV_BATTERY_TYPE_LIPO, 32767,
                volts, current, -1, -1, remaining,
            )
        )

    def encode_home_position(
        self, t_s: float, lat_deg: float, lon_deg: float, alt_amsl_m: float,
        p_w_m: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> bytes:
        """HOME_POSITION: WGS84 degrees / m AMSL and the local position of home (world ENU m,
        sent NED); ``t_s`` becomes time_usec."""
        x, y, z = enu_to_ned(_vec3(p_w_m, "p_w_m"))
        return self._emit(
            self._tx.home_position_encode(
                _int_in(lat_deg, "lat_deg", -900_000_000, 900_000_000, 1e7),
                _int_in(lon_deg, "lon_deg", -1_800_000_000, 1_800_000_000, 1e7),
                _int_in(alt_amsl_m, "alt_amsl_m", -(2**31), 2**31 - 1, 1e3),
                x, y, z, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                _int_in(t_s, "t_s", 0, 2**64 - 1, 1e6),
            )
        )

    def encode_gps_global_origin(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float, t_s: float = 0.0
    ) -> bytes:
        """GPS_GLOBAL_ORIGIN (the answer to SET_GPS_GLOBAL_ORIGIN): WGS84 degrees, m AMSL."""
        return self._emit(
            self._tx.gps_global_origin_encode(
                _int_in(lat_deg, "lat_deg", -900_000_000, 900_000_000, 1e7),
                _int_in(lon_deg, "lon_deg", -1_800_000_000, 1_800_000_000, 1e7),
                _int_in(alt_amsl_m, "alt_amsl_m", -(2**31), 2**31 - 1, 1e3),
                _int_in(t_s, "t_s", 0, 2**64 - 1, 1e6),
            )
        )

    def encode_param_value(
        self, param_id: str, value: float, param_type: int, count: int, index: int, *,
        bytewise: bool = True,
    ) -> bytes:
        """PARAM_VALUE; integer types are packed bytewise (PX4) or cast (ArduPilot, ``bytewise``
        False), see :func:`~mocapnav.codecs.mavlink.events.param_to_wire`."""
        name = str(param_id)
        if not 0 < len(name) <= 16 or not name.isascii():
            raise MavlinkCodecError(f"param_id: 1..16 ASCII characters, got {param_id!r}")
        return self._emit(
            self._tx.param_value_encode(
                name.encode("ascii"),
                param_to_wire(value, _int_in(param_type, "param_type", 1, 10), bytewise=bytewise),
                param_type,
                _int_in(count, "count", 0, 65535),
                _int_in(index, "index", 0, 65535),
            )
        )

    def encode_statustext(self, severity: int, text: str) -> bytes:
        """STATUSTEXT (MAV_SEVERITY 0..7); text of more than 50 characters is cut."""
        raw = str(text).encode("ascii", "replace")[:50]
        return self._emit(
            self._tx.statustext_encode(_int_in(severity, "severity", 0, 7), raw, 0, 0)
        )

    def encode_timesync(self, tc1_ns: int, ts1_ns: int) -> bytes:
        """TIMESYNC (nanoseconds): the answer to a request carries our time in ``tc1_ns`` and
        the request's ``ts1_ns``."""
        return self._emit(
            self._tx.timesync_encode(
                _int_in(tc1_ns, "tc1_ns", -(2**63), 2**63 - 1),
                _int_in(ts1_ns, "ts1_ns", -(2**63), 2**63 - 1),
            )
        )

    def encode_ping(
        self, time_usec: int, seq: int, target_system: int, target_component: int
    ) -> bytes:
        """PING (an answer: the request's time and sequence, addressed to its sender)."""
        return self._emit(
            self._tx.ping_encode(
                _int_in(time_usec, "time_usec", 0, 2**64 - 1),
                _int_in(seq, "seq", 0, 2**32 - 1),
                _int_in(target_system, "target_system", 0, 255),
                _int_in(target_component, "target_component", 0, 255),
            )
        )
