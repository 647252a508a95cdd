"""Declared against observed frame rate (issue 16 item 3): forged frames added to a stream, or
a second stream interleaved, are a conflict; a real stream, jittery, bursty or captured from a
real Motive, never is."""

from __future__ import annotations

import random

import pytest

from helpers import ROOT, pcapng
from mocapnav.codecs import natnet as N
from mocapnav.core.stream_rate import FrameRateWatch, plausible_rate_hz


def _feed(w: FrameRateWatch, arrivals: list[float]) -> list[tuple[float, str]]:
    """Each arrival a frame; the watch sampled at every one (as the flight does)."""
    return [(t, p) for n, t in enumerate(arrivals, 1) if (p := w.sample(t, n)) is not None]


def _stream(rate_hz: float, t0: float, t1: float, rng: random.Random,
            jitter_s: float = 0.002) -> list[float]:
    """Arrival times of a ``rate_hz`` stream from ``t0`` to ``t1`` with random delivery jitter
    (arrivals stay in order, as a socket's do)."""
    out, t = [], t0
    while t < t1:
        out.append(t + rng.uniform(0.0, jitter_s))
        t += 1.0 / rate_hz
    out.sort()
    return out


def _stalled(arrivals: list[float], rng: random.Random, every_s: float = 3.0,
             stall_s: float = 0.45) -> list[float]:
    """The receiver stalls for ``stall_s`` every ``every_s`` (a loaded machine): the frames of
    the stall all arrive at its end, in one burst."""
    out = []
    for t in arrivals:
        phase = t % every_s
        out.append(t - phase + stall_s if phase < stall_s else t)
    return out


@pytest.mark.parametrize("seed", range(40))
def test_a_real_jittery_stalling_stream_never_fires(seed: int) -> None:
    rng = random.Random(seed)
    rate = rng.choice([100.0, 120.0, 180.0, 240.0, 360.0])
    arrivals = _stalled(_stream(rate, 0.0, 60.0, rng, jitter_s=rng.uniform(0.0, 0.008)), rng,
                        every_s=rng.uniform(1.5, 5.0), stall_s=rng.uniform(0.0, 0.45))
    declared = FrameRateWatch(expected_hz=rate)
    learnt = FrameRateWatch()
    assert _feed(declared, arrivals) == [] and _feed(learnt, arrivals) == []
    assert learnt.learnt and learnt.expected_hz == pytest.approx(rate, rel=0.5)
    assert declared.max_ratio < 1.6


def test_a_second_stream_interleaved_is_a_conflict_after_the_hold() -> None:
    """Motive at 120 Hz, from t = 5 s a forger at the same rate: twice the frames."""
    rng = random.Random(1)
    real = _stream(120.0, 0.0, 20.0, rng)
    forged = [t + 0.004 for t in _stream(120.0, 5.0, 20.0, rng)]
    found = _feed(FrameRateWatch(expected_hz=120.0), sorted(real + forged))
    assert len(found) == 1                       # once, not on every frame
    t, problem = found[0]
    assert 6.0 <= t <= 7.5                       # a window to see it, then the hold
    assert "declared" in problem and "2.0 times" in problem


def test_with_no_declared_rate_the_rate_measured_on_the_ground_is_the_reference() -> None:
    rng = random.Random(2)
    w = FrameRateWatch()
    real = _stream(100.0, 0.0, 20.0, rng)
    forged = [t + 0.001 for t in _stream(400.0, 10.0, 20.0, rng)]
    found = _feed(w, sorted(real + forged))
    assert w.learnt and w.expected_hz == pytest.approx(100.0, rel=0.05)
    assert found and 11.0 <= found[0][0] <= 12.5 and "measured at first" in found[0][1]


def test_short_spikes_each_followed_by_a_normal_rate_never_fire() -> None:
    """Hysteresis: 0.5 s of 2x, then 1.5 s at the normal rate (below the release), again."""
    rng = random.Random(3)
    arrivals: list[float] = []
    for k in range(10):
        t0 = 2.0 * k
        arrivals += _stream(240.0, t0, t0 + 0.5, rng) + _stream(120.0, t0 + 0.5, t0 + 2.0, rng)
    assert _feed(FrameRateWatch(expected_hz=120.0), sorted(arrivals)) == []


def test_the_declared_rate_replaces_a_learnt_one_and_implausible_rates_are_ignored() -> None:
    w = FrameRateWatch()
    _feed(w, [i / 50.0 for i in range(300)])
    assert w.learnt and w.expected_hz == pytest.approx(50.0, rel=0.05)
    w.declare(float("nan"))
    w.declare(0.0)
    assert w.learnt
    w.declare(120.0)
    assert (w.expected_hz, w.learnt) == (120.0, False)
    w.declare(240.0)                         # a declared rate stays
    assert w.expected_hz == 120.0
    assert [plausible_rate_hz(r) for r in (None, -1.0, 0.5, 120.0, 1e9)] == [
        None, None, None, 120.0, None]


def test_a_source_whose_count_restarts_is_counted_afresh() -> None:
    w = FrameRateWatch(expected_hz=100.0)
    assert _feed(w, [i / 100.0 for i in range(500)]) == []
    # the count restarts (a new source object): no negative or doubled rate
    assert all(w.sample(5.0 + i / 100.0, i + 1) is None for i in range(500))
    assert w.observed_hz == pytest.approx(100.0, rel=0.05)


def test_the_real_motive_capture_streams_at_the_rate_motive_declared() -> None:
    """traffic.pcapng: Motive 2.1 declared 120 Hz (its answer to "FrameRate"); its frames as
    captured (arrival times from the capture) are at that rate and raise nothing."""
    capture = ROOT / "tests" / "fixtures" / "natnet-motive-2.1" / "traffic.pcapng"
    traffic = list(pcapng().read_udp(capture))
    answer = next(N.decode(d.payload) for d in traffic if d.payload[:2] == b"\x03\x00"
                  and len(d.payload) == 8 and d.src_port == 1510 and d.t_s > traffic[0].t_s
                  and N.decode(d.payload).float_value == 120.0)
    frames = [d.t_s for d in traffic if d.payload[:2] == b"\x07\x00"]
    w = FrameRateWatch()
    w.declare(answer.float_value)
    assert len(frames) > 200 and _feed(w, frames) == []
    assert w.observed_hz == pytest.approx(120.0, rel=0.1)


def _drained(captures: list[float], stall_at_s: float, stall_s: float,
             drain_hz: float) -> list[float]:
    """A receiver that reads nothing for ``stall_s`` from ``stall_at_s`` (a loaded machine),
    then works through the backlog at most ``drain_hz`` frames a second until it has caught
    up: the frames held back arrive spread over a second or more, not in one burst."""
    out: list[float] = []
    for c in captures:
        a = c if c < stall_at_s else max(c, stall_at_s + stall_s)
        if out and c >= stall_at_s:
            a = max(a, out[-1] + 1.0 / drain_hz)
        out.append(a)
    return out


@pytest.mark.parametrize("rate, stall_s, drain_hz", [
    (120.0, 1.6, 197.0),     # seen under load: 197 Hz for over 2 s after the stall
    (120.0, 2.0, 200.0),     # 3 s of catching up at 1.67 times the rate
    (100.0, 1.5, 170.0),     # 2.1 s at 1.7 times
    (240.0, 1.5, 400.0),     # 2.3 s at 1.67 times
    (120.0, 0.7, 197.0),     # 1.1 s: under the hold before as now
])
def test_a_backlog_read_slowly_after_a_stall_never_fires(rate: float, stall_s: float,
                                                        drain_hz: float) -> None:
    """A backlog that takes longer to drain than the hold (1 s) is still only what the stall
    held back: counted over a window that reaches back to the stall, the rate is the stream's.
    Counted over the last second alone it was 1.6-1.7 times the rate for over a second, a
    false conflict."""
    rng = random.Random(4)
    arrivals = _drained(_stream(rate, 0.0, 20.0, rng), 8.0, stall_s, drain_hz)
    assert _feed(FrameRateWatch(expected_hz=rate), arrivals) == []
    assert _feed(FrameRateWatch(), arrivals) == []


def test_a_forger_starting_right_after_a_stall_is_still_caught() -> None:
    """The look back to a stall lasts a window and a hold: a second stream that starts as
    the stream resumes is found soon after that."""
    rng = random.Random(5)
    real = _drained(_stream(120.0, 0.0, 20.0, rng), 8.0, 0.5, 240.0)
    forged = [t + 0.003 for t in _stream(120.0, 8.5, 20.0, rng)]
    found = _feed(FrameRateWatch(expected_hz=120.0), sorted(real + forged))
    assert len(found) == 1 and 9.5 <= found[0][0] <= 12.0
