"""The fast watchdog envelope (core/envelope.py + core/stopping.py) bounds every command to the
same bits as the envelope before the speed work (tests/envelope_reference.py, 630bbfa's code):
seeded random flights of calls (the envelope keeps the previous command's tilt between calls),
both links, with and without the fence and walkers, near boxes and walls so that every branch
runs: the command left alone, a sidestep, the blend ladder, the hover, none clear."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import envelope_reference as ref
import numpy as np
import pytest

from mocapnav.core import envelope as new
from mocapnav.core.geofence import Geofence, GeofenceParams
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.tilt import TiltParams
from mocapnav.core.types import Estimate, LinkAction, LinkCommand, Obstacle, VelocityCommand

FENCE = Geofence(GeofenceParams())


def _bits(lc: LinkCommand) -> tuple:
    """Every number of a link command as its exact bits (float.hex), and its action."""
    def h(v: object) -> object:
        if isinstance(v, float):
            return v.hex()
        if isinstance(v, tuple):
            return tuple(h(x) for x in v)
        return v
    tw = lc.twist_b
    return (lc.action, None if tw is None else (h(tw.v_b_mps), h(tw.yaw_rate_radps)),
            h(lc.v_b_est_mps), h(lc.yaw_w_rad))


def _boxes(rng: np.random.Generator, x: float, y: float, walkers: bool) -> list[Obstacle]:
    """0-6 boxes, most within 1.5 m of the drone (some overlapping it), of 0-0.8 m sides and
    any yaw; a third of them moving when walkers are judged, a few slow ones otherwise."""
    out = []
    for i in range(int(rng.integers(0, 7))):
        r = float(rng.uniform(0.0, 1.5)) if rng.random() < 0.8 else float(rng.uniform(1.5, 5))
        a = float(rng.uniform(-math.pi, math.pi))
        v = (0.0, 0.0)
        if rng.random() < (0.35 if walkers else 0.15):
            s = 1.0 if walkers else 0.04
            v = (float(rng.uniform(-s, s)), float(rng.uniform(-s, s)))
        size = (float(rng.uniform(0.0, 0.8)), float(rng.uniform(0.05, 0.8)))
        out.append(Obstacle(f"b{i}", (x + r * math.cos(a), y + r * math.sin(a)), size,
                            float(rng.uniform(-math.pi, math.pi)), v))
    return out


def _call(rng: np.random.Generator, walkers: bool) -> tuple[Estimate, LinkCommand,
                                                            list[Obstacle]]:
    p = (float(rng.uniform(-3.2, 3.2)), float(rng.uniform(-3.2, 3.2)),
         float(rng.uniform(0.2, 2.6)))
    v = tuple(float(c) for c in rng.uniform(-1.5, 1.5, 3) * rng.uniform(0, 1) * (1, 1, 0.4))
    yaw = float(rng.uniform(-math.pi, math.pi))
    est = Estimate(float(rng.uniform(0, 100)), p, yaw, v, float(rng.uniform(-1, 1)),
                   (1e-6,) * 3, 1e-6, (1e-4,) * 3, 1e-4, False)
    kind = rng.random()
    if kind < 0.05:
        lc = LinkCommand(LinkAction.HOVER, yaw_w_rad=yaw)
    else:
        cmd = tuple(float(c) for c in rng.uniform(-1.2, 1.2, 3) * (1, 1, 0.5))
        vb = (math.cos(yaw) * v[0] + math.sin(yaw) * v[1],
              -math.sin(yaw) * v[0] + math.cos(yaw) * v[1], v[2])
        lc = LinkCommand(LinkAction.FLY, VelocityCommand(cmd, float(rng.uniform(-1.5, 1.5))),
                         vb if kind < 0.9 else None, yaw)
    return est, lc, _boxes(rng, p[0], p[1], walkers)


def _without_air(env: new.WatchdogEnvelope) -> new.WatchdogEnvelope:
    """The envelope with the AR.Drone's air observer, commands in flight and residual margin
    off (EnvelopeParams.air, core/wind_observer.py): the model 630bbfa had, which the speed
    work kept to the bit; with them on the AR.Drone's paths are meant to differ
    (tests/core/test_wind_observer.py)."""
    return new.WatchdogEnvelope(env.model, dataclasses.replace(env.p, air=False), env.fence)


def _pair(link: str, flavour: str | None, fence: bool, walkers: bool):
    envs = []
    for mod in (ref, new):
        env = mod.for_link(link, flavour, TiltParams(), VehicleParams(), 0.3,
                           FENCE if fence else None)
        assert env is not None
        if walkers:
            env = mod.WatchdogEnvelope(env.model, mod.EnvelopeParams(0.3, walkers=True),
                                       FENCE if fence else None)
        if mod is new:
            env = _without_air(env)
        envs.append(env)
    return envs


@pytest.mark.parametrize("link, flavour", [("ardrone", None), ("mavlink", "px4"),
                                           ("mavlink", "ardupilot")])
@pytest.mark.parametrize("fence", [True, False])
@pytest.mark.parametrize("walkers", [False, True])
def test_every_bounded_command_is_the_same_to_the_bit(link: str, flavour: str | None,
                                                      fence: bool, walkers: bool) -> None:
    rng = np.random.default_rng([18, len(link), fence, walkers, len(flavour or "")])
    old_env, new_env = _pair(link, flavour, fence, walkers)
    seen: Counter[str] = Counter()
    for _ in range(600):
        est, lc, obstacles = _call(rng, walkers)
        a = old_env.bound(est, lc, obstacles)
        b = new_env.bound(est, lc, obstacles)
        assert _bits(a) == _bits(b), (est, lc, obstacles)
        assert (a is lc) == (b is lc)
        seen["alone" if a is lc else "hover" if a.action is LinkAction.HOVER else "bounded"] += 1
        # the state carried to the next call
        assert new_env._prev_tilt == old_env._prev_tilt
    assert new_env.bounded == old_env.bounded
    # every outcome was reached (the test judged something)
    assert seen["alone"] > 50 and seen["bounded"] > 50, seen
    if link == "ardrone":
        assert seen["hover"] > 0, seen


def test_paths_and_clearances_are_the_same_to_the_bit() -> None:
    """The pieces the decision is made of: the stopping path of any command and its
    clearance, for both links."""
    rng = np.random.default_rng(1818)
    for link, flavour in (("ardrone", None), ("mavlink", "px4")):
        old_env, new_env = _pair(link, flavour, True, True)
        for _ in range(300):
            est, lc, obstacles = _call(rng, True)
            old_env._prev_tilt = new_env._prev_tilt = tuple(
                float(t) for t in rng.uniform(-0.2, 0.2, 2))
            pa, pb = old_env.path(est, lc), new_env.path(est, lc)
            assert [tuple(v.hex() for v in pt) for pt in pa] == \
                   [tuple(v.hex() for v in pt) for pt in pb]
            assert old_env.clearance_m(pa, obstacles).hex() == \
                   new_env.clearance_m(pb, obstacles).hex()
            assert ref._threats(est.p_w_m[0], est.p_w_m[1], pa, obstacles, 0.3, 0.05) == \
                   _new_threats(est, pb, obstacles)


def _new_threats(est: Estimate, path, obstacles) -> list[tuple[float, float]]:
    from mocapnav.core.stopping import nearest_box, toward_box

    near = nearest_box(path, obstacles, 0.3, 0.05)
    return [] if near is None else toward_box(est.p_w_m[0], est.p_w_m[1], path, *near)


@pytest.mark.parametrize("closed_loop", [True, False])
def test_a_flown_mission_is_bounded_the_same(closed_loop: bool) -> None:
    """Recorded inputs: the calls the supervisor makes in 20 s of a mission round boxes (the
    corners of a 1 m square, 5 boxes on the ring outside it, the fence on), the drone the
    simulator's AR.Drone model following the commands (closed loop) or a circle that never
    does (open loop: the velocity loop holds a full tilt, most commands are bounded, the
    ladder runs), replayed through the old and the new envelope."""
    from mocapnav.config import Config
    from mocapnav.core.avoidance import PotentialField
    from mocapnav.core.estimator import CoastingEstimator
    from mocapnav.core.navigator import Navigator, Tolerance, Waypoint
    from mocapnav.core.pid import PositionController
    from mocapnav.core.supervisor import Phase, Supervisor, Timeouts
    from mocapnav.core.tilt import ardrone_inputs
    from mocapnav.core.types import DroneMode
    from mocapnav.sim.model.ardrone import ArdroneVehicle

    cfg = Config()
    rng = np.random.default_rng(20261224)
    boxes = [Obstacle(f"b{i}", (1.55 * math.cos(a), 1.55 * math.sin(a)), (0.4, 0.3), a)
             for i, a in enumerate(2 * math.pi * k / 5 + 0.4 for k in range(5))]
    corners = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
    nav = Navigator([Waypoint((x, y, 1.0)) for _ in range(20) for x, y in corners],
                    Tolerance(cfg.navigator.position_tolerance_m, cfg.yaw_tolerance_rad))
    c = cfg.controller
    env = new.for_link("ardrone", None, cfg.velocity_loop, cfg.sim.vehicle,
                       cfg.avoidance.hull_radius_m, Geofence(cfg.geofence))
    assert env is not None
    env = _without_air(env)
    sup = Supervisor(nav, PositionController(c.x.gains(), c.y.gains(), c.z.gains(), c.yaw.gains()),
                     PotentialField(cfg.avoidance), Timeouts(mission_s=1e9), "hover",
                     envelope=env)
    calls: list[tuple[Estimate, LinkCommand, list[Obstacle]]] = []
    bound = env.bound

    def recorded(est: Estimate, lc: LinkCommand, obstacles) -> LinkCommand:
        calls.append((est, lc, list(obstacles)))
        return bound(est, lc, obstacles)

    env.bound = recorded  # type: ignore[method-assign]
    est = CoastingEstimator(cfg.estimator.params())
    drone = ArdroneVehicle(cfg.sim.vehicle, np.random.default_rng(5), (1.0, 0.0, 1.0), 2.5)
    drone.mode = DroneMode.FLYING
    for k in range(2400):
        t = k / 120.0
        if closed_loop:
            drone.step_to(t)
            x, y, z, yaw = drone.x_w_m, drone.y_w_m, drone.z_w_m, drone.yaw_w_rad
        else:
            a = 2 * math.pi * t / 20.0
            x, y, z, yaw = math.cos(a), math.sin(a), 1.0, math.remainder(2.5 + 0.6 * t, 2 * math.pi)
        n = rng.normal(0.0, 1.0, 4)
        pose = (x + 5e-4 * float(n[0]), y + 5e-4 * float(n[1]), z + 5e-4 * float(n[2]),
                math.remainder(yaw + 2e-3 * float(n[3]), 2 * math.pi))
        e = est.measurement(t, pose)
        out = sup.step(t, e, DroneMode.HOVERING if k < 2 else DroneMode.FLYING, boxes)
        drone.receive_pcmd(t, ardrone_inputs(out.command, cfg.velocity_loop).tilt)
    assert sup.phase is Phase.MISSION and len(calls) > 2000
    old_env, new_env = _pair("ardrone", None, True, False)
    changed = gentler = 0
    for e, lc, obstacles in calls:
        a, b = old_env.bound(e, lc, obstacles), new_env.bound(e, lc, obstacles)
        assert _bits(a) == _bits(b) and (a is lc) == (b is lc), (e, lc)
        changed += a is not lc
        gentler += a is not lc and a.action is LinkAction.FLY     # a sidestep or a blend
    assert new_env.bounded == old_env.bounded == changed == env.bounded
    assert changed > 20 and gentler > 10, (changed, gentler)


def test_a_path_asked_for_before_bound_does_not_change_the_bound() -> None:
    """The path's start is kept for one bound() (core/envelope.py): a ``path()`` asked for
    with the same estimate before ``bound()`` (the observer not yet updated by it) must not
    be reused there: the same answers as an envelope that was never asked."""
    from mocapnav.core.envelope import WatchdogEnvelope

    rng = np.random.default_rng(515)
    a = new.for_link("ardrone", None, TiltParams(), VehicleParams(), 0.3, FENCE)
    b = new.for_link("ardrone", None, TiltParams(), VehicleParams(), 0.3, FENCE)
    assert isinstance(a, WatchdogEnvelope) and isinstance(b, WatchdogEnvelope)
    bounded = 0
    for k in range(800):
        est, lc, obstacles = _call(rng, False)
        est = dataclasses.replace(est, t_s=k / 30.0)     # a stream: the observer runs
        b.path(est, lc)
        ra, rb = a.bound(est, lc, obstacles), b.bound(est, lc, obstacles)
        assert _bits(ra) == _bits(rb) and (ra is lc) == (rb is lc)
        bounded += ra is not lc
    assert bounded > 50 and a.bounded == b.bounded
