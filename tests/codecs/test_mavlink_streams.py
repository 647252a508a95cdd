"""The session's fixed-rate outputs alone: the grids, the pause, the pose rules."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import CompanionEndpoint
from mocapnav.codecs.mavlink.session_events import Outbox, SessionStats, StreamChanged
from mocapnav.codecs.mavlink.streams import (
    HEARTBEAT_PERIOD_S,
    POSE_GAP_RESET_S,
    POSE_STALE_S,
    SETPOINT_PERIOD_S,
    PositionMessage,
    Setpoint,
    Streams,
    pose_covariance,
)
from mocapnav.core.types import BodyPose

RATE_HZ = 20.0
POSE = BodyPose("drone", (1.0, 2.0, 0.5), (0.0, 0.0, 0.0, 1.0), 0.0)


class Desk:
    def __init__(self, setpoint: Setpoint = ((0.0, 0.0, 0.0), 0.0)) -> None:
        self.out = Outbox(SessionStats())
        self.out.live = True
        self.setpoint = setpoint
        self.streams = Streams(CompanionEndpoint(255, 191), self.out, lambda: self.setpoint,
                               PositionMessage.VISION_POSITION_ESTIMATE, RATE_HZ,
                               pose_covariance((1e-4, 2e-4, 3e-4), 1e-4))
        self.log: list[tuple[float, mavcommon.MAVLink_message]] = []

    def run(self, t_end_s: float, step_s: float = 0.001) -> None:
        """Tick at every deadline up to ``t_end_s`` (as the session's caller would)."""
        parser = mavcommon.MAVLink(None)
        while (ds := self.streams.deadlines_s()) and min(ds) <= t_end_s:
            t = min(ds)
            self.streams.tick(t)
            for data in self.out.take_frames():
                (msg,) = parser.parse_buffer(data)
                self.log.append((t, msg))

    def times(self, kind: str) -> list[float]:
        return [t for t, m in self.log if m.get_type() == kind]


def test_heartbeats_from_the_start_on_their_grid() -> None:
    d = Desk()
    d.streams.start(10.0)
    assert len(d.out.take_frames()) == 1            # the first heartbeat at once
    d.run(13.5)
    assert d.times("HEARTBEAT") == pytest.approx([11.0, 12.0, 13.0])
    assert d.times("SET_POSITION_TARGET_LOCAL_NED") == []   # the stream is off


def test_the_setpoint_stream_on_off_and_paused() -> None:
    d = Desk(((0.2, 0.0, 0.0), 0.1))
    d.streams.start(0.0)
    d.out.take_frames()
    d.streams.catch_up(0.33)
    d.streams.switch(True, 0.33)
    assert len(d.out.take_frames()) == 1            # one setpoint at once
    assert d.out.take_events() == [StreamChanged(0.33, True)]
    d.run(0.5)
    sp = d.times("SET_POSITION_TARGET_LOCAL_NED")
    assert sp == pytest.approx([0.35, 0.40, 0.45, 0.50])   # on the grid, not from 0.33
    d.streams.paused = True
    d.run(0.7)
    assert d.times("SET_POSITION_TARGET_LOCAL_NED") == sp
    d.streams.catch_up(0.71)            # before the input that resumes it, as the session does
    d.streams.paused = False
    d.run(0.81)
    assert d.times("SET_POSITION_TARGET_LOCAL_NED")[-2:] == pytest.approx([0.75, 0.8])
    d.streams.switch(False, 0.8)
    assert d.out.take_events() == [StreamChanged(0.8, False)]
    assert d.streams.deadlines_s() == [pytest.approx(1.0)]    # only the heartbeat
    assert d.out.stats.setpoints == 7


def test_a_late_tick_skips_the_missed_ones() -> None:
    d = Desk()
    d.streams.start(0.0)
    d.streams.switch(True, 0.0)
    d.out.take_frames()
    d.streams.tick(0.05 + 3.5 * SETPOINT_PERIOD_S)      # woken late: one setpoint, no burst
    assert len(d.out.take_frames()) == 1
    assert min(d.streams.deadlines_s()) == pytest.approx(0.05 + 4 * SETPOINT_PERIOD_S +
                                                         SETPOINT_PERIOD_S * 0.5)


def test_the_pose_at_its_rate_until_stale() -> None:
    d = Desk()
    d.streams.start(0.0)
    d.out.take_frames()
    d.streams.track(POSE, 0.0)
    d.run(0.5)
    poses = [m for t, m in d.log if m.get_type() == "VISION_POSITION_ESTIMATE"]
    times = d.times("VISION_POSITION_ESTIMATE")
    assert times == pytest.approx([1 / RATE_HZ, 2 / RATE_HZ])   # then older than POSE_STALE_S
    assert max(times) <= POSE_STALE_S
    assert (poses[0].x, poses[0].y, poses[0].z) == pytest.approx((2.0, 1.0, -0.5))  # NED
    assert poses[0].covariance[0] == pytest.approx(2e-4)       # NED x is ENU y
    assert poses[0].reset_counter == 0


def test_a_pose_back_after_a_gap_resets_and_an_untracked_or_older_one_is_ignored() -> None:
    d = Desk()
    d.streams.track(POSE, 1.0)
    d.streams.track(BodyPose("drone", (9.0, 9.0, 9.0), (0.0, 0.0, 0.0, 1.0), 0.0, False), 1.1)
    d.streams.track(BodyPose("drone", (8.0, 8.0, 8.0), (0.0, 0.0, 0.0, 1.0), 0.0), 0.9)
    d.streams.track(POSE, 1.0 + POSE_GAP_RESET_S + 0.01)
    assert d.out.stats.position_resets == 1
    d.streams.start(1.0 + POSE_GAP_RESET_S + 0.01)
    d.out.take_frames()
    d.run(1.0 + POSE_GAP_RESET_S + 0.08)
    sent = [m for _t, m in d.log if m.get_type() == "VISION_POSITION_ESTIMATE"]
    assert len(sent) == 1
    assert all(m.reset_counter == 1 and m.x == pytest.approx(2.0) for m in sent)


def test_a_setpoint_the_wire_cannot_carry_goes_out_as_zero_with_a_warning() -> None:
    d = Desk(((float("nan"), 0.0, 0.0), 0.0))
    d.streams.start(0.0)
    d.out.take_frames()
    d.streams.switch(True, 0.0)
    (data,) = d.out.take_frames()
    (msg,) = mavcommon.MAVLink(None).parse_buffer(data)
    assert (msg.vx, msg.vy, msg.vz) == (0.0, 0.0, 0.0)
    assert any(getattr(e, "kind", "") == "warning" for e in d.out.take_events())
    assert HEARTBEAT_PERIOD_S > SETPOINT_PERIOD_S
