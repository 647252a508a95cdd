"""The air observer (core/wind_observer.py) and the watchdog envelope's path in a wind, against
the simulator's own AR.Drone model (sim/model/ardrone.py) in a steady wind: the path predicted
with the observed air is right where the no-wind one is wrong."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocapnav.core.envelope import EnvelopeParams, TiltHold, WatchdogEnvelope
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.tilt import TiltParams, velocity_to_tilt
from mocapnav.core.types import DroneMode, Estimate, LinkAction, LinkCommand, VelocityCommand
from mocapnav.core.wind_observer import SEND_LAG_S, TiltHistory, WindObserver
from mocapnav.sim.model.ardrone import ArdroneVehicle

VP = VehicleParams(hover_bias_mps=0.0, hover_noise_mps=0.0)   # the onboard flow exact
TP = TiltParams()
RATE_HZ = 120.0          # the estimates (the mocap's rate)
LINK_EVERY = 4           # the link sends every 4th command (30 Hz)


def _est(d: ArdroneVehicle, coasting: bool = False) -> Estimate:
    return Estimate(d.t_s, (d.x_w_m, d.y_w_m, d.z_w_m), d.yaw_w_rad,
                    (d.vx_w_mps, d.vy_w_mps, d.vz_w_mps), d.yaw_rate_radps, (1e-6,) * 3, 1e-6,
                    (1e-4,) * 3, 1e-4, coasting)


def _fly_in_wind(wind: tuple[float, float], cmd_w: tuple[float, float], yaw: float,
                 seconds: float) -> tuple[ArdroneVehicle, WatchdogEnvelope, Estimate,
                                          LinkCommand]:
    """The simulated drone flying a velocity command (world frame, m/s) in ``wind`` for
    ``seconds``, every command through the envelope (nothing near: none bounded) and every
    4th sent; the drone, the envelope, the last estimate and the last command."""
    drone = ArdroneVehicle(VP, np.random.default_rng(0), (0.0, 0.0, 1.0), yaw)
    drone.mode = DroneMode.FLYING
    drone.wind_xy_w = wind
    env = WatchdogEnvelope(TiltHold.of(TP, VP), EnvelopeParams(0.3))
    c, s = math.cos(yaw), math.sin(yaw)
    cmd_b = (c * cmd_w[0] + s * cmd_w[1], -s * cmd_w[0] + c * cmd_w[1], 0.0)
    n = round(seconds * RATE_HZ)
    for k in range(n + 1):
        drone.step_to(k / RATE_HZ)
        est = _est(drone)
        vb = (c * est.v_w_mps[0] + s * est.v_w_mps[1], -s * est.v_w_mps[0] + c * est.v_w_mps[1],
              est.v_w_mps[2])
        lc = LinkCommand(LinkAction.FLY, VelocityCommand(cmd_b, 0.0), vb, yaw)
        out = env.bound(est, lc, [])
        assert out is lc
        if k % LINK_EVERY == 0 and k < n:
            drone.step_to(est.t_s + SEND_LAG_S)      # it leaves with the link's cycle
            drone.receive_pcmd(drone.t_s, velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, TP))
    return drone, env, est, lc


def _path_error_m(drone: ArdroneVehicle, env: WatchdogEnvelope, est: Estimate,
                  lc: LinkCommand, t_max_s: float) -> list[tuple[float, float]]:
    """(t, |truth - predicted|) over the path of ``lc`` as its last command (sent after
    ``est``), up to ``t_max_s`` into it."""
    path = env.path(est, lc)
    drone.step_to(est.t_s + SEND_LAG_S)
    drone.receive_pcmd(drone.t_s, velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, TP))
    out = []
    for t, x, y, _ in path[1:]:
        if t > t_max_s:
            break
        drone.step_to(est.t_s + t)
        out.append((t, math.hypot(drone.x_w_m - x, drone.y_w_m - y)))
    return out


@pytest.mark.parametrize("wind, cmd, yaw", [((0.3, -0.1), (0.4, 0.0), 0.0),
                                            ((-0.2, 0.25), (0.1, -0.5), 1.2)])
def test_the_observer_finds_a_steady_wind(wind: tuple[float, float],
                                          cmd: tuple[float, float], yaw: float) -> None:
    _, env, _, _ = _fly_in_wind(wind, cmd, yaw, 3.0)
    assert env.air is not None
    assert math.dist(env.air.w_mps, wind) < 0.02, env.air.w_mps


@pytest.mark.parametrize("wind, cmd, yaw", [((0.3, -0.1), (0.4, 0.0), 0.0),
                                            ((-0.2, 0.25), (0.1, -0.5), 1.2)])
def test_in_a_steady_wind_the_path_with_the_air_is_right_and_without_wrong(
        wind: tuple[float, float], cmd: tuple[float, float], yaw: float) -> None:
    """The held tilt balances the drag on the air-relative velocity: a model without the air
    sees the drone slow by the wind and is 0.2-0.3 m short after the 2 s watchdog; with the
    observed air within 3 cm over the hold and the onboard hover's brake (4 s)."""
    drone, env, est, lc = _fly_in_wind(wind, cmd, yaw, 3.0)
    with_air = _path_error_m(drone, env, est, lc, 4.0)
    assert max(e for _, e in with_air) < 0.03, with_air
    drone, env, est, lc = _fly_in_wind(wind, cmd, yaw, 3.0)
    assert env.air is not None
    env.air.w_mps = (0.0, 0.0)               # the model before the observer
    without = _path_error_m(drone, env, est, lc, 4.0)
    assert max(e for _, e in without) > 0.15, without


def test_the_tilt_in_effect_follows_the_commands_in_flight() -> None:
    """A command acts command_delay_s + SEND_LAG_S after its estimate; the tilt follows it
    first order; what has not acted yet is pending."""
    h = TiltHistory(0.1, 0.1)
    h.sent(0.0, (0.1, 0.0))
    assert h.tilt_at(0.1) == (0.0, 0.0)       # not acting yet: level
    assert h.pending(0.1) == [(0.0, 0.0, 0.0), (pytest.approx(0.02), 0.1, 0.0)]
    h.sent(0.05, (0.1, 0.0))
    tilt = h.tilt_at(0.14)                    # 0.02 s after the first acted
    assert tilt is not None
    assert tilt[0] == pytest.approx(0.1 * (1.0 - math.exp(-0.2))) and tilt[1] == 0.0
    h.sent(0.08, None)                        # the onboard hover: unknown
    assert h.tilt_at(0.3) is None
    h.sent(0.1, (0.0, 0.2))
    assert h.tilt_at(0.1) == (0.0, 0.0)       # afresh from level
    assert h.tilt_at(0.5) is None             # no command for more than gap_s


def test_the_observer_resets_on_a_mode_change_and_skips_coasting() -> None:
    drone, env, est, _ = _fly_in_wind((0.3, 0.0), (0.3, 0.0), 0.0, 2.0)
    air = env.air
    assert air is not None and air.w_mps[0] > 0.2
    w = air.w_mps
    drone.step_to(est.t_s + 1.0 / RATE_HZ)
    assert air.update(_est(drone, coasting=True)) == w      # a prediction: not used
    hover = LinkCommand(LinkAction.HOVER)
    env.bound(_est(drone), hover, [])                       # the onboard hover goes out
    drone.step_to(drone.t_s + 1.0 / RATE_HZ)
    assert env.bound(_est(drone), hover, []) is hover
    assert air.w_mps == (0.0, 0.0) and air.v_mps is None    # unknown tilt: afresh


def test_the_air_is_bounded() -> None:
    h = TiltHistory(0.1, 0.1)
    air = WindObserver(h, 0.58)
    for k in range(240):   # level, yet accelerating at 3 m/s^2: no wind explains it
        t = k / RATE_HZ
        h.sent(t, (0.0, 0.0))
        air.update(Estimate(t, (1.5 * t * t, 0.0, 1.0), 0.0, (3.0 * t, 0.0, 0.0), 0.0,
                            (1e-6,) * 3, 1e-6, (1e-4,) * 3, 1e-4, False))
    assert abs(air.w_mps[0]) <= air.p.max_mps


def test_a_command_the_field_dodges_with_still_goes_into_the_history() -> None:
    """While the obstacle field dodges a walker the envelope is not asked to bound, but the
    command goes out all the same: its tilt is in flight for the next path."""
    from mocapnav.core.avoidance import AvoidanceOutput, Threat
    from mocapnav.core.supervisor import bounded

    env = WatchdogEnvelope(TiltHold.of(TP, VP), EnvelopeParams(0.3))
    est = Estimate(1.0, (0.0, 0.0, 1.0), 0.0, (0.3, 0.0, 0.0), 0.0, (1e-6,) * 3, 1e-6,
                   (1e-4,) * 3, 1e-4, False)
    lc = LinkCommand(LinkAction.FLY, VelocityCommand((0.8, 0.0, 0.0), 0.0), (0.3, 0.0, 0.0),
                     0.0)
    dodge = AvoidanceOutput(lc.twist_b, (0.0, 0.0), 0.5, True, 0.3,
                            threats=(Threat("walker", 1.0, 3.0, 0.5, (1.0, 0.0)),))
    assert bounded(env, est, lc, [], dodge) is lc
    (_, fwd, left), = env.tilts.pending(est.t_s)[1:]
    assert (fwd, left) == env._tilt_refs(lc)[:2] and fwd > 0.0   # tilted forward
