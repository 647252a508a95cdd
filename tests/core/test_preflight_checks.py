"""core/preflight_checks.py, the preflight as a flight runs it, alone (bench/mutation.py group
preflight; docs/safety.md, "Mutation testing"): what is judged without parameters, which
poses the gate takes, its readings before the first step, its messages and its time limit."""

from __future__ import annotations

import pytest

from mocapnav.core.geofence import Geofence, GeofenceParams
from mocapnav.core.preflight import PreflightParams
from mocapnav.core.preflight_checks import PreflightChecks
from mocapnav.core.response import Response
from mocapnav.core.types import Estimate, LinkAction, LinkCommand, VelocityCommand


def est(t: float, p=(0.0, 0.0, 0.0), *, coasting: bool = False, t_pose: float | None = None,
        v=(0.0, 0.0, 0.0)) -> Estimate:
    """An estimate at ``t`` (world frame, metres); ``t_pose`` the capture time of its pose."""
    return Estimate(t, tuple(p), 0.0, tuple(v), 0.0, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0,
                    coasting=coasting, t_pose_s=t if t_pose is None else t_pose)


P = PreflightParams(window_s=0.5)


def at_rest(c: PreflightChecks, until_s: float, p=(0.0, 0.0, 0.0), rate_hz: float = 40.0,
            fence: Geofence | None = None, waited_s: float = 0.0) -> tuple[bool, str | None]:
    """Poses at rest at ``rate_hz`` from 0 to ``until_s`` (``waited_s`` into the wait at 0):
    the last verdict."""
    out: tuple[bool, str | None] = (False, None)
    for k in range(int(round(until_s * rate_hz)) + 1):
        t = k / rate_hz
        out = c.ground(t, waited_s + t, est(t, p), fence)
    return out


@pytest.mark.parametrize("params", [None, PreflightParams(enabled=False)])
def test_without_a_preflight_every_check_passes(params: PreflightParams | None) -> None:
    c = PreflightChecks(params, 5.0)
    assert c.gate is None and c.climb is None and c.heading is None
    assert c.ground(0.0, 0.0, est(0.0, (0.0, 0.0, 2.0)), None) == (True, None)
    assert c.climb_problem(est(0.0, (5.0, 0.0, 0.0))) is None
    lc = LinkCommand(LinkAction.FLY, VelocityCommand((1.0, 0.0, 0.0), 0.0))
    assert c.heading_problem(est(0.0), lc, steered=False, rearm=False) is None
    c.rearm_heading()                                    # nothing to rearm: no error


def test_an_enabled_preflight_has_its_three_checks() -> None:
    c = PreflightChecks(P, 5.0)
    assert c.gate is not None and c.climb is not None and c.heading is not None
    assert c.first_pose_s == 5.0 and c.params is P


def test_before_any_reading_the_link_is_taken_as_up_and_the_vehicle_as_ready() -> None:
    """The readings before the first heard(): link up, battery unknown, vehicle ready to
    arm, so a drone at rest passes once the window is full."""
    c = PreflightChecks(P, 5.0)
    assert (c.link_up, c.battery_pct, c.vehicle) == (True, None, (True, None))
    assert at_rest(c, 0.6) == (True, None)


def test_no_estimate_is_not_judged() -> None:
    c = PreflightChecks(P, 0.1)
    assert c.ground(9.0, 9.0, None, None) == (True, None)   # the supervisor waits for a pose


def test_the_readings_heard_are_what_the_gate_judges() -> None:
    c = PreflightChecks(P, 5.0)
    c.heard(False, 80.0, (True, None))
    assert at_rest(c, 0.6) == (False, None)                  # link down: wait
    c.heard(True, 10.0, (True, None))
    ready, problem = c.ground(0.6, 0.6, est(0.6), None)
    assert not ready and problem == "preflight: battery at 10 % (take-off needs >= 30 %)"
    c.heard(True, 80.0, (False, "PreArm: gyros not calibrated"))
    assert c.ground(0.625, 0.625, est(0.625), None) == (False, None)   # not ready: wait


def test_every_problem_is_named_in_one_message() -> None:
    c = PreflightChecks(P, 5.0)
    c.heard(True, 10.0, (True, None))
    fence = Geofence(GeofenceParams(x_max_m=1.0))
    ready, problem = at_rest(c, 0.6, (2.0, 0.0, 0.0), fence=fence)
    assert not ready
    assert problem == ("preflight: the drone is outside the geofence: (2.0, 0.0) is 1.0 m "
                       "past x_max_m 1.0; battery at 10 % (take-off needs >= 30 %)")


def test_coasting_estimates_are_not_poses_for_the_gate() -> None:
    """Predictions between poses do not count toward the gate's pose rate (here stamped
    with their own time: as poses they would make 40 Hz)."""
    c = PreflightChecks(P, 5.0)
    out: tuple[bool, str | None] = (False, None)
    for k in range(26):                      # 40 Hz, two of every three predictions
        t = k / 40.0
        e = est(t)
        if k % 3:
            e = Estimate(t, e.p_w_m, 0.0, e.v_w_mps, 0.0, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0,
                         coasting=True, t_pose_s=None)
        out = c.ground(t, t, e, None)
    ready, problem = out
    assert not ready and problem is not None and "tracked at 14 Hz" in problem


def test_the_gate_times_poses_by_their_capture() -> None:
    """A measured estimate carries its pose's capture time: the gate's window is of those
    (here the poses were captured 0.4 s before they were stepped, so only the ones of the
    last 0.5 s of capture count)."""
    c = PreflightChecks(P, 5.0)
    for k in range(41):                      # stepped 0 .. 1 s at 40 Hz, captured 1 s earlier
        t = k / 40.0
        c.ground(t, t, est(t, t_pose=t - 1.0), None)
    assert c.gate is not None
    assert [round(t, 3) for t, _ in c.gate._poses][0] == pytest.approx(-0.5)


def test_the_gate_gives_up_only_past_the_first_pose_wait_and_its_window() -> None:
    """Not ready (the link never came up): still waiting at exactly first_pose_s +
    window_s, then the problem names what it waited for."""
    c = PreflightChecks(P, 2.0)
    c.heard(False, None, (True, None))
    assert at_rest(c, 1.0, waited_s=1.5) == (False, None)          # waited 2.5 s
    ready, problem = c.ground(1.025, 2.525, est(1.025), None)
    assert not ready and problem == "preflight: the link to the vehicle is not up"


def test_the_vehicles_refusal_is_quoted_when_the_gate_gives_up() -> None:
    c = PreflightChecks(P, 2.0)
    c.heard(True, None, (False, "PreArm: gyros not calibrated"))
    ready, problem = at_rest(c, 1.0, waited_s=2.0)
    assert not ready
    assert problem == ("preflight: the vehicle is not ready to arm: it says "
                       "'PreArm: gyros not calibrated'")


def test_the_climb_check_skips_predictions() -> None:
    c = PreflightChecks(P, 5.0)
    assert c.climb_problem(est(0.0)) is None
    assert c.climb_problem(est(0.1, (0.5, 0.0, 0.0), coasting=True)) is None   # not judged
    problem = c.climb_problem(est(0.2, (0.5, 0.0, 0.0)))
    assert problem is not None and "on +x" in problem


def test_the_heading_check_gets_the_command_sent_and_rearms() -> None:
    """The command that goes out (+x at 0.5 m/s), the drone moving -x: a mismatch, judged
    once; after rearm_heading it is judged again."""
    c = PreflightChecks(P, 5.0)
    lc = LinkCommand(LinkAction.FLY, VelocityCommand((0.5, 0.0, 0.0), 0.0))

    def run() -> str | None:
        found = None
        for k in range(12):
            e = est(0.1 * k, (-0.05 * k, 0.0, 1.0), v=(-0.5, 0.0, 0.0))
            found = found or c.heading_problem(e, lc, steered=False, rearm=False)
        return found
    first = run()
    assert first is not None and "off the commanded direction" in first
    assert run() is None                                 # judged once
    c.rearm_heading()
    assert run() is not None
    assert c.heading_problem(est(9.0), lc, steered=False, rearm=True) is None


def test_with_a_response_the_check_judges_what_the_command_sent_makes_the_vehicle_do() -> None:
    """An autopilot's servo (v' = (u - v) / 0.3 s) told +x at 1 m/s: flying +x passes, flying
    +y (its x axis 90 deg off) is a mismatch; a command that is no FLY (the onboard hover)
    starts the window again, and ``steered`` no longer matters."""
    servo = Response(1.0 / 0.3, 0.0, None, 2.0)
    lc = LinkCommand(LinkAction.FLY, VelocityCommand((1.0, 0.0, 0.0), 0.0))

    def run(c: PreflightChecks, axis: int, cmd: LinkCommand = lc) -> str | None:
        found, p, v = None, [0.0, 0.0], [0.0, 0.0]
        for k in range(100):
            e = est(0.02 * k, (p[0], p[1], 1.0), v=(v[0], v[1], 0.0))
            found = found or c.heading_problem(e, cmd, steered=True, rearm=False,
                                               response=servo)
            v[axis] += (1.0 - v[axis]) * 0.02 / 0.3
            p[axis] += v[axis] * 0.02
        return found
    right = PreflightChecks(P, 5.0)
    assert run(right, 0) is None and right.heading is not None and right.heading.done
    wrong = run(PreflightChecks(P, 5.0), 1)
    assert wrong is not None and "+90 deg off the commanded direction" in wrong
    hover = PreflightChecks(P, 5.0)
    assert run(hover, 1, LinkCommand(LinkAction.HOVER)) is None
    assert hover.heading is not None and not hover.heading.done
