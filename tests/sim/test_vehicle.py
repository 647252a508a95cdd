"""The AR.Drone model against the checks in docs/simulator.md ("Checks of the model"),
derived independently from the identified constants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocapnav.config import VehicleParams, WindParams
from mocapnav.core.tilt import HOVER, TiltCommand
from mocapnav.core.types import DroneMode
from mocapnav.mission import ObstacleSpec, Occlusion
from mocapnav.sim.model.ardrone import ArdroneVehicle
from mocapnav.sim.model.simulator import SimScenario, Simulator, quat_from_euler_zyx


def _flying(params: VehicleParams | None = None, yaw: float = 0.0) -> ArdroneVehicle:
    v = ArdroneVehicle(params or VehicleParams(), np.random.default_rng(0), (0.0, 0.0, 1.0), yaw)
    v.mode = DroneMode.HOVERING
    return v


def _hold(v: ArdroneVehicle, cmd: TiltCommand, seconds: float, dt: float = 0.01) -> None:
    t = v.t_s
    while v.t_s < t + seconds - 1e-9:
        v.receive_pcmd(v.t_s, cmd)          # resent like the real link does
        v.step_to(v.t_s + dt)


def test_full_pitch_terminal_speed_and_rise_time() -> None:
    v = _flying()
    _hold(v, TiltCommand(0.0, -1.0, 0.0, 0.0), 12.0)      # pitch -1 = nose down = forward
    terminal = 9.81 * math.tan(0.209) / 0.58                # drag balance, ~3.6 m/s
    assert v.vx_w_mps == pytest.approx(terminal, rel=0.02)
    assert 3.4 < v.vx_w_mps < 3.8 and abs(v.vy_w_mps) < 1e-3
    v2 = _flying()
    _hold(v2, TiltCommand(0.0, -1.0, 0.0, 0.0), 1.9 + 0.2)  # + command delay and tilt lag
    assert v2.vx_w_mps / terminal == pytest.approx(0.63, abs=0.05)


def test_full_gaz_and_yaw_rate() -> None:
    v = _flying()
    _hold(v, TiltCommand(0.0, 0.0, 1.0, 0.0), 3.1)
    assert v.vz_w_mps == pytest.approx(0.69, abs=0.02)
    v = _flying()
    _hold(v, TiltCommand(0.0, 0.0, 0.0, -1.0), 2.0)         # AR.Drone yaw -1 = counter-clockwise
    assert v.yaw_rate_radps == pytest.approx(math.radians(100), rel=0.01)


def test_roll_and_yaw_signs_in_world() -> None:
    v = _flying(yaw=math.pi / 2)                              # facing world +y
    _hold(v, TiltCommand(-1.0, 0.0, 0.0, 0.0), 3.0)         # roll -1 = left = world -x here
    assert v.vx_w_mps < -1.0 and abs(v.vy_w_mps) < 0.05


def test_onboard_hover_brakes() -> None:
    v = _flying()
    v.vx_w_mps = 3.6
    x0 = v.x_w_m
    _hold(v, HOVER, 8.0)
    assert abs(v.vx_w_mps) < 0.1
    assert 1.5 < v.x_w_m - x0 < 3.5                               # spec: about 2.8 m


def test_command_delay() -> None:
    v = _flying(VehicleParams(hover_bias_mps=0.0, hover_noise_mps=0.0))
    v.receive_pcmd(0.0, TiltCommand(0.0, -1.0, 0.0, 0.0))
    v.step_to(0.099)
    assert v.pitch_fwd_rad == 0.0
    v.step_to(0.2)
    assert v.pitch_fwd_rad > 0.0


def test_takeoff_land_emergency() -> None:
    v = ArdroneVehicle(VehicleParams(), np.random.default_rng(0))
    assert v.mode is DroneMode.LANDED
    v.receive_ref(0.0, fly=True, emergency=False)
    for k in range(1, 600):
        v.receive_ref(k * 0.01, fly=True, emergency=False)
        v.step_to(k * 0.01)
    assert v.mode is DroneMode.HOVERING and 0.7 <= v.z_w_m <= 1.0       # spec: 0.7-1.0 m
    t = v.t_s
    v.receive_ref(t, fly=False, emergency=False)
    v.step_to(t + 0.5)
    assert v.mode is DroneMode.LANDING and v.vz_w_mps < -0.2
    v.step_to(t + 5.0)
    assert v.mode is DroneMode.LANDED and v.z_w_m == 0.0
    v.receive_ref(v.t_s, fly=True, emergency=False)
    v.step_to(v.t_s + 2.0)
    v.receive_ref(v.t_s, fly=True, emergency=True)
    v.step_to(v.t_s + 0.2)
    assert v.mode is DroneMode.EMERGENCY
    v.step_to(v.t_s + 2.0)
    assert v.z_w_m == 0.0


def test_link_loss_hovers() -> None:
    v = _flying()
    v.receive_pcmd(0.0, TiltCommand(0.0, -0.5, 0.0, 0.0))
    v.step_to(2.5)
    assert v.mode is DroneMode.HOVERING


def _sim(**kw) -> Simulator:
    return Simulator(SimScenario(**kw), np.random.default_rng(1))


def test_mocap_rate_noise_and_occlusion() -> None:
    s = _sim(occlusions=(Occlusion(0.5, 0.25, "absent"), Occlusion(1.0, 0.25, "untracked")),
             wind=WindParams(sigma_mps=0.0))
    frames = []
    while s.next_capture_s <= 1.5:
        s.advance_to(s.next_capture_s)
        frames.append(s.capture())
    assert len(frames) == 180                                  # 120 Hz
    t = np.array([f.t_capture_s for f in frames])
    assert np.allclose(np.diff(t), 1 / 120)
    lat = np.array([f.t_deliver_s - f.t_capture_s for f in frames])
    assert 0.004 <= lat.min() and lat.max() <= 0.006
    absent = [f for f in frames if 0.5 <= f.t_capture_s < 0.75]
    assert absent and all(f.body("drone") is None for f in absent)
    untracked = [f for f in frames if 1.0 <= f.t_capture_s < 1.25]
    assert untracked and all(not f.body("drone").tracking_valid for f in untracked)
    seen = [f.body("drone").p_w_m for f in frames if f.t_capture_s < 0.5]
    assert np.std(np.array(seen), axis=0).max() < 0.001          # sub-millimetre noise


def test_moving_obstacle_ping_pong_and_collisions() -> None:
    spec = ObstacleSpec("walker", (0.4, 0.4), ((-1.0, 0.0), (1.0, 0.0)), speed_mps=0.5)
    assert spec.position(0.0) == (-1.0, 0.0)
    assert spec.position(2.0) == pytest.approx((0.0, 0.0))
    assert spec.position(4.0) == pytest.approx((1.0, 0.0))
    assert spec.position(6.0) == pytest.approx((0.0, 0.0))    # coming back
    s = _sim(obstacles=(ObstacleSpec("box", (0.4, 0.4), ((0.0, 0.0),)),),
             start_p_w_m=(0.4, 0.0, 0.0))                      # hull overlaps the box
    s.advance_to(0.01)
    s.advance_to(0.02)
    assert s.collisions.collisions == 1                        # one contact, not one per step
    assert s.collisions.min_clearance_m == pytest.approx(0.4 - 0.2 - 0.3)


def test_quaternion_matches_rotation() -> None:
    yaw, pitch, roll = 0.7, 0.1, -0.2
    x, y, z, w = quat_from_euler_zyx(yaw, pitch, roll)
    assert x * x + y * y + z * z + w * w == pytest.approx(1.0)
    from mocapnav.core.frames import yaw_from_quat_xyzw
    assert yaw_from_quat_xyzw(x, y, z, w) == pytest.approx(yaw)


def test_deterministic() -> None:
    def run(seed: int) -> list:
        s = Simulator(SimScenario(), np.random.default_rng(seed))
        s.receive_ref(True)
        out = []
        while s.next_capture_s <= 3.0:
            s.advance_to(s.next_capture_s)
            out.append(s.capture().bodies)
        return out
    assert run(4) == run(4)
    assert run(4) != run(5)
