"""The simulated autopilot's MAVLink side without an event loop: a ground station's datagrams
packed by pymavlink are fed with a sender and a time, the replies parsed by pymavlink, and the
streams' timing read from the times the test feeds."""

from __future__ import annotations

import math

import pytest
from mavlink_helpers import make_sim
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import DatagramParser, MavCmd, MavResult, enu_to_ned, px4_custom_mode
from mocapnav.sim.autopilot import CLIENT_TIMEOUT_S, PX4_PARAMS, SimAutopilot
from mocapnav.sim.model import ardupilot as apm

M = mavcommon
GCS = ("127.0.0.1", 14555)
QGC = ("127.0.0.1", 14550)
FLAG = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class Station:
    """A pymavlink ground station that never touches a socket."""

    def __init__(self, system_id: int = 255) -> None:
        self.mav = M.MAVLink(None, srcSystem=system_id, srcComponent=190)

    def pack(self, *msgs) -> bytes:
        return b"".join(m.pack(self.mav) for m in msgs)

    def command(self, command: int, *params: float, target: int = 1) -> bytes:
        p = list(params) + [0.0] * (7 - len(params))
        return self.pack(self.mav.command_long_encode(target, 1, command, 0, *p))

    def vision(self, p_w_m=(0.0, 0.0, 0.0)) -> bytes:
        x, y, z = enu_to_ned(p_w_m)
        return self.pack(self.mav.vision_position_estimate_encode(
            0, x, y, z, 0.0, 0.0, math.pi / 2, [0.01] + [0.0] * 20, 0))


def parse(out: list[tuple[bytes, tuple[str, int]]]) -> list[tuple[object, tuple[str, int]]]:
    """(pymavlink message, destination) of every datagram, each parsed on its own."""
    rows = []
    for data, addr in out:
        rx = M.MAVLink(None)
        msgs = rx.parse_buffer(data) or []
        assert len(msgs) == 1, data.hex()        # one message per datagram, all valid
        rows.append((msgs[0], addr))
    return rows


def kinds(rows, to=None) -> list[str]:
    return [m.get_type() for m, a in rows if to is None or a == to]


def px4(**kw) -> SimAutopilot:
    kw.setdefault("settle_s", 0.0)        # ready at once: these test other rules
    return SimAutopilot(make_sim("px4"), **kw)


def run_timer(ap: SimAutopilot, until_s: float, log: list) -> None:
    """Call the timer at every deadline it asks for, up to ``until_s`` (exclusive)."""
    while (t := max(ap.next_deadline_s(), ap.sim.t_s + ap.t0_s)) < until_s:
        log.extend((t, m, a) for m, a in parse(ap.handle_timer(t)))


def test_a_new_client_gets_a_heartbeat_and_its_answers_alone() -> None:
    ap = px4(destinations=[QGC])
    gs = Station()
    rows = parse(ap.feed(gs.pack(gs.mav.heartbeat_encode(6, 8, 0, 0, 0)), GCS, 0.0))
    assert kinds(rows) == ["HEARTBEAT"] and rows[0][1] == GCS
    assert rows[0][0].autopilot == M.MAV_AUTOPILOT_PX4
    assert ap.clients == [GCS] and ap.stats.companion_heartbeats == 1
    # arming without a fused position: the ack to the asker, the text to everyone
    out = ap.feed(gs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0), GCS, 0.1)
    rows = parse(out)
    # ... and PX4's two events (the failed check, the denial) to everyone: EVENT is not in
    # pymavlink's common dialect (UNKNOWN_410 to it), our codec reads it
    assert [(m.get_type(), a) for m, a in rows] == [
        ("COMMAND_ACK", GCS), ("STATUSTEXT", QGC), ("STATUSTEXT", GCS),
        ("UNKNOWN_410", QGC), ("UNKNOWN_410", GCS), ("UNKNOWN_410", QGC),
        ("UNKNOWN_410", GCS)]
    assert rows[0][0].result == MavResult.TEMPORARILY_REJECTED
    assert rows[0][0].target_system == 255
    assert rows[1][0].text == "Preflight Fail: No valid local position estimate"
    events = [DatagramParser().feed(d)[0][0] for d, a in out[3:] if a == GCS]
    assert [(e.text, e.sequence) for e in events] == [
        ("No valid local position estimate", 65526),
        ("Arming denied: Resolve system health failures first", 65527)]
    assert ap.stats.refusals[-1][1:3] == (MavCmd.COMPONENT_ARM_DISARM, "TEMPORARILY_REJECTED")


def test_streams_run_on_the_fed_time_and_follow_set_message_interval() -> None:
    ap = px4()
    gs = Station()
    ap.feed(gs.pack(gs.mav.heartbeat_encode(6, 8, 0, 0, 0)), GCS, 0.0)
    log: list = []
    run_timer(ap, 1.99, log)
    att = [t for t, m, _ in log if m.get_type() == "ATTITUDE"]
    assert len(att) == 60 and att[0] == 0.0
    assert all(b - a == pytest.approx(1 / 30) for a, b in zip(att, att[1:]))
    assert [t for t, m, _ in log if m.get_type() == "HEARTBEAT"] == pytest.approx([0.0, 1.0])
    assert not [m for _, m, _ in log if m.get_type() == "LOCAL_POSITION_NED"]  # no position
    assert ap.sim.t_s == pytest.approx(max(t for t, _, _ in log))   # caught up on each tick
    # 10 Hz from now on; BATTERY_STATUS off
    for msg_id, us in ((M.MAVLINK_MSG_ID_ATTITUDE, 100_000),
                       (M.MAVLINK_MSG_ID_BATTERY_STATUS, -1)):
        rows = parse(ap.feed(gs.command(MavCmd.SET_MESSAGE_INTERVAL, msg_id, us), GCS, 2.0))
        assert rows[0][0].result == MavResult.ACCEPTED
    assert ap.rate_hz(M.MAVLINK_MSG_ID_ATTITUDE) == 10.0
    assert ap.next_deadline_s() <= 2.0                  # the restarted stream is due now
    log = []
    run_timer(ap, 3.99, log)
    att = [t for t, m, _ in log if m.get_type() == "ATTITUDE"]
    assert att[0] == 2.0 and len(att) == 20
    assert all(b - a == pytest.approx(0.1) for a, b in zip(att, att[1:]))
    assert not [m for _, m, _ in log if m.get_type() == "BATTERY_STATUS"]
    # an unknown message is refused, nothing changes
    rows = parse(ap.feed(gs.command(MavCmd.SET_MESSAGE_INTERVAL, 9999, 1000), GCS, 4.0))
    assert rows[0][0].result == MavResult.UNSUPPORTED


def test_a_late_timer_skips_ahead_instead_of_bursting() -> None:
    ap = px4(destinations=[QGC])
    ap.handle_timer(0.0)
    rows = parse(ap.handle_timer(0.5))        # 14 attitude ticks missed: one is sent
    assert kinds(rows).count("ATTITUDE") == 1
    assert ap.next_deadline_s() == pytest.approx(0.5 + 1 / 30)


def test_vision_fuses_then_arms_and_local_position_streams() -> None:
    ap = px4(t0_s=100.0)                       # the clock reads 100 s at simulator time 0
    gs = Station()
    assert parse(ap.feed(gs.vision((0.5, 0.0, 0.0)), GCS, 100.2))[0][0].get_type() == "HEARTBEAT"
    assert ap.stats.vision_poses == ap.stats.fused == 1
    assert ap.sim.t_s == pytest.approx(0.2)
    rows = parse(ap.feed(gs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0), GCS, 100.25))
    assert kinds(rows) == ["COMMAND_ACK", "STATUSTEXT"] and rows[0][0].result == 0
    rows = parse(ap.handle_timer(100.3))
    hb = next(m for m, _ in rows if m.get_type() == "HEARTBEAT")
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == px4_custom_mode(4, 3)             # AUTO.LOITER
    assert "LOCAL_POSITION_NED" in kinds(rows) and "HOME_POSITION" in kinds(rows)
    # ATT_POS_MOCAP is counted, not fused by PX4
    ap.feed(gs.pack(gs.mav.att_pos_mocap_encode(0, [1, 0, 0, 0], 0, 0, 0, [math.nan] * 21)),
            GCS, 100.35)
    assert ap.stats.att_pos_mocap == 1 and ap.stats.fused == 1
    # the clock offset: TIMESYNC answers in simulator time
    rows = parse(ap.feed(gs.pack(gs.mav.timesync_encode(0, 777)), GCS, 100.5))
    assert (rows[0][0].tc1, rows[0][0].ts1) == (500_000_000, 777)


def test_parameters_list_read_and_set() -> None:
    ap = px4()
    gs = Station()
    ap.feed(gs.pack(gs.mav.heartbeat_encode(6, 8, 0, 0, 0)), GCS, 0.0)
    rows = parse(ap.feed(gs.pack(gs.mav.param_request_list_encode(1, 1)), GCS, 0.1))
    names = [m.param_id for m, _ in rows]
    assert names == sorted(s.name for s in PX4_PARAMS)
    assert [m.param_index for m, _ in rows] == list(range(len(PX4_PARAMS)))
    assert {m.param_count for m, _ in rows} == {len(PX4_PARAMS)}
    rows = parse(ap.feed(gs.pack(gs.mav.param_set_encode(
        1, 1, b"MPC_XY_VEL_MAX", 1.25, M.MAV_PARAM_TYPE_REAL32)), GCS, 0.2))
    assert [(m.param_id, m.param_value) for m, _ in rows] == [("MPC_XY_VEL_MAX", 1.25)]
    assert ap.sim.vehicle.p.v_max_xy_mps == 1.25 and ap.stats.params_set == 1
    rows = parse(ap.feed(gs.pack(gs.mav.param_set_encode(        # out of range: unchanged
        1, 1, b"MPC_XY_VEL_MAX", -3.0, M.MAV_PARAM_TYPE_REAL32)), GCS, 0.3))
    assert rows[0][0].param_value == 1.25 and ap.stats.params_set == 1
    assert ap.feed(gs.pack(gs.mav.param_set_encode(
        1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)), GCS, 0.4) == []


def test_junk_foreign_targets_and_concatenated_messages() -> None:
    ap = px4()
    gs = Station()
    ap.feed(gs.pack(gs.mav.heartbeat_encode(6, 8, 0, 0, 0)), GCS, 0.0)
    assert ap.feed(b"\xfd\x09\x00\x00junk that is no frame at all", GCS, 0.1) == []
    assert ap.stats.malformed == 1
    assert ap.feed(gs.command(MavCmd.NAV_LAND, target=7), GCS, 0.2) == []
    assert ap.stats.not_for_us == 1
    both = gs.pack(gs.mav.ping_encode(42, 7, 0, 0), gs.mav.timesync_encode(0, 5))
    rows = parse(ap.feed(both + b"\x00trailing", GCS, 0.3))
    assert kinds(rows) == ["PING", "TIMESYNC"] and ap.stats.malformed == 2


def test_silent_clients_are_forgotten_by_the_timer() -> None:
    ap = px4(destinations=[QGC])
    gs = Station()
    ap.feed(gs.pack(gs.mav.heartbeat_encode(6, 8, 0, 0, 0)), GCS, 0.0)
    rows = parse(ap.handle_timer(CLIENT_TIMEOUT_S - 0.1))
    assert {a for _, a in rows} == {QGC, GCS}
    rows = parse(ap.handle_timer(CLIENT_TIMEOUT_S + 0.1))
    assert ap.clients == [] and {a for _, a in rows} == {QGC}


def test_ardupilot_needs_an_origin_to_arm_in_guided() -> None:
    ap = SimAutopilot(make_sim("ardupilot"), flavour="ardupilot", settle_s=0.0)
    gs = Station()
    rows = parse(ap.feed(gs.command(MavCmd.DO_SET_MODE, FLAG, apm.GUIDED), GCS, 0.0))
    assert kinds(rows) == ["HEARTBEAT", "COMMAND_ACK"] and rows[1][0].result == 0
    assert rows[0][0].autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    ap.feed(gs.vision(), GCS, 0.1)
    rows = parse(ap.feed(gs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0), GCS, 0.2))
    assert rows[0][0].result == MavResult.FAILED
    assert rows[1][0].text == "Arm: AHRS: waiting for home"
    rows = parse(ap.feed(gs.pack(gs.mav.set_gps_global_origin_encode(
        1, 473977420, 85455940, 488000, 0)), GCS, 0.3))
    assert [(m.get_type(), a) for m, a in rows] == [("GPS_GLOBAL_ORIGIN", GCS),
                                                     ("STATUSTEXT", GCS), ("STATUSTEXT", GCS)]
    assert [m.text for m, _ in rows[1:]] == ["EKF3 IMU0 origin set", "Field Elevation Set: 0m"]
    ap.feed(gs.vision(), GCS, 0.35)
    rows = parse(ap.feed(gs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0), GCS, 0.4))
    assert rows[0][0].result == MavResult.ACCEPTED and rows[1][0].text == "Arming motors"
    hb = next(m for m, _ in parse(ap.handle_timer(0.5)) if m.get_type() == "HEARTBEAT")
    assert hb.custom_mode == apm.GUIDED and hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED
