"""The simulated AR.Drone's sensors (sim/model/ardrone_sensors.py): statistics of the noise and
bias, what the accelerometers and gyroscopes read when the vehicle's state is set by hand, the
ultrasound's limits and its reading over a surface, and the optical flow's bias."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocapnav.core.simparams import VehicleParams
from mocapnav.core.tilt import G_MPS2
from mocapnav.core.types import DroneMode, Obstacle
from mocapnav.sim.model.ardrone import ArdroneVehicle
from mocapnav.sim.model.ardrone_sensors import ArdroneSensors, SensorParams, Surface

QUIET = SensorParams(accel_noise_mps2=0.0, accel_bias_mps2=0.0, gyro_noise_radps=0.0,
                     gyro_bias_radps=0.0, us_noise_m=0.0)


def _vehicle(z_m: float = 1.0) -> ArdroneVehicle:
    v = ArdroneVehicle(VehicleParams(hover_bias_mps=0.0, hover_noise_mps=0.0),
                       np.random.default_rng(0), (0.0, 0.0, z_m))
    v.mode = DroneMode.FLYING
    return v


def test_at_rest_the_accelerometers_read_gravity_plus_a_fixed_bias_and_white_noise() -> None:
    params = SensorParams()
    sensors = ArdroneSensors(params, np.random.default_rng(7))
    v = _vehicle()
    reads = np.array([sensors.read(v, i * 0.005).specific_force_b_frd_mps2
                      for i in range(4000)])
    bias = np.array(sensors.accel_bias_b_frd)
    assert np.all(np.abs(bias) <= params.accel_bias_mps2) and np.any(bias != 0.0)
    assert reads.mean(axis=0) == pytest.approx(bias + (0.0, 0.0, -G_MPS2), abs=0.005)
    assert reads.std(axis=0) == pytest.approx([params.accel_noise_mps2] * 3, rel=0.06)
    rates = np.array([sensors.read(v, 20 + i * 0.005).rates_b_frd_radps for i in range(4000)])
    assert rates.mean(axis=0) == pytest.approx(sensors.gyro_bias_b_frd, abs=3e-4)
    assert rates.std(axis=0) == pytest.approx([params.gyro_noise_radps] * 3, rel=0.06)


def test_a_steady_tilt_is_read_from_gravity_and_an_acceleration_is_not_a_tilt() -> None:
    sensors = ArdroneSensors(QUIET, np.random.default_rng(0))
    v = _vehicle()
    v.pitch_fwd_rad = 0.1                      # nose down, steady (drag balances: a = 0)
    v.vx_w_mps = 1.0
    sensors.read(v, 0.0)
    r = sensors.read(v, 0.005)
    assert r.specific_force_b_frd_mps2 == pytest.approx(
        (-G_MPS2 * math.sin(0.1), 0.0, -G_MPS2 * math.cos(0.1)))
    assert (r.tilt_theta_rad, r.tilt_phi_rad) == pytest.approx((-0.1, 0.0))
    assert (r.theta_rad, r.phi_rad, r.psi_rad) == pytest.approx((-0.1, 0.0, 0.0))
    # level but speeding up forward at 2 m/s^2: the accelerometers say "nose up"
    v.pitch_fwd_rad = 0.0
    sensors.read(v, 1.0)
    v.vx_w_mps += 2.0 * 0.01
    r = sensors.read(v, 1.01)
    assert r.specific_force_b_frd_mps2 == pytest.approx((2.0, 0.0, -G_MPS2))
    assert r.tilt_theta_rad == pytest.approx(math.atan2(2.0, G_MPS2))


def test_the_gyros_read_the_body_rates_in_frd() -> None:
    sensors = ArdroneSensors(QUIET, np.random.default_rng(0))
    v = _vehicle()
    sensors.read(v, 0.0)
    v.yaw_w_rad = 0.01                         # + counter-clockwise at 1 rad/s for 10 ms
    v.roll_left_rad = -0.005                   # right wing going down at 0.5 rad/s
    r = sensors.read(v, 0.01)
    p, q, rz = r.rates_b_frd_radps
    assert p == pytest.approx(0.5, rel=0.01)          # roll rate, + right wing down
    assert rz == pytest.approx(-1.0, rel=0.01)        # FRD z is down: CCW is negative
    assert abs(q) < 0.01
    # yaw across +-pi is a small turn, not a spin
    v.yaw_w_rad = math.pi - 0.001
    sensors.read(v, 1.0)
    v.yaw_w_rad = -math.pi + 0.001
    assert sensors.read(v, 1.01).rates_b_frd_radps[2] == pytest.approx(-0.2, rel=0.01)


def test_the_ultrasound_range_limits() -> None:
    sensors = ArdroneSensors(QUIET, np.random.default_rng(0))
    assert sensors.ultrasound_m(0.0, 0.0, 1.3) == pytest.approx(1.3)
    assert sensors.ultrasound_m(0.0, 0.0, 0.1) == 0.25      # closer than its minimum
    assert sensors.ultrasound_m(0.0, 0.0, 0.0) == 0.25      # landed
    assert sensors.ultrasound_m(0.0, 0.0, 5.0) == pytest.approx(5.0)
    assert sensors.ultrasound_m(0.0, 0.0, 7.0) == pytest.approx(5.0)   # no echo: holds
    noisy = ArdroneSensors(SensorParams(us_noise_m=0.005), np.random.default_rng(1))
    reads = np.array([noisy.ultrasound_m(0.0, 0.0, 1.0) for _ in range(2000)])
    assert reads.mean() == pytest.approx(1.0, abs=5e-4)
    assert reads.std() == pytest.approx(0.005, rel=0.08)


def test_over_a_box_the_ultrasound_reads_the_distance_to_its_top() -> None:
    table = Surface(Obstacle("table", (2.0, 0.0), (1.0, 1.0)), top_m=0.7)
    sensors = ArdroneSensors(QUIET, np.random.default_rng(0), [table])
    assert sensors.ultrasound_m(2.0, 0.0, 1.2) == pytest.approx(0.5)    # right above it
    # its cone (half angle 0.45 rad) reaches 1.2 tan(0.45) = 0.58 m out: an edge 0.3 m away
    # is seen, one 0.8 m away is not
    assert sensors.ultrasound_m(2.8, 0.0, 1.2) == pytest.approx(0.5)
    assert sensors.ultrasound_m(3.3, 0.0, 1.2) == pytest.approx(1.2)
    assert sensors.ultrasound_m(2.0, 0.0, 0.6) == pytest.approx(0.6)    # below its top: floor


def test_the_optical_flow_carries_the_vehicles_own_bias() -> None:
    v = ArdroneVehicle(VehicleParams(hover_bias_mps=0.03, hover_noise_mps=0.0),
                       np.random.default_rng(5), (0.0, 0.0, 1.0))
    v.mode = DroneMode.HOVERING
    v.step_to(0.01)                              # draws the bias
    sensors = ArdroneSensors(QUIET, np.random.default_rng(0))
    r = sensors.read(v, 0.01)
    fwd, left, _ = v.measured_velocity_b()
    assert r.v_flow_b_frd_mps[:2] == pytest.approx((fwd, -left))
    bias = (fwd - v.v_body()[0], left - v.v_body()[1])
    assert 0.0 < max(abs(b) for b in bias) <= 0.03


def test_reading_the_sensors_draws_nothing_from_the_vehicles_generator() -> None:
    v = _vehicle()
    before = v.rng.bit_generator.state
    sensors = ArdroneSensors(SensorParams(), np.random.default_rng(2))
    for i in range(10):
        sensors.read(v, i * 0.005)
    assert v.rng.bit_generator.state == before
