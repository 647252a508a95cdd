"""What the vehicle reported: the view updated from decoded messages, and nothing else.

Messages are encoded by the codec's VehicleEndpoint (or pymavlink, for what it will not send:
NaN, an absurd battery) and decoded by the DatagramParser, as the session receives them."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import (
    COPTER_MODE_GUIDED,
    COPTER_MODE_LAND,
    PX4_CUSTOM_MODE_OFFBOARD,
    CompanionEndpoint,
    LandedState,
    VehicleEndpoint,
    px4_custom_mode,
)
from mocapnav.codecs.mavlink.session_events import SessionStats
from mocapnav.codecs.mavlink.vehicle_view import (
    CONNECTED_TIMEOUT_S,
    GROUND_ALT_M,
    HeartbeatNews,
    VehicleView,
)
from mocapnav.codecs.mavlink.wire import DatagramParser


def decoded(data: bytes) -> object:
    (msg,), junk = DatagramParser().feed(data)
    assert not junk
    return msg


class Sky:
    """A view and the vehicle (system 1) it watches."""

    def __init__(self, autopilot: int = mavcommon.MAV_AUTOPILOT_PX4) -> None:
        self.stats = SessionStats()
        self.view = VehicleView(self.stats)
        self.v = VehicleEndpoint(1, 1, autopilot=autopilot)
        self.raw = mavcommon.MAVLink(None, srcSystem=1, srcComponent=1)

    def heartbeat(self, custom_mode: int = 0, armed: bool = False, t_s: float = 0.0,
                  vehicle: VehicleEndpoint | None = None) -> HeartbeatNews:
        hb = decoded((vehicle or self.v).encode_heartbeat(custom_mode, armed))
        return self.view.on_heartbeat(hb, t_s)   # type: ignore[arg-type]

    def tell(self, data: bytes) -> None:
        self.view.on_telemetry(decoded(data))

    def at(self, z_m: float) -> None:
        self.tell(self.v.encode_local_position_ned(0.0, (0.0, 0.0, z_m), (0.0, 0.0, 0.0)))


def test_the_first_heartbeat_names_the_target_and_others_are_foreign() -> None:
    sky = Sky()
    assert sky.view.target is None and not sky.view.connected(0.0)
    assert sky.heartbeat(t_s=1.0) is HeartbeatNews.FIRST
    assert sky.view.target == (1, 1) and sky.view.is_target(1) and not sky.view.is_target(2)
    assert sky.heartbeat(t_s=2.0) is HeartbeatNews.AGAIN
    assert sky.heartbeat(t_s=2.5, vehicle=VehicleEndpoint(2, 1)) is HeartbeatNews.FOREIGN
    companion = decoded(CompanionEndpoint(7, 191).encode_heartbeat())   # autopilot invalid
    assert sky.view.on_heartbeat(companion, 2.6) is HeartbeatNews.FOREIGN  # type: ignore[arg-type]
    assert sky.stats.heartbeats == 2 and sky.stats.foreign == 2
    assert sky.view.heartbeat_t_s == 2.0      # foreign heartbeats keep nobody connected


def test_connected_ends_three_heartbeat_periods_after_the_last() -> None:
    sky = Sky()
    sky.heartbeat(t_s=10.0)
    assert sky.view.connected(10.0 + CONNECTED_TIMEOUT_S - 0.01)
    assert not sky.view.connected(10.0 + CONNECTED_TIMEOUT_S)


def test_an_accepted_command_is_believed_until_the_next_heartbeat() -> None:
    sky = Sky()
    sky.heartbeat(armed=False)
    assert not sky.view.armed() and not sky.view.guided()
    sky.view.assume_armed(True)
    sky.view.assume_guided()
    assert sky.view.armed() and sky.view.guided()
    sky.heartbeat(armed=False, t_s=1.0)          # the vehicle says otherwise: it wins
    assert not sky.view.armed() and not sky.view.guided()
    sky.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=True, t_s=2.0)
    assert sky.view.armed() and sky.view.guided()


def test_landing_mode_per_flavour() -> None:
    px4 = Sky()
    px4.heartbeat(px4_custom_mode(4, 6))               # AUTO.LAND
    assert px4.view.landing_mode()
    px4.heartbeat(px4_custom_mode(4, 3), t_s=1.0)      # AUTO.LOITER
    assert not px4.view.landing_mode()
    copter = Sky(mavcommon.MAV_AUTOPILOT_ARDUPILOTMEGA)
    copter.heartbeat(COPTER_MODE_LAND)
    assert copter.view.landing_mode()
    copter.heartbeat(COPTER_MODE_GUIDED, t_s=1.0)
    assert not copter.view.landing_mode() and copter.view.guided()


def test_telemetry_updates_the_view() -> None:
    sky = Sky()
    sky.heartbeat(armed=True)
    sky.at(0.5)
    assert sky.view.altitude_m() == pytest.approx(0.5)
    sky.tell(sky.v.encode_extended_sys_state(LandedState.IN_AIR))
    assert sky.view.landed is LandedState.IN_AIR and not sky.view.on_ground()
    sky.tell(sky.v.encode_sys_status(76))
    assert sky.view.battery_pct == 76.0
    assert not sky.view.origin_known
    sky.tell(sky.v.encode_gps_global_origin(47.4, 8.5, 488.0))
    assert sky.view.origin_known


@pytest.mark.parametrize("z_m", [math.nan, math.inf, -math.inf, 5000.0])
def test_an_implausible_altitude_is_ignored(z_m: float) -> None:
    sky = Sky()
    sky.at(0.3)
    sky.tell(sky.raw.local_position_ned_encode(0, 0.0, 0.0, -z_m, 0.0, 0.0, 0.0).pack(sky.raw))
    assert sky.view.altitude_m() == pytest.approx(0.3) and sky.stats.implausible == 1


@pytest.mark.parametrize("remaining", [101, 127])
def test_an_implausible_battery_is_ignored(remaining: int) -> None:
    sky = Sky()
    sky.tell(sky.v.encode_sys_status(50))
    sky.tell(sky.raw.sys_status_encode(0, 0, 0, 0, 11000, -1, remaining, 0, 0, 0, 0, 0, 0)
             .pack(sky.raw))
    assert sky.view.battery_pct == 50.0 and sky.stats.implausible == 1


def test_not_sent_battery_leaves_the_last_value() -> None:
    sky = Sky()
    sky.tell(sky.v.encode_sys_status(50))
    sky.tell(sky.v.encode_sys_status(None))
    assert sky.view.battery_pct == 50.0 and sky.stats.implausible == 0


def test_heights_count_from_the_ground_and_the_mocap_stands_in() -> None:
    sky = Sky()
    sky.view.on_pose_height(0.2)                   # no LOCAL_POSITION_NED yet: the mocap's
    assert sky.view.altitude_m() == pytest.approx(0.2)
    sky.view.set_ground_here()
    assert sky.view.altitude_m() == pytest.approx(0.0)
    sky.at(1.2)                                    # the vehicle's own altitude wins
    assert sky.view.altitude_m() == pytest.approx(1.0)


def test_on_ground_from_the_landed_state_or_the_height() -> None:
    sky = Sky()
    sky.heartbeat(armed=False)
    assert sky.view.on_ground()                    # disarmed, nothing else known
    sky.heartbeat(armed=True, t_s=1.0)
    sky.at(GROUND_ALT_M / 2)
    assert sky.view.on_ground()                    # armed, low, no landed state
    sky.at(GROUND_ALT_M * 3)
    assert not sky.view.on_ground()
    sky.tell(sky.v.encode_extended_sys_state(LandedState.ON_GROUND))
    assert not sky.view.on_ground()                # the fresher altitude wins while armed
    sky.at(0.0)
    assert sky.view.on_ground()
    sky.tell(sky.v.encode_extended_sys_state(LandedState.TAKEOFF))
    assert not sky.view.on_ground()                # taking off is not on the ground
