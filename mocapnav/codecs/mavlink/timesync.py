"""The vehicle's clock against ours, from TIMESYNC round trips (pure: every input carries its
time on our clock, seconds).

MAVLink's time synchronisation (mavlink.io, "Time Synchronization"): a request carries
``tc1`` 0 and the sender's time in ``ts1`` (ns); the answer echoes ``ts1`` and puts the
answerer's time in ``tc1``. From one round trip, ``rtt = now - ts1`` and, assuming the same
delay both ways, the answerer's clock minus ours is ``tc1 - (ts1 + now) / 2``.

:class:`TimeSync` keeps two things:

- **our estimate** of the vehicle's clock (``offset_s``, its minus ours), from the answers to
  our own requests (:meth:`request` every ``REQUEST_PERIOD_S``): answers slower than
  ``MAX_RTT_S`` are not used (PX4's Timesync.hpp MAX_RTT_SAMPLE, 10 ms: a slow round trip's
  split is unknown), of the rest the one with the shortest round trip among the last
  ``WINDOW`` wins (the NTP clock filter); ``converged`` after ``CONVERGED_SAMPLES``; a jump
  (``JUMP_S`` off the estimate ``JUMPS`` times in a row: the vehicle rebooted, its clock
  stepped) starts over.
- **the vehicle's view**: every request of the vehicle we answer (PX4 sends them at 10 Hz on an
  onboard link, mavlink_main.cpp ``configure_stream_local("TIMESYNC", 10.0f)``) is one sample
  of *its* filter, used only when the round trip is under 10 ms (Timesync.cpp
  ``Timesync::update``); after ``PX4_CONVERGENCE_WINDOW`` (500) such samples PX4's
  ``sync_stamp`` converts our vision timestamps to its clock, before that it stamps them on
  arrival. ``vehicle_converts`` says when that should be the case (counted while our own
  measured round trip is under the limit).

What the vision messages carry is decided per flavour (:data:`VISION_TIME_BASE`): both PX4 and
ArduPilot convert the companion's own clock themselves, so the capture time on our clock (the
clock our TIMESYNC answers carry) is right for both; the vehicle's clock would be converted a
second time by PX4.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Mapping
from types import MappingProxyType

from mocapnav.codecs.mavlink.constants import AutopilotFlavour

REQUEST_PERIOD_S = 1.0
"""Our own TIMESYNC requests: one a second (ArduPilot's system_time module sends one every
10 s; the estimate needs only a few good round trips)."""

MAX_RTT_S = 0.010
"""Round trips slower than this are not used: PX4's MAX_RTT_SAMPLE (Timesync.hpp)."""

WINDOW = 8
"""The shortest round trip of the last this many good answers gives the offset."""

CONVERGED_SAMPLES = 3
JUMP_S = 0.1
"""PX4's MAX_DEVIATION_SAMPLE: a sample this far off the estimate is a jump, not noise..."""
JUMPS = 5
"""... and this many in a row start the estimate over."""

PX4_CONVERGENCE_WINDOW = 500
"""Timesync.hpp CONVERGENCE_WINDOW: PX4 converts our stamps after this many good samples."""

MAX_PENDING = 8


class TimeBase(enum.Enum):
    """Which clock a vision message's timestamp is on."""

    OWN = "own"            # ours (the capture time on the daemon's clock, as our TIMESYNC says)
    VEHICLE = "vehicle"    # the vehicle's, through our offset estimate


VISION_TIME_BASE: Mapping[AutopilotFlavour, TimeBase] = MappingProxyType({
    # mavlink_receiver.cpp handle_message_vision_position_estimate (and _odometry,
    # _att_pos_mocap): timestamp_sample = _mavlink_timesync.sync_stamp(usec), which is
    # usec + its offset once converged (from our answers, on our clock), its arrival time before
    AutopilotFlavour.PX4: TimeBase.OWN,
    # GCS_Common.cpp handle_common_vision_position_estimate_data / handle_odometry:
    # correct_offboard_timestamp_usec_to_ms -> AP_RTC JitterCorrection, which learns any
    # sender clock's offset from the fastest message; EKF3 then subtracts VISO_DELAY_MS
    AutopilotFlavour.ARDUPILOT: TimeBase.OWN,
})
"""The clock each autopilot expects the vision timestamps on (see the module doc)."""


class TimeSync:
    """Our estimate of the vehicle's clock and the vehicle's estimate of ours (module doc)."""

    def __init__(self) -> None:
        self._pending: deque[int] = deque(maxlen=MAX_PENDING)   # ts1 of our open requests
        self._samples: deque[tuple[float, float]] = deque(maxlen=WINDOW)  # (rtt s, offset s)
        self._good = 0
        self._off = 0
        self.offset_s: float | None = None    # the vehicle's clock minus ours (None: unknown)
        self.rtt_s: float | None = None       # the latest round trip of ours
        self.slow = 0                         # answers too slow to use
        self.answered = 0                     # the vehicle's requests answered
        self.answered_fast = 0                # ... while our round trip was under MAX_RTT_S

    @property
    def converged(self) -> bool:
        return self._good >= CONVERGED_SAMPLES

    @property
    def vehicle_converts(self) -> bool:
        """PX4 should be converting our stamps (module doc); False: it stamps on arrival."""
        return self.answered_fast >= PX4_CONVERGENCE_WINDOW

    def request(self, now_s: float) -> int:
        """A request of ours goes out now: its ``ts1`` (ns, our clock)."""
        ts1 = round(now_s * 1e9)
        self._pending.append(ts1)
        return ts1

    def on_request(self, now_s: float) -> None:
        """The vehicle asked (we answer it with our time in ``tc1``)."""
        self.answered += 1
        if self.rtt_s is not None and self.rtt_s < MAX_RTT_S:
            self.answered_fast += 1

    def on_answer(self, tc1_ns: int, ts1_ns: int, now_s: float) -> bool:
        """An answer: True if it answers a request of ours (and was used or counted slow)."""
        if ts1_ns not in self._pending:
            return False
        self._pending.remove(ts1_ns)
        rtt = now_s - ts1_ns * 1e-9
        if not (math.isfinite(rtt) and rtt >= -1e-6):    # ns rounding of an instant answer
            return True
        rtt = max(0.0, rtt)
        self.rtt_s = rtt
        if rtt >= MAX_RTT_S:
            self.slow += 1
            return True
        offset = tc1_ns * 1e-9 - (ts1_ns * 1e-9 + now_s) / 2.0
        if self.offset_s is not None and abs(offset - self.offset_s) > JUMP_S:
            self._off += 1
            if self._off < JUMPS:
                return True
            self._samples.clear()               # the vehicle's clock jumped: start over
            self._good = 0
        self._off = 0
        self._samples.append((rtt, offset))
        self._good += 1
        self.offset_s = min(self._samples)[1]
        return True

    def to_vehicle_s(self, t_s: float) -> float | None:
        """``t_s`` on our clock as the vehicle's clock reads it (None: not converged)."""
        if not self.converged or self.offset_s is None:
            return None
        return t_s + self.offset_s
