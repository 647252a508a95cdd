"""Coasting on a measured velocity: the velocity loop damps with it, and the failsafe ladder
flies on the prediction for failsafe.coast_measured_s while the vehicle's velocity is fused
(core/estimation.py velocity_measured, core/failsafe.py TrackingWatch, core/supervisor.py
fenced_fly)."""

from __future__ import annotations

from mocapnav.core.estimation import velocity_measured
from mocapnav.core.estimator import CoastingEstimator, EstimatorParams
from mocapnav.core.failsafe import TrackingWatch
from mocapnav.core.supervisor import fenced_fly
from mocapnav.core.types import Estimate, VehicleSample, VelocityCommand


def _lost(flow: bool, coast_s: float = 1.0) -> Estimate:
    """The cv estimator tracked at rest for 0.25 s, then the pose lost for ``coast_s``, the
    vehicle's velocity fused every 5 ms (full navdata) when ``flow``; the prediction then."""
    est = CoastingEstimator(EstimatorParams(accel_noise_xyz_mps2=(1.0, 1.0, 1.0),
                                            meas_sigma_xyz_m=(0.003, 0.003, 0.003)))
    for i in range(31):
        est.measurement(i / 120.0, (0.0, 0.0, 1.0, 0.0))
    t_last = 30 / 120.0
    if flow:
        fused = [est.vehicle_sample(VehicleSample(t_last + 0.005 * k,
                                                  v_b_flu_mps=(0.2, 0.0, 0.0)))
                 for k in range(1, int(coast_s / 0.005) + 1)]
        assert fused[-1] and sum(fused) >= len(fused) - 6   # but the first coast period's
    out = est.poll(t_last + coast_s)
    assert out is not None and out.coasting
    return out


def test_a_velocity_is_measured_while_tracked_or_while_the_vehicles_own_is_fused() -> None:
    assert velocity_measured(_lost(flow=True))
    assert not velocity_measured(_lost(flow=False))               # predicted only
    assert not velocity_measured(_lost(flow=False, coast_s=0.15))  # 0.15 s on is enough


def test_the_velocity_loop_damps_with_a_measured_velocity_only() -> None:
    cmd = VelocityCommand((0.3, 0.0, 0.0), 0.0)
    measured = fenced_fly(_lost(flow=True), cmd, None)
    assert measured.v_b_est_mps is not None and abs(measured.v_b_est_mps[0] - 0.2) < 0.02
    assert fenced_fly(_lost(flow=False), cmd, None).v_b_est_mps is None


def test_the_ladder_flies_on_a_measured_velocity_for_coast_measured_s() -> None:
    for flow, blind in ((True, False), (False, True)):
        est = _lost(flow=flow, coast_s=1.0)
        watch = TrackingWatch(0.5, 0.15, measured_coast_s=2.5)
        assert (watch.blind_s(est.t_s, est) is not None) is blind
    est = _lost(flow=True, coast_s=2.6)
    assert TrackingWatch(0.5, 0.15, measured_coast_s=2.5).blind_s(est.t_s, est) is not None
    est = _lost(flow=True, coast_s=1.0)     # the default: coast_measured_s as coast_s
    assert TrackingWatch(0.5, 0.15).blind_s(est.t_s, est) is not None
