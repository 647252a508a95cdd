"""The vehicle velocity's bias learnt against the mocap (core/flow_bias.py), also while the
drone accelerates onto a leg (where the filter's own velocity lags)."""

from __future__ import annotations

import math
import random

from mocapnav.core.estimator import CoastingEstimator, EstimatorParams
from mocapnav.core.flow_bias import FlowBiasCalibration
from mocapnav.core.types import VehicleSample

BIAS_B = (0.02, -0.015)     # body x, y (m/s)
YAW = 0.6
LEG_S = 2.5                 # the acceleration onto the leg starts


def _truth(t_s: float) -> tuple[float, float, float, float]:
    """(x, y, vx, vy), world: at rest until LEG_S, then 2 m/s^2 along +y to 0.5 m/s, then
    cruising (a thesis leg's start)."""
    if t_s < LEG_S:
        return 0.0, 0.0, 0.0, 0.0
    ta = min(t_s - LEG_S, 0.25)
    y = 0.5 * 2.0 * ta * ta + 0.5 * max(0.0, t_s - LEG_S - 0.25)
    return 0.0, y, 0.0, 2.0 * ta


def _flow(t_s: float, rng: random.Random, noise: float) -> tuple[float, float]:
    _, _, vx, vy = _truth(t_s)
    c, s = math.cos(YAW), math.sin(YAW)
    return (c * vx + s * vy + BIAS_B[0] + rng.uniform(-noise, noise),
            -s * vx + c * vy + BIAS_B[1] + rng.uniform(-noise, noise))


def _fly(until_s: float, sink, rng: random.Random, noise: float = 0.05) -> None:
    """Mocap poses at 120 Hz (0.15 mm noise) and velocity samples at 200 Hz, in time order."""
    events = [(k / 120.0, "pose") for k in range(int(until_s * 120) + 1)]
    events += [(k / 200.0 + 0.001, "flow") for k in range(int(until_s * 200))]
    for t, kind in sorted(events):
        if kind == "pose":
            x, y, _, _ = _truth(t)
            sink.pose(t, x + rng.gauss(0, 1.5e-4), y + rng.gauss(0, 1.5e-4))
        else:
            sink.sample(t, _flow(t, rng, noise), YAW)


def test_the_bias_is_learnt_while_the_drone_accelerates() -> None:
    cal = FlowBiasCalibration(0.7)
    _fly(LEG_S + 0.4, cal, random.Random(3))       # at rest, then the whole acceleration, cruising
    bx, by = cal.bias_b_mps
    assert abs(bx - BIAS_B[0]) < 0.003 and abs(by - BIAS_B[1]) < 0.003
    assert cal.used > 200


def test_a_sample_waits_for_the_pose_after_it_and_the_lost_pose_drops_it() -> None:
    cal = FlowBiasCalibration(0.7, half_s=0.05)
    for k in range(13):
        cal.pose(k / 120.0, 0.0, 0.0)
    cal.sample(0.06, (0.1, 0.0), 0.0)
    assert cal.used == 0                   # the pose 50 ms after it has not come
    cal.pose(0.111, 0.0, 0.0)
    assert cal.used == 1 and cal.bias_b_mps == (0.0, 0.0)   # the first only starts the clock
    cal.sample(0.13, (0.1, 0.0), 0.0)
    for k in range(1, 10):
        cal.pose(0.111 + k / 120.0, 0.0, 0.0)
    assert cal.used == 2 and math.isclose(cal.bias_b_mps[0], 0.1 * 0.07 / 0.7)
    cal.sample(0.2, (0.3, 0.0), 0.0)
    cal.drop()
    for k in range(40):
        cal.pose(0.5 + k / 120.0, 0.0, 0.0)
    assert cal.used == 2                   # dropped: never compared


class _Through:
    """The estimator fed like the flight: poses by measurement(), samples by
    vehicle_sample() (yaw: the published estimate's)."""

    def __init__(self, est: CoastingEstimator) -> None:
        self.est = est

    def pose(self, t_s: float, x: float, y: float) -> None:
        self.est.measurement(t_s, (x, y, 1.0, YAW))

    def sample(self, t_s: float, v: tuple[float, float], yaw: float) -> None:
        self.est.vehicle_sample(VehicleSample(t_s, v_b_flu_mps=(v[0], v[1], 0.0)))


def test_the_coasting_estimator_learns_the_bias_against_the_mocap_not_its_lagging_filter(
) -> None:
    """Just after the acceleration onto the leg the filter's velocity lags by about
    sqrt(2) a / omega (several cm/s): a bias learnt against it would be that far off (it
    was, before core/flow_bias.py: 0.05 m/s on the thesis's occlusion seed 0)."""
    est = CoastingEstimator(EstimatorParams(accel_noise_xyz_mps2=(1.0, 1.0, 1.0),
                                            meas_sigma_xyz_m=(0.003, 0.003, 0.003)))
    _fly(LEG_S + 0.3, _Through(est), random.Random(5), noise=0.0)
    bx, by = est.velocity_bias_b
    assert abs(bx - BIAS_B[0]) < 0.002 and abs(by - BIAS_B[1]) < 0.002
    lag = est.kf._v[1] - _truth(LEG_S + 0.3)[3]
    assert abs(lag) > 0.005      # the filter itself does lag (what the bias must not learn)
