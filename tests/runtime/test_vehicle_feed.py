"""The vehicle's own sensors reach the estimator through one seam (runtime/vehicle_feed.py):
both links deliver VehicleSamples (AR.Drone demo and full navdata, MAVLink ATTITUDE and
LOCAL_POSITION_NED), the flight log records them on /vehicle/sample, the reader rebuilds them,
and replay feeds the very same samples to the estimator (compared, not only the commands)."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from pathlib import Path

from helpers import short_hover

from mocapnav.codecs.mavlink.events import Attitude, LocalPosition
from mocapnav.codecs.mavlink.vehicle_sample import VehicleSamples, heading_frame_of_enu
from mocapnav.config import Config
from mocapnav.core.estimation import make_estimator
from mocapnav.core.estimator import EstimatorParams
from mocapnav.core.plausibility import PlausibilityParams
from mocapnav.core.types import VehicleSample
from mocapnav.flightlog.reader import vehicle_samples
from mocapnav.interfaces import DroneLink
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import FlightOptions, fly
from mocapnav.runtime.gates import InputGate
from mocapnav.runtime.protocols import Choice
from mocapnav.runtime.replay import replay
from mocapnav.runtime.vehicle_feed import VehicleFeed

def _fly(tmp_path: Path, link: str, cfg: Config) -> Path:
    """A 10 s hover at 1 m (missions/hover.yaml's 60 s hold would only repeat it), logged."""
    log = tmp_path / f"{link}.mcap"
    mission = load_mission(short_hover(tmp_path), cfg)
    flown = fly(cfg, mission, FlightOptions(Choice("natnet"), Choice(link), fast=True, seed=4,
                                            log_path=log))
    assert flown.summary()["completed"]
    assert type(flown.flight.estimator).__name__ == "CoastingEstimator"   # kind cv
    return log


def test_demo_navdata_samples_are_logged_and_replayed_identically(tmp_path: Path) -> None:
    log = _fly(tmp_path, "ardrone", Config())
    samples = vehicle_samples(log)
    assert len(samples) > 100
    s = samples[len(samples) // 2]
    # demo navdata: attitude, velocity, altitude; no rates or accelerations
    assert s.roll_pitch_yaw_rad is not None and s.v_b_flu_mps is not None
    assert s.altitude_m is not None and 0.3 < s.altitude_m < 2.0
    assert s.rates_b_flu_radps is None and s.specific_force_b_flu_mps2 is None
    assert all(b.t_s > a.t_s for a, b in zip(samples, samples[1:]))
    r = replay(log)
    assert r.identical, str(r.divergence)
    assert r.samples_recorded == r.samples_replayed == len(samples)


def test_full_navdata_samples_carry_the_imu(tmp_path: Path) -> None:
    cfg = Config()
    cfg = dataclasses.replace(cfg, link=dataclasses.replace(
        cfg.link, ardrone=dataclasses.replace(cfg.link.ardrone, navdata="full")))
    log = _fly(tmp_path, "ardrone", cfg)
    samples = vehicle_samples(log)
    airborne = [s for s in samples if s.altitude_m is not None and s.altitude_m > 0.5]
    assert len(airborne) > 1000                       # 200 Hz, not 15
    s = airborne[len(airborne) // 2]
    assert s.rates_b_flu_radps is not None and s.specific_force_b_flu_mps2 is not None
    assert abs(s.specific_force_b_flu_mps2[2] - 9.81) < 0.5   # hovering: about +g along z up
    r = replay(log)
    assert r.identical, str(r.divergence)
    assert r.samples_recorded == r.samples_replayed == len(samples)


def test_mavlink_samples_come_from_attitude_and_local_position(tmp_path: Path) -> None:
    log = _fly(tmp_path, "mavlink", Config())
    samples = vehicle_samples(log)
    att = [s for s in samples if s.roll_pitch_yaw_rad is not None]
    pos = [s for s in samples if s.v_b_flu_mps is not None]
    assert len(att) > 100 and len(pos) > 100
    assert all(s.rates_b_flu_radps is not None and s.v_b_flu_mps is None for s in att)
    airborne = [s for s in pos if s.altitude_m > 0.5]
    n = len(airborne)
    hover = airborne[n // 3: 2 * n // 3]          # the hover: climbing and sinking hardly
    assert hover and all(abs(s.v_b_flu_mps[2]) < 0.3 for s in hover)
    r = replay(log)
    assert r.identical, str(r.divergence)
    assert r.samples_recorded == r.samples_replayed == len(samples)


def test_local_position_ned_becomes_heading_frame_velocity() -> None:
    b = VehicleSamples()
    b.on_message(LocalPosition(1, 1, 0.5, (0.0, 0.0, 1.0), (1.0, 0.0, 0.2)), 1.0)
    yaw = math.pi / 2                                 # facing north (ENU)
    b.on_message(Attitude(1, 1, 0.51, 0.1, -0.05, yaw, (0.01, 0.02, 0.03)), 1.01)
    b.on_message(LocalPosition(1, 1, 0.52, (0.0, 0.0, 1.2), (0.0, 1.0, -0.1)), 1.02)
    first, attitude, second = b.take()
    assert first.v_b_flu_mps is None and first.altitude_m == 1.0   # no heading yet
    assert attitude.roll_pitch_yaw_rad == (0.1, -0.05, yaw)
    assert attitude.rates_b_flu_radps == (0.01, 0.02, 0.03) and attitude.t_vehicle_s == 0.51
    vx, vy, vz = second.v_b_flu_mps                      # north while facing north: forward
    assert math.isclose(vx, 1.0) and abs(vy) < 1e-12 and vz == -0.1
    assert second.altitude_m == 1.2 and b.take() == []
    assert heading_frame_of_enu((0.0, 1.0, 0.0), 0.0) == (0.0, 1.0, 0.0)


class _Link(DroneLink):
    async def run(self, commands) -> None:  # noqa: ANN001
        raise NotImplementedError


def test_the_feed_gates_drops_stale_and_can_withhold_the_velocity() -> None:
    rejected: Counter[str] = Counter()
    gate = InputGate(PlausibilityParams(), rejected)
    link = _Link()
    est = make_estimator("cv", EstimatorParams())
    est.measurement(0.0, (0.0, 0.0, 1.0, 0.0))
    seen: list[VehicleSample] = []
    feed = VehicleFeed(link, est, gate, None)
    feed.on_sample = seen.append
    link.deliver_sample(VehicleSample(1.0, (math.nan, 0.0, 0.0), v_b_flu_mps=(0.2, 0.0, 0.0)))
    link.deliver_sample(VehicleSample(0.5, v_b_flu_mps=(0.2, 0.0, 0.0)))        # older: stale
    link.deliver_sample(VehicleSample(1.1, v_b_flu_mps=(90.0, 0.0, 0.0), altitude_m=math.inf))
    assert feed.step() == 1            # the first (coasting: the pose is 1 s old) is fused
    assert feed.taken == 3 and feed.stale == 1 and not link.samples
    assert seen[0].roll_pitch_yaw_rad is None and seen[0].v_b_flu_mps == (0.2, 0.0, 0.0)
    assert seen[1].v_b_flu_mps is None and seen[1].altitude_m is None
    assert dict(rejected) == {"sample:roll_pitch_yaw_rad:non_finite": 1,
                              "sample:v_b_flu_mps:too_fast": 1,
                              "sample:altitude_m:non_finite": 1}
    off = VehicleFeed(link, est, gate, None, fuse_velocity=False)
    link.deliver_sample(VehicleSample(1.2, v_b_flu_mps=(0.2, 0.0, 0.0)))
    assert off.step() == 0                             # no velocity: nothing the cv could use
