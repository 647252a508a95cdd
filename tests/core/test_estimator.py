"""The constant-velocity Kalman filter and the coasting estimator.

The reference is filterpy's ``KalmanFilter`` fed F, Q, H, R built here from the thesis formulas
(the thesis's filter, docs/architecture.md "The core"), not from mocapnav's own helpers.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocapnav.core.checked import RangeError
from mocapnav.core.estimator import (
    CoastingEstimator,
    ConstantVelocityKF,
    EstimatorParams,
    kf_step_matrix,
)
from mocapnav.core.frames import wrap_to_pi

PARAMS = EstimatorParams()
ACCEL, SIGMA = PARAMS.accel_noise_per_axis, PARAMS.meas_sigma_per_axis
RATE_HZ = 120.0


# -- the thesis model, written out independently -------------------------------------------------
def thesis_F(dt: float) -> np.ndarray:
    F = np.eye(8)
    for i in range(4):
        F[i, i + 4] = dt                      # x_t = x_{t-1} + v_{t-1} dt
    return F


def thesis_Q(dt: float, accel: tuple[float, ...]) -> np.ndarray:
    Q = np.zeros((8, 8))
    for i, a in enumerate(accel):
        Q[i, i] = a**2 * dt**4 / 4
        Q[i, i + 4] = Q[i + 4, i] = a**2 * dt**3 / 2
        Q[i + 4, i + 4] = a**2 * dt**2
    return Q


def thesis_H() -> np.ndarray:
    H = np.zeros((4, 8))
    H[0, 0] = H[1, 1] = H[2, 2] = H[3, 3] = 1.0
    return H


def thesis_R(sigma: tuple[float, ...]) -> np.ndarray:
    return np.diag([s**2 for s in sigma])


def initial_P(params: EstimatorParams) -> np.ndarray:
    return np.diag([s**2 for s in params.meas_sigma_per_axis]
                   + [s**2 for s in params.initial_vel_sigma_per_axis])


def fresh_kf(params: EstimatorParams, t0: float, z0: np.ndarray) -> ConstantVelocityKF:
    kf = ConstantVelocityKF(params)
    kf.reset(t0, z0, [s**2 for s in params.initial_vel_sigma_per_axis])
    return kf


def jittered_times(rng: np.random.Generator, n: int) -> np.ndarray:
    """Capture times at ~120 Hz with +-50 % jitter and an occasional dropped run of frames."""
    dt = (1.0 / RATE_HZ) * rng.uniform(0.5, 1.5, size=n)
    drops = rng.random(n) < 0.01
    dt[drops] *= rng.integers(2, 12, size=int(drops.sum()))
    return np.cumsum(dt)


# -- filterpy differential test ------------------------------------------------------------------
def test_matches_filterpy_over_10000_jittered_steps() -> None:
    from filterpy.kalman import KalmanFilter   # with scipy: only in the worker that runs this

    rng = np.random.default_rng(20170623)
    params = EstimatorParams(accel_noise_xyz_mps2=(0.3, 0.2, 0.25), accel_noise_yaw_radps2=0.1,
                             meas_sigma_xyz_m=(0.01, 0.012, 0.008), meas_sigma_yaw_rad=0.02)
    n = 10_000
    t = jittered_times(rng, n)
    truth = np.column_stack([
        1.5 * np.sin(0.4 * t), 1.0 * np.cos(0.3 * t), 1.0 + 0.3 * np.sin(0.7 * t),
        1.2 * np.sin(0.2 * t),                # yaw stays within +-1.2 rad: no wrap involved
    ])
    z = truth + rng.normal(scale=params.meas_sigma_per_axis, size=(n, 4))

    ref = KalmanFilter(dim_x=8, dim_z=4)
    ref.x = np.concatenate([z[0], np.zeros(4)]).reshape(8, 1)
    ref.P = initial_P(params)
    ref.H = thesis_H()
    ref.R = thesis_R(params.meas_sigma_per_axis)
    kf = fresh_kf(params, t[0], z[0])
    np.testing.assert_allclose(kf.x, ref.x.ravel(), rtol=0, atol=1e-15)
    np.testing.assert_allclose(kf.P, ref.P, rtol=0, atol=0)

    worst_x = worst_p = 0.0
    for k in range(1, n):
        dt = t[k] - t[k - 1]
        ref.F = thesis_F(dt)
        ref.Q = thesis_Q(dt, params.accel_noise_per_axis)
        ref.predict()
        ref.update(z[k].reshape(4, 1))
        kf.step(t[k], z[k])
        worst_x = max(worst_x, float(np.max(np.abs(kf.x - ref.x.ravel()))))
        worst_p = max(worst_p, float(np.max(np.abs(kf.P - ref.P))))
        # relative too: the covariance entries are ~1e-5, an absolute 1e-9 alone would be lax
        np.testing.assert_allclose(kf.P, ref.P, rtol=1e-9, atol=1e-18)
    assert worst_x < 1e-9
    assert worst_p < 1e-9
    assert kf.t_s == t[-1]
    # the filter tracked something: a sanity check that the comparison was not trivial
    assert np.max(np.abs(kf.x[:4] - truth[-1])) < 0.05


def test_class_agrees_with_matrix_form_across_yaw_wrap() -> None:
    rng = np.random.default_rng(5)
    n = 3000
    t = jittered_times(rng, n)
    yaw = wrap_to_pi_arr(-2.5 + 1.3 * t)       # a steady turn: crosses +-pi several times
    z = np.column_stack([0.2 * t, -0.1 * t, np.full(n, 1.0), yaw])
    z += rng.normal(scale=0.01, size=z.shape)
    z[:, 3] = wrap_to_pi_arr(z[:, 3])
    kf = fresh_kf(PARAMS, t[0], z[0])
    x, P = kf.x.copy(), kf.P.copy()
    for k in range(1, n):
        x, P = kf_step_matrix(x, P, z[k], t[k] - t[k - 1], ACCEL, SIGMA)
        kf.step(t[k], z[k])
        d = kf.x - x
        d[3] = wrap_to_pi(d[3])
        assert np.max(np.abs(d)) < 1e-9
        np.testing.assert_allclose(kf.P, P, rtol=1e-9, atol=1e-18)
    assert np.count_nonzero(np.abs(np.diff(z[:, 3])) > math.pi) >= 3   # the wrap was exercised


def wrap_to_pi_arr(a: np.ndarray) -> np.ndarray:
    return np.array([wrap_to_pi(float(v)) for v in a])


# -- yaw continuity -------------------------------------------------------------------------------
def test_yaw_estimate_is_continuous_through_the_wrap() -> None:
    rng = np.random.default_rng(11)
    rate = 1.0                                 # rad/s, a steady turn
    n = int(20 * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    true_yaw = 3.0 + rate * t
    meas_yaw = wrap_to_pi_arr(true_yaw + rng.normal(scale=0.005, size=n))
    est = CoastingEstimator(PARAMS)
    prev = None
    crossings = 0
    for k in range(n):
        e = est.measurement(t[k], (0.0, 0.0, 1.0, meas_yaw[k]))
        assert -math.pi < e.yaw_w_rad <= math.pi
        if prev is not None:
            assert abs(wrap_to_pi(e.yaw_w_rad - prev)) < 0.05, f"yaw jumped at t={t[k]:.3f}"
            crossings += abs(e.yaw_w_rad - prev) > math.pi
        if t[k] > 2.0:
            assert abs(wrap_to_pi(e.yaw_w_rad - true_yaw[k])) < 0.03
            assert e.yaw_rate_radps == pytest.approx(rate, abs=0.1)
        prev = e.yaw_w_rad
    assert crossings >= 3


def test_yaw_measurement_just_across_pi_is_unwrapped() -> None:
    kf = fresh_kf(PARAMS, 0.0, np.array([0.0, 0.0, 1.0, math.pi - 0.01]))
    kf.step(0.01, (0.0, 0.0, 1.0, -math.pi + 0.01))   # 0.02 rad further on, across the cut
    yaw = kf.x[3]
    assert abs(wrap_to_pi(yaw - (math.pi - 0.01))) < 0.02 + 1e-9
    assert abs(wrap_to_pi(yaw - math.pi)) < 0.011      # between the two, near the cut
    assert -math.pi < yaw <= math.pi
    assert kf.x[7] > 0.0                                # turning counter-clockwise


# -- coasting -------------------------------------------------------------------------------------
def test_coasting_timeline() -> None:
    """Measurements at 120 Hz for 1 s, a 2 s gap, then measurements again; polled every ms."""
    period = PARAMS.coast_period_s
    est = CoastingEstimator(PARAMS)
    v_true = (0.5, -0.2, 0.1)
    yaw_rate = 0.3
    rng = np.random.default_rng(3)

    def z_at(ts: float) -> tuple[float, float, float, float]:
        noise = rng.normal(scale=0.002, size=4)
        return (v_true[0] * ts + noise[0], v_true[1] * ts + noise[1],
                1.0 + v_true[2] * ts + noise[2], wrap_to_pi(2.9 + yaw_rate * ts + noise[3]))

    gap_start, gap_end = 1.0, 3.0
    queue = [k / RATE_HZ for k in range(121)] + [gap_end + k / RATE_HZ for k in range(61)]
    pre_gap = None
    P_pre = np.zeros((8, 8))
    coasted = []
    fused_after = []
    for ms in range(3501):
        now = ms / 1000.0
        while queue and queue[0] <= now + 1e-12:
            ts = queue.pop(0)
            e = est.measurement(ts, z_at(ts))
            assert not e.coasting
            assert e.t_s == ts and e.t_pose_s == ts
            if ts >= gap_end:
                fused_after.append(e)
            else:
                pre_gap, P_pre = e, est.kf.P.copy()
        out = est.poll(now)
        if out is not None:
            assert gap_start < now < gap_end, f"coasting output at {now} outside the gap"
            assert out.t_s == now
            coasted.append(out)
    assert pre_gap is not None and pre_gap.t_s == gap_start

    # one prediction per period across the 2 s gap, each within one poll step (1 ms)
    assert coasted, "no prediction during the gap"
    assert gap_start + period <= coasted[0].t_s <= gap_start + period + 0.001 + 1e-9
    gaps = np.diff([c.t_s for c in coasted])
    assert np.all(gaps >= period - 1e-9)
    assert np.all(gaps <= period + 0.001 + 1e-9)
    assert coasted[-1].t_s >= gap_end - period - 0.001 - 1e-9       # until the gap's end
    assert est.coasted_outputs == len(coasted)

    # each prediction is a constant-velocity extrapolation of the last fused estimate
    for c in coasted:
        assert c.coasting
        dt = c.t_s - pre_gap.t_s
        for i in range(3):
            assert c.p_w_m[i] == pytest.approx(pre_gap.p_w_m[i] + pre_gap.v_w_mps[i] * dt,
                                               abs=1e-12)
        assert abs(wrap_to_pi(c.yaw_w_rad - (pre_gap.yaw_w_rad + pre_gap.yaw_rate_radps * dt))) \
            < 1e-12
        assert -math.pi < c.yaw_w_rad <= math.pi
        assert c.v_w_mps == pre_gap.v_w_mps
        assert c.yaw_rate_radps == pre_gap.yaw_rate_radps
        assert c.t_pose_s == pre_gap.t_s                 # the age of the pose it came from
    # the extrapolation followed the true motion (thesis experiment 5)
    assert coasted[-1].p_w_m[0] == pytest.approx(v_true[0] * coasted[-1].t_s, abs=0.05)

    # the published variances are the diagonal of F P F' + Q over the time since the last fusion
    for c in coasted[:: 10]:
        dt = c.t_s - pre_gap.t_s
        P_pred = np.diag(thesis_F(dt) @ P_pre @ thesis_F(dt).T + thesis_Q(dt, ACCEL))
        np.testing.assert_allclose((*c.var_p_m2, c.var_yaw_rad2, *c.var_v_m2ps2,
                                    c.var_yaw_rate_rad2ps2), P_pred, rtol=1e-9)

    # uncertainty grows monotonically while coasting
    for a, b in itertools.pairwise(coasted):
        assert all(vb > va for va, vb in zip(a.var_p_m2, b.var_p_m2))
        assert b.var_yaw_rad2 > a.var_yaw_rad2
        assert all(vb > va for va, vb in zip(a.var_v_m2ps2, b.var_v_m2ps2))
        assert b.var_yaw_rate_rad2ps2 > a.var_yaw_rate_rad2ps2

    # measurements return: fused (the variance falls back), no more coasting
    back = fused_after[0]
    assert not back.coasting
    assert all(vb < vc for vb, vc in zip(back.var_p_m2, coasted[-1].var_p_m2))
    assert fused_after[-1].var_p_m2[0] < 10 * PARAMS.meas_sigma_per_axis[0] ** 2


def _walk(est: CoastingEstimator, t0: float, t1: float, rng: np.random.Generator) -> None:
    for ts in np.arange(t0, t1, 1.0 / RATE_HZ):
        est.measurement(float(ts), (0.4 * ts, 0.1, 1.0, 0.2) + rng.normal(scale=0.005, size=4))


def test_gap_is_bridged_with_dt_from_timestamps() -> None:
    """Coasting does not advance the filter: the first measurement after a gap is one
    predict+update over the whole gap, as the matrix form computes it."""
    rng = np.random.default_rng(8)
    est = CoastingEstimator(PARAMS)
    _walk(est, 0.0, 1.0, rng)
    t_last = est.kf.t_s
    x0, P0 = est.kf.x.copy(), est.kf.P.copy()
    for ms in range(1, 1500):
        est.poll(t_last + ms / 1000.0)
    assert est.coasted_outputs > 40
    np.testing.assert_array_equal(est.kf.x, x0)      # polling never touched the filter
    z = np.array([0.4 * (t_last + 1.5), 0.1, 1.0, 0.2])
    e = est.measurement(t_last + 1.5, z)
    x_ref, P_ref = kf_step_matrix(x0, P0, z, 1.5, ACCEL, SIGMA)
    np.testing.assert_allclose(est.kf.x, x_ref, atol=1e-12)
    np.testing.assert_allclose(est.kf.P, P_ref, rtol=1e-9, atol=1e-18)
    assert not e.coasting and e.t_s == t_last + 1.5
    assert est.poll(t_last + 1.5 + PARAMS.coast_period_s) is None   # coasting stopped


def test_out_of_order_measurement_does_not_go_backwards() -> None:
    rng = np.random.default_rng(9)
    est = CoastingEstimator(PARAMS)
    _walk(est, 0.0, 1.0, rng)
    t_last = est.kf.t_s
    x0, P0 = est.kf.x.copy(), est.kf.P.copy()
    late = np.array([0.39, 0.1, 1.0, 0.2])
    e = est.measurement(t_last - 0.02, late)           # captured before the newest one
    assert est.kf.t_s == t_last and e.t_s == t_last
    x_ref, P_ref = kf_step_matrix(x0, P0, late, 0.0, ACCEL, SIGMA)
    np.testing.assert_allclose(est.kf.x, x_ref, atol=1e-12)     # fused with dt = 0
    np.testing.assert_allclose(est.kf.P, P_ref, rtol=1e-9, atol=1e-18)
    # the pose's age still counts from the newest capture time
    assert est.seconds_since_measurement(t_last + 0.015) == pytest.approx(0.015)
    assert est.poll(t_last + 0.015) is None
    # the next one in order uses dt from the newest timestamp, not from the late one
    x1, P1 = est.kf.x.copy(), est.kf.P.copy()
    z = np.array([0.4 * (t_last + 0.01), 0.1, 1.0, 0.2])
    est.measurement(t_last + 0.01, z)
    x_ref, P_ref = kf_step_matrix(x1, P1, z, 0.01, ACCEL, SIGMA)
    np.testing.assert_allclose(est.kf.x, x_ref, atol=1e-12)
    np.testing.assert_allclose(est.kf.P, P_ref, rtol=1e-9, atol=1e-18)


def test_late_measurement_after_a_prediction_is_fused_forward() -> None:
    """A frame stamped before the last published prediction is still fused with dt >= 0 from
    the last fused measurement."""
    rng = np.random.default_rng(10)
    est = CoastingEstimator(PARAMS)
    _walk(est, 0.0, 1.0, rng)
    t_last = est.kf.t_s
    x0, P0 = est.kf.x.copy(), est.kf.P.copy()
    pred = est.poll(t_last + 0.2)
    assert pred is not None and pred.coasting
    z = np.array([0.4 * (t_last + 0.15), 0.1, 1.0, 0.2])
    e = est.measurement(t_last + 0.15, z)
    x_ref, _ = kf_step_matrix(x0, P0, z, 0.15, ACCEL, SIGMA)
    np.testing.assert_allclose(est.kf.x, x_ref, atol=1e-12)
    assert e.t_s == t_last + 0.15 and not e.coasting


def test_no_coasting_while_measurements_flow() -> None:
    est = CoastingEstimator(PARAMS)
    assert est.poll(0.0) is None                        # nothing before the first measurement
    assert est.seconds_since_measurement(1.0) == math.inf
    for ms in range(2000):
        now = ms / 1000.0
        if ms % 8 == 0:                                # 125 Hz
            est.measurement(now, (0.0, 0.0, 1.0, 0.0))
        assert est.poll(now) is None
    assert est.coasted_outputs == 0
    assert est.seconds_since_measurement(2.0) == pytest.approx(2.0 - 1.992)


def test_first_measurement_initializes_state_and_covariance() -> None:
    est = CoastingEstimator(PARAMS)
    e = est.measurement(5.0, (1.0, 2.0, 3.0, 4.0))      # yaw 4 rad wraps
    assert est.initialized
    assert e.p_w_m == (1.0, 2.0, 3.0)
    assert e.yaw_w_rad == pytest.approx(4.0 - 2 * math.pi)
    assert e.v_w_mps == (0.0, 0.0, 0.0) and e.yaw_rate_radps == 0.0   # thesis: zero velocities
    np.testing.assert_array_equal(est.kf.P, initial_P(PARAMS))


# -- covariance properties -------------------------------------------------------------------------
steps = st.lists(
    st.tuples(
        st.floats(min_value=0.0, max_value=2.0, allow_nan=False),                  # dt
        st.tuples(*[st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)] * 4),  # z
    ),
    min_size=1, max_size=60,
)
noise = st.tuples(*[st.floats(min_value=1e-3, max_value=5.0)] * 4)
sigma = st.tuples(*[st.floats(min_value=1e-3, max_value=1.0)] * 4)


@given(steps, noise, sigma)
@settings(max_examples=300, deadline=None)
def test_covariance_stays_symmetric_psd(seq, accel, meas) -> None:
    params = EstimatorParams(accel_noise_xyz_mps2=accel[:3], accel_noise_yaw_radps2=accel[3],
                             meas_sigma_xyz_m=meas[:3], meas_sigma_yaw_rad=meas[3])
    kf = fresh_kf(params, 0.0, np.zeros(4))
    t = 0.0
    for dt, z in seq:
        t += dt
        kf.step(t, z)
        P = kf.P
        np.testing.assert_array_equal(P, P.T)
        scale = float(np.max(np.abs(P)))
        assert np.min(np.linalg.eigvalsh(P)) >= -1e-12 * scale
        assert np.all(np.isfinite(kf.x))
        assert -math.pi < kf.x[3] <= math.pi
        _, _, vp, vv = kf.predicted(t + 0.5)
        assert min(vp) >= 0.0 and min(vv) >= 0.0


def test_params_are_validated() -> None:
    with pytest.raises(RangeError, match="coast_period_s"):
        EstimatorParams(coast_period_s=0.0)
    with pytest.raises(RangeError, match="meas_sigma_xyz_m"):
        EstimatorParams(meas_sigma_xyz_m=(0.01, 0.01, -0.01))
