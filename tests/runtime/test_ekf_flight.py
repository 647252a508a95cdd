"""``estimator.kind: ekf`` in a flight: it flies the hover over the AR.Drone's wire protocol
with demo navdata, its flight replays bit for bit, and without an attitude from the vehicle
the drone does not take off, the flight saying why."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from helpers import short_hover

from mocapnav.config import Config
from mocapnav.core.ekf import EkfEstimator
from mocapnav.core.supervisor import ExitReason
from mocapnav.interfaces import DroneLink
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import fly_simulated
from mocapnav.runtime.replay import replay
from mocapnav.runtime.vehicle_feed import NO_ATTITUDE
from mocapnav.sim.direct import SimArdroneLink

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _ekf() -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, estimator=dataclasses.replace(cfg.estimator, kind="ekf"))


def test_the_ekf_flies_and_replays_identically(tmp_path: Path) -> None:
    cfg = _ekf()
    log = tmp_path / "ekf.mcap"
    r = fly_simulated(cfg, load_mission(short_hover(tmp_path), cfg), fast=True, seed=5,
                      log_path=log)
    est = r.flight.estimator
    assert isinstance(est, EkfEstimator) and r.summary()["completed"]
    assert est.attitude_samples > 100 and est.flow_fusions > 100 and est.rejected == 0
    rp = replay(log)
    assert rp.identical, str(rp.divergence)
    assert rp.samples_recorded == rp.samples_replayed > 100


def test_without_an_attitude_the_ekf_does_not_take_off(tmp_path: Path, monkeypatch) -> None:
    def deliver_without_attitude(self, sample) -> None:  # noqa: ANN001
        DroneLink.deliver_sample(self, dataclasses.replace(sample, roll_pitch_yaw_rad=None))

    monkeypatch.setattr(SimArdroneLink, "deliver_sample", deliver_without_attitude)
    cfg = _ekf()
    r = fly_simulated(cfg, load_mission(MISSIONS / "hover.yaml", cfg), fast=True, seed=5,
                      direct=True)
    sup = r.flight.supervisor
    assert sup.reason is ExitReason.PREFLIGHT_FAILED and sup.t_takeoff_s is None
    assert sup.problem == f"preflight: the vehicle is not ready to arm: it says {NO_ATTITUDE!r}"
    assert r.flight.feed.taken > 10 and r.flight.feed.attitudes == 0


def test_the_ekf_flies_a_mavlink_vehicle_on_its_attitude(tmp_path: Path) -> None:
    """PX4's ATTITUDE (30 Hz here) drives the model the same way; LOCAL_POSITION_NED's velocity
    teaches the flow bias (a MAVLink vehicle's own estimate, nearly unbiased)."""
    from mocapnav.runtime.assembly import FlightOptions, fly
    from mocapnav.runtime.protocols import Choice

    cfg = _ekf()
    r = fly(cfg, load_mission(MISSIONS / "hover.yaml", cfg),
            FlightOptions(Choice("natnet"), Choice("mavlink"), fast=True, seed=2))
    est = r.flight.estimator
    assert isinstance(est, EkfEstimator) and r.summary()["completed"]
    assert est.attitude_samples > 100 and est.flow_fusions > 100
    assert all(abs(b) < 0.05 for b in est.flow_bias_b_mps)
