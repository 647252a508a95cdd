"""runtime/trust.py's motion hook (issue 16 item 3): while the mocap and the vehicle's own
velocity part, the geofence is judged on the dead-reckoned position, before the 1-s hold makes
the disagreement a mocap_conflict; nothing is judged outside the mission and the hold."""

from __future__ import annotations

import asyncio
import sys
from collections import Counter
from pathlib import Path

from helpers import ROOT
from mocapnav.adapters.motive_csv import MotiveCsvSource
from mocapnav.aio.clock import Clock
from mocapnav.config import Config
from mocapnav.core.supervisor import ExitReason, Phase
from mocapnav.interfaces import VehicleStatus
from mocapnav.runtime.trust import MocapTrust

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))
from test_supervisor import airborne, est, make  # noqa: E402

TAKE = ROOT / "tests" / "fixtures" / "motive-csv" / "range_100hz.csv"


def _trust():
    sup = make()
    t0 = airborne(sup)
    loop = asyncio.new_event_loop()
    source = MotiveCsvSource(TAKE, Clock(loop))          # never run: only its stats are read
    loop.close()
    return MocapTrust(source, Config(), Counter(), sup), sup, t0


def _hover_then_drift(trust: MocapTrust, t0: float, t1: float, v_after_s: float = 3.0,
                     mavlink: bool = False):
    """The mocap holds the drone at y = 2.8 m (a forgery) while from ``t0 + v_after_s`` the
    vehicle's navdata says it flies +y (body left, yaw 0) at 0.5 m/s: the first finding.
    ``mavlink``: the vehicle reports its own position too (LOCAL_POSITION_NED at 30 Hz)."""
    k, t = 0, t0
    while t < t1:
        v = (0.0, 0.5 if t > t0 + v_after_s else 0.0, 0.0)
        t_v = t0 + (k // 4) * 4 / 120 if mavlink else t0 + (k // 8) * 8 / 120   # 30 / 15 Hz
        own_y = 2.8 + 0.5 * max(0.0, t_v - t0 - v_after_s)
        st = VehicleStatus(t_s=t, connected=True, v_b_mps=v, t_v_b_s=t_v,
                           p_w_m=(0.0, own_y, 1.0) if mavlink else None)
        found = trust.motion(t, est(t, (0.0, 2.8, 1.0)), st)
        if found[2] is not None:
            return found
        k += 1
        t = t0 + k / 120
    return None


def test_the_dead_reckoned_position_past_a_wall_is_a_breach_before_the_conflict() -> None:
    trust, _sup, t0 = _trust()
    found = _hover_then_drift(trust, t0, t0 + 10.0)
    assert found is not None
    t, reason, problem = found
    assert reason is ExitReason.GEOFENCE_BREACH and "dead-reckoned" in problem
    assert "y_max_m" in problem and t - t0 < 3.0 + 1.5      # well before the conflict's hold
    assert trust.agreement.in_doubt


def test_on_mavlink_the_dead_reckoned_breach_comes_before_the_position_conflict() -> None:
    """The same forgery against a MAVLink vehicle, whose own position goes with the real
    drone: the dead-reckoned fence is judged for it too, and fires first."""
    trust, _sup, t0 = _trust()
    found = _hover_then_drift(trust, t0, t0 + 10.0, mavlink=True)
    assert found is not None
    t, reason, problem = found
    assert reason is ExitReason.GEOFENCE_BREACH and "dead-reckoned" in problem, problem
    assert t - t0 < 3.0 + 1.5


def test_on_mavlink_far_from_a_wall_its_own_position_parts_and_is_a_conflict() -> None:
    trust, _sup, t0 = _trust()
    trust.fence = None
    found = _hover_then_drift(trust, t0, t0 + 10.0, mavlink=True)
    assert found is not None and found[1] is ExitReason.MOCAP_CONFLICT
    assert "own position estimate" in found[2] or "its own velocity says" in found[2]
    assert found[0] - t0 < 3.0 + 2.5


def test_far_from_a_wall_the_parting_is_a_conflict() -> None:
    trust, _sup, t0 = _trust()
    trust.fence = None                               # no wall to reach: only the agreement
    found = _hover_then_drift(trust, t0, t0 + 10.0)
    assert found is not None and found[1] is ExitReason.MOCAP_CONFLICT
    assert "its own velocity says" in found[2]


def test_nothing_is_judged_outside_the_mission_and_the_hold() -> None:
    trust, sup, t0 = _trust()
    sup.phase = Phase.LANDING
    assert _hover_then_drift(trust, t0, t0 + 10.0) is None
    assert not trust.agreement.in_doubt


def _frame(t_rx: float, n: int, stamp: float) -> tuple:
    from mocapnav.core.types import BodyPose, MocapFrame
    body = BodyPose(Config().drone.rigid_body, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), 0.0)
    return MocapFrame(t_rx, n, (body,), t_source_s=stamp), t_rx


def test_a_reanchor_right_after_the_daemons_own_stall_is_a_warning_not_a_conflict() -> None:
    """The daemon frozen 1.5 s in the air (SIGSTOP, a loaded machine): the frames the socket
    held arrive at once, late by up to the stall, and the filter refuses them as jumps and
    re-anchors. That is the daemon's stall, not a teleport: a warning, no landing. The same
    re-anchor with the frames on time is a conflict, as before."""
    trust, _, t0 = _trust()
    n = 0
    for k in range(240):                                         # 2 s on time, 120 Hz
        n += 1
        assert trust.frame(*_frame(t0 + k / 120 + 0.004, n, 50.0 + k / 120)) is None
    on_time, land = trust.reanchored()
    assert land and "teleport" in on_time
    t_resume = t0 + 2.0 + 1.5
    for i in range(180):                                         # the backlog, at once
        n += 1
        trust.frame(*_frame(t_resume + 0.0001 * i, n, 50.0 + 2.0 + i / 120))
    said, land = trust.reanchored()
    assert not land and "daemon stalled" in said, said
    for k in range(240):                                         # 2 s on time again
        n += 1
        trust.frame(*_frame(t_resume + 0.1 + k / 120, n, 50.0 + 3.5 + 0.1 + k / 120))
    later, land = trust.reanchored()
    assert land and "teleport" in later


def test_forged_frames_read_without_a_stall_keep_the_reanchor_a_conflict() -> None:
    """Frames whose stamps lie far behind (a forger's own clock) arrive "late" too, but the
    daemon never stopped reading: the re-anchor they cause stays a conflict."""
    trust, _, t0 = _trust()
    n = 0
    for k in range(240):
        n += 1
        trust.frame(*_frame(t0 + k / 120 + 0.004, n, 50.0 + k / 120))
        n += 1
        trust.frame(*_frame(t0 + k / 120 + 0.005, n, 0.0))         # stamped 0: went back
    said, land = trust.reanchored()
    assert land and "teleport" in said, said


def _moving_frame(t_rx: float, n: int, stamp: float, latency_s: float = 0.002) -> tuple:
    """The drone flying +x at 0.5 m/s (its pose at the stamp's time); the source's capture
    time is the arrival less NatNet's latency, as the adapter gives it."""
    from mocapnav.core.types import BodyPose, MocapFrame
    body = BodyPose(Config().drone.rigid_body, (0.5 * (stamp - 50.0), 0.0, 1.0),
                    (0.0, 0.0, 0.0, 1.0), 0.0)
    return MocapFrame(t_rx - latency_s, n, (body,), t_source_s=stamp), t_rx


def test_a_backlog_after_the_daemons_own_stall_is_fused_at_its_own_times() -> None:
    """The daemon frozen 1.5 s while the drone flies on at 0.5 m/s: the socket's backlog is
    read at once. Timed by arrival, the first old frame sits 0.75 m behind the prediction:
    the filter refuses the backlog and re-anchors (a teleport). Timed by the frames' own
    stamps through the learnt offset, they are the old frames they are, each accepted."""
    from mocapnav.core.estimation import make_estimator

    cfg = Config()
    t0 = 10.0

    def fly(use_timed: bool) -> tuple[int, int, list[float]]:
        trust, _, _ = _trust()
        kf = make_estimator(cfg.estimator.kind, cfg.estimator.params(), cfg.estimator.ekf)
        n, refused, times = 0, 0, []

        def feed(frame_now: tuple) -> None:
            nonlocal refused
            assert trust.frame(*frame_now) is None and not trust.refused
            f = trust.timed if use_timed else frame_now[0]
            times.append(f.t_s)
            b = f.bodies[0]
            if kf.measurement(f.t_s, (*b.p_w_m, b.yaw_w_rad)) is None:
                refused += 1

        for k in range(240):                                     # 2 s on time, 120 Hz
            n += 1
            feed(_moving_frame(t0 + k / 120 + 0.004, n, 50.0 + k / 120))
        t_resume = t0 + 2.0 + 1.5
        for i in range(180):                                     # the backlog, at once
            n += 1
            feed(_moving_frame(t_resume + 0.0001 * i, n, 50.0 + 2.0 + i / 120))
        return refused, kf.resets, times

    refused, resets, _ = fly(use_timed=False)
    assert refused >= 12 and resets >= 1                         # before: a teleport
    refused, resets, times = fly(use_timed=True)
    assert refused == 0 and resets == 0, (refused, resets)
    backlog = times[240:]
    for i, t in enumerate(backlog):                 # their capture times, within 2 ms
        assert abs(t - (t0 + 2.0 + i / 120 + 0.002)) < 2e-3, (i, t)


def test_forged_frames_gain_nothing_from_the_stamp_timing() -> None:
    """A forger's frames whose stamps go back are refused before any timing; the timed frame
    of an on-time one is the frame itself."""
    trust, _, t0 = _trust()
    n = 0
    for k in range(240):
        n += 1
        f, now = _frame(t0 + k / 120 + 0.004, n, 50.0 + k / 120)
        trust.frame(f, now)
        assert trust.timed is f
        n += 1
        trust.frame(*_frame(t0 + k / 120 + 0.005, n, 0.0))       # stamped 0: went back
        assert trust.refused
    assert trust.retimed == 0
