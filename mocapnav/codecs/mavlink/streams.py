"""The session's fixed-rate outputs: HEARTBEAT, the velocity-setpoint stream and the external
position, each on its own drift-free grid (:func:`mocapnav.core.schedule.next_due_s`).

- HEARTBEAT every ``HEARTBEAT_PERIOD_S`` (onboard controller), always.
- SET_POSITION_TARGET_LOCAL_NED (BODY_NED, velocity + yaw rate) every ``SETPOINT_PERIOD_S``
  while the stream is on and not paused; what it carries is asked of ``setpoint()`` at each
  tick (the sequences decide it).
- VISION_POSITION_ESTIMATE, ODOMETRY or ATT_POS_MOCAP at ``position_rate_hz`` from the latest
  tracked pose, with the mocap's measurement variances as covariance; a pose older than
  ``POSE_STALE_S`` is not repeated, and one back after more than ``POSE_GAP_RESET_S``
  increments ``reset_counter``.

Another stream (e.g. a telemetry-interval request) is one more :class:`Periodic` row.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeAlias

from mocapnav.codecs.mavlink.constants import MavlinkCodecError
from mocapnav.codecs.mavlink.deadlines import TIMER_SLACK_S, reached
from mocapnav.codecs.mavlink.peers import CompanionEndpoint
from mocapnav.codecs.mavlink.session_events import Outbox, StreamChanged
from mocapnav.core.schedule import next_due_s
from mocapnav.core.types import BodyPose

HEARTBEAT_PERIOD_S = 1.0
"""The MAVLink heartbeat protocol rate; PX4 drops a companion silent for a few seconds."""

SETPOINT_PERIOD_S = 0.05
"""20 Hz: PX4 wants > 2 Hz; ten times that keeps one lost datagram from tripping the failsafe."""

POSITION_RATE_HZ = 30.0
"""External-position rate: PX4's EKF2 wants 30-50 Hz ("if the rate is too low, EKF2 will not
fuse"), ArduPilot 4 Hz or more; the mocap's 120 Hz would only load the radio link."""

POSE_STALE_S = 0.1
"""A pose older than this is not sent again: the mocap lost the drone, and repeating the last
pose would tell the autopilot it is not moving."""

POSE_GAP_RESET_S = 0.5
"""A pose back after a gap longer than this increments reset_counter (the autopilot then resets
its vision fusion rather than rejecting the jump)."""

POSE_VAR_XYZ_M2 = (1e-4, 1e-4, 1e-4)
POSE_VAR_ATTITUDE_RAD2 = 1e-4
"""Default measurement variances (the estimator's default 0.01 m / 0.01 rad sigmas)."""

Setpoint: TypeAlias = tuple[tuple[float, float, float], float]
"""A body-FLU velocity (m/s) and a yaw rate about z up (rad/s)."""

ZERO_SETPOINT: Setpoint = ((0.0, 0.0, 0.0), 0.0)


class PositionMessage(enum.Enum):
    """How the external position reaches the autopilot."""

    VISION_POSITION_ESTIMATE = "vision_position_estimate"
    ODOMETRY = "odometry"
    ATT_POS_MOCAP = "att_pos_mocap"


@dataclass(slots=True)
class Periodic:
    """An output on the grid ``first + n * period_s`` while ``active()``; like
    :class:`mocapnav.aio.clock.Ticker`, a late tick skips the missed ones."""

    period_s: float
    emit: Callable[[float], None]
    active: Callable[[], bool]
    next_s: float = math.inf

    def tick(self, now_s: float) -> None:
        if not reached(now_s, self.next_s):
            return
        if not self.active():
            self.catch_up(now_s)
            return
        self.emit(now_s)
        self.next_s = next_due_s(self.next_s, self.period_s, now_s, TIMER_SLACK_S)

    def catch_up(self, now_s: float) -> None:
        """Move an idle grid past ``now_s`` (it wakes nobody while inactive)."""
        if reached(now_s, self.next_s):
            missed = math.floor((now_s + TIMER_SLACK_S - self.next_s) / self.period_s) + 1
            self.next_s += missed * self.period_s


def pose_covariance(var_xyz_m2: tuple[float, float, float],
                    var_attitude_rad2: float) -> list[float]:
    """The NED/FRD upper triangle of the 6x6 (x, y, z, roll, pitch, yaw): ENU x <-> NED y."""
    vx, vy, vz = (float(v) for v in var_xyz_m2)
    va = float(var_attitude_rad2)
    cov = [0.0] * 21
    for i, v in zip((0, 6, 11, 15, 18, 20), (vy, vx, vz, va, va, va)):
        cov[i] = v
    return cov


class Streams:
    """The three fixed-rate outputs, queued into ``outbox``; ``setpoint()`` says what the
    setpoint stream carries at each tick."""

    def __init__(self, mav: CompanionEndpoint, outbox: Outbox, setpoint: Callable[[], Setpoint],
                 position_message: PositionMessage, position_rate_hz: float,
                 pose_cov: list[float]) -> None:
        self._mav = mav
        self._out = outbox
        self._stats = outbox.stats
        self._setpoint = setpoint
        self.position_message = position_message
        self._pose_cov = pose_cov
        self.streaming = False       # the setpoint stream is on (paused or not)
        self.paused = False          # ... but sends nothing for now
        self.since_s = 0.0           # when it was last switched on
        self._pose: BodyPose | None = None          # the latest tracked pose, world ENU
        self._pose_t_s = -math.inf                  # its capture time
        self._reset_counter = 0
        self.stamp: Callable[[float], float | None] = lambda t_s: t_s
        """A capture time (our clock) as the position message carries it (None: not now)."""
        self._heartbeat = Periodic(HEARTBEAT_PERIOD_S, self._send_heartbeat, lambda: True)
        self._setpoints = Periodic(SETPOINT_PERIOD_S, self._send_setpoint,
                                   lambda: self.streaming and not self.paused)
        self._positions = Periodic(1.0 / position_rate_hz, self._send_position,
                                   lambda: self._pose is not None)
        self._rows = (self._heartbeat, self._setpoints, self._positions)

    def start(self, now_s: float) -> None:
        """The first heartbeat now; every grid starts one period later."""
        self._send_heartbeat(now_s)
        for p in self._rows:
            p.next_s = now_s + p.period_s

    def catch_up(self, now_s: float) -> None:
        """Before an input: a stream that starts now starts on its grid."""
        for p in self._rows:
            if not p.active():
                p.catch_up(now_s)

    def tick(self, now_s: float) -> None:
        for p in self._rows:
            p.tick(now_s)

    def deadlines_s(self) -> list[float]:
        return [p.next_s for p in self._rows if p.active()]

    def switch(self, on: bool, now_s: float) -> None:
        """The setpoint stream on (with one setpoint at once) or off."""
        if on and not self.streaming:
            self.streaming = True
            self.since_s = now_s
            self._out.report(StreamChanged(now_s, True))
            self._send_setpoint(now_s)
        elif not on and self.streaming:
            self.streaming = False
            self._out.report(StreamChanged(now_s, False))

    def track(self, pose: BodyPose, t_s: float) -> None:
        """A fused mocap pose captured at ``t_s``: kept if tracked and not older."""
        if pose.tracking_valid and t_s >= self._pose_t_s:
            if self._pose is not None and t_s - self._pose_t_s > POSE_GAP_RESET_S:
                self._reset_counter = (self._reset_counter + 1) % 256
                self._stats.position_resets += 1
            self._pose, self._pose_t_s = pose, t_s

    # -- the frames -------------------------------------------------------------------------
    def _send_heartbeat(self, now_s: float) -> None:
        self._out.queue(self._mav.encode_heartbeat())

    def _send_setpoint(self, now_s: float) -> None:
        v_b, rate = self._setpoint()
        try:
            data = self._mav.encode_velocity_body(v_b, rate, now_s)
        except MavlinkCodecError:
            self._out.warn(f"velocity {v_b}, {rate} cannot be sent: zero instead", now_s)
            data = self._mav.encode_velocity_body((0.0, 0.0, 0.0), 0.0, now_s)
        self._out.queue(data)
        self._stats.setpoints += 1

    def _send_position(self, now_s: float) -> None:
        pose, t_s = self._pose, self._pose_t_s
        assert pose is not None
        if now_s - t_s > POSE_STALE_S:
            return
        wire_t_s = self.stamp(t_s)
        if wire_t_s is None:
            return
        t_s = max(0.0, wire_t_s)
        try:
            if self.position_message is PositionMessage.VISION_POSITION_ESTIMATE:
                data = self._mav.encode_vision_position_estimate(
                    t_s, pose.p_w_m, pose.q_wb_xyzw, self._pose_cov, self._reset_counter)
            elif self.position_message is PositionMessage.ODOMETRY:
                data = self._mav.encode_odometry(t_s, pose.p_w_m, pose.q_wb_xyzw,
                                                 self._pose_cov, self._reset_counter)
            else:
                data = self._mav.encode_att_pos_mocap(t_s, pose.p_w_m, pose.q_wb_xyzw,
                                                      self._pose_cov)
        except MavlinkCodecError:
            self._stats.pose_errors += 1
            return
        self._out.queue(data)
        self._stats.poses += 1
