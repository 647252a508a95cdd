"""Each failsafe and check triggered in the simulator on the simulated clock, ending hovering
or landed as docs/safety.md says, within the stated times."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from mocapnav.cli import main
from mocapnav.config import Config, MocapParams, SimConfig, VehicleParams
from mocapnav.core.supervisor import EventKind, ExitReason
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import fly_simulated

from helpers import write_file

DATA = Path(__file__).resolve().parents[1] / "data"


def _sim(cfg: Config, **mocap) -> Config:
    return dataclasses.replace(cfg, sim=dataclasses.replace(
        cfg.sim, mocap=dataclasses.replace(cfg.sim.mocap, **mocap)))


def _events(r, kind: EventKind) -> list:
    return [e for e in r.flight.supervisor.events if e.kind is kind]


def test_a_1s_occlusion_is_coasted_and_hovered_through_and_the_mission_resumes(
        tmp_path: Path) -> None:
    m = write_file(tmp_path, "o1.yaml", "name: o1\nwaypoints:\n  - {x_m: 0, y_m: -1, z_m: 1}\n"
               "  - {x_m: 0, y_m: 1, z_m: 1}\nsim: {occlusions: [{start_s: 8, duration_s: 1}]}\n")
    cfg = Config()
    r = fly_simulated(cfg, load_mission(m, cfg), fast=True, seed=1)
    s = r.summary()
    assert s["completed"] and s["waypoints_reached"] == 2
    lost, back = _events(r, EventKind.TRACKING_LOST), _events(r, EventKind.TRACKING_REGAINED)
    assert len(lost) == 1 and len(back) == 1
    assert 8.4 <= lost[0].t_s <= 8.7               # coasted coast_s (0.5 s), then hovered
    assert 8.95 <= back[0].t_s <= 9.2


def test_a_5s_occlusion_ends_landed_without_collision(tmp_path: Path) -> None:
    m = write_file(tmp_path, "o5.yaml", "name: o5\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, "
               "hold_s: 20}\nsim: {occlusions: [{start_s: 8, duration_s: 5}]}\n")
    cfg = Config()
    r = fly_simulated(cfg, load_mission(m, cfg), fast=True, seed=1)
    s = r.summary()
    assert s["reason"] == "tracking_lost" and s["final_state"] == "landed"
    assert s["collisions"] == 0 and not s["completed"]
    landing = next(e for e in r.flight.supervisor.events
                   if e.phase is not None and e.phase.value == "landing")
    assert 10.9 <= landing.t_s <= 11.3              # lost_land_s (3 s) after the last pose


def test_a_drained_battery_warns_then_lands(tmp_path: Path) -> None:
    m = write_file(tmp_path, "b.yaml", "name: b\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, "
               "hold_s: 60}\n")
    cfg = Config()
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, vehicle=dataclasses.replace(
        cfg.sim.vehicle, battery_drain_pct_per_s=8.0)))
    r = fly_simulated(cfg, load_mission(m, cfg), fast=True, seed=1)
    s = r.summary()
    assert s["reason"] == "battery_low" and s["final_state"] == "landed"
    warnings = [e.detail for e in _events(r, EventKind.WARNING)]
    assert any(w.startswith("battery low") for w in warnings)
    assert any("landing" in w for w in warnings)


def test_a_y_up_stream_read_as_z_up_is_refused_before_take_off(tmp_path: Path, capsys) -> None:
    """Motive streams Y-up, the config says z, the drone sits off the axes: its 'height' is
    a horizontal coordinate; the preflight refuses, naming mocap.up_axis; exit 1."""
    m = write_file(tmp_path, "m.yaml", "name: m\nwaypoints:\n  - {x_m: 1, y_m: 0.5, z_m: 1}\n"
               "sim: {start: {x_m: 1.0, y_m: 0.5}}\n")
    c = write_file(tmp_path, "c.yaml", "mocap: {up_axis: z}\nsim: {mocap: {stream_up_axis: y}}\n")
    assert main(["fly", str(m), "--config", str(c), "--fast", "--headless", "--no-log"]) == 1
    err = capsys.readouterr().err
    assert "mocapnav: error: preflight:" in err and "mocap.up_axis" in err


def test_a_y_up_stream_on_the_axis_is_caught_during_the_climb(tmp_path: Path) -> None:
    """On the y axis the height reads right (0), but the climb shows on +y: the take-off is
    cut and the drone landed, naming mocap.up_axis."""
    m = write_file(tmp_path, "m.yaml", "name: m\nwaypoints:\n  - {x_m: 1, y_m: 0, z_m: 1}\n"
               "sim: {start: {x_m: 1.0, y_m: 0.0}}\n")
    cfg = _sim(dataclasses.replace(Config(), mocap=dataclasses.replace(Config().mocap,
                                                                        up_axis="z")),
               stream_up_axis="y")
    r = fly_simulated(cfg, load_mission(m, cfg), fast=True, seed=1)
    s = r.summary()
    assert s["reason"] == "up_axis_mismatch" and not s["completed"]
    assert "mocap.up_axis" in s["error"] and "+y" in s["error"]
    assert s["final_state"] == "landed"


def test_a_rigid_body_yawed_off_the_nose_is_caught_on_the_first_motion(tmp_path: Path) -> None:
    m = write_file(tmp_path, "m.yaml", "name: m\nwaypoints:\n  - {x_m: 1.0, y_m: 0, z_m: 1}\n")
    cfg = _sim(Config(), body_yaw_offset_deg=90.0)
    r = fly_simulated(cfg, load_mission(m, cfg), fast=True, seed=1)
    s = r.summary()
    assert s["reason"] == "heading_mismatch" and s["final_state"] == "landed"
    assert "x axis is not along the drone's nose" in s["error"]
    assert r.flight.supervisor.reason is ExitReason.HEADING_MISMATCH


@pytest.mark.parametrize("layout", ["030", "147"])
def test_a_crowded_layout_bounded_by_the_envelope_raises_no_heading_alarm(layout: str) -> None:
    """Two of the six crowded layouts that 630bbfa landed with a false heading_mismatch on a
    right rigid body (030 after the turn-around at the far waypoint, where the envelope held
    the command back from a box and the fence; 147 on its first leg): the watchdog envelope
    bounds the command, the drone flies the bounded one, and the check judges that one, by
    the vehicle's response to it. Both complete."""
    cfg = Config()
    r = fly_simulated(cfg, load_mission(DATA / f"crowded_layout_{layout}.yaml", cfg), fast=True,
                      seed=0)
    s = r.summary()
    assert r.flight.supervisor.envelope is not None and r.flight.supervisor.envelope.bounded
    assert s["reason"] == "completed" and s["completed"] and s["collisions"] == 0, s["error"]


@pytest.mark.parametrize("offset_deg", [90.0, -90.0])
def test_a_yawed_body_on_a_crowded_layout_is_caught_before_the_fence(offset_deg: float) -> None:
    cfg = _sim(Config(), body_yaw_offset_deg=offset_deg)
    r = fly_simulated(cfg, load_mission(DATA / "crowded_layout_147.yaml", cfg), fast=True, seed=0)
    s = r.summary()
    assert s["reason"] == "heading_mismatch" and s["final_state"] == "landed", s["error"]
    assert s["collisions"] == 0


def test_a_correct_set_up_passes_every_check(tmp_path: Path) -> None:
    cfg = Config()
    m = write_file(tmp_path, "m.yaml", "name: m\nwaypoints:\n  - {x_m: 1.0, y_m: 0.5, z_m: 1}\n"
               "sim: {start: {x_m: -0.5, y_m: 0.3, yaw_deg: 40}}\n")
    r = fly_simulated(cfg, load_mission(m, cfg), fast=True, seed=1)
    s = r.summary()
    assert s["completed"] and s["error"] is None, s
    assert MocapParams().stream_up_axis is None and SimConfig() and VehicleParams()
