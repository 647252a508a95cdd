"""The mocap stream's consistency checks (issue 16, finding 4): two streams interleaving is a
conflict, a server restart is not."""

from __future__ import annotations

from mocapnav.core.consistency import MocapConsistency


def test_a_monotonic_stream_and_one_restart_are_not_a_conflict() -> None:
    c = MocapConsistency()
    assert all(c.frame(0.01 * i, 1000 + i) is None for i in range(100))
    assert c.frame(1.0, 0) is None                        # the server restarted
    assert all(c.frame(1.0 + 0.01 * i, 1 + i) is None for i in range(100))
    assert c.out_of_order == 1


def test_two_interleaved_streams_are_a_conflict_within_a_few_frames() -> None:
    c = MocapConsistency()
    found = []
    for i in range(20):
        found.append(c.frame(0.01 * i, 5000 + i))         # the server's
        found.append(c.frame(0.01 * i + 0.005, i))        # the forger's, its own counter
    problems = [p for p in found if p is not None]
    assert problems and "out of order" in problems[0]
    assert found.index(problems[0]) <= 8


def test_out_of_order_frames_far_apart_are_not_a_conflict() -> None:
    c = MocapConsistency(window_s=2.0)
    for k in range(5):                                    # a restart every 10 s
        assert c.frame(10.0 * k, 100 * k + 1) is None
        assert c.frame(10.0 * k + 0.01, 0) is None
        c.last_frame = 100 * (k + 1)
