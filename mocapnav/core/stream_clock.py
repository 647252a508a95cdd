"""The mocap frames' own time stamps against the arrival clock, pure: a frame whose stamp goes
back or jumps is refused, and repeated ones are a conflict.

A mocap server stamps each frame on its own clock (NatNet: seconds since Motive started; VRPN:
the server's time of the report). For one server the stamps go forward, and the arrival time
minus the stamp (the *offset*: the clocks' difference plus the delivery delay) stays close to
its smallest value, the fastest delivery (``base``). A frame is a *violation* when its stamp

- **goes back**: earlier than the last accepted one by more than ``reorder_s`` (less is a
  datagram the next ones overtook on the network, or a float stamp's rounding: accepted,
  the reference unmoved);
- **jumps ahead**: its offset is below ``base`` by more than ``jump_s`` (it claims a capture
  later than it could have arrived);
- **is late**: its offset is above ``base`` by more than ``late_s`` while its stamp goes
  forward: the backlog of a receiver that stalled longer than ``late_s`` (a frozen process, a
  loaded machine), or a server clock running slow. Such a frame is stale: refused (not fused)
  and counted in :attr:`SourceClock.stale`, but it is no sign of a second clock (a replayed or
  second stream's stamps go back) and never counts toward a conflict; a backlog drains within
  a moment, and only late frames for ``window_s`` of arrival time in a row (a slow clock)
  re-anchor the reference, with a note.

A stamp that is no time (NaN, inf: a malformed frame; every comparison with it would pass)
is a violation too: refused and counted like one that went back, never the reference nor a
restart's.

A violation (back or ahead) is counted and the frame refused (not fused). The reference
moves only with accepted frames (``base`` follows the smallest offset, so a slow drift of the
two clocks is followed), except after a restart: ``restart_frames`` violations in a row that
agree with each other (stamps forward, offsets within ``jump_s``) are the server's new clock,
and the check re-anchors to it, never silently: :meth:`SourceClock.frame` says so. More than
``max_violations`` within ``window_s`` seconds is two clocks interleaving: a conflict.

**A late frame's own time.** A frame read late (the daemon stalled, the socket's backlog read
at once) carries its capture time in its stamp: :meth:`SourceClock.capture_s` maps a stamp to
the daemon's clock through the smallest ``t_capture_s - t_source_s`` of the accepted frames
(the source's own capture time, e.g. NatNet's arrival less its latency fields, less the stamp:
the clocks' difference plus the fastest delivery; let rise by 1 ms per second at most, as the
clocks drift apart), so a backlog is fused as the old frames it is, at their real times, not
as a pose that jumped. A forged frame gains nothing from it: its
stamp still goes back or jumps ahead, and is refused first.

Times are seconds: ``t_rx_s`` on the daemon's clock, ``t_source_s`` on the server's.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

CLOCK_REORDER_S = 0.05      # a few frames overtaken on the network
CLOCK_JUMP_S = 0.25
CLOCK_LATE_S = 2.0
CLOCK_RESTART_FRAMES = 3
CLOCK_MAX_VIOLATIONS = 5
CLOCK_WINDOW_S = 2.0
CAPTURE_DRIFT = 1e-3        # the capture offset may rise this fast (s/s): clocks drifting apart


_isfinite = math.isfinite


def _unusable(t_source_s: float) -> str:
    """The ``why`` of a frame whose stamp is not a time (NaN, inf): refused like one that went
    back or jumped; it never anchors, moves or re-anchors the reference."""
    return f"had no usable time stamp ({t_source_s})"


@dataclass(frozen=True, slots=True)
class ClockVerdict:
    """``refused``: the frame is not to be fused (``why``: back, ahead, late); ``conflict``:
    the stream is not one server's (a sentence); ``note``: the check re-anchored (a sentence
    for the event log)."""

    refused: bool = False
    why: str | None = None
    conflict: str | None = None
    note: str | None = None


ACCEPTED = ClockVerdict()


@dataclass
class SourceClock:
    """Feeds on each frame's stamp and arrival time (:meth:`frame`)."""

    reorder_s: float = CLOCK_REORDER_S
    jump_s: float = CLOCK_JUMP_S
    late_s: float = CLOCK_LATE_S
    restart_frames: int = CLOCK_RESTART_FRAMES
    max_violations: int = CLOCK_MAX_VIOLATIONS
    window_s: float = CLOCK_WINDOW_S
    violations: int = 0            # in all, for the summary
    stale: int = 0                 # late frames refused (a stalled receiver's backlog)
    delay_s: float = 0.0           # the last frame's delay beyond the fastest delivery
    reanchors: int = 0
    last_s: float | None = None    # the last accepted stamp (server's clock)
    base_s: float | None = None    # the smallest offset of accepted frames
    capture_base_s: float | None = None   # the smallest t_capture_s - t_source_s of them
    _capture_t_s: float = 0.0      # (the stamp it was last learnt at)
    _run: list[tuple[float, float]] = field(default_factory=list)   # (stamp, offset)
    _recent: collections.deque[float] = field(default_factory=collections.deque)
    _fired: bool = False
    _late_since_s: float | None = None   # arrival time of the first of the late frames in a row

    def frame(self, t_rx_s: float, t_source_s: float,
              t_capture_s: float | None = None) -> ClockVerdict:
        """A frame stamped ``t_source_s`` arrived at ``t_rx_s`` (``t_capture_s``: the capture
        time its source gave it, daemon clock; None: ``t_rx_s``). :attr:`delay_s` is then how
        much later than the fastest delivery it arrived (seconds, >= 0 for one server's)."""
        offset = t_rx_s - t_source_s
        last, base = self.last_s, self.base_s
        if last is None or base is None:
            if not _isfinite(offset):
                return ClockVerdict(True, _unusable(t_source_s))   # nothing to anchor to
            self.last_s, self.base_s = t_source_s, offset
            self._learn_capture(t_source_s, t_rx_s if t_capture_s is None else t_capture_s)
            return ACCEPTED
        self.delay_s = offset - base
        # the common case first: none of _violation's three tests holds (NaN stamps and
        # offsets, for which the negations are not the tests, go to _violation itself)
        if (t_source_s >= last - self.reorder_s and offset >= base - self.jump_s
                and offset <= base + self.late_s):
            why = None
        else:
            why = self._violation(t_source_s, offset)
        if why is None:
            if self._run:
                self._run.clear()
            self._late_since_s = None
            if t_source_s > last:          # max(last, t_source_s), min(base, offset)
                self.last_s = t_source_s
            if offset < base:
                self.base_s = offset
            self._learn_capture(t_source_s, t_rx_s if t_capture_s is None else t_capture_s)
            return ACCEPTED
        if why.startswith("arrived"):
            return self._late(t_rx_s, t_source_s, offset, why)
        self._late_since_s = None
        self.violations += 1
        recent = self._recent
        recent.append(t_rx_s)
        while recent and recent[0] < t_rx_s - self.window_s:
            recent.popleft()
        conflict = None
        if len(recent) > self.max_violations and not self._fired:
            self._fired = True
            conflict = (f"mocap conflict: {len(recent)} frames in {self.window_s:g} s whose "
                        f"own time stamps went back or jumped (the last {why}): two clocks "
                        f"interleave, one stream forged")
        return ClockVerdict(True, why, conflict, self._restart(t_source_s, offset))

    def capture_s(self, t_source_s: float) -> float | None:
        """The capture time on the daemon's clock of a frame stamped ``t_source_s`` (seconds;
        None before a frame was accepted)."""
        base = self.capture_base_s
        return None if base is None else t_source_s + base

    def _learn_capture(self, t_source_s: float, t_capture_s: float) -> None:
        """The smallest offset, let rise by at most ``CAPTURE_DRIFT`` per second of stamps
        (the two clocks drift apart by tens of ppm; a backlog of a second moves it 1 ms)."""
        c, base = t_capture_s - t_source_s, self.capture_base_s
        if base is None or c < base:
            self.capture_base_s = c
        else:
            rise = CAPTURE_DRIFT * max(0.0, t_source_s - self._capture_t_s)
            self.capture_base_s = base + min(c - base, rise)
        self._capture_t_s = t_source_s

    def _violation(self, t_source_s: float, offset: float) -> str | None:
        assert self.last_s is not None and self.base_s is not None
        if not _isfinite(offset):   # every comparison below would be False: "accepted"
            return _unusable(t_source_s)
        if t_source_s < self.last_s - self.reorder_s:
            return f"went back {self.last_s - t_source_s:.3f} s"
        if offset < self.base_s - self.jump_s:
            return f"jumped {self.base_s - offset:.3f} s ahead of its arrival"
        if offset > self.base_s + self.late_s:
            return f"arrived {offset - self.base_s:.3f} s late"
        return None

    def _late(self, t_rx_s: float, t_source_s: float, offset: float, why: str) -> ClockVerdict:
        """A stale frame (late, its stamp forward): refused, no conflict; late for
        ``window_s`` in a row, the clock is slow: re-anchored to it, with a note."""
        self.stale += 1
        self._run.clear()
        if self._late_since_s is None:
            self._late_since_s = t_rx_s
        if t_rx_s - self._late_since_s < self.window_s:
            return ClockVerdict(True, why)
        old = self.base_s
        self.last_s, self.base_s, self._late_since_s = t_source_s, offset, None
        self.capture_base_s = None          # learnt again from the next accepted frame
        self.reanchors += 1
        return ClockVerdict(True, why, None,
                            f"mocap clock re-anchored: the frames arrived late for "
                            f"{self.window_s:g} s in a row (the server's clock runs slow: its "
                            f"offset went from {old:.3f} s to {offset:.3f} s)")

    def _restart(self, t_source_s: float, offset: float) -> str | None:
        """Violations in a row that agree among themselves: the server's clock restarted."""
        run = self._run
        if not _isfinite(offset):   # no clock to re-anchor to
            run.clear()
            return None
        if run and (t_source_s < run[-1][0] - self.reorder_s
                    or abs(offset - run[0][1]) > self.jump_s):
            run.clear()
        run.append((t_source_s, offset))
        if len(run) < self.restart_frames:
            return None
        old = self.last_s
        self.last_s, self.base_s = t_source_s, min(o for _, o in run)
        self.capture_base_s = None          # a new clock: learnt again
        run.clear()
        self.reanchors += 1
        return (f"mocap clock restarted: the frames' own time stamps went from {old:.3f} s "
                f"to {t_source_s:.3f} s and stayed there; re-anchored to the new clock")
