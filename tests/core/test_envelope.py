"""The watchdog envelope (core/envelope.py): a command whose stopping path, were it the
vehicle's last, meets a box or breaches the fence is bounded; any other is left alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocapnav.core.envelope import (
    EnvelopeParams,
    TiltHold,
    VelocityHold,
    WatchdogEnvelope,
    for_link,
)
from mocapnav.core.geofence import Geofence, GeofenceParams
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.tilt import TiltCommand, TiltParams, velocity_to_tilt
from mocapnav.core.types import (
    DroneMode,
    Estimate,
    LinkAction,
    LinkCommand,
    Obstacle,
    VelocityCommand,
)
from mocapnav.sim.model.ardrone import ArdroneVehicle

BOX = Obstacle("box1", (0.0, 0.0), (0.4, 0.4))
FENCE = Geofence(GeofenceParams())


def _est(p: tuple[float, float, float], v: tuple[float, float, float], yaw: float = 0.0,
         t_s: float = 0.0) -> Estimate:
    return Estimate(t_s, p, yaw, v, 0.0, (1e-6,) * 3, 1e-6, (1e-4,) * 3, 1e-4, False)


def _fly(v_b: tuple[float, float, float], v_est_b: tuple[float, float, float]) -> LinkCommand:
    return LinkCommand(LinkAction.FLY, VelocityCommand(v_b, 0.0), v_est_b, 0.0)


def _flying(env: WatchdogEnvelope, est: Estimate, lc: LinkCommand) -> None:
    """The AR.Drone has flown ``lc``'s tilt for the last half second (its commands sent at
    the link's 30 Hz before ``est``)."""
    refs = env._tilt_refs(lc)[:2]
    for k in range(15, 0, -1):
        env.tilts.sent(est.t_s - k / 30.0, refs)


def _ardrone(fence: Geofence | None = FENCE) -> WatchdogEnvelope:
    env = for_link("ardrone", None, TiltParams(), VehicleParams(), 0.3, fence)
    assert env is not None
    return env


# obstacle_in_path-s196 at the outage (14.28 s): passing the box on its +x side, moving -y
# at 0.48 m/s and still +x at 0.3 m/s; the field asks (-0.03, -0.5) m/s, and the velocity loop
# turns the +x velocity's braking into a tilt toward the box
S196_EST = _est((0.917, 0.454, 1.0), (0.295, -0.48, 0.0))
S196_CMD = _fly((-0.03, -0.5, 0.0), (0.295, -0.48, 0.0))


def test_the_s196_command_held_to_the_watchdog_meets_the_box_and_is_bounded() -> None:
    env = _ardrone()
    _flying(env, S196_EST, S196_CMD)         # the previous commands: the same one
    raw = env.clearance_m(env.path(S196_EST, S196_CMD), [BOX])
    assert raw < 0.0                         # the simulator's contact: -0.04 m
    out = env.bound(S196_EST, S196_CMD, [BOX])
    assert out is not S196_CMD and env.bounded == 1
    check = _ardrone()      # judged as bound judged it
    _flying(check, S196_EST, S196_CMD)
    assert check.clearance_m(check.path(S196_EST, out), [BOX]) >= env.p.margin_m
    # the same drone with the box 2 m away: left alone, the very same command
    far = Obstacle("box1", (-1.5, 0.0), (0.4, 0.4))
    assert env.bound(S196_EST, S196_CMD, [far]) is S196_CMD and env.bounded == 1


def test_open_space_commands_are_left_alone() -> None:
    env = _ardrone()
    for v in ((0.5, 0.0, 0.0), (0.0, -0.5, 0.2), (0.3, 0.3, 0.0)):
        lc = _fly(v, (0.0, 0.0, 0.0))
        assert env.bound(_est((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)), lc, []) is lc
    hover = LinkCommand(LinkAction.HOVER)
    assert env.bound(_est((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)), hover, [BOX]) is hover
    assert env.bounded == 0


def test_a_full_tilt_toward_a_wall_is_bounded_short_of_a_breach() -> None:
    """2 s of full tilt from rest is about 3 m, the hover's brake 1 m more: 2 m from the
    x = 3 m wall it would breach; bounded, its path stays short of breach_m past the wall."""
    env = _ardrone()
    est = _est((1.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    lc = _fly((0.5, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert max(p[1] for p in env.path(est, lc)) > 3.0 + FENCE.p.breach_m
    out = env.bound(est, lc, [])
    assert out is not lc
    assert max(p[1] for p in _ardrone().path(est, out)) < 3.0 + FENCE.p.breach_m - 0.04
    assert out.twist_b.v_b_mps[0] < lc.twist_b.v_b_mps[0]     # the same way, gentler
    # without a fence the same command is free
    assert _ardrone(None).bound(est, lc, []) is lc


def test_a_walker_is_the_fields_unless_asked_then_judged_where_it_will_be() -> None:
    est = _est((0.0, 0.0, 1.0), (0.3, 0.0, 0.0))
    lc = _fly((0.3, 0.0, 0.0), (0.3, 0.0, 0.0))
    still = Obstacle("walker", (0.8, 1.5), (0.4, 0.4))
    coming = Obstacle("walker", (0.8, 1.5), (0.4, 0.4), v_w_mps=(0.0, -1.0))
    default = _ardrone(None)
    assert default.bound(est, lc, [coming]) is lc      # moving: the obstacle field's
    env = WatchdogEnvelope(TiltHold.of(TiltParams(), VehicleParams()),
                           EnvelopeParams(0.3, walkers=True))
    assert env.bound(est, lc, [still]) is lc
    assert env.clearance_m(env.path(est, lc), [coming]) < 0.0
    assert env.bound(est, lc, [coming]) is not lc


def test_a_dodge_of_a_moving_obstacle_is_never_bounded() -> None:
    """While the field dodges a walker (a threat with weight) its command goes out as it is:
    the dodge comes first, the envelope protects against the still boxes and the walls."""
    from mocapnav.core.avoidance import AvoidanceOutput, Threat
    from mocapnav.core.supervisor import bounded

    env = _ardrone()
    env.bound(S196_EST, S196_CMD, [])
    calm = AvoidanceOutput(S196_CMD.twist_b, (0.0, 0.0), 0.5, False, 0.3)
    dodging = AvoidanceOutput(S196_CMD.twist_b, (0.0, 0.0), 0.5, False, 0.3,
                              threats=(Threat("walker", 1.0, 0.1, 0.8, (1.0, 0.0)),))
    assert bounded(env, S196_EST, S196_CMD, [BOX], calm) is not S196_CMD
    assert bounded(env, S196_EST, S196_CMD, [BOX], dodging) is S196_CMD
    assert bounded(None, S196_EST, S196_CMD, [BOX], calm) is S196_CMD


@pytest.mark.parametrize(("flavour", "timeout_s"), [("px4", 1.0), ("ardupilot", 3.0)])
def test_mavlink_holds_the_setpoint_for_the_autopilots_timeout(flavour: str,
                                                               timeout_s: float) -> None:
    env = for_link("mavlink", flavour, TiltParams(), VehicleParams(), 0.3, None)
    assert env is not None and isinstance(env.model, VelocityHold)
    assert env.model.timeout_s == timeout_s
    est = _est((-2.0, 0.0, 1.0), (0.8, 0.0, 0.0))
    lc = _fly((0.8, 0.0, 0.0), (0.8, 0.0, 0.0))
    path = env.path(est, lc)
    stop_m = 0.8 * 0.8 / (2 * env.model.brake_mps2)
    assert path[-1][1] == pytest.approx(-2.0 + 0.8 * timeout_s + stop_m, abs=0.02)
    out = env.bound(est, lc, [BOX])         # the box 1.5 m from the hull
    if flavour == "px4":                    # 0.8 + 0.16 m: clear
        assert out is lc
    else:                                   # 2.4 + 0.16 m: into the box; slower
        assert out is not lc and out.twist_b.v_b_mps[0] < 0.8
        assert env.clearance_m(env.path(est, out), [BOX]) >= env.p.margin_m


def test_other_links_have_no_envelope() -> None:
    assert for_link("replay", None, TiltParams(), VehicleParams(), 0.3, FENCE) is None


def test_the_ardrone_prediction_follows_the_simulated_drone() -> None:
    """The path predicted for the last PCMD against the simulator's AR.Drone given that PCMD
    and nothing more (no wind, no hover noise): within 5 cm and 3 % of the way flown at every
    point."""
    vp = VehicleParams(hover_bias_mps=0.0, hover_noise_mps=0.0)
    tp = TiltParams()
    env = WatchdogEnvelope(TiltHold.of(tp, vp), EnvelopeParams(0.3))
    for yaw, v, cmd in ((0.0, (0.3, -0.5, 0.0), (-0.03, -0.5, 0.1)),
                        (1.0, (0.0, 0.0, 0.0), (0.5, 0.2, 0.0)),
                        (-2.0, (0.6, 0.1, 0.0), (0.0, 0.0, 0.0))):
        vb = (math.cos(yaw) * v[0] + math.sin(yaw) * v[1],
              -math.sin(yaw) * v[0] + math.cos(yaw) * v[1], v[2])
        lc = LinkCommand(LinkAction.FLY, VelocityCommand(cmd, 0.0), vb, yaw)
        env.tilts.sent(-1.0, None)     # nothing in flight: level
        path = env.path(_est((0.0, 0.0, 1.0), v, yaw), lc)
        drone = ArdroneVehicle(vp, np.random.default_rng(0), (0.0, 0.0, 1.0), yaw)
        drone.mode = DroneMode.FLYING
        drone._cmd = TiltCommand()   # flying level before: the prediction's previous tilt, 0
        drone.vx_w_mps, drone.vy_w_mps, drone.vz_w_mps = v
        drone.receive_pcmd(0.0, velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, tp))
        for t, x, y, _ in path[1:]:
            drone.step_to(t)
            tol_m = 0.05 + 0.03 * math.hypot(x, y)     # 5 cm and 3 % of the way
            assert math.hypot(drone.x_w_m - x, drone.y_w_m - y) < tol_m, (yaw, t)


@pytest.mark.parametrize("link", ["ardrone", "mavlink"])
def test_the_reach_bound_holds_the_computed_path(link: str) -> None:
    """reach_m decides that a path need not be computed: it must never be shorter than the
    path (horizontally from the start, up, in time), over random states and commands."""
    env = for_link(link, "ardupilot", TiltParams(), VehicleParams(), 0.3, None)
    assert env is not None
    rng = np.random.default_rng(7)
    for _ in range(400):
        v = rng.uniform(-2.0, 2.0, 3) * rng.uniform(0.0, 1.0) * (1.0, 1.0, 0.3)
        cmd = rng.uniform(-1.5, 1.5, 3) * rng.uniform(0.0, 1.0) * (1.0, 1.0, 0.5)
        yaw = float(rng.uniform(-3.0, 3.0))
        vb = (math.cos(yaw) * v[0] + math.sin(yaw) * v[1],
              -math.sin(yaw) * v[0] + math.cos(yaw) * v[1], v[2])
        lc = LinkCommand(LinkAction.FLY, VelocityCommand(tuple(cmd), float(rng.uniform(-1, 1))),
                         vb if rng.random() < 0.9 else None, yaw)
        if link == "ardrone":
            if rng.random() < 0.5:      # commands in flight, and an air velocity
                for k in range(3, 0, -1):
                    env.tilts.sent(-k / 30.0, tuple(rng.uniform(-0.2, 0.2, 2)))
            else:
                env.tilts.sent(-1.0, None)
            assert env.air is not None
            env.air.w_mps = tuple(rng.uniform(-0.5, 0.5, 2))
        est = _est((0.0, 0.0, 1.0), tuple(v), yaw)
        horizontal_m, up_m, t_end_s = env.reach_m(est, lc)
        path = env.path(est, lc)
        assert max(math.hypot(x, y) for _, x, y, _ in path) <= horizontal_m + 1e-9
        assert max(z for *_, z in path) - 1.0 <= up_m + 1e-9
        assert path[-1][0] <= t_end_s + 1e-9


# obstacle_in_path passing the box's corner diagonally (seeds 6 and 24 of the thesis suite,
# 7.2-7.3 s): the velocity loop's braking of the lateral speed, held for 2 s, would turn the
# drone back into the box; blending the whole forcing toward the stop braked the +y progress
# too and the field's next push made the lateral velocity weave
@pytest.mark.parametrize("p, v, cmd", [
    ((0.78, -0.58, 1.0), (0.44, 0.50, 0.0), (0.07, 0.5, 0.0)),
    ((-0.75, -0.57, 1.0), (-0.51, 0.50, 0.0), (-0.10, 0.5, 0.0)),
])
def test_a_bound_near_a_corner_keeps_the_part_across_the_box(
        p: tuple[float, float, float], v: tuple[float, float, float],
        cmd: tuple[float, float, float]) -> None:
    env = _ardrone()
    est, lc = _est(p, v), _fly(cmd, v)
    _flying(env, est, lc)              # the previous commands: the same one
    assert env.clearance_m(env.path(est, lc), [BOX]) < 0.0
    out = env.bound(est, lc, [BOX])
    assert out is not lc and out.action is LinkAction.FLY
    assert env.clearance_m(env.path(est, out), [BOX]) >= env.p.margin_m
    # the +y progress past the box kept (the blend toward the stop asked 0.35-0.4 m/s)
    assert out.twist_b.v_b_mps[1] >= cmd[1]
    # only the part toward the box went: the lateral command moved away from it
    assert abs(out.twist_b.v_b_mps[0]) > abs(cmd[0])


def test_a_threat_of_no_weight_is_no_dodge_and_the_command_is_bounded() -> None:
    """A walker the field weighs 0 (out of its reach) is not being dodged: the envelope still
    bounds the command (``w > 0``, not ``>= 0``)."""
    from mocapnav.core.avoidance import AvoidanceOutput, Threat
    from mocapnav.core.supervisor import bounded

    env = _ardrone()
    env.bound(S196_EST, S196_CMD, [])
    idle = AvoidanceOutput(S196_CMD.twist_b, (0.0, 0.0), 0.5, False, 0.3,
                           threats=(Threat("walker", 1.0, 3.0, 0.0, (1.0, 0.0)),))
    assert bounded(env, S196_EST, S196_CMD, [BOX], idle) is not S196_CMD



@pytest.mark.parametrize("manual", [False, True])
def test_the_supervisor_sends_the_bounded_command_in_the_mission_and_in_manual(
        manual: bool) -> None:
    """Supervisor._fly and _manual pass their command through the envelope: in the s196
    situation (passing the box's +x side, moving -y and still +x), the command that goes out
    is the bounded one, not the field's."""
    from mocapnav.core.avoidance import AvoidanceParams, PotentialField
    from mocapnav.core.navigator import Navigator, Tolerance, Waypoint
    from mocapnav.core.pid import PidGains, PositionController
    from mocapnav.core.pilot import OperatorRequest
    from mocapnav.core.supervisor import OnFinish, Supervisor, Timeouts

    def run(envelope: WatchdogEnvelope | None) -> tuple[float, ...]:
        lin = PidGains(kp=1.0, ki=0.1, kd=0.0, i_max=0.1, out_max=0.5)
        ctl = PositionController(lin, lin, lin, PidGains(1.5, 0.0, 0.0, 0.1, 1.0))
        sup = Supervisor(Navigator([Waypoint((0.9, -2.0, 1.0), 0.0)], Tolerance()), ctl,
                         PotentialField(AvoidanceParams()), Timeouts(), OnFinish("land"))
        sup.envelope = envelope
        p0 = S196_EST.p_w_m
        for t, mode in ((0.0, DroneMode.LANDED), (0.1, DroneMode.TAKING_OFF),
                        (0.2, DroneMode.HOVERING)):
            sup.step(t, _est(p0, (0.0, 0.0, 0.0), t_s=t), mode, [BOX])
        if manual:
            sup.operator(0.25, OperatorRequest.MANUAL)
            sup.manual_twist_b = VelocityCommand((-0.3, -0.5, 0.0), 0.0)   # toward the box
        for t in (0.3, 0.35):
            out = sup.step(t, _est(p0, S196_EST.v_w_mps, t_s=t), DroneMode.FLYING, [BOX])
        assert sup.manual is manual
        return out.command.twist_b.v_b_mps

    free = run(None)
    env = _ardrone(None)
    assert run(env) != free and env.bounded >= 1
