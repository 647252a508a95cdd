"""Tests of the MAVLink codec: frames, encoders against an independent parser, streams, fuzz.

No MAVLink capture exists in the shared fixtures, so bytes from other encoders stand in for one:
rust-mavlink's hand-written HEARTBEAT test vectors (mavlink/rust-mavlink,
mavlink/tests/test_shared/mod.rs, checked there against the C library) and frames packed by
pymavlink's ardupilotmega dialect. Every frame we encode is checked by a fresh, strict pymavlink
parser and by recomputing its CRC.
"""

from __future__ import annotations

import ast
import math
import struct
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega, common
from pymavlink.generator.mavcrc import x25crc

from mocapnav.codecs import mavlink as mv
from mocapnav.core.frames import wrap_to_pi
from mocapnav.errors import CodecError

NAN = math.nan
T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
B_FRD_FLU = np.diag([1.0, -1.0, -1.0])

# rust-mavlink test vectors: ArduPilot quadrotor, LOITER (5), base_mode 0x59, standby, seq 239,
# system 1, component 2.
RUST_HEARTBEAT_V2 = bytes.fromhex("fd090000ef01020000000500000002035903032e73")
RUST_HEARTBEAT_V1 = bytes.fromhex("fe09ef0102000500000002035903031f50")


# --- helpers ----------------------------------------------------------------------------------


def reference_parse(data: bytes) -> list[common.MAVLink_message]:
    """Messages of ``data`` by a fresh, strict pymavlink parser (raises on any bad frame)."""
    return common.MAVLink(None).parse_buffer(data) or []


def parse_one(data: bytes) -> common.MAVLink_message:
    msgs = reference_parse(data)
    assert len(msgs) == 1, msgs
    return msgs[0]


def assert_valid_v2_frame(data: bytes) -> common.MAVLink_message:
    """A single MAVLink 2 frame whose length and CRC (with the message's crc_extra) are right."""
    msg = parse_one(data)
    assert data[0] == 0xFD
    assert len(data) == 10 + data[1] + 2
    crc = x25crc(data[1:-2] + bytes([msg.crc_extra])).crc
    assert data[-2:] == struct.pack("<H", crc)
    return msg


def rotmat_xyzw(q: tuple[float, ...]) -> np.ndarray:
    """Rotation matrix of a unit Hamilton quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotmat_euler_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def wxyz_to_xyzw(q: tuple[float, ...]) -> tuple[float, ...]:
    return (q[1], q[2], q[3], q[0])


def yaw_quat_xyzw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def random_unit_quat(rng: np.random.Generator) -> tuple[float, float, float, float]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return tuple(float(c) for c in q)


def same_rotation(q1: tuple[float, ...], q2: tuple[float, ...], tol: float = 1e-6) -> bool:
    return abs(abs(float(np.dot(q1, q2))) - 1.0) < tol


def approx(value: object) -> object:
    return pytest.approx(value, rel=1e-6, abs=1e-6)


# --- frame conversions ------------------------------------------------------------------------


def test_enu_to_ned_axes() -> None:
    assert mv.enu_to_ned((1.0, 0.0, 0.0)) == (0.0, 1.0, 0.0)  # east is NED +y
    assert mv.enu_to_ned((0.0, 1.0, 0.0)) == (1.0, 0.0, 0.0)  # north is NED +x
    assert mv.enu_to_ned((0.0, 0.0, 1.0)) == (0.0, 0.0, -1.0)  # up is NED -z
    assert mv.ned_to_enu((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)
    assert mv.flu_to_frd((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0)


def test_enu_ned_round_trip_seeded() -> None:
    rng = np.random.default_rng(7)
    for p in rng.uniform(-100, 100, size=(1000, 3)):
        assert mv.ned_to_enu(mv.enu_to_ned(p)) == tuple(p)
        assert mv.frd_to_flu(mv.flu_to_frd(p)) == tuple(p)
        assert np.allclose(mv.enu_to_ned(p), T_ENU_NED @ p)


@pytest.mark.parametrize(
    ("yaw_enu", "yaw_ned"),
    [
        (0.0, math.pi / 2),  # facing east
        (math.pi / 2, 0.0),  # facing north
        (math.pi, -math.pi / 2),  # facing west
        (-math.pi / 2, math.pi),  # facing south: pi, not -pi
        (-math.pi, -math.pi / 2),
        (2 * math.pi, math.pi / 2),
    ],
)
def test_yaw_conversion_table(yaw_enu: float, yaw_ned: float) -> None:
    assert mv.yaw_enu_to_ned(yaw_enu) == pytest.approx(yaw_ned, abs=1e-12)
    assert math.cos(mv.yaw_ned_to_enu(yaw_ned) - yaw_enu) == pytest.approx(1.0)


@given(st.floats(min_value=-math.pi, max_value=math.pi, exclude_min=True))
def test_yaw_round_trip(yaw: float) -> None:
    back = mv.yaw_ned_to_enu(mv.yaw_enu_to_ned(yaw))
    assert -math.pi < back <= math.pi
    assert abs(wrap_to_pi(back - yaw)) < 1e-12  # -pi + eps may come back as pi


def test_yaw_non_finite_is_nan() -> None:
    assert math.isnan(mv.yaw_enu_to_ned(NAN))
    assert math.isnan(mv.yaw_ned_to_enu(math.inf))


@pytest.mark.parametrize(
    ("yaw_enu", "yaw_ned"),
    [(0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2), (-math.pi / 2, math.pi)],
)
def test_quat_yaw_only(yaw_enu: float, yaw_ned: float) -> None:
    q_ned = mv.quat_enu_to_ned(yaw_quat_xyzw(yaw_enu))
    expected = (math.cos(yaw_ned / 2), 0.0, 0.0, math.sin(yaw_ned / 2))
    assert same_rotation(q_ned, expected)
    roll, pitch, yaw = mv.euler_from_quat_wxyz(q_ned)
    assert (roll, pitch) == (pytest.approx(0.0, abs=1e-12), pytest.approx(0.0, abs=1e-12))
    assert math.cos(yaw - yaw_ned) == pytest.approx(1.0)


def test_quat_identity_faces_east() -> None:
    # Body x (forward) along ENU x (east): NED yaw +90 degrees.
    assert mv.quat_enu_to_ned((0.0, 0.0, 0.0, 1.0)) == approx(
        (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))
    )


def test_quat_conversion_matches_rotation_matrices() -> None:
    rng = np.random.default_rng(11)
    for _ in range(500):
        q_enu = random_unit_quat(rng)
        r_enu = rotmat_xyzw(q_enu)
        q_ned = mv.quat_enu_to_ned(q_enu)
        r_ned = rotmat_xyzw(wxyz_to_xyzw(q_ned))
        assert np.allclose(r_ned, T_ENU_NED @ r_enu @ B_FRD_FLU, atol=1e-12)
        # The physical meaning: a body vector, carried to the world in either convention.
        v_flu = rng.normal(size=3)
        v_w_enu = r_enu @ v_flu
        v_w_ned = r_ned @ np.array(mv.flu_to_frd(v_flu))
        assert np.allclose(v_w_ned, mv.enu_to_ned(v_w_enu), atol=1e-12)
        assert same_rotation(mv.quat_ned_to_enu(q_ned), q_enu, 1e-12)


def test_euler_conversion_matches_rotation_matrices() -> None:
    rng = np.random.default_rng(12)
    for _ in range(500):
        roll, yaw = rng.uniform(-math.pi, math.pi, size=2)
        pitch = rng.uniform(-1.5, 1.5)
        r_enu = rotmat_euler_zyx(roll, pitch, yaw)
        r_ned = rotmat_euler_zyx(*mv.euler_enu_to_ned(roll, pitch, yaw))
        assert np.allclose(r_ned, T_ENU_NED @ r_enu @ B_FRD_FLU, atol=1e-12)
        back = mv.euler_ned_to_enu(*mv.euler_enu_to_ned(roll, pitch, yaw))
        assert np.allclose(rotmat_euler_zyx(*back), r_enu, atol=1e-12)
        q = mv.quat_wxyz_from_euler(roll, pitch, yaw)
        assert np.allclose(rotmat_xyzw(wxyz_to_xyzw(q)), r_enu, atol=1e-12)
        assert np.allclose(rotmat_euler_zyx(*mv.euler_from_quat_wxyz(q)), r_enu, atol=1e-9)


# --- companion encoders, checked by an independent parser -------------------------------------


def companion(**kwargs: object) -> mv.CompanionEndpoint:
    return mv.CompanionEndpoint(system_id=250, component_id=191, target_system=7, **kwargs)


def test_heartbeat_gcs_and_onboard() -> None:
    msg = assert_valid_v2_frame(mv.CompanionEndpoint().encode_heartbeat())
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (255, 190)
    assert (msg.type, msg.autopilot, msg.base_mode, msg.custom_mode) == (6, 8, 0, 0)
    onboard = companion(kind=mv.CompanionKind.ONBOARD_CONTROLLER)
    msg = assert_valid_v2_frame(onboard.encode_heartbeat())
    assert (msg.type, msg.autopilot, msg.get_srcSystem(), msg.get_srcComponent()) == (
        18,
        8,
        250,
        191,
    )


def test_att_pos_mocap_fields_in_ned() -> None:
    yaw_enu = 0.3
    data = companion().encode_att_pos_mocap(12.345678, (1.0, 2.0, 3.0), yaw_quat_xyzw(yaw_enu))
    msg = assert_valid_v2_frame(data)
    assert msg.get_type() == "ATT_POS_MOCAP"
    assert msg.time_usec == 12_345_678
    assert (msg.x, msg.y, msg.z) == approx((2.0, 1.0, -3.0))
    yaw_ned = math.pi / 2 - yaw_enu
    assert same_rotation(msg.q, (math.cos(yaw_ned / 2), 0, 0, math.sin(yaw_ned / 2)))
    assert math.isnan(msg.covariance[0])
    assert msg.covariance[1:] == [0.0] * 20


def test_att_pos_mocap_explicit_covariance_and_normalised_quaternion() -> None:
    cov = [0.01 * i for i in range(21)]
    msg = parse_one(companion().encode_att_pos_mocap(0.0, (0, 0, 0), (0, 0, 0, 2.0), cov))
    assert msg.covariance == approx(cov)
    assert msg.q == approx([math.sqrt(0.5), 0, 0, math.sqrt(0.5)])


def test_vision_position_estimate_fields_in_ned() -> None:
    rng = np.random.default_rng(3)
    q_enu = random_unit_quat(rng)
    msg = assert_valid_v2_frame(companion().encode_vision_position_estimate(2.5, (4, 5, 6), q_enu))
    assert msg.get_type() == "VISION_POSITION_ESTIMATE"
    assert msg.usec == 2_500_000
    assert (msg.x, msg.y, msg.z) == approx((5.0, 4.0, -6.0))
    r_wire = rotmat_euler_zyx(msg.roll, msg.pitch, msg.yaw)
    assert np.allclose(r_wire, T_ENU_NED @ rotmat_xyzw(q_enu) @ B_FRD_FLU, atol=1e-6)
    assert math.isnan(msg.covariance[0])


@pytest.mark.parametrize(
    ("v_b_mps", "v_frd"),
    [
        ((1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),  # forward stays +x
        ((0.0, 1.0, 0.0), (0.0, -1.0, 0.0)),  # left becomes -y (right is +y)
        ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)),  # up becomes -z
        ((0.5, -0.25, 0.125), (0.5, 0.25, -0.125)),
    ],
)
def test_velocity_body_frame(v_b_mps: tuple[float, ...], v_frd: tuple[float, ...]) -> None:
    msg = assert_valid_v2_frame(companion().encode_velocity_body(v_b_mps, 0.5, t_boot_s=3.25))
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert msg.type_mask == 1479
    assert mv.TYPE_MASK_VELOCITY_YAW_RATE == 0x05C7
    assert msg.coordinate_frame == common.MAV_FRAME_BODY_NED == 8
    assert (msg.vx, msg.vy, msg.vz) == approx(v_frd)
    assert msg.yaw_rate == approx(-0.5)  # counter-clockwise from above is negative in NED
    assert (msg.target_system, msg.target_component, msg.time_boot_ms) == (7, 1, 3250)


@pytest.mark.parametrize(
    ("v_w_mps", "v_ned"),
    [
        ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),  # east becomes NED +y
        ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),  # north becomes NED +x
        ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)),
    ],
)
def test_velocity_world_frame(v_w_mps: tuple[float, ...], v_ned: tuple[float, ...]) -> None:
    msg = assert_valid_v2_frame(companion().encode_velocity_world(v_w_mps, -0.2))
    assert msg.type_mask == 1479
    assert msg.coordinate_frame == common.MAV_FRAME_LOCAL_NED == 1
    assert (msg.vx, msg.vy, msg.vz) == approx(v_ned)
    assert msg.yaw_rate == approx(0.2)


CommandCase = tuple[Callable[[mv.CompanionEndpoint], bytes], int, tuple[float, ...]]
COMMAND_CASES: dict[str, CommandCase] = {
    "arm": (lambda e: e.encode_arm(True), 400, (1, 0, 0, 0, 0, 0, 0)),
    "disarm": (lambda e: e.encode_arm(False), 400, (0, 0, 0, 0, 0, 0, 0)),
    "force_disarm": (lambda e: e.encode_arm(False, force=True), 400, (0, 21196, 0, 0, 0, 0, 0)),
    "takeoff": (lambda e: e.encode_takeoff(1.5), 22, (0, 0, 0, NAN, NAN, NAN, 1.5)),
    "land": (lambda e: e.encode_land(), 21, (0, 0, 0, NAN, 0, 0, 0)),
    "px4_offboard": (
        lambda e: e.encode_set_mode_px4(mv.PX4_MAIN_MODE_OFFBOARD),
        176,
        (1, 6, 0, 0, 0, 0, 0),
    ),
    "px4_auto_land": (lambda e: e.encode_set_mode_px4(4, 6), 176, (1, 4, 6, 0, 0, 0, 0)),
    "copter_guided": (lambda e: e.encode_set_mode_ardupilot(4), 176, (1, 4, 0, 0, 0, 0, 0)),
    "copter_land": (lambda e: e.encode_set_mode_ardupilot(9), 176, (1, 9, 0, 0, 0, 0, 0)),
}


@pytest.mark.parametrize("name", sorted(COMMAND_CASES))
def test_command_long_encoders(name: str) -> None:
    encode, command, params = COMMAND_CASES[name]
    msg = assert_valid_v2_frame(encode(companion()))
    assert msg.get_type() == "COMMAND_LONG"
    assert (msg.command, msg.target_system, msg.target_component, msg.confirmation) == (
        command,
        7,
        1,
        0,
    )
    got = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    for g, want in zip(got, params, strict=True):
        assert math.isnan(g) if math.isnan(want) else g == want


def test_mode_constants() -> None:
    assert mv.PX4_CUSTOM_MODE_OFFBOARD == 6 << 16 == mv.px4_custom_mode(6)
    assert mv.px4_split_custom_mode(mv.px4_custom_mode(4, 6)) == (4, 6)
    assert (mv.COPTER_MODE_GUIDED, mv.COPTER_MODE_LAND) == (4, 9)


def test_sequence_numbers_count_up_and_survive_errors() -> None:
    ep = companion()
    seqs = [parse_one(ep.encode_heartbeat()).get_seq() for _ in range(3)]
    with pytest.raises(mv.MavlinkCodecError):
        ep.encode_att_pos_mocap(0.0, (NAN, 0, 0), (0, 0, 0, 1))
    seqs.append(parse_one(ep.encode_land()).get_seq())
    assert seqs == [0, 1, 2, 3]


# --- vehicle encoders -------------------------------------------------------------------------


def test_vehicle_heartbeat() -> None:
    vehicle = mv.VehicleEndpoint()
    msg = assert_valid_v2_frame(vehicle.encode_heartbeat(mv.PX4_CUSTOM_MODE_OFFBOARD, True))
    assert (msg.type, msg.autopilot, msg.custom_mode) == (2, 12, 6 << 16)
    assert msg.base_mode == common.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | 128
    assert msg.system_status == common.MAV_STATE_ACTIVE
    msg = parse_one(vehicle.encode_heartbeat(mv.px4_custom_mode(4, 3), False))
    assert (msg.base_mode, msg.system_status) == (1, common.MAV_STATE_STANDBY)


def test_vehicle_telemetry_encoders() -> None:
    v = mv.VehicleEndpoint(system_id=3, component_id=1)
    msg = assert_valid_v2_frame(v.encode_command_ack(400, mv.MavResult.DENIED, target_system=9))
    assert (msg.command, msg.result, msg.target_system) == (400, 2, 9)
    msg = assert_valid_v2_frame(v.encode_local_position_ned(1.5, (1, 2, 3), (0.1, 0.2, 0.3)))
    assert (msg.time_boot_ms, msg.x, msg.y, msg.z) == (1500, 2.0, 1.0, -3.0)
    assert (msg.vx, msg.vy, msg.vz) == approx((0.2, 0.1, -0.3))
    msg = assert_valid_v2_frame(v.encode_attitude(2.0, 0.1, 0.2, 0.0, (0.01, 0.02, 0.03)))
    assert (msg.roll, msg.pitch, msg.yaw) == approx((0.1, -0.2, math.pi / 2))
    assert (msg.rollspeed, msg.pitchspeed, msg.yawspeed) == approx((0.01, -0.02, -0.03))
    msg = assert_valid_v2_frame(v.encode_sys_status(76, 11.1))
    assert (msg.battery_remaining, msg.voltage_battery, msg.current_battery) == (76, 11100, -1)
    msg = parse_one(v.encode_sys_status(None))
    assert (msg.battery_remaining, msg.voltage_battery) == (-1, 65535)
    msg = assert_valid_v2_frame(v.encode_extended_sys_state(mv.LandedState.IN_AIR))
    assert msg.landed_state == common.MAV_LANDED_STATE_IN_AIR
    msg = assert_valid_v2_frame(
        v.encode_global_position_int(4.0, 47.3977419, 8.5455938, 488.1, 1.25, (1, 2, -0.5), 0.0)
    )
    assert (msg.lat, msg.lon, msg.alt, msg.relative_alt) == (473977419, 85455938, 488100, 1250)
    assert (msg.vx, msg.vy, msg.vz, msg.hdg) == (200, 100, 50, 9000)
    assert parse_one(v.encode_global_position_int(0, 0, 0, 0, 0, (0, 0, 0), None)).hdg == 65535
    msg = assert_valid_v2_frame(v.encode_autopilot_version(flight_sw_version=0x01020300, uid=42))
    assert msg.capabilities & common.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert msg.capabilities & common.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    assert (msg.flight_sw_version, msg.uid, msg.get_srcSystem()) == (0x01020300, 42, 3)


# --- round trips between the two sides --------------------------------------------------------


def test_companion_to_vehicle_round_trip() -> None:
    gcs, vehicle = companion(), mv.VehicleEndpoint()
    rng = np.random.default_rng(5)
    q = random_unit_quat(rng)
    data = (
        gcs.encode_heartbeat()
        + gcs.encode_att_pos_mocap(7.25, (0.5, -1.5, 1.0), q)
        + gcs.encode_vision_position_estimate(7.5, (0.5, -1.5, 1.0), q)
        + gcs.encode_velocity_body((0.4, -0.3, 0.2), 0.25, t_boot_s=1.0)
        + gcs.encode_velocity_world((0.1, 0.2, -0.3), -0.5)
        + gcs.encode_arm(True)
    )
    hb, mocap, vision, body, world, arm = vehicle.feed(data)
    assert isinstance(hb, mv.Heartbeat)
    assert (hb.sys_id, hb.comp_id, hb.mav_type, hb.flavour) == (
        250,
        191,
        6,
        mv.AutopilotFlavour.OTHER,
    )
    for pose, t_s in ((mocap, 7.25), (vision, 7.5)):
        assert isinstance(pose, mv.MocapPose)
        assert pose.t_s == t_s
        assert pose.p_w_m == approx((0.5, -1.5, 1.0))
        assert same_rotation(pose.q_wb_xyzw, q)
    assert (mocap.source, vision.source) == ("ATT_POS_MOCAP", "VISION_POSITION_ESTIMATE")
    assert isinstance(body, mv.VelocitySetpoint) and isinstance(world, mv.VelocitySetpoint)
    assert body.frame == mv.MavFrame.BODY_NED and body.is_velocity_yaw_rate
    assert body.v_b_mps == approx((0.4, -0.3, 0.2)) and body.v_w_mps is None
    assert (body.yaw_rate_radps, body.t_boot_s, body.target_system) == (approx(0.25), 1.0, 7)
    assert world.frame == mv.MavFrame.LOCAL_NED and world.v_b_mps is None
    assert world.v_w_mps == approx((0.1, 0.2, -0.3))
    assert world.yaw_rate_radps == approx(-0.5)
    assert isinstance(arm, mv.CommandLong)
    assert (arm.command, arm.params[0], arm.target_system) == (mv.MavCmd.COMPONENT_ARM_DISARM, 1, 7)
    assert vehicle.stats.frames_decoded == 6


def test_vehicle_to_companion_round_trip() -> None:
    vehicle, gcs = mv.VehicleEndpoint(system_id=1, component_id=1), companion()
    data = (
        vehicle.encode_heartbeat(mv.PX4_CUSTOM_MODE_OFFBOARD, True)
        + vehicle.encode_command_ack(176, mv.MavResult.TEMPORARILY_REJECTED)
        + vehicle.encode_local_position_ned(10.0, (1.0, 2.0, 0.5), (0.25, -0.5, 0.125))
        + vehicle.encode_attitude(10.0, 0.05, -0.1, 2.5, (0.1, 0.2, 0.3))
        + vehicle.encode_sys_status(64, 15.2)
        + vehicle.encode_extended_sys_state(mv.LandedState.LANDING)
        + vehicle.encode_global_position_int(10.0, 47.0, 8.0, 500.0, 0.5, (0, 0, 0), 1.0)
    )
    hb, ack, pos, att, bat, landed, gpi = gcs.feed(data)
    assert isinstance(hb, mv.Heartbeat)
    assert (hb.flavour, hb.armed, hb.custom_mode_enabled) == (mv.AutopilotFlavour.PX4, True, True)
    assert (hb.px4_main_mode, hb.px4_sub_mode, hb.mode_name) == (6, 0, "OFFBOARD")
    assert mv.is_offboard_or_guided(hb)
    assert ack == mv.CommandAck(1, 1, 176, mv.MavResult.TEMPORARILY_REJECTED, 1, 0)
    assert isinstance(pos, mv.LocalPosition) and pos.t_boot_s == 10.0
    assert pos.p_w_m == approx((1.0, 2.0, 0.5)) and pos.v_w_mps == approx((0.25, -0.5, 0.125))
    assert isinstance(att, mv.Attitude)
    assert (att.roll_rad, att.pitch_rad, att.yaw_w_rad) == approx((0.05, -0.1, 2.5))
    assert att.omega_b_radps == approx((0.1, 0.2, 0.3))
    assert bat == mv.BatteryStatus(1, 1, 64, approx(15.2))
    assert landed == mv.LandedStateReport(1, 1, mv.LandedState.LANDING)
    assert gpi.get_type() == "GLOBAL_POSITION_INT"  # passed through as pymavlink's message


def test_heartbeat_from_other_encoders() -> None:
    gcs = companion()
    for data in (RUST_HEARTBEAT_V2, RUST_HEARTBEAT_V1):
        (hb,) = gcs.feed(data)
        assert isinstance(hb, mv.Heartbeat)
        assert (hb.sys_id, hb.comp_id, hb.mav_type, hb.system_status) == (1, 2, 2, 3)
        assert (hb.flavour, hb.custom_mode, hb.mode_name) == (
            mv.AutopilotFlavour.ARDUPILOT,
            5,
            "LOITER",
        )
        assert (hb.armed, hb.custom_mode_enabled, hb.px4_main_mode) == (False, True, None)
        assert not mv.is_offboard_or_guided(hb)
    other = common.MAVLink(None, 1, 1)
    guided = other.heartbeat_encode(2, 3, 1 | 128, 4, 4).pack(other)
    (hb,) = gcs.feed(guided)
    assert hb.armed and hb.mode_name == "GUIDED" and mv.is_offboard_or_guided(hb)
    posctl = other.heartbeat_encode(2, 12, 1, mv.px4_custom_mode(3), 4).pack(other)
    no_custom = other.heartbeat_encode(2, 12, 0, mv.PX4_CUSTOM_MODE_OFFBOARD, 4).pack(other)
    auto_land = other.heartbeat_encode(2, 12, 1, mv.px4_custom_mode(4, 6), 4).pack(other)
    hb1, hb2, hb3 = gcs.feed(posctl + no_custom + auto_land)
    assert hb1.mode_name == "POSCTL" and not mv.is_offboard_or_guided(hb1)
    assert not mv.is_offboard_or_guided(hb2)
    assert hb3.mode_name == "AUTO.LAND" and (hb3.px4_main_mode, hb3.px4_sub_mode) == (4, 6)


def test_unknown_enum_codes_do_not_break_events() -> None:
    other = common.MAVLink(None, 1, 1)
    data = other.command_ack_encode(400, 200).pack(other)
    data += other.extended_sys_state_encode(0, 99).pack(other)
    ack, landed = companion().feed(data)
    assert (ack.result, ack.result_code) == (mv.MavResult.UNKNOWN, 200)
    assert landed.landed_state is mv.LandedState.UNDEFINED


# --- streams ----------------------------------------------------------------------------------


def telemetry_stream(n: int) -> bytes:
    v = mv.VehicleEndpoint()
    parts = []
    for i in range(n):
        t = i * 0.02
        parts.append(v.encode_local_position_ned(t, (i * 0.01, 0, 1), (0.5, 0, 0)))
        parts.append(v.encode_attitude(t, 0, 0, i * 0.001))
        if i % 10 == 0:
            parts.append(v.encode_heartbeat(mv.PX4_CUSTOM_MODE_OFFBOARD, True))
            parts.append(v.encode_global_position_int(t, 47, 8, 500, 1, (0, 0, 0), 0))
    return b"".join(parts)


def comparable(items: list[object]) -> list[object]:
    return [i if not isinstance(i, common.MAVLink_message) else i.to_dict() for i in items]


def test_whole_bytewise_and_chunked_feeding_agree() -> None:
    data = telemetry_stream(50)
    whole = mv.CompanionEndpoint().feed(data)
    assert len(whole) == 50 * 2 + 5 * 2
    bytewise_ep = mv.CompanionEndpoint()
    bytewise = [e for i in range(len(data)) for e in bytewise_ep.feed(data[i : i + 1])]
    assert comparable(bytewise) == comparable(whole)
    rng = np.random.default_rng(2)
    chunk_ep, chunked, pos = mv.CompanionEndpoint(), [], 0
    while pos < len(data):
        step = int(rng.integers(1, 120))
        chunked += chunk_ep.feed(memoryview(data)[pos : pos + step])
        pos += step
        assert chunk_ep.buffered_bytes < mv.MAX_FRAME_BYTES
    assert comparable(chunked) == comparable(whole)
    assert chunk_ep.stats == mv.MavlinkStats(len(data), 110, 0, 0, 0, 0)


def test_parser_memory_stays_bounded_on_misaligned_chunks() -> None:
    # pymavlink frees its buffer only when a call ends on a frame boundary; the endpoint must
    # keep it to about one frame however the stream is cut.
    data = telemetry_stream(400)
    rng = np.random.default_rng(4)
    ep, pos, n_events = mv.CompanionEndpoint(), 0, 0
    while pos < len(data):
        step = int(rng.integers(20, 200))
        n_events += len(ep.feed(data[pos : pos + step]))
        pos += step
        assert len(ep._rx.buf) <= mv.MAX_FRAME_BYTES + 8
    assert n_events == 400 * 2 + 40 * 2


def test_junk_around_frames() -> None:
    rng = np.random.default_rng(9)
    junk = bytes(b for b in rng.integers(0, 256, 600, dtype=np.uint8) if b not in (0xFD, 0xFE))
    frames = telemetry_stream(3)
    ep = mv.CompanionEndpoint()
    events = ep.feed(junk[:250] + frames + junk[250:400] + frames + junk[400:])
    assert comparable(events) == comparable(mv.CompanionEndpoint().feed(frames + frames))
    assert ep.stats.bytes_dropped == len(junk)
    assert ep.stats.frames_bad == 0


def test_false_start_byte_costs_the_frames_it_covers() -> None:
    # As in the MAVLink C library: a junk 0xFD whose length byte claims 48 payload bytes eats
    # the next 56 bytes (the first 40-byte frame and part of the second); the rest decode.
    v = mv.VehicleEndpoint()
    frames = [v.encode_local_position_ned(i, (i, 0, 0), (0, 0, 0)) for i in range(5)]
    assert all(len(f) == 40 for f in frames)
    ep = mv.CompanionEndpoint()
    events = ep.feed(b"\x01\x02\xfd\x30\x00\x00" + b"".join(frames))
    assert [e.p_w_m for e in events] == [(float(i), 0.0, 0.0) for i in (2, 3, 4)]
    # Its "message id" comes from the covered bytes; here no common message has it.
    assert ep.stats.frames_bad + ep.stats.frames_unknown == 1
    assert ep.stats.bytes_dropped == 6 + 80


def test_partial_frame_waits_for_the_rest() -> None:
    data = companion().encode_att_pos_mocap(1.0, (1, 2, 3), (0, 0, 0, 1))
    ep = mv.VehicleEndpoint()
    assert ep.feed(data[:20]) == []
    assert ep.buffered_bytes == 20
    (pose,) = ep.feed(data[20:])
    assert pose.p_w_m == (1.0, 2.0, 3.0) and ep.buffered_bytes == 0


def test_corrupt_frame_is_dropped_and_the_next_decoded() -> None:
    v = mv.VehicleEndpoint()
    bad = bytearray(v.encode_heartbeat(0, False))
    bad[12] ^= 0x10
    good = v.encode_extended_sys_state(mv.LandedState.ON_GROUND)
    with pytest.raises(common.MAVError):  # the reference parser agrees the frame is bad
        reference_parse(bytes(bad))
    ep = mv.CompanionEndpoint()
    events = ep.feed(bytes(bad) + good)
    assert events == [mv.LandedStateReport(1, 1, mv.LandedState.ON_GROUND)]
    assert (ep.stats.frames_bad, ep.stats.bytes_dropped) == (1, len(bad))


def test_other_dialect_message_is_counted_and_skipped() -> None:
    apm = ardupilotmega.MAVLink(None, 1, 1)
    ahrs = apm.ahrs_encode(0.1, 0.2, 0.3, 0.0, 0.0, 0.01, 0.02).pack(apm)
    assert ardupilotmega.MAVLINK_MSG_ID_AHRS not in common.mavlink_map
    hb = apm.heartbeat_encode(2, 3, 1, 4, 4).pack(apm)
    ep = mv.CompanionEndpoint()
    (event,) = ep.feed(ahrs + hb)
    assert isinstance(event, mv.Heartbeat) and event.mode_name == "GUIDED"
    assert (ep.stats.frames_unknown, ep.stats.bytes_dropped) == (1, len(ahrs))


def test_parser_failure_resets_instead_of_raising(monkeypatch: pytest.MonkeyPatch) -> None:
    ep = mv.CompanionEndpoint()

    def boom(_: bytes) -> None:
        raise IndexError("simulated pymavlink bug")

    monkeypatch.setattr(ep._rx, "parse_char", boom)
    assert ep.feed(b"\xfd\x09\x00") == []
    assert ep.stats.parser_resets >= 1
    (hb,) = ep.feed(RUST_HEARTBEAT_V2)
    assert isinstance(hb, mv.Heartbeat)


# --- local misuse -----------------------------------------------------------------------------


@pytest.mark.parametrize("data", ["fd09", None, 42, [0xFD]])
def test_feed_rejects_non_bytes(data: object) -> None:
    with pytest.raises(mv.MavlinkCodecError, match="expected bytes"):
        mv.CompanionEndpoint().feed(data)  # type: ignore[arg-type]


BAD_CALLS: dict[str, Callable[[], bytes]] = {
    "nan_position": lambda: companion().encode_att_pos_mocap(0, (NAN, 0, 0), (0, 0, 0, 1)),
    "short_position": lambda: companion().encode_att_pos_mocap(0, (0, 0), (0, 0, 0, 1)),
    "text_position": lambda: companion().encode_att_pos_mocap(0, "abc", (0, 0, 0, 1)),
    "zero_quaternion": lambda: companion().encode_att_pos_mocap(0, (0, 0, 0), (0, 0, 0, 0)),
    "negative_time": lambda: companion().encode_vision_position_estimate(
        -1, (0, 0, 0), (0, 0, 0, 1)
    ),
    "short_covariance": lambda: companion().encode_att_pos_mocap(0, (0, 0, 0), (0, 0, 0, 1), [0]),
    "inf_velocity": lambda: companion().encode_velocity_body((math.inf, 0, 0)),
    "nan_yaw_rate": lambda: companion().encode_velocity_world((0, 0, 0), NAN),
    "eight_params": lambda: companion().encode_command_long(400, [0] * 8),
    "big_command": lambda: companion().encode_command_long(70000),
    "mode_300": lambda: companion().encode_set_mode_px4(300),
    "battery_150": lambda: mv.VehicleEndpoint().encode_sys_status(150),
    "voltage_none_str": lambda: mv.VehicleEndpoint().encode_sys_status(50, "x"),  # type: ignore[arg-type]
    "landed_999": lambda: mv.VehicleEndpoint().encode_extended_sys_state(999),  # type: ignore[arg-type]
    "lat_100": lambda: mv.VehicleEndpoint().encode_global_position_int(
        0, 100, 0, 0, 0, (0, 0, 0), 0
    ),
    "fast_gpi": lambda: mv.VehicleEndpoint().encode_global_position_int(
        0, 0, 0, 0, 0, (400, 0, 0), 0
    ),
    "status_300": lambda: mv.VehicleEndpoint().encode_heartbeat(0, False, system_status=300),
    "ack_result_unknown": lambda: mv.VehicleEndpoint().encode_command_ack(
        400, mv.MavResult.UNKNOWN
    ),
    "system_id_0": lambda: mv.CompanionEndpoint(system_id=0).encode_heartbeat(),
    "component_256": lambda: mv.VehicleEndpoint(component_id=256).encode_heartbeat(0, False),
    "target_str": lambda: mv.CompanionEndpoint(target_system="1").encode_land(),  # type: ignore[arg-type]
}


@pytest.mark.parametrize("name", sorted(BAD_CALLS))
def test_encoder_misuse_raises_codec_error(name: str) -> None:
    with pytest.raises(mv.MavlinkCodecError) as info:
        BAD_CALLS[name]()
    assert isinstance(info.value, CodecError) and isinstance(info.value, ValueError)
    assert str(info.value)


def test_module_stays_sans_io() -> None:
    """Every module of the codec package (it may be a package or one module)."""
    root = Path(mv.__file__)
    files = sorted(root.parent.rglob("*.py")) if root.name == "__init__.py" else [root]
    imported: set[str] = set()
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                imported |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module)
    roots = {name.split(".")[0] for name in imported}
    assert not roots & {"asyncio", "socket", "time", "yaml", "rich", "select", "threading"}
    assert not any("mavutil" in name for name in imported)
    assert "pymavlink.dialects.v20" in imported


# --- fuzz -------------------------------------------------------------------------------------

FUZZ_CASES = 100_000


def fuzz_corpus() -> list[bytes]:
    gcs, vehicle = companion(), mv.VehicleEndpoint()
    q = (0.1, -0.2, 0.3, 0.9)
    apm = ardupilotmega.MAVLink(None, 1, 1)
    frames = [
        gcs.encode_heartbeat(),
        gcs.encode_att_pos_mocap(1.0, (1, 2, 3), q),
        gcs.encode_vision_position_estimate(1.0, (1, 2, 3), q),
        gcs.encode_velocity_body((1, 0, 0), 0.1),
        gcs.encode_velocity_world((0, 1, 0)),
        gcs.encode_arm(True),
        gcs.encode_set_mode_px4(6),
        vehicle.encode_heartbeat(mv.PX4_CUSTOM_MODE_OFFBOARD, True),
        vehicle.encode_command_ack(400, 0),
        vehicle.encode_local_position_ned(1, (1, 2, 3), (0, 0, 0)),
        vehicle.encode_attitude(1, 0.1, 0.2, 0.3),
        vehicle.encode_sys_status(50, 12.0),
        vehicle.encode_extended_sys_state(mv.LandedState.IN_AIR),
        vehicle.encode_global_position_int(1, 47, 8, 500, 1, (0, 0, 0), 0.5),
        vehicle.encode_autopilot_version(),
        apm.ahrs_encode(0.1, 0.2, 0.3, 0.0, 0.0, 0.01, 0.02).pack(apm),
        RUST_HEARTBEAT_V1,
        RUST_HEARTBEAT_V2,
    ]
    for f in frames[:-3]:
        reference_parse(f)
    return frames


def mutate(rng: np.random.Generator, corpus: list[bytes]) -> bytes:
    frame = bytearray(corpus[int(rng.integers(len(corpus)))])
    kind = int(rng.integers(8))
    if kind == 0:  # truncated
        return bytes(frame[: int(rng.integers(len(frame)))])
    if kind == 1:  # 1..4 bit flips
        for _ in range(int(rng.integers(1, 5))):
            frame[int(rng.integers(len(frame)))] ^= 1 << int(rng.integers(8))
        return bytes(frame)
    if kind == 2:  # random bytes
        return rng.bytes(int(rng.integers(1, 120)))
    if kind == 3:  # a start byte and random rest
        return bytes([0xFD if rng.random() < 0.7 else 0xFE]) + rng.bytes(int(rng.integers(300)))
    if kind == 4:  # header fields rewritten: length, incompat flags (signed), message id
        frame[int(rng.choice([1, 2, 3, 7, 8, 9]))] = int(rng.integers(256))
        return bytes(frame)
    if kind == 5:  # a byte inserted or deleted
        i = int(rng.integers(len(frame)))
        if rng.random() < 0.5:
            del frame[i]
        else:
            frame.insert(i, int(rng.integers(256)))
        return bytes(frame)
    if kind == 6:  # payload bytes randomised, CRC recomputed: valid frames with wild values
        payload = rng.bytes(frame[1]) if frame[0] == 0xFD else b""
        if payload:
            frame[10 : 10 + len(payload)] = payload
            msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
            extra = common.mavlink_map[msg_id].crc_extra if msg_id in common.mavlink_map else 0
            crc = x25crc(bytes(frame[1 : 10 + len(payload)]) + bytes([extra])).crc
            frame[10 + len(payload) : 12 + len(payload)] = struct.pack("<H", crc)
        return bytes(frame)
    return bytes(frame) + rng.bytes(int(rng.integers(1, 40)))  # trailing junk


ALLOWED = (
    mv.Heartbeat,
    mv.CommandAck,
    mv.LocalPosition,
    mv.Attitude,
    mv.BatteryStatus,
    mv.LandedStateReport,
    mv.VelocitySetpoint,
    mv.CommandLong,
    mv.MocapPose,
)


def test_fuzz_never_raises() -> None:
    rng = np.random.default_rng(20240601)
    corpus = fuzz_corpus()
    stream_ep = mv.VehicleEndpoint()  # carries state across cases, like a long-lived link
    started = time.perf_counter()
    n_events = 0
    for i in range(FUZZ_CASES):
        data = mutate(rng, corpus)
        ep = stream_ep if i % 2 else mv.CompanionEndpoint()
        try:
            events = ep.feed(data)
        except mv.MavlinkCodecError:
            events = []  # allowed by contract, though feed never raises on bytes
        for event in events:
            assert isinstance(event, ALLOWED) or (
                isinstance(event, common.MAVLink_message)
                and not isinstance(event, (common.MAVLink_bad_data, common.MAVLink_unknown))
            )
        n_events += len(events)
        assert ep.buffered_bytes < mv.MAX_FRAME_BYTES
    elapsed = time.perf_counter() - started
    assert n_events > FUZZ_CASES // 10  # the mutations still reach the decoders
    assert stream_ep.stats.frames_bad > 0 and stream_ep.stats.frames_unknown > 0
    assert elapsed < 60.0, f"fuzz took {elapsed:.1f} s"
