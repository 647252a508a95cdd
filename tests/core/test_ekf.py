"""The attitude-driven EKF (core/ekf.py): its Jacobians against finite differences, coasting
through a 2 s occlusion on the identified AR.Drone model far better than constant velocity,
the flow and tilt biases learnt, outliers refused; and ``estimator.kind: ekf`` in the config."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mocapnav.config import load_config
from mocapnav.core.ekf import (
    BAX,
    BAY,
    BFX,
    BFY,
    N_STATES,
    PX,
    PZ,
    VX,
    YAW,
    AttitudeEkf,
    EkfEstimator,
    flow_jacobian,
    flow_model,
    motion,
    motion_jacobian,
    tilt_acceleration,
)
from mocapnav.core.ekf_params import DRAG_PER_S, EkfParams
from mocapnav.core.estimation import ESTIMATOR_KINDS, StateEstimator, make_estimator
from mocapnav.core.estimator import CoastingEstimator, EstimatorParams
from mocapnav.core.tilt import G_MPS2
from mocapnav.core.types import VehicleSample
from mocapnav.errors import ConfigError

from helpers import write_file

G = G_MPS2


def _numeric_jacobian(fun, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:  # noqa: ANN001
    cols = []
    for j in range(x.size):
        d = np.zeros_like(x)
        d[j] = eps
        cols.append((fun(x + d) - fun(x - d)) / (2 * eps))
    return np.array(cols).T


def _state(rng: np.random.Generator) -> np.ndarray:
    x = rng.normal(0.0, 0.5, N_STATES)
    x[YAW] = 2.5          # near the wrap: the Jacobian must not see it
    return x


@pytest.mark.parametrize("u", [(0.8, -0.4), None])
@pytest.mark.parametrize("h", [0.008, 0.02])
def test_the_motion_jacobian_matches_finite_differences(u, h: float) -> None:  # noqa: ANN001
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = _state(rng)
        num = _numeric_jacobian(lambda s: motion(s, u, h, DRAG_PER_S), x)
        assert np.allclose(motion_jacobian(x, u, h, DRAG_PER_S), num, atol=1e-8)


def test_the_flow_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(4)
    for _ in range(5):
        x = _state(rng)
        assert np.allclose(flow_jacobian(x), _numeric_jacobian(flow_model, x), atol=1e-8)


def test_the_tilt_drives_the_model_as_the_identified_dynamics_say() -> None:
    # pitch + nose down speeds forward, roll + right side down speeds to the right
    ax, ay = tilt_acceleration(0.1, 0.2)
    assert math.isclose(ax, G * math.tan(0.2)) and math.isclose(ay, -G * math.tan(0.1))
    x = np.zeros(N_STATES)
    x[YAW] = math.pi / 2                     # facing +y: forward is +y in the world
    for _ in range(2000):                    # 40 s at full forward tilt: the drag's balance
        x = motion(x, tilt_acceleration(0.0, 0.209), 0.02, DRAG_PER_S)
    v_inf = G * math.tan(0.209) / DRAG_PER_S  # 3.6 m/s (docs/simulator.md)
    assert abs(x[VX]) < 1e-9 and math.isclose(x[VX + 1], v_inf, rel_tol=1e-3)


# -- a flight on the identified model ------------------------------------------------------------

class _Truth:
    """The identified AR.Drone (docs/simulator.md): first-order tilt (0.1 s) toward a schedule,
    ``a = R(yaw) g tan(tilt) - 0.58 v``, integrated at 1 kHz; yaw fixed, height fixed."""

    def __init__(self, yaw: float = 0.4) -> None:
        self.t, self.yaw = 0.0, yaw
        self.p = np.array([0.0, 0.0, 1.0])
        self.v = np.zeros(3)
        self.roll = self.pitch = 0.0

    @staticmethod
    def reference(t: float) -> tuple[float, float]:
        pitch = 0.10 if t < 3.0 else -0.06 if t < 4.6 else 0.09 if t < 5.4 else -0.04
        return 0.06 * math.sin(1.3 * t), pitch

    def step_to(self, t_end: float, h: float = 1e-3) -> None:
        while self.t < t_end - 1e-12:
            dt = min(h, t_end - self.t)
            roll_ref, pitch_ref = self.reference(self.t)
            e = math.exp(-dt / 0.1)
            self.roll = roll_ref + (self.roll - roll_ref) * e
            self.pitch = pitch_ref + (self.pitch - pitch_ref) * e
            ux, uy = tilt_acceleration(self.roll, self.pitch)
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            a = np.array([c * ux - s * uy, s * ux + c * uy, 0.0]) - DRAG_PER_S * self.v
            a[2] = 0.0
            self.p = self.p + self.v * dt + 0.5 * a * dt * dt
            self.v = self.v + a * dt
            self.t += dt

    def flow(self, bias: tuple[float, float]) -> tuple[float, float, float]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return (c * self.v[0] + s * self.v[1] + bias[0], -s * self.v[0] + c * self.v[1]
                + bias[1], self.v[2])


def _fly(est: StateEstimator, gap=(4.0, 6.0), t_end: float = 6.05,  # noqa: ANN001
         flow_bias: tuple[float, float] | None = None, attitude_bias: float = 0.0,
         seed: int = 1) -> tuple[float, _Truth]:
    """Poses at 120 Hz (0.2 mm noise) but in ``gap``, attitude (and flow) at 15 Hz, a poll
    every 30 ms; the error of the last prediction of the gap (m) and the truth."""
    rng = np.random.default_rng(seed)
    truth = _Truth()
    events = sorted([(k / 120.0, "pose") for k in range(1, int(t_end * 120))]
                    + [(k / 15.0 + 0.001, "sample") for k in range(1, int(t_end * 15))]
                    + [(gap[0] + 0.03 * k, "poll") for k in range(1, 200)
                       if gap[0] + 0.03 * k < gap[1]])
    err = math.nan
    for t, kind in events:
        truth.step_to(t)
        if kind == "pose" and not gap[0] <= t < gap[1]:
            z = (*(truth.p + rng.normal(0.0, 2e-4, 3)), truth.yaw + rng.normal(0.0, 1e-3))
            est.measurement(t, z)
        elif kind == "sample":
            est.vehicle_sample(VehicleSample(
                t, (truth.roll + attitude_bias, truth.pitch + attitude_bias, 0.0),
                v_b_flu_mps=None if flow_bias is None else truth.flow(flow_bias),
                altitude_m=truth.p[2]))
        elif kind == "poll":
            out = est.poll(t)
            if out is not None:
                err = float(np.linalg.norm(np.array(out.p_w_m) - truth.p))
    return err, truth


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_coasting_on_the_attitude_beats_constant_velocity_by_ten(seed: int) -> None:
    """A 2 s occlusion while the drone brakes and speeds up again, no velocity sensor: the
    prediction driven by the reported attitude (15 Hz, as demo navdata) ends the gap more than
    ten times closer than constant velocity (measured on seeds 1-3: 1.9-4.6 cm against
    67 cm, 15-35 times)."""
    p = EstimatorParams(meas_sigma_xyz_m=(0.003,) * 3)
    e_ekf, _ = _fly(EkfEstimator(p), seed=seed)
    e_cv, _ = _fly(CoastingEstimator(p), seed=seed)
    assert e_ekf < 0.05
    assert e_cv > 10.0 * e_ekf


def test_with_the_optical_flow_too_the_ekf_still_wins() -> None:
    """Both fuse the same biased flow (15 Hz) across the gap: the EKF, its flow bias learnt
    while the pose was tracked, ends it within 2 cm, more than ten times closer than the
    constant-velocity filter (measured on seeds 1-3: 0.25-0.51 cm against 34 cm)."""
    p = EstimatorParams(meas_sigma_xyz_m=(0.003,) * 3)
    e_ekf, _ = _fly(EkfEstimator(p), flow_bias=(0.03, -0.02))
    e_cv, _ = _fly(CoastingEstimator(p), flow_bias=(0.03, -0.02))
    assert e_ekf < 0.02 and e_cv > 10.0 * e_ekf


@pytest.mark.parametrize("psd", [EkfParams().accel_psd_xy_m2ps3, 0.5])
def test_the_biases_converge_while_the_pose_is_tracked(psd: float) -> None:
    """The flow bias with the defaults; the tilt bias is learnt through the dynamics, slowly
    when the model is trusted little (the default 5.0, chosen in flight: after 30 s a third
    of it), within 0.03 m/s^2 with ``accel_psd_xy_m2ps3`` 0.5."""
    est = EkfEstimator(EstimatorParams(meas_sigma_xyz_m=(0.003,) * 3),
                       EkfParams(accel_psd_xy_m2ps3=psd))
    _fly(est, gap=(100.0, 101.0), t_end=30.0, flow_bias=(0.03, -0.02), attitude_bias=0.01)
    bfx, bfy = est.flow_bias_b_mps
    assert abs(bfx - 0.03) < 0.008 and abs(bfy + 0.02) < 0.008
    # a pitch and roll read 0.01 rad too high: the tilt's acceleration is off by about
    # (-g 0.01, +g 0.01) in the heading frame; the filter's bias takes it back
    bax, bay = est.tilt_bias_mps2
    if psd <= 0.5:
        assert abs(bax + G * 0.01) < 0.03 and abs(bay - G * 0.01) < 0.03
    else:
        assert -G * 0.01 < bax < -0.2 * G * 0.01 and 0.2 * G * 0.01 < bay < G * 0.01


def test_outliers_are_refused_by_the_gate_and_a_run_of_them_resets() -> None:
    p = EstimatorParams(reset_after_rejections=5)
    est = EkfEstimator(p)
    for k in range(120):
        assert est.measurement(k / 120.0, (0.0, 0.0, 1.0, 0.0)) is not None
    x_before = est.filter.x.copy()
    assert est.measurement(1.0, (1.0, 0.0, 1.0, 0.0)) is None          # a 1 m jump
    assert est.measurement(1.01, (0.0, 0.0, 1.0, 2.0)) is None         # a flipped body
    assert est.rejected == 2 and np.array_equal(est.filter.x, x_before)
    for k in range(3):
        assert est.measurement(1.02 + 0.01 * k, (2.0, 0.0, 1.0, 0.0)) is None
    out = est.measurement(1.06, (2.0, 0.0, 1.0, 0.0))                  # the 6th: elsewhere
    assert out is not None and out.p_w_m[0] == 2.0 and est.resets == 1


def test_vehicle_outliers_are_refused_too() -> None:
    est = EkfEstimator(EstimatorParams())
    for k in range(120):
        est.measurement(k / 120.0, (0.0, 0.0, 1.0, 0.0))
    assert not est.vehicle_sample(VehicleSample(1.0, v_b_flu_mps=(3.0, 0.0, 0.0)))
    assert est.flow_refused == 1 and abs(est.filter.x[VX]) < 0.01
    # the pose lost: the altitude is fused, but not over an obstacle 0.5 m high
    assert est.vehicle_sample(VehicleSample(1.2, altitude_m=1.01))
    assert not est.vehicle_sample(VehicleSample(1.25, altitude_m=0.5))
    assert est.altitude_fusions == 1 and est.altitude_refused == 1
    assert abs(est.filter.x[PZ] - 1.0) < 0.02


def test_without_a_recent_attitude_the_model_is_constant_velocity() -> None:
    f = AttitudeEkf(EstimatorParams(), EkfParams())
    f.reset(0.0, (0.0, 0.0, 1.0, 0.0))
    f.x[VX] = 1.0
    x, _ = f.predicted(2.0, None)
    assert math.isclose(x[PX], 2.0) and math.isclose(x[VX], 1.0)   # no drag, no tilt
    x, _ = f.predicted(2.0, (0.0, 0.0))
    assert x[VX] < 0.4                                              # level: the drag brakes
    est = EkfEstimator(EstimatorParams())
    est.vehicle_sample(VehicleSample(0.0, (0.0, 0.1, 0.0)))
    assert est.attitude_input(0.4) is not None and est.attitude_input(0.6) is None


def test_its_bias_states_start_at_zero_with_their_sigmas() -> None:
    e = EkfParams()
    f = AttitudeEkf(EstimatorParams(), e)
    f.reset(1.0, (0.1, 0.2, 0.3, 4.0))
    assert f.x[PX] == 0.1 and math.isclose(f.x[YAW], 4.0 - 2 * math.pi)
    assert all(f.x[i] == 0.0 for i in (BAX, BAY, BFX, BFY))
    assert math.isclose(f.P[BFX, BFX], e.flow_bias_sigma_mps ** 2)


def test_ekf_is_selectable_in_the_config(tmp_path: Path) -> None:
    assert ESTIMATOR_KINDS == ("cv", "ekf")
    est = make_estimator("ekf", EstimatorParams(), EkfParams(drag_per_s=0.6))
    assert isinstance(est, EkfEstimator) and isinstance(est, StateEstimator)
    assert est.filter.ekf.drag_per_s == 0.6
    ok = write_file(tmp_path, "ok.yaml", "estimator: {kind: ekf, ekf: {drag_per_s: 0.5}}\n")
    cfg = load_config(ok)
    assert cfg.estimator.kind == "ekf" and cfg.estimator.ekf.drag_per_s == 0.5
    bad = write_file(tmp_path, "bad.yaml", "estimator: {kind: ekf, ekf: {drag_per_s: -1}}\n")
    with pytest.raises(ConfigError, match="estimator.ekf.drag_per_s"):
        load_config(bad)
    with pytest.raises(ValueError, match="expected one of cv, ekf, got 'ukf'"):
        make_estimator("ukf", EstimatorParams())


def test_process_noise_is_the_continuous_white_acceleration_per_pair() -> None:
    e = EkfParams()
    f = AttitudeEkf(EstimatorParams(), e)
    h = 0.0083
    Q = f.process_noise(h)
    pairs = ((PX, VX, e.accel_psd_xy_m2ps3), (PZ, PZ + 4, e.accel_psd_z_m2ps3),
             (YAW, YAW + 4, e.yaw_accel_psd_rad2ps3))
    for i, j, q in pairs:
        assert np.allclose(Q[np.ix_((i, j), (i, j))],
                           q * np.array([[h ** 3 / 3, h ** 2 / 2], [h ** 2 / 2, h]]))
    assert math.isclose(Q[BFX, BFX], e.flow_bias_walk_mps_per_sqrt_s ** 2 * h)
    assert math.isclose(Q[BAY, BAY], e.tilt_bias_walk_mps2_per_sqrt_s ** 2 * h)
    assert np.count_nonzero(Q) == 4 * 4 + 4 and np.array_equal(Q, Q.T)


def test_the_pose_update_is_the_textbook_kalman_update() -> None:
    """fuse_pose's plain-float S^-1 and its gain against P H' inv(H P H' + R) in numpy, after
    a prediction with a tilt (a full, correlated P)."""
    p = EstimatorParams()
    f = AttitudeEkf(p, EkfParams())
    f.reset(0.0, (0.1, -0.2, 1.0, 2.9))
    for k in range(1, 40):                 # correlate P: a tilted flight with poses
        f.fuse_pose(k / 120.0, (0.1 + 0.01 * k, -0.2, 1.0, 2.9 + 0.002 * k), (0.3, -0.2),
                    None)
    t, z, u = 40 / 120.0, np.array([0.52, -0.19, 1.01, -3.1]), (0.3, -0.2)
    x_pred, P_pred = f.predicted(t, u)
    H = np.zeros((4, N_STATES))
    H[:, :4] = np.eye(4)
    R = np.diag(np.square(p.meas_sigma_per_axis))
    y = z - H @ x_pred
    y[3] = math.remainder(y[3], 2 * math.pi)
    K = P_pred @ H.T @ np.linalg.inv(H @ P_pred @ H.T + R)
    x_ref = x_pred + K @ y
    x_ref[YAW] = math.remainder(x_ref[YAW], 2 * math.pi)
    P_ref = (np.eye(N_STATES) - K @ H) @ P_pred
    assert f.fuse_pose(t, z, u, None) is not None
    assert np.allclose(f.x, x_ref, atol=1e-12) and np.allclose(f.P, P_ref, atol=1e-12)
