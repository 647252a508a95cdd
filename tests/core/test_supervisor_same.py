"""The supervisor's own step, the position controller, the navigator and the obstacle tracks
made cheaper without changing any output, pinned by a digest:

- ``PositionController.update`` over seeded setpoints and estimates (steps forward, none and
  back in time, the horizontal integrals held now and then, outputs saturating);
- ``ObstacleTracks`` over seeded poses of still boxes (the same pose again and again, some at
  -0.0), a box that stands, walks and stands again, walkers pacing to and fro, jittered and
  repeated capture times and a track going stale, ``obstacles`` at each step;
- ``Supervisor.step`` closed round a first-order vehicle (the command's body velocity turned
  to the world, a 0.3 s lag) from the ground to the end: the take-off, waypoints past still
  boxes and a walker seen through the tracks, with the preflight's checks and the AR.Drone's
  response judging the heading (and without them), the fence on, a pilot taking over and
  handing back, every output (the command, the setpoint, the field's output) and the events.

Every float goes into the digest by its bits (``float.hex``). ``DIGEST`` is what cb57819
gives: ``python -c "import sys; sys.path.insert(0, 'tests/core'); import
test_supervisor_same as t; print(t.digest())"`` run in that tree. A deliberate change to what
these compute changes it: say so in the commit and take the new digest. Taken again for issue
18's fifth round (routes 0.25 m clear, ``core.route.shortcut``, ``YieldOutput.clear``): with
those three undone (``avoidance.route_clearance_m=0.35``, ``shortcut`` False, ``clear`` empty)
the step gives cb57819's ``f9162dcd...`` still."""

from __future__ import annotations

import hashlib
import math

import numpy as np

from helpers import bits
from mocapnav.config import Config
from mocapnav.core.avoidance import PotentialField
from mocapnav.core.events import Event
from mocapnav.core.geofence import Geofence
from mocapnav.core.navigator import Navigator, Tolerance, Waypoint
from mocapnav.core.pid import PositionController
from mocapnav.core.pilot import OperatorRequest
from mocapnav.core.response import for_link
from mocapnav.core.route import fence_room
from mocapnav.core.supervisor import OnFinish, Supervisor, Timeouts
from mocapnav.core.tracks import ObstacleTracks
from mocapnav.core.types import DroneMode, Estimate, Setpoint, VelocityCommand

DIGEST = "0d758b79e5c01b48218583ce64acb5c2ddf6275480cf486d402f06b4b3bba540"


def _h(x: object) -> str:
    """Floats by their bits, everything else by repr (helpers.bits); an event by its fields."""
    return bits(x, lambda v: (v.t_s, v.kind.value, v.detail, v.phase)
                if isinstance(v, Event) else None, records=True)


def _estimate(t: float, p: tuple[float, float, float], yaw: float,
              v: tuple[float, float, float], rate: float = 0.0, coasting: bool = False
              ) -> Estimate:
    return Estimate(t, p, yaw, v, rate, (1e-6,) * 3, 1e-6, (1e-4,) * 3, 1e-4, coasting, t)


def _controller(cfg: Config) -> PositionController:
    g = cfg.controller
    return PositionController(g.x.gains(), g.y.gains(), g.z.gains(), g.yaw.gains())


def _pid(out: hashlib._Hash) -> None:
    cfg = Config()
    rng = np.random.default_rng(20261224)
    for run in range(20):
        ctl = _controller(cfg)
        t = 0.0
        for k in range(300):
            t += float(rng.choice([0.0083, 0.0, -0.004, 0.05, 0.0083]))
            sp = Setpoint(tuple(float(v) for v in rng.uniform(-3.0, 3.0, 3)),
                          float(rng.uniform(-4.0, 4.0)))
            e = _estimate(t, tuple(float(v) for v in rng.normal(0.0, 1.0, 3)),
                          float(rng.uniform(-math.pi, math.pi)),
                          tuple(float(v) for v in rng.normal(0.0, 0.5, 3)),
                          float(rng.normal(0.0, 0.5)))
            cmd = ctl.update(sp, e, integrate_xy=bool(k % 7))
            out.update(_h((cmd.v_b_mps, cmd.yaw_rate_radps, ctl.x.integral, ctl.y.integral,
                           ctl.z.integral, ctl.yaw.integral)).encode())
            if k == 150:
                ctl.reset()


def _tracks(out: hashlib._Hash) -> None:
    rng = np.random.default_rng([20261224, 1])
    for run in range(12):
        tr = ObstacleTracks()
        t = 0.0
        for k in range(600):
            t += float(rng.choice([1 / 120, 1 / 120, 0.0, 0.001, 1 / 60]))
            if run % 3 == 2 and 300 < k < 400:
                obs = tr.obstacles(t)           # unseen: the tracks go stale
                out.update(_h(obs).encode())
                continue
            tr.update(t, "still", (1.0, -0.0), (0.4, 0.4), 0.0)
            tr.update(t, "zero", (-0.0, 0.0), (0.3, 0.5), -0.0)
            jit = (float(rng.normal(0.0, 1e-4)), float(rng.normal(0.0, 1e-4)))
            tr.update(t, "jitter", (0.5 + jit[0], 0.5 + jit[1]), (0.4, 0.4), 0.3)
            go = min(max(t - 1.0 - 0.1 * run, 0.0), 1.5)   # still, walks 1.5 s, still again
            tr.update(t, "starter", (-1.0 + 0.3 * go, 0.2 * go), (0.4, 0.4), 0.0)
            x = 1.5 * math.sin(0.4 * t + run)        # pacing to and fro
            tr.update(t, "walker", (x, 0.3 * math.cos(0.2 * t)), (0.4, 0.4), 0.1 * t)
            out.update(_h(tr.obstacles(t)).encode())


def _flight(out: hashlib._Hash, seed: int, preflight: bool, link: str, off_rad: float = 0.0
            ) -> None:
    """``off_rad``: the rigid body's yaw off the nose (the heading check's case)."""
    cfg = Config()
    rng = np.random.default_rng([seed, 3])
    wps = [Waypoint((1.8, float(rng.uniform(-0.4, 0.4)), 1.0), None),
           Waypoint((-1.8, 0.0, 1.0), float(rng.uniform(-2.0, 2.0)), 0.5),
           Waypoint((0.0, 1.0, 1.2), None)]
    fence = Geofence(cfg.geofence)
    sup = Supervisor(Navigator(wps, Tolerance()), _controller(cfg),
                     PotentialField(cfg.avoidance, fence_room(cfg.geofence)),
                     Timeouts(mission_s=60.0), OnFinish.LAND, geofence=fence,
                     preflight=cfg.preflight if preflight else None)
    sup.response = for_link(link, None, cfg.velocity_loop, cfg.sim.vehicle)
    tracks = ObstacleTracks()
    boxes = [("b0", (0.0, float(rng.uniform(-0.3, 0.3))), (0.4, 0.5), 0.2),
             ("b1", (-1.0, 0.6), (0.3, 0.3), 0.0)]
    x, y, z, yaw = -1.5, 0.0, 0.0, float(rng.uniform(-1.0, 1.0))
    vx = vy = vz = 0.0
    mode = DroneMode.LANDED
    t, dt = 0.0, 1.0 / 120.0
    for k in range(120 * 25):
        t += dt
        for name, c, size, byaw in boxes:
            tracks.update(t, name, c, size, byaw)
        tracks.update(t, "walker", (1.0 + 0.3 * math.sin(0.25 * t), 1.2 - 0.3 * t % 2.4),
                      (0.4, 0.4), 0.0)
        obs = tracks.obstacles(t)
        noise = rng.normal(0.0, 5e-4, 3)
        e = _estimate(t, (x + float(noise[0]), y + float(noise[1]), z + float(noise[2])),
                      math.remainder(yaw + off_rad, 2.0 * math.pi), (vx, vy, vz),
                      coasting=k % 500 == 499)
        if k == 1500:
            sup.operator(t, OperatorRequest.MANUAL)
            sup.manual_twist_b = VelocityCommand((0.0, 0.3, 0.0), 0.0)
        if k == 1700:
            sup.operator(t, OperatorRequest.AUTONOMOUS)
        o = sup.step(t, e, mode, obs)
        lc = o.command
        out.update(_h((lc, o.setpoint, o.avoidance, sup.phase, sup.reason)).encode())
        a = lc.action.value
        if a == "takeoff":
            mode = DroneMode.TAKING_OFF
            vz = 0.5
        elif a == "fly":
            mode = DroneMode.FLYING
            c, s = math.cos(yaw), math.sin(yaw)
            bx, by, bz = lc.twist_b.v_b_mps
            k_v = dt / 0.3
            vx += k_v * (c * bx - s * by - vx)
            vy += k_v * (s * bx + c * by - vy)
            vz += k_v * (bz - vz)
            yaw = math.remainder(yaw + lc.twist_b.yaw_rate_radps * dt, 2.0 * math.pi)
        elif a == "land":
            vx = vy = 0.0
            vz = -0.4
            if z <= 0.0:
                mode = DroneMode.LANDED
        else:
            vx = vy = vz = 0.0
        if mode is DroneMode.TAKING_OFF and z >= 0.9:
            mode, vz = DroneMode.HOVERING, 0.0
        x, y, z = x + vx * dt, y + vy * dt, max(0.0, z + vz * dt)
        if sup.t_end_s is not None:
            break
    out.update(_h((sup.events, sup.problem, sup.avoider.stalls)).encode())


def digest() -> str:
    out = hashlib.sha256()
    _pid(out)
    _tracks(out)
    for seed in range(3):
        _flight(out, seed, True, "ardrone")
        _flight(out, seed, True, "mavlink")
        _flight(out, seed, False, "ardrone")
    _flight(out, 0, True, "ardrone", 0.5 * math.pi)
    _flight(out, 1, True, "mavlink", -0.5 * math.pi)
    return out.hexdigest()


def test_the_step_is_cb57819s_to_the_bit() -> None:
    assert digest() == DIGEST
