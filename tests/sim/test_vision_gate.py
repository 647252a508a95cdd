"""The simulated autopilots' innovation gate on external vision (sim/autopilot/vision_fusion.py,
as PX4's ev_pos_control.cpp and ArduPilot's AP_NavEKF3_PosVelFusion.cpp gate it)."""

from __future__ import annotations

import math

from mocapnav.sim.autopilot.vision_fusion import VisionFusion, ardupilot_gate, px4_gate

RATE_HZ = 30.0


def _fly(fusion: VisionFusion, seconds: float, forged, t0_s: float = 0.0) -> float:
    """The vehicle still at the origin; vision at 30 Hz reporting ``forged(t)`` (m, in x):
    the estimate's largest x error."""
    worst, n = 0.0, int(seconds * RATE_HZ)
    for k in range(n):
        t = t0_s + k / RATE_HZ
        fusion.record(t, (0.0, 0.0, 1.0))
        fusion.fuse(t, t, (forged(t), 0.0, 1.0))
        worst = max(worst, abs(fusion.error_p_w_m[0]))
    return worst


def test_px4_refuses_a_teleport_its_imu_did_not_feel_then_resets_to_it_after_1_s() -> None:
    f = VisionFusion(gate=px4_gate())
    _fly(f, 5.0, lambda t: 0.0)
    assert f.rejected == 0
    # 2 m in 0.5 s: the estimate stays with the IMU (within the first few samples' pull)
    worst = _fly(f, 0.9, lambda t: min(2.0, 4.0 * (t - 5.0)), t0_s=5.0)
    assert f.rejected > 10 and worst < 0.6, (f.rejected, worst)
    assert f.resets == 0
    _fly(f, 0.5, lambda t: 2.0, t0_s=5.9)         # refused for 1 s: reset to the vision
    assert f.resets == 1 and abs(f.error_p_w_m[0] - 2.0) < 0.05


def test_px4_follows_a_slow_drift_it_cannot_tell_from_motion() -> None:
    f = VisionFusion(gate=px4_gate())
    _fly(f, 12.0, lambda t: 0.25 * t)              # 0.25 m/s: each innovation small
    assert f.rejected == 0
    assert abs(f.error_p_w_m[0] - 0.25 * 12.0) < 0.3   # the estimate went with it


def test_the_gates_sizes_follow_the_firmware_defaults() -> None:
    px4, apm = px4_gate(), ardupilot_gate()
    a, _ = px4.gains(1 / RATE_HZ)
    assert 0.05 < a < 0.12
    one_axis = 5.0 * math.sqrt(px4.observation_var_m2() / (1 - a))
    assert 0.45 < one_axis < 0.6                   # EKF2_EVP_NOISE 0.1 m, EKF2_EVP_GATE 5
    assert px4.passes((0.9 * one_axis, 0.0, 0.0), a) == (True, True)
    assert px4.passes((1.1 * one_axis, 0.0, 0.0), a) == (False, True)
    a, _ = apm.gains(1 / RATE_HZ)                  # VISO_POS_M_NSE 0.2, EK3_POS_I_GATE 500
    assert apm.passes((1.0, 1.0, 0.0), a)[0] and not apm.passes((1.2, 1.2, 0.0), a)[0]
