"""The preflight gate's "vehicle ready to arm" input (issue 17): a vehicle that is not ready yet
is waited for, not refused; once its time is up the flight ends in the vehicle's own words."""

from __future__ import annotations

import dataclasses

from mocapnav.core.preflight import Preflight, PreflightParams
from mocapnav.core.supervisor import ExitReason, Phase
from mocapnav.core.types import DroneMode, LinkAction
from test_supervisor import est, make

ON_FLOOR = (0.0, 0.0, 0.0)
GYROS = "PreArm: Gyros inconsistent"


def _at_rest(pre: Preflight, seconds: float = 1.0) -> None:
    for i in range(round(seconds * 100) + 1):
        pre.add(0.01 * i, ON_FLOOR)


def test_the_gate_waits_for_a_vehicle_that_is_not_ready_to_arm() -> None:
    pre = Preflight(PreflightParams())
    _at_rest(pre)
    assert pre.verdict(1.0, True, None, None, vehicle_ready=False) == (False, [])
    assert pre.verdict(1.0, True, None, None, vehicle_ready=True) == (True, [])
    # a real problem is still reported while the vehicle is not ready
    ready, problems = pre.verdict(1.0, True, 10.0, None, vehicle_ready=False)
    assert not ready and any("battery" in p for p in problems)


def test_what_the_gate_waited_for_quotes_the_vehicle() -> None:
    assert Preflight.waited_for(False, False, GYROS) == "the link to the vehicle is not up"
    assert Preflight.waited_for(True, False, GYROS) == \
        f"the vehicle is not ready to arm: it says {GYROS!r}"
    assert Preflight.waited_for(True, False, None) == "the vehicle is not ready to arm"


def _gated():
    sup = make()
    return dataclasses.replace(sup, preflight=PreflightParams())


def test_the_supervisor_takes_off_once_the_vehicle_is_ready() -> None:
    sup = _gated()
    t = 0.0
    while t < 3.0:                       # 100 Hz at rest on the floor, the vehicle settling
        out = sup.step(t, est(t, ON_FLOOR), DroneMode.LANDED, [], True, None, (False, GYROS))
        assert sup.phase is Phase.WAIT_POSE and out.command.action is LinkAction.IDLE
        t += 0.01
    sup.step(t, est(t, ON_FLOOR), DroneMode.LANDED, [], True, None, (True, None))
    assert sup.phase is Phase.TAKEOFF and sup.reason is None


def test_a_vehicle_never_ready_ends_the_flight_with_its_reason() -> None:
    sup = _gated()
    t = 0.0
    while not sup.done and t < 20.0:
        sup.step(t, est(t, ON_FLOOR), DroneMode.LANDED, [], True, None, (False, GYROS))
        t += 0.01
    assert sup.reason is ExitReason.PREFLIGHT_FAILED
    assert sup.problem == f"preflight: the vehicle is not ready to arm: it says {GYROS!r}"
    # first_pose_s (5 s) + the gate's window (1 s): not before
    assert 6.0 < t < 6.2


def test_the_dashboard_shows_the_vehicles_refusal_while_it_waits() -> None:
    from collections import Counter

    from mocapnav.runtime.pilot_view import failsafe_stage
    from mocapnav.runtime.heard import HeardBodies

    sup = _gated()
    heard = HeardBodies("drone", None, Counter(), 5.0)   # type: ignore[arg-type]  (unread)
    sup.step(0.0, est(0.0, ON_FLOOR), DroneMode.LANDED, [], True, None, (False, GYROS))
    assert failsafe_stage(sup, est(0.0, ON_FLOOR), True, heard, GYROS) == \
        f"waiting for the vehicle to arm: it says {GYROS!r}"
    assert failsafe_stage(sup, est(0.0, ON_FLOOR), True, heard, None) == "ok"
