"""What the simulated autopilots do with a vision message's timestamp, as the firmware does.

Times are the autopilot's own clock (its boot time, seconds: the simulator's time, which its
messages' ``time_boot_ms`` carry too).

- PX4 (:class:`Px4Timesync`, src/lib/timesync/Timesync.cpp): it sends TIMESYNC requests (10 Hz
  on an onboard link, mavlink_main.cpp ``configure_stream_local("TIMESYNC", 10.0f)``) and
  learns the companion's clock from the answers (``Timesync::update``: round trips of 10 ms or
  more are not used, a double exponential filter whose gains fall from 0.05 to 0.003 over the
  first 500 samples, ten samples in a row 100 ms off the estimate reset it). A vision message's
  sample time is ``sync_stamp(usec)`` (mavlink_receiver.cpp
  ``handle_message_vision_position_estimate``): ``usec`` plus the offset once 500 samples
  converged it, its arrival time before. EKF2 then takes it ``EKF2_EV_DELAY`` earlier.
- ArduPilot (:class:`JitterCorrection`, libraries/AP_RTC/JitterCorrection.cpp, called through
  GCS_Common.cpp ``correct_offboard_timestamp_usec_to_ms``): any sender clock; the offset is
  the smallest (arrival - stamp) seen, renewed every 100 messages, a stamp never later than
  its arrival nor more than 500 ms before it. EKF3 then takes it ``VISO_DELAY_MS`` earlier
  (AP_VisualOdom_MAV.cpp: ``writeExtNavData(..., time_ms, _frontend.get_delay_ms(), ...)``).
"""

from __future__ import annotations

import math

ALPHA_GAIN_INITIAL = 0.05
BETA_GAIN_INITIAL = 0.05
ALPHA_GAIN_FINAL = 0.003
BETA_GAIN_FINAL = 0.003
CONVERGENCE_WINDOW = 500
MAX_RTT_SAMPLE_S = 0.010
MAX_DEVIATION_SAMPLE_S = 0.100
MAX_CONSECUTIVE_HIGH_DEVIATION = 10
"""Timesync.hpp's constants (in seconds here)."""

PX4_TIMESYNC_PERIOD_S = 0.1
"""PX4's TIMESYNC stream on an onboard link: 10 Hz."""


class Px4Timesync:
    """PX4's Timesync: the companion's clock learned from the answers to its requests."""

    def __init__(self) -> None:
        self.sequence = 0
        self.offset_s = 0.0           # our (the autopilot's) clock minus the companion's
        self._skew_s = 0.0
        self._alpha = ALPHA_GAIN_INITIAL
        self._beta = BETA_GAIN_INITIAL
        self._high_deviation = 0
        self.high_rtt = 0

    @property
    def converged(self) -> bool:
        return self.sequence >= CONVERGENCE_WINDOW

    def update(self, now_s: float, remote_ns: int, originate_ns: int) -> None:
        """An answer (``tc1`` = ``remote_ns`` > 0) to our request sent at ``originate_ns``."""
        if remote_ns <= 0:
            return
        offset = (originate_ns * 1e-9 + now_s - remote_ns * 1e-9 * 2.0) / 2.0
        rtt = now_s - originate_ns * 1e-9
        deviation = abs(self.offset_s - offset)
        if rtt >= MAX_RTT_SAMPLE_S:
            self.high_rtt += 1
            return
        if self.converged and deviation > MAX_DEVIATION_SAMPLE_S:
            self._high_deviation += 1
            if self._high_deviation > MAX_CONSECUTIVE_HIGH_DEVIATION:
                self.__init__()          # "Time jump detected. Resetting time synchroniser."
            return
        if not self.converged:
            progress = self.sequence / CONVERGENCE_WINDOW
            p = 1.0 - math.exp(0.5 * (1.0 - 1.0 / (1.0 - progress)))
            self._alpha = p * ALPHA_GAIN_FINAL + (1.0 - p) * ALPHA_GAIN_INITIAL
            self._beta = p * BETA_GAIN_FINAL + (1.0 - p) * BETA_GAIN_INITIAL
        else:
            self._alpha, self._beta = ALPHA_GAIN_FINAL, BETA_GAIN_FINAL
        prev = self.offset_s
        if self.sequence == 0:
            self.offset_s = offset
        else:
            self.offset_s = self._alpha * offset + (1.0 - self._alpha) * (prev + self._skew_s)
            self._skew_s = (self._beta * (self.offset_s - prev)
                            + (1.0 - self._beta) * self._skew_s)
        self.sequence += 1
        self._high_deviation = 0
        self.high_rtt = 0

    def sync_stamp(self, remote_s: float, now_s: float) -> float:
        """A companion timestamp on our clock: converted once converged, else now."""
        return remote_s + self.offset_s if self.converged else now_s


class JitterCorrection:
    """ArduPilot's JitterCorrection (max_lag 500 ms, 100 loops), in seconds."""

    def __init__(self, max_lag_s: float = 0.5, convergence_loops: int = 100) -> None:
        self.max_lag_s = max_lag_s
        self.loops = convergence_loops
        self._link_offset_s = 0.0
        self._initialised = False
        self._min_s = 0.0
        self._count = 0

    def correct(self, offboard_s: float, local_s: float) -> float:
        diff = local_s - offboard_s
        if not self._initialised or diff < self._link_offset_s:
            self._link_offset_s = diff   # a stamp from the future is impossible
            self._initialised = True
        estimate = offboard_s + self._link_offset_s
        if estimate + self.max_lag_s < local_s:
            estimate = local_s - self.max_lag_s
            self._link_offset_s = estimate - offboard_s
        if self._count == 0:
            self._min_s = diff
        self._count += 1
        self._min_s = min(self._min_s, diff)
        if self._count == self.loops:
            self._link_offset_s = self._min_s
            self._count = 0
        return estimate
