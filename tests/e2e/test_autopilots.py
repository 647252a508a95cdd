"""The MAVLink link against the simulated PX4 and the simulated ArduCopter over loopback
sockets on the wall clock, as ``mocapnav fly --link mavlink[?flavour=...]`` wires them: the
square flown to the end with the vehicle fusing the VISION_POSITION_ESTIMATE the link sends,
and refused when only ATT_POS_MOCAP (which EKF2 does not fuse) arrives."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mocapnav.analysis.metrics import truth_arrays
from mocapnav.codecs.mavlink import sequencer
from mocapnav.config import Config
from mocapnav.mission import load_mission
from mocapnav.runtime.protocols import configured, parse
from mocapnav.runtime.assembly import FlightOptions, fly
from mocapnav.sim.model.ardupilot import SETTLE_S, ArduCopterVehicle
from mocapnav.sim.model.px4 import HEADING_SETTLE_S, Px4Vehicle

from loop_load import Starvation

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
HOP = Path(__file__).resolve().parents[1] / "campaign" / "hop.yaml"   # about 6 s of flight


def _fly(link: str, cfg: Config | None = None, mission: str | Path = "square_xy.yaml",
         fast: bool = False, seed: int = 0, starved: Starvation | None = None):
    """``fast``: the same codecs on the simulated clock over the in-memory network;
    ``starved`` measures, in the flight's loop, the time the machine kept it off the CPU."""
    choice = parse(link, "link")
    cfg = configured(choice, cfg or Config())
    m = load_mission(MISSIONS / mission, cfg)
    return fly(cfg, m, FlightOptions(link=choice, fast=fast, seed=seed),
               on_start=None if starved is None else lambda flight: starved.start())


@pytest.mark.parametrize("link,model", [("mavlink", Px4Vehicle),
                                        ("mavlink?flavour=ardupilot", ArduCopterVehicle)])
def test_square_xy_over_loopback_with_vision_fused(link: str, model: type) -> None:
    starved = Starvation()
    r = _fly(link, starved=starved)
    s = r.summary()
    assert s["completed"] and s["reason"] == "completed" and s["final_state"] == "landed", s
    assert s["waypoints_reached"] == s["waypoints_total"] == 5 and s["collisions"] == 0
    assert type(r.sim.vehicle) is model
    link_ = r.flight.link
    assert link_.errors == [] and link_.session.position_message.value == \
        "vision_position_estimate"
    # the steady 30 Hz, not a pose per 120 Hz mocap frame: never faster; at least half of it
    # over the time the process could run (the machine's load taken off the flight's time: a
    # tick whose newest pose went stale on a loaded machine sends none, as it should)
    duration = s["duration_s"]
    avail = starved.available_s(duration, starved.starved_s(1 / 30))
    assert link_.stats.poses < 0.3 * s["mocap_frames"] and link_.stats.poses < 33 * duration
    assert link_.stats.poses > 15 * avail, (link_.stats.poses, duration, avail)
    tr = truth_arrays(r.sim)
    assert np.max(tr["p_w_m"][:, 2]) > 0.8          # it really flew


def test_ardupilot_needed_the_origin_and_got_it() -> None:
    r = _fly("mavlink?flavour=ardupilot", mission=HOP, fast=True)
    assert r.summary()["completed"]
    assert r.flight.link.session.view.origin_known
    assert r.flight.link.session.flavour.value == "ardupilot"


def test_att_pos_mocap_alone_is_not_fused_and_the_take_off_is_refused() -> None:
    cfg = Config()
    cfg = dataclasses.replace(cfg, link=dataclasses.replace(
        cfg.link, mavlink=dataclasses.replace(cfg.link.mavlink,
                                              position_message="att_pos_mocap")))
    r = _fly("mavlink", cfg, mission="hover.yaml", fast=True)
    s = r.summary()
    assert not s["completed"] and s["final_state"] == "landed", s
    errors = [str(e) for e in r.flight.link.errors]
    assert errors and "arm" in errors[0] and "TEMPORARILY_REJECTED" in errors[0], errors
    # a vehicle that never becomes ready: asked until arm_timeout_s, then its own reason
    # (PX4's EVENT for the failed check, decoded from its id; the STATUSTEXT says the same)
    assert "the vehicle says 'PX4: No valid local position estimate'" in errors[0]
    assert "arm_timeout_s 60 s" in errors[0] and s["error"] == errors[0]
    assert s["vehicle_refusal"] == "PX4: No valid local position estimate"
    # each refusal was on the flight's event list (the dashboard's warnings, the summary)
    said = [e["detail"] for e in s["events"] if e["kind"] == "warning"]
    assert any("the vehicle refuses to arm (PX4: No valid local position estimate)"
               in d for d in said), said
    assert r.exit_code == 1
    assert not r.sim.vehicle.armed and np.max(truth_arrays(r.sim)["p_w_m"][:, 2]) < 0.05


def _acks(r, what: str) -> list[float]:
    return [e.t_s for e in r.flight.link.events if e.kind == "ack" and e.detail == what]


@pytest.mark.parametrize("link,settle_s", [("mavlink", HEADING_SETTLE_S),
                                           ("mavlink?flavour=ardupilot", SETTLE_S)])
def test_a_flight_started_while_the_vehicle_settles_arms_once_ready(link: str,
                                                                   settle_s: float) -> None:
    """The strict simulators refuse to arm for their settling time (ArduCopter "Gyros
    inconsistent" after boot, PX4's heading after vision starts): the session waits for the
    vehicle's pre-arm bit, arms, flies, lands and ends only with the vehicle disarmed."""
    r = _fly(link, mission=HOP, fast=True)
    s = r.summary()
    assert s["completed"] and s["final_state"] == "landed", s
    t_connected = next(e.t_s for e in r.flight.link.events if e.kind == "connected")
    (t_arm,) = _acks(r, "arm: accepted")
    assert t_arm - t_connected >= settle_s - 0.2
    assert r.flight.link.errors == [] and not r.sim.vehicle.armed   # disarmed by the vehicle
    assert r.exit_code == 0


def test_arducopter_streams_only_what_was_asked_and_the_battery_failsafe_uses_it() -> None:
    cfg = Config()
    cfg = dataclasses.replace(cfg, failsafe=dataclasses.replace(
        cfg.failsafe, battery_warn_pct=99.9, battery_land_pct=99.8))
    r = _fly("mavlink?flavour=ardupilot", cfg, mission="hover.yaml", fast=True)
    s = r.summary()
    assert s["reason"] == "battery_low" and s["final_state"] == "landed", s
    view = r.flight.link.session.view
    assert view.battery_pct is not None and view.landed.name == "ON_GROUND"
    assert not r.flight.link.session._telemetry.missing()   # everything asked for came


@pytest.mark.parametrize("climb_hold,seed", [(True, 0), (False, 1)])
def test_px4s_sideways_drift_on_the_climb_does_not_trip_the_heading_check(
        monkeypatch: pytest.MonkeyPatch, climb_hold: bool, seed: int) -> None:
    """The simulated PX4 drifts sideways on a climb with zero horizontal velocity setpoints
    (0.3-0.5 m per metre climbed, seeded: sim/model/px4.py ClimbDrift), as a real one did;
    with the session's hold of the take-off point (and without it, the real flight's case)
    the square is flown to the end and the first move back is no heading mismatch."""
    if not climb_hold:
        monkeypatch.setattr(sequencer, "CLIMB_HOLD_MAX_MPS", 0.0)
    r = _fly("mavlink", seed=seed, fast=True)
    s = r.summary()
    drift = r.sim.vehicle.commander.climb_drift
    assert drift is not None and 0.3 <= drift.per_m <= 0.5
    p = truth_arrays(r.sim)["p_w_m"]
    lift = int(np.argmax(p[:, 2] > 0.02))
    top = lift + int(np.argmax(p[lift:, 2] > 0.9))
    sideways = float(np.max(np.hypot(p[lift:top, 0] - p[lift, 0], p[lift:top, 1] - p[lift, 1])))
    if climb_hold:
        assert 0.1 < sideways < 0.3, sideways        # drifted, and held back
    else:
        assert 0.3 <= sideways <= 0.5, sideways      # the real PX4's 0.3-0.5 m
    assert s["completed"] and s["reason"] == "completed", s
    assert s["waypoints_reached"] == s["waypoints_total"] == 5
    assert not any("heading" in e["kind"] or "heading" in e["detail"] for e in s["events"])
