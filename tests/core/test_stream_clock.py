"""The mocap frames' own time stamps (issue 16 item 3): monotonic per server and consistent
with the arrival clock; a stamp that goes back or jumps is refused and counted, repeated ones
are a conflict, a server's restart is re-anchored with a note, never silently."""

from __future__ import annotations

import math
import random

import pytest

from helpers import ROOT, pcapng
from mocapnav.codecs import natnet as N
from mocapnav.core.stream_clock import SourceClock

TRAFFIC = ROOT / "tests" / "fixtures" / "natnet-motive-2.1" / "traffic.pcapng"


def _real(rng: random.Random, rate_hz: float, t0_s: float, t1_s: float,
          stamp0_s: float = 1356.0, jitter_s: float = 0.003, stall_every_s: float = 3.0,
          stall_s: float = 0.45) -> list[tuple[float, float]]:
    """(arrival, stamp) of a real stream in delivery order: stamps at the rate on the server's
    clock, arrivals later by a jittery delay (a socket delivers in order), held back by a
    receiver stall every ``stall_every_s``."""
    out, k, last = [], 0, -1.0
    while (t := t0_s + k / rate_hz) < t1_s:
        arrival = t + 0.004 + rng.uniform(0.0, jitter_s)
        phase = arrival % stall_every_s
        if phase < stall_s:
            arrival += stall_s - phase
        last = max(last, arrival)
        out.append((last, stamp0_s + k / rate_hz))
        k += 1
    return out


def _run(c: SourceClock, frames: list[tuple[float, float]]) -> list:
    """Each frame, in arrival order (two streams merged by their arrival times)."""
    return [c.frame(t, stamp) for t, stamp in sorted(frames, key=lambda f: f[0])]


@pytest.mark.parametrize("seed", range(40))
def test_a_real_jittery_stalling_stream_is_never_refused(seed: int) -> None:
    rng = random.Random(seed)
    frames = _real(rng, rng.choice([100.0, 120.0, 240.0, 360.0]), 0.0, 60.0,
                   jitter_s=rng.uniform(0.0, 0.01), stall_every_s=rng.uniform(1.0, 5.0),
                   stall_s=rng.uniform(0.0, 0.45))
    c = SourceClock()
    assert not any(v.refused for v in _run(c, frames))
    assert c.violations == 0 and c.reanchors == 0


def test_the_real_motive_capture_is_monotonic_and_consistent_with_its_arrival() -> None:
    """traffic.pcapng: Motive 2.1's frame timestamps against the capture's arrival times."""
    traffic = list(pcapng().read_udp(TRAFFIC))
    info = next(N.decode(d.payload) for d in traffic if d.payload[:2] == b"\x01\x00")
    frames = [(d.t_s, N.decode(d.payload, info.version).timestamp_s)
              for d in traffic if d.payload[:2] == b"\x07\x00"]
    c = SourceClock()
    assert len(frames) > 200 and not any(v.refused for v in _run(c, frames))
    assert c.violations == 0


def test_a_server_restart_costs_a_few_frames_and_is_said() -> None:
    rng = random.Random(1)
    before = _real(rng, 120.0, 0.0, 5.0, stall_s=0.0)
    after = _real(rng, 120.0, 5.0, 10.0, stamp0_s=0.0, stall_s=0.0)   # Motive restarted
    c = SourceClock()
    verdicts = _run(c, before + after)
    refused = [v for v in verdicts if v.refused]
    notes = [v.note for v in verdicts if v.note]
    assert len(refused) == c.restart_frames and all("went back" in v.why for v in refused)
    assert len(notes) == 1 and "restarted" in notes[0] and "re-anchored" in notes[0]
    assert not any(v.conflict for v in verdicts)
    assert not any(v.refused for v in verdicts[len(before) + c.restart_frames:])


@pytest.mark.parametrize("forged_stamp", ["zero", "own_clock", "ahead"])
def test_a_second_stream_interleaved_is_refused_and_a_conflict(forged_stamp: str) -> None:
    """Frames forged from t = 5 s (timestamp 0 as a naive forger leaves it, its own clock
    from 0, or the real clock 1 s ahead), one per real frame."""
    rng = random.Random(2)
    real = _real(rng, 120.0, 0.0, 10.0, stall_s=0.0)
    forged = [(t + 0.002, {"zero": 0.0, "own_clock": t - 5.0, "ahead": s + 1.0}[forged_stamp])
              for t, s in real if t > 5.0]
    c = SourceClock()
    verdicts = _run(c, real + forged)
    conflicts = [(i, v.conflict) for i, v in enumerate(verdicts) if v.conflict]
    first_forged = next(i for i, (t, _) in enumerate(sorted(real + forged)) if t > 5.0 + 0.002
                        and (t, _) in forged)
    assert len(conflicts) == 1 and "interleave" in conflicts[0][1]
    assert conflicts[0][0] - first_forged < 20            # within ~10 real frames
    assert sum(v.refused for v in verdicts) >= c.max_violations + 1


def test_one_stamp_far_ahead_is_refused_and_does_not_move_the_reference() -> None:
    c = SourceClock()
    for k in range(100):
        assert not c.frame(k / 100.0 + 0.005, 50.0 + k / 100.0).refused
    v = c.frame(1.005, 55.0)                               # 4 s ahead of what it can be
    assert v.refused and "ahead" in v.why and v.note is None
    assert not c.frame(1.015, 51.01).refused               # the real stream goes on
    assert c.violations == 1 and c.last_s == pytest.approx(51.01)


def test_a_clock_drifting_past_the_bound_is_refused_and_each_reanchor_said() -> None:
    """The stamps fall behind the arrival clock by 0.5 s per second (a slow or frozen server
    clock): past ``late_s`` frames are refused and every re-anchoring is a note."""
    c = SourceClock()
    verdicts = [c.frame(k / 100.0, 0.5 * k / 100.0) for k in range(1000)]   # 10 s
    late = [v for v in verdicts if v.refused]
    assert late and all("late" in v.why for v in late)
    assert c.reanchors >= 1 and sum(1 for v in verdicts if v.note) == c.reanchors


@pytest.mark.parametrize("stall_s", [2.5, 4.0])
def test_a_receiver_stalled_past_late_s_drops_its_backlog_without_a_conflict(
        stall_s: float) -> None:
    """The daemon frozen for longer than ``late_s`` (SIGSTOP, a loaded machine): the frames the
    socket held arrive at once, their stamps forward but late by the stall. They are stale,
    refused, and no sign of a second clock: no conflict, no re-anchor; the frames after the
    backlog are accepted against the old reference."""
    c = SourceClock()
    frames = [(k / 120.0 + 0.004, 100.0 + k / 120.0) for k in range(600)]        # 5 s
    t_resume = 5.0 + stall_s
    held = [(t_resume + 0.0001 * i, 100.0 + (600 + i) / 120.0)
            for i in range(int(stall_s * 120))]                                  # the backlog
    after = [(t_resume + 0.05 + k / 120.0, 100.0 + (600 + len(held)) / 120.0 + k / 120.0)
             for k in range(240)]                                                # 2 s more
    verdicts = [c.frame(t, stamp) for t, stamp in frames + held + after]
    assert not any(v.conflict for v in verdicts) and c.reanchors == 0 and c.violations == 0
    assert c.stale > 0 and all(v.refused and "late" in v.why for v in verdicts if v.refused)
    assert not any(v.refused for v in verdicts[-200:])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_stamp_that_is_no_time_is_refused_and_moves_nothing(bad: float) -> None:
    """A NaN or infinite stamp (a malformed frame) is refused and counted; the reference, the
    capture offset and the late-frame check stay as the finite stamps made them (before the
    fix a NaN was accepted and turned the capture offset NaN: no backlog retimed until a
    re-anchor)."""
    c = SourceClock()
    for k in range(100):
        assert not c.frame(k / 100.0 + 0.005, 50.0 + k / 100.0, k / 100.0).refused
    state = (c.last_s, c.base_s, c.capture_base_s)
    for _ in range(c.restart_frames + 1):                    # never a "restart" to it
        v = c.frame(1.005, bad, 1.0)
        assert v.refused and "no usable time stamp" in v.why and v.note is None
    assert (c.last_s, c.base_s, c.capture_base_s) == state
    assert c.violations == c.restart_frames + 1 and c.reanchors == 0
    assert c.capture_s(51.0) == pytest.approx(1.0)           # the retiming still maps stamps
    assert c.frame(3.6, 51.0).refused                        # 2.59 s late: still caught
    assert not c.frame(1.015, 51.01).refused                 # the real stream goes on


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_first_stamp_that_is_no_time_anchors_nothing(bad: float) -> None:
    """Before the fix a NaN first stamp became the reference: every later frame compared
    False against it and was accepted, however forged."""
    c = SourceClock()
    assert c.frame(0.0, bad).refused and c.last_s is None and c.base_s is None
    assert not c.frame(0.01, 50.0).refused
    assert c.frame(0.02, 10.0).refused                       # went back 40 s: caught
