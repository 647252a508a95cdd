"""The simulated autopilot's stream schedule: each message's rate and when it is due next, on
the time the caller passes in (seconds of its clock)."""

from __future__ import annotations

import math

from mocapnav.codecs.mavlink import MavResult
from mocapnav.core.schedule import next_due_s
from mocapnav.sim.autopilot.telemetry import DEFAULT_RATES_HZ, MSG_AUTOPILOT_VERSION, REQUESTABLE

MAX_SLEEP_S = 0.05
"""The timer wakes at least this often (a changed interval takes effect within it, and the
simulation is caught up this often even with every stream off)."""

MAX_RATE_HZ = 100.0
"""SET_MESSAGE_INTERVAL faster than this is served at this rate (one timer tick per stream)."""

_DUE_SLACK_S = 1e-9
"""A tick due within this of now is due now (float sums of periods land a hair late)."""


class StreamSchedule:
    """Rates (Hz, 0: off) and next due times of the streamed messages."""

    def __init__(self, defaults_hz: dict[int, float] | None = None,
                 requestable: frozenset[int] = REQUESTABLE) -> None:
        self.defaults_hz = dict(DEFAULT_RATES_HZ if defaults_hz is None else defaults_hz)
        self.requestable = requestable
        self.rates_hz = dict(self.defaults_hz)
        self._next_s: dict[int, float] = {}
        self._wake_s = -math.inf

    def rate_hz(self, msg_id: int) -> float:
        return self.rates_hz.get(msg_id, 0.0)

    def due(self, now_s: float) -> list[int]:
        """The messages due at ``now_s``, in the order of the rate table; each is scheduled
        one period on (drift-free, a late tick skips ahead)."""
        wake = now_s + MAX_SLEEP_S
        out: list[int] = []
        for msg_id, rate in self.rates_hz.items():
            if rate <= 0.0:
                continue
            due = self._next_s.get(msg_id, now_s)
            if due <= now_s + _DUE_SLACK_S:
                out.append(msg_id)
                due = next_due_s(due, 1.0 / rate, now_s)
                self._next_s[msg_id] = due
            wake = min(wake, due)
        self._wake_s = wake
        return out

    def next_deadline_s(self) -> float:
        """When :meth:`due` should run next (-inf: now, it has never run)."""
        wake = self._wake_s
        for msg_id, rate in self.rates_hz.items():
            if rate > 0.0:
                wake = min(wake, self._next_s.get(msg_id, -math.inf))
        return wake

    def set_interval(self, msg_id: int, interval_us: float, now_s: float
                     ) -> tuple[MavResult, str]:
        """MAV_CMD_SET_MESSAGE_INTERVAL: 0 the default rate, < 0 off; the stream restarts
        at ``now_s``."""
        if msg_id not in self.requestable or msg_id == MSG_AUTOPILOT_VERSION:
            return MavResult.UNSUPPORTED, f"message {msg_id} not simulated"
        if interval_us == 0:
            rate = self.defaults_hz.get(msg_id, 0.0)
        elif interval_us < 0:
            rate = 0.0
        else:
            rate = min(1e6 / interval_us, MAX_RATE_HZ)
        self.set_rate(msg_id, rate, now_s)
        return MavResult.ACCEPTED, ""

    def set_rate(self, msg_id: int, rate_hz: float, now_s: float) -> None:
        """``msg_id`` at ``rate_hz`` (0: off), restarting at ``now_s``."""
        self.rates_hz[msg_id] = min(max(0.0, rate_hz), MAX_RATE_HZ)
        self._next_s[msg_id] = now_s
