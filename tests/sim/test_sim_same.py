"""The simulator's model (``sim/model/``: the AR.Drone vehicle, the wind and bias processes, the
mocap capture, the collision monitor) made cheaper without changing any output, pinned by a
digest: seeded scenarios (wind or none, mocap bias, bursts of lost frames, outliers, a yaw
offset, occlusions of both modes, still and moving boxes) flown by seeded command streams
(PCMD of every kind including the hover flag, REF take-off, land and emergency, CONFIG limits,
silences past the link timeout), advanced to every capture and to commands in between as
``SimPeer`` does. Every frame, truth sample, vehicle state, the collisions and the generator's
state after the run go into the digest, floats by their bits (``float.hex``).

``DIGEST`` is what cb57819 gives: ``python -c "import sys; sys.path.insert(0, 'tests/sim');
import test_sim_same as t; print(t.digest())"`` run in that tree. A deliberate change to what
the simulator flies changes it: say so in the commit and take the new digest."""

from __future__ import annotations

import hashlib
import math

import numpy as np

from helpers import bits
from mocapnav.core.simparams import (
    MocapParams,
    ObstacleSpec,
    Occlusion,
    VehicleParams,
    WindParams,
)
from mocapnav.core.tilt import HOVER, TiltCommand
from mocapnav.sim.model.simulator import SimScenario, Simulator

DIGEST = "5cf949408d1b391dfd8e166749f37ab25d3b6106b1823f2d7895b9e13bf84a31"


_h = bits   # floats by their bits, everything else by repr (helpers.bits)


def _scenario(rng: np.random.Generator, k: int) -> tuple[SimScenario, MocapParams,
                                                          VehicleParams]:
    boxes = []
    for i in range(int(rng.integers(0, 4))):
        pts = tuple((float(a), float(b)) for a, b in rng.uniform(-2.0, 2.0, (int(
            rng.integers(1, 4)), 2)))
        boxes.append(ObstacleSpec(f"box{i}", (float(rng.uniform(0.2, 0.8)),
                                              float(rng.uniform(0.2, 0.8))), pts,
                                  float(rng.choice([0.0, 0.3, 0.8])),
                                  float(rng.uniform(-math.pi, math.pi)), bool(k % 3 == 0)))
    occ = tuple(Occlusion(float(rng.uniform(0.5, 6.0)), float(rng.uniform(0.05, 1.0)),
                          str(rng.choice(["absent", "untracked"])))
                for _ in range(int(rng.integers(0, 3))))
    wind = WindParams(sigma_mps=float(rng.choice([0.0, 0.1, 0.3])),
                      tau_s=float(rng.uniform(0.5, 3.0)),
                      mean_w_mps=(float(rng.uniform(-0.2, 0.2)), 0.0))
    mocap = MocapParams(rate_hz=float(rng.choice([100.0, 120.0, 240.0])),
                        latency_jitter_s=float(rng.choice([0.0, 0.001, 0.003])),
                        pos_bias_sigma_m=float(rng.choice([0.0, 0.0001])),
                        burst_p_lose=float(rng.choice([0.0, 0.0, 0.05])),
                        outlier_p=float(rng.choice([0.0, 0.0, 0.02])),
                        body_yaw_offset_deg=float(rng.choice([0.0, 0.0, 12.0])))
    vehicle = VehicleParams(drag_per_s=float(rng.choice([0.58, 0.58, 0.0])),
                            hover_bias_mps=float(rng.choice([0.03, 0.0])),
                            hover_noise_mps=float(rng.choice([0.05, 0.0])),
                            link_timeout_s=float(rng.choice([2.0, 0.5])))
    start = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), 0.0)
    return (SimScenario(start, float(rng.uniform(-math.pi, math.pi)), tuple(boxes), occ, wind),
            mocap, vehicle)


def _command(rng: np.random.Generator) -> TiltCommand:
    if rng.random() < 0.15:
        return HOVER
    u = rng.uniform(-1.0, 1.0, 4)
    if rng.random() < 0.1:
        u = np.zeros(4)
    return TiltCommand(float(u[0]), float(u[1]), float(u[2]), float(u[3]))


def _run(k: int) -> str:
    rng = np.random.default_rng(1000 + k)
    scenario, mocap, vehicle = _scenario(rng, k)
    sim = Simulator(scenario, np.random.default_rng(k), vehicle, mocap)
    out: list[str] = []
    t_cmd = 0.02
    flying = False
    duration_s = 7.0
    while sim.next_capture_s < duration_s:
        # commands between captures, as the peer hands them in (advanced to their time first)
        while t_cmd < sim.next_capture_s:
            if t_cmd > sim.t_s:
                sim.advance_to(t_cmd)
            u = rng.random()
            if u < 0.008 or (not flying and u < 0.5):
                flying = not flying if u < 0.008 else True
                sim.receive_ref(flying, bool(rng.random() < 0.05))
            elif u < 0.013:
                sim.vehicle.configure(tilt_max_rad=float(rng.uniform(0.1, 0.4)),
                                      vz_max_mps=float(rng.uniform(0.3, 1.5)))
            elif u < 0.9:
                sim.receive_pcmd(_command(rng))
            t_cmd += float(rng.choice([1 / 30, 1 / 30, 0.05, 0.7 if k % 4 == 0 else 0.01]))
        sim.advance_to(max(sim.next_capture_s, sim.t_s))
        f = sim.capture()
        v = sim.vehicle
        out.append(_h((f.frame_number, f.t_capture_s, f.t_deliver_s,
                       [(b.name, b.p_w_m, b.q_wb_xyzw, b.yaw_w_rad, b.tracking_valid)
                        for b in f.bodies],
                       v.x_w_m, v.y_w_m, v.z_w_m, v.vx_w_mps, v.vy_w_mps, v.vz_w_mps,
                       v.roll_left_rad, v.pitch_fwd_rad, v.yaw_w_rad, v.yaw_rate_radps,
                       v.battery_pct, v.mode, v.wind_xy_w, v.measured_velocity_b())))
    out.append(_h([(s.t_s, s.p_w_m, s.yaw_w_rad, s.mode, s.occluded) for s in sim.truth]))
    c = sim.collisions
    out.append(_h((c.collisions, c.min_clearance_m, c.events, sim.rng.random())))
    return "\n".join(out)


def digest(runs: int = 24) -> str:
    h = hashlib.sha256()
    for k in range(runs):
        h.update(_run(k).encode())
    return h.hexdigest()


def test_the_simulator_flies_as_before() -> None:
    assert digest() == DIGEST
