"""Declared against observed frame rate of one mocap source, pure: forged frames added to a
stream, or a second stream interleaved with it, make it arrive faster than the mocap system
streams.

The rate expected is, in this order: the configured ``mocap.expected_rate_hz``, the rate the
server declares (NatNet answers the ``FrameRate`` request with Motive's camera rate), else
the largest rate measured over a whole window within the first ``learn_s`` seconds of
frames (on the ground, before the take-off). The rate observed is the source's frame count
over the last ``window_s`` seconds. A real stream's count over a second is steady even when
its datagrams are jittery or arrive in bursts after a stall (a burst only delivers frames the
stall held back). A receiver that stalled (no frame for ``STALL_GAP_S``) may take seconds to
work through the backlog at well over the stream's rate, so after a stall, until the backlog
is worked through (a whole window below ``release`` times the rate), the count reaches back
to where the stall began: the frames held back are counted over the time they were captured
in, and the rate is the stream's. To fire, the observed rate must stay above ``factor`` times
the rate expected for ``hold_s`` seconds in a row, and it re-arms only below ``release`` times it
(hysteresis). A stream slower than expected is not a conflict: that is the mocap-loss
failsafe's business.

Times are seconds on the caller's clock (``t_s``); frame counts are the source's running total
(``frames``), so frames the flight never looked at (a latest-value mailbox keeps only the
newest) still count.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

RATE_FACTOR = 1.6      # observed / expected above this is too fast
RATE_RELEASE = 1.3     # ... and below this again it re-arms
RATE_WINDOW_S = 1.0    # frames counted over this long
RATE_HOLD_S = 1.0      # too fast for this long in a row: a conflict
RATE_LEARN_S = 3.0     # with no declared rate, the first this long of frames sets it
RATE_MIN_HZ = 1.0      # a declared or learnt rate below this is no rate (ignored)
RATE_MAX_HZ = 10_000.0
STALL_GAP_S = 0.1      # no frame for this long: the receiver (or the stream) stalled


def plausible_rate_hz(rate_hz: float | None) -> float | None:
    """``rate_hz`` when it can be a mocap frame rate (finite, 1 Hz to 10 kHz), else None."""
    if rate_hz is None or not math.isfinite(rate_hz) or not RATE_MIN_HZ <= rate_hz <= RATE_MAX_HZ:
        return None
    return float(rate_hz)


@dataclass
class FrameRateWatch:
    """Feeds on the source's frame total (:meth:`sample`); returns the conflict found (a
    sentence) or None. ``expected_hz`` may be set at any time (the server's answer arrives
    after the first frames); ``learnt`` says it was measured, not declared."""

    expected_hz: float | None = None
    factor: float = RATE_FACTOR
    release: float = RATE_RELEASE
    window_s: float = RATE_WINDOW_S
    hold_s: float = RATE_HOLD_S
    learn_s: float = RATE_LEARN_S
    learnt: bool = False
    observed_hz: float | None = None   # over the last window (None until a window is full)
    max_ratio: float = 0.0             # the largest observed / expected, for the summary
    _first: tuple[float, int] | None = None
    _samples: collections.deque[tuple[float, int]] = field(default_factory=collections.deque)
    _fast_since_s: float | None = None
    _fired: bool = False
    _learning_hz: float = 0.0
    # the earliest stall still looked back to: (its start s, the frame total then, its end s)
    _stall: tuple[float, int, float] | None = None
    _declared_hz: float | None = field(default=None, repr=False, compare=False)

    def declare(self, rate_hz: float | None) -> None:
        """The server's (or configuration's) rate, replacing a learnt one; implausible: kept.

        Called with every frame: the rate declared last time again is skipped, since
        declaring a rate twice in a row changes nothing (after the first, the rate expected is
        either it, not learnt, or a rate that stays; only a watch with none expected learns),
        and neither does None, the first time."""
        if rate_hz == self._declared_hz:
            return
        self._declared_hz = rate_hz
        rate = plausible_rate_hz(rate_hz)
        if rate is not None and (self.expected_hz is None or self.learnt):
            self.expected_hz, self.learnt = rate, False

    def sample(self, t_s: float, frames: int) -> str | None:
        """The source had delivered ``frames`` frames in all by ``t_s``."""
        if self._first is None and frames > 0:
            self._first = (t_s, frames)
        samples = self._samples
        if samples:
            last_s, last_n = samples[-1]
            if t_s < last_s or frames < last_n:
                samples.clear()           # a restarted source or clock: count afresh
                self._fast_since_s, self._stall = None, None
            elif t_s - last_s > STALL_GAP_S:
                stall = self._stall
                self._stall = ((last_s, last_n, t_s) if stall is None
                               else (stall[0], stall[1], t_s))
        samples.append((t_s, frames))
        window_s = self.window_s
        while len(samples) > 2 and samples[1][0] <= t_s - window_s:
            samples.popleft()
        t0, n0 = samples[0]
        if t_s - t0 < window_s:
            return None
        self.observed_hz = (frames - n0) / (t_s - t0)
        if (stall := self._stall) is not None:
            if self._caught_up(t_s, stall[2]):
                self._stall = None
            elif stall[0] < t0:           # the backlog over the time it was held back
                self.observed_hz = (frames - stall[1]) / (t_s - stall[0])
        if self.expected_hz is None:
            self._learn(t_s)
            return None
        ratio = self.observed_hz / self.expected_hz
        if ratio > self.max_ratio:        # max(max_ratio, ratio)
            self.max_ratio = ratio
        if ratio < self.release:
            self._fast_since_s, self._fired = None, False
            return None
        if ratio <= self.factor:
            return None                  # between the thresholds: as before
        if self._fast_since_s is None:
            self._fast_since_s = t_s
        if self._fired or t_s - self._fast_since_s < self.hold_s:
            return None
        self._fired = True
        return (f"mocap conflict: frames arrive at {self.observed_hz:.0f} Hz for "
                f"{t_s - self._fast_since_s:.1f} s, {ratio:.1f} times the "
                f"{self.expected_hz:.0f} Hz {'measured at first' if self.learnt else 'declared'}"
                f": a second stream (forged frames) is mixed into the mocap's")

    def _caught_up(self, t_s: float, stall_end_s: float) -> bool:
        """The backlog of the stall that ended at ``stall_end_s`` is worked through: the last
        window, all of it after the stall, came at less than ``release`` times the rate (with
        no rate yet, a window and a hold after the stall)."""
        if t_s - stall_end_s < self.window_s:
            return False
        if self.expected_hz is None:
            return t_s - stall_end_s > self.window_s + self.hold_s
        return self.observed_hz is not None and self.observed_hz < self.release * self.expected_hz

    def _learn(self, t_s: float) -> None:
        """The largest whole-window rate within ``learn_s`` of the first frame (a stall only
        lowers a window's rate; the largest is the stream's)."""
        if self._first is None or self.observed_hz is None:
            return
        t_first = self._first[0]
        if self._samples[0][0] >= t_first:
            self._learning_hz = max(self._learning_hz, self.observed_hz)
        if t_s - t_first >= self.learn_s:
            rate = plausible_rate_hz(self._learning_hz)
            if rate is not None:
                self.expected_hz, self.learnt = rate, True
