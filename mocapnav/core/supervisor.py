"""The flight's state machine: wait for a pose, take off, fly the mission, finish, land.

Pure: each :meth:`Supervisor.step` gets the time, the latest estimate, the vehicle's mode and
the obstacles, and returns the command for the link. Exit reasons are an enum; events (waypoint
reached, tracking lost, ...) are collected for the log and the summary.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from mocapnav.core.avoidance import AvoidanceOutput, PotentialField
from mocapnav.core.envelope import WatchdogEnvelope
from mocapnav.core.estimation import velocity_measured
from mocapnav.core.events import Event, EventKind, OnFinish, Phase
from mocapnav.core.failsafe import BatteryWatch, LinkWatch, TrackingWatch
from mocapnav.core.frames import body_to_world_xy, world_to_body_xy
from mocapnav.core.geofence import Geofence
from mocapnav.core.navigator import Navigator, NavState
from mocapnav.core.pilot import OperatorRequest
from mocapnav.core.pid import PositionController
from mocapnav.core.preflight import PreflightParams
from mocapnav.core.preflight_checks import PreflightChecks
from mocapnav.core.response import Response
from mocapnav.core.reset_watch import TakeoffResetWatch
from mocapnav.core.types import (
    ZERO_COMMAND,
    DroneMode,
    Estimate,
    LinkAction,
    LinkCommand,
    Obstacle,
    Setpoint,
    VelocityCommand,
    new_link_command,
)


class ExitReason(enum.Enum):
    COMPLETED = "completed"
    TIMEOUT = "timeout"
    INTERRUPTED = "interrupted"      # SIGINT (Ctrl-C)
    TERMINATED = "terminated"        # SIGTERM
    HANGUP = "hangup"                # SIGHUP (the terminal closed, the SSH session dropped)
    TASK_FAILED = "task_failed"      # a flight task raised: see the flight's failure
    LINK_LOST = "link_lost"          # no navdata / heartbeat for Timeouts.link_lost_end_s
    TRACKING_LOST = "tracking_lost"  # no pose for Timeouts.lost_land_s: landed
    GEOFENCE_BREACH = "geofence_breach"  # past a virtual wall by more than breach_m: landed
    PREFLIGHT_FAILED = "preflight_failed"  # refused to take off: see Supervisor.problem
    UP_AXIS_MISMATCH = "up_axis_mismatch"  # the climb showed on another axis: landed
    HEADING_MISMATCH = "heading_mismatch"  # the drone moved off the commanded way: landed
    BATTERY_LOW = "battery_low"      # below Timeouts.battery_land_pct: landed
    OPERATOR_LAND = "operator_land"  # the pilot asked to land
    OPERATOR_STOP = "operator_stop"  # the pilot's emergency stop
    NO_POSE = "no_pose"
    TAKEOFF_FAILED = "takeoff_failed"
    LANDING_TIMEOUT = "landing_timeout"
    EMERGENCY = "emergency"
    VEHICLE_RESET = "vehicle_reset"  # landed mid-mission or again in the take-off: a reset
    VEHICLE_FAILSAFE = "vehicle_failsafe"  # it left OFFBOARD/GUIDED or landed on its own
    MOCAP_CONFLICT = "mocap_conflict"  # the mocap stream is not one server's: landed
    LIMIT_CYCLE = "limit_cycle"      # a controlled axis kept overshooting: landed


@dataclass(frozen=True, slots=True)
class Timeouts:
    first_pose_s: float = 5.0
    takeoff_s: float = 15.0
    mission_s: float = 120.0
    landing_s: float = 15.0
    max_coast_s: float = 3.0      # flying on predictions longer than this: let the drone hover
    coast_sigma_max_m: float = math.inf  # ... or once the predicted position sigma exceeds this
    measured_coast_s: float = 0.0  # max_coast_s while the prediction's velocity is measured
    lost_land_s: float | None = None     # still no pose this long after the last one: land
    battery_warn_pct: float | None = None   # below: a warning event
    battery_land_pct: float | None = None   # below: land
    hold_s: float | None = None   # after on_finish: hover, end after this long (None: never)
    link_lost_end_s: float = 10.0  # the link lost this long in the air: land (queued)
    land_retry_s: float = 20.0    # a land or emergency queued on a lost link: kept this long
    link_timeout_s: float = 1.0   # a vehicle silent longer is lost (the flight's link_up)


# a tuple: membership by identity, no enum __hash__ (a Python call) each step
_AIRBORNE_PHASES = (Phase.TAKEOFF, Phase.MISSION, Phase.HOLD, Phase.LANDING)


@dataclass
class SupervisorOutput:
    command: LinkCommand
    setpoint: Setpoint | None = None
    avoidance: AvoidanceOutput | None = None


@dataclass
class Supervisor:
    navigator: Navigator
    controller: PositionController
    avoider: PotentialField
    timeouts: Timeouts
    on_finish: OnFinish = OnFinish.LAND
    phase: Phase = Phase.WAIT_POSE
    reason: ExitReason | None = None
    events: list[Event] = field(default_factory=list)
    t_takeoff_s: float | None = None
    t_mission_s: float | None = None
    t_end_s: float | None = None
    _t_phase_s: float = 0.0
    _abort: ExitReason | None = None
    _emergency: ExitReason | None = None
    _repelled: bool = False
    _takeoff_requested: bool = False
    _liftoff_unheard: bool = False   # a take-off went out; no airborne report since
    geofence: Geofence | None = None           # the virtual walls (None: none)
    preflight: PreflightParams | None = None   # the gate before take-off (None: none)
    problem: str | None = None                 # what a failed check found, for the pilot
    takeoff_on_request: bool = False           # wait for the pilot's take-off (a joystick)
    manual: bool = False                       # the pilot flies (autonomous: the mission)
    manual_twist_b: VelocityCommand = ZERO_COMMAND
    operator_connected: bool = True            # False: the pilot's device is gone
    unconfirmed: bool = False                  # ended without the vehicle confirming it
    lead: Estimate | None = None   # the estimate predicted to when the drone obeys (latency.py)
    envelope: WatchdogEnvelope | None = None   # bounds FLY for the vehicle's own failsafe
    response: Response | None = None   # how the vehicle answers FLY, for the heading check

    def __post_init__(self) -> None:
        self._checks = PreflightChecks(self.preflight, self.timeouts.first_pose_s)
        self._heading = self._checks.heading              # None: no preflight
        to = self.timeouts
        self._link = LinkWatch(to.link_lost_end_s, to.land_retry_s, self.events)
        self._battery = BatteryWatch(to.battery_warn_pct, to.battery_land_pct, self.events)
        self._tracking = TrackingWatch(to.max_coast_s, to.coast_sigma_max_m, self.events,
                                       measured_coast_s=to.measured_coast_s)
        self._resets = TakeoffResetWatch()   # a reset during the take-off: no second one

    def request_abort(self, reason: ExitReason = ExitReason.INTERRUPTED) -> None:
        """Stop the mission (Ctrl-C, SIGTERM, a failed task): land now. The first reason
        given is the one reported."""
        if self._abort is None:
            self._abort = reason

    def operator(self, t_s: float, request: OperatorRequest) -> None:
        """A pilot's request. MANUAL hands the drone to the pilot's stick while it flies;
        AUTONOMOUS resumes the mission from where the drone is, toward the current waypoint;
        LAND lands; EMERGENCY stops the motors; TAKEOFF starts a flight still waiting."""
        if request is OperatorRequest.EMERGENCY:
            self.events.append(Event(t_s, EventKind.OPERATOR, "emergency stop"))
            self.request_emergency(ExitReason.OPERATOR_STOP)
        elif request is OperatorRequest.LAND:
            self.events.append(Event(t_s, EventKind.OPERATOR, "land"))
            self.request_abort(ExitReason.OPERATOR_LAND)
        elif request is OperatorRequest.MANUAL:
            if self.phase in (Phase.MISSION, Phase.HOLD) and not self.manual:
                self.manual = True
                self.events.append(Event(t_s, EventKind.CONTROL_MODE, "manual"))
            else:
                self.events.append(Event(t_s, EventKind.OPERATOR,
                                         f"manual refused in phase {self.phase.value}"))
        elif request is OperatorRequest.AUTONOMOUS:
            if self.manual:
                self.manual = False
                self.controller.reset()
                self.avoider.reset()
                self._checks.rearm_heading()   # judge the first move after the hand-back afresh
                self.events.append(Event(t_s, EventKind.CONTROL_MODE, "autonomous"))
        elif request is OperatorRequest.TAKEOFF:
            self.events.append(Event(t_s, EventKind.OPERATOR, "take off"))
            self._takeoff_requested = True

    def vehicle_silent(self) -> None:
        """The link reports the vehicle disconnected (the flight tells, each step it does)."""
        self._resets.link_gap |= self.phase is Phase.TAKEOFF

    def link_failed(self) -> None:
        """The link reports an error (a refused arm, a sequence that failed): in the take-off,
        a "landed" after it is that failure, not a reset (the take-off timeout ends it)."""
        self._resets.failed |= self.phase is Phase.TAKEOFF

    def request_emergency(self, reason: ExitReason = ExitReason.INTERRUPTED) -> None:
        """Cut the motors now (a second Ctrl-C): the next step sends EMERGENCY and ends."""
        if self._emergency is None:
            self._emergency = reason

    @property
    def done(self) -> bool:
        return self.phase is Phase.DONE

    @property
    def tracking_lost(self) -> bool:
        """The drone's pose is lost: it is left to its onboard hover."""
        return self._tracking.blind

    def _enter(self, t_s: float, phase: Phase, detail: str = "") -> None:
        self.phase = phase
        self._t_phase_s = t_s
        self.events.append(Event(t_s, EventKind.PHASE, detail, phase))

    def _land(self, t_s: float, reason: ExitReason) -> None:
        if self.reason is None:
            self.reason = reason
        self._enter(t_s, Phase.LANDING, reason.value)

    def step(self, t_s: float, est: Estimate | None, mode: DroneMode,
             obstacles: Sequence[Obstacle], link_up: bool = True,
             battery_pct: float | None = None,
             vehicle: tuple[bool, str | None] = (True, None),
             failsafe: str | None = None) -> SupervisorOutput:
        """One control step at ``t_s``: ``est`` the latest estimate, ``mode`` what the vehicle
        reports, ``link_up`` False once the link has been silent longer than its timeout,
        ``battery_pct`` the vehicle's battery (None: unknown), ``vehicle`` (armable, the refusal),
        ``failsafe`` what the vehicle did on its own in the air (VehicleStatus.failsafe)."""
        if self.phase is Phase.DONE:
            return self._done(t_s, est, mode, obstacles)  # type: ignore[return-value]
        if mode is DroneMode.EMERGENCY and self.phase is not Phase.WAIT_POSE:
            self.reason = self.reason or ExitReason.EMERGENCY
            self._finish(t_s)
            return SupervisorOutput(LinkCommand(LinkAction.IDLE))
        if self.phase in _AIRBORNE_PHASES:
            if not link_up:
                return self._link_lost(t_s)
            if self._link.lost:
                self._link_regained(t_s)
        self._checks.heard(link_up, battery_pct, vehicle)
        self._liftoff_unheard &= not mode.airborne
        if (battery_pct is not None and self.phase in (Phase.MISSION, Phase.HOLD)
                and self._battery.check(t_s, battery_pct)):
            self._land(t_s, ExitReason.BATTERY_LOW)
        if self._emergency is not None:
            self.reason = self.reason or self._emergency
            self.events.append(Event(t_s, EventKind.WARNING, "emergency stop requested"))
            self._finish(t_s)
            return SupervisorOutput(LinkCommand(LinkAction.EMERGENCY))
        if self._abort is not None and self.phase is Phase.WAIT_POSE:
            self.reason = self._abort
            self._finish(t_s)
            return SupervisorOutput(LinkCommand(LinkAction.IDLE))
        if self._abort is not None and self.phase in (Phase.TAKEOFF, Phase.MISSION, Phase.HOLD):
            self._land(t_s, self._abort)
        if self.phase in (Phase.MISSION, Phase.HOLD) and (
                mode is DroneMode.LANDED or failsafe is not None):
            self.reason, problem = vehicle_own_end(failsafe)   # ends even a HOLD
            self._abort_in_air(t_s, self.reason, problem)
        elif self.phase is Phase.TAKEOFF and (problem := self._resets.problem(mode)):
            self.reason = ExitReason.VEHICLE_RESET
            self._abort_in_air(t_s, self.reason, problem)

        # a handler returns the command, or None when it moved to a phase that acts now
        while (out := self._handlers[self.phase._name_](self, t_s, est, mode, obstacles)) is None:
            pass
        return out

    def _link_lost(self, t_s: float) -> SupervisorOutput:
        """No word from the vehicle: its own failsafe holds it (the AR.Drone hovers after its
        command watchdog, PX4 leaves OFFBOARD). Ask for a hover, so that the first command
        after the link returns is not a stale one; an emergency stop or a landing (asked, or
        after ``link_lost_end_s``) is queued instead, to go out the moment the vehicle answers,
        for ``land_retry_s``; past that the flight ends, unconfirmed."""
        overdue = self._link.silent(t_s)
        if self._emergency is None and self.phase is not Phase.LANDING and (
                self._abort is not None or overdue):
            self._land(t_s, self._abort or ExitReason.LINK_LOST)
        action, problem = self._link.command(t_s, self._emergency is not None,
                                             self.phase is Phase.LANDING)
        if problem is not None:
            self._end(t_s, ExitReason.LINK_LOST, problem, unconfirmed=True)
        return SupervisorOutput(LinkCommand(action))

    def _link_regained(self, t_s: float) -> None:
        self._link.regained(t_s)
        self.controller.reset()   # no integral wound up while nothing flew
        if self.phase is Phase.LANDING:
            self._t_phase_s = t_s   # the landing's time counts from when it can be heard

    def flown_s(self, now_s: float) -> float:
        """Seconds from the take-off request to the end (or to ``now_s`` while flying)."""
        if self.t_takeoff_s is None:
            return 0.0
        return (self.t_end_s if self.t_end_s is not None else now_s) - self.t_takeoff_s

    # -- one handler per phase ------------------------------------------------------------------
    def _wait_pose(self, t_s: float, est: Estimate | None, mode: DroneMode,
                   obstacles: Sequence[Obstacle]) -> SupervisorOutput | None:
        elapsed = t_s - self._t_phase_s
        ready, problem = self._checks.ground(t_s, elapsed, est, self.geofence)
        if problem is not None:
            return self._end(t_s, ExitReason.PREFLIGHT_FAILED, problem)
        if not ready:
            return SupervisorOutput(LinkCommand(LinkAction.IDLE))
        if est is not None and self.takeoff_on_request and not self._takeoff_requested:
            return SupervisorOutput(LinkCommand(LinkAction.IDLE))   # ready: the pilot decides
        if est is not None:
            self.t_takeoff_s = t_s
            self._enter(t_s, Phase.TAKEOFF)
        elif elapsed > self.timeouts.first_pose_s:
            self.reason = ExitReason.NO_POSE
            self._finish(t_s)
        return SupervisorOutput(LinkCommand(LinkAction.IDLE))

    def _end(self, t_s: float, reason: ExitReason, problem: str, *,
             unconfirmed: bool = False) -> SupervisorOutput:
        """End now and say why: a check failed on the ground (``reason``, nothing flew), or
        ``unconfirmed``: the vehicle never reported landed or stopped (exit 1; the reason
        given first is kept, ``reason`` else)."""
        self.problem, self.unconfirmed = problem, unconfirmed
        self.reason = (self.reason or reason) if unconfirmed else reason
        self.events.append(Event(t_s, EventKind.WARNING, problem))
        self._finish(t_s)
        return SupervisorOutput(LinkCommand(LinkAction.IDLE))

    def _abort_in_air(self, t_s: float, reason: ExitReason, problem: str) -> SupervisorOutput:
        """A check failed in the air: hover now, then land, and say why."""
        self.problem = problem
        self.events.append(Event(t_s, EventKind.WARNING, problem))
        self._land(t_s, reason)
        return SupervisorOutput(LinkCommand(LinkAction.HOVER))

    def _takeoff(self, t_s: float, est: Estimate | None, mode: DroneMode,
                 obstacles: Sequence[Obstacle]) -> SupervisorOutput | None:
        elapsed = t_s - self._t_phase_s
        if est is not None and (problem := self._checks.climb_problem(est)) is not None:
            return self._abort_in_air(t_s, ExitReason.UP_AXIS_MISMATCH, problem)
        if mode in (DroneMode.HOVERING, DroneMode.FLYING):
            self.controller.reset()
            self.avoider.reset()
            self.t_mission_s = t_s
            self._enter(t_s, Phase.MISSION)
            return None
        if elapsed > self.timeouts.takeoff_s:
            self._land(t_s, ExitReason.TAKEOFF_FAILED)
            return None
        self._liftoff_unheard = True
        return SupervisorOutput(LinkCommand(LinkAction.TAKEOFF))

    def _mission(self, t_s: float, est: Estimate | None, mode: DroneMode,
                 obstacles: Sequence[Obstacle]) -> SupervisorOutput | None:
        started = self.t_mission_s if self.t_mission_s is not None else t_s
        if t_s - started > self.timeouts.mission_s:
            self.events.append(Event(t_s, EventKind.TIMEOUT, f"{self.timeouts.mission_s:.1f} s"))
            self._land(t_s, ExitReason.TIMEOUT)
            return None
        out = self._fly(t_s, est, obstacles, track=True)
        if self.navigator.state is NavState.FINISHED:
            if self.on_finish is OnFinish.HOVER:
                self.reason = ExitReason.COMPLETED
                self._enter(t_s, Phase.HOLD)
            else:
                self._land(t_s, ExitReason.COMPLETED)
        return out

    def _hold(self, t_s: float, est: Estimate | None, mode: DroneMode,
              obstacles: Sequence[Obstacle]) -> SupervisorOutput | None:
        elapsed = t_s - self._t_phase_s
        hold = self.timeouts.hold_s
        if hold is not None and elapsed >= hold:
            self._finish(t_s)
            return SupervisorOutput(LinkCommand(LinkAction.HOVER))
        return self._fly(t_s, est, obstacles, track=False)

    def _landing(self, t_s: float, est: Estimate | None, mode: DroneMode,
                 obstacles: Sequence[Obstacle]) -> SupervisorOutput | None:
        elapsed = t_s - self._t_phase_s
        # after a take-off the vehicle never confirmed, "landed" may predate it: only a report
        # heard since the landing began (the link up for longer than its timeout) confirms
        if mode is DroneMode.LANDED and (not self._liftoff_unheard
                                         or elapsed > self.timeouts.link_timeout_s):
            self._finish(t_s)
            return SupervisorOutput(LinkCommand(LinkAction.IDLE))
        if elapsed > self.timeouts.landing_s:
            if self.reason is ExitReason.COMPLETED:
                self.reason = ExitReason.LANDING_TIMEOUT
            self._end(t_s, ExitReason.LANDING_TIMEOUT, f"landing timed out: the landing could "
                      f"not be confirmed (the vehicle reports {mode.value} after "
                      f"{self.timeouts.landing_s:g} s)", unconfirmed=True)
        return SupervisorOutput(LinkCommand(LinkAction.LAND))

    def _done(self, t_s: float, est: Estimate | None, mode: DroneMode,
              obstacles: Sequence[Obstacle]) -> SupervisorOutput | None:
        return SupervisorOutput(LinkCommand(LinkAction.IDLE if not mode.airborne
                                            else LinkAction.HOVER))

    _handlers = {ph.name: h for ph, h in (   # by name: a str's cached hash, no enum __hash__
        (Phase.WAIT_POSE, _wait_pose), (Phase.TAKEOFF, _takeoff), (Phase.MISSION, _mission),
        (Phase.HOLD, _hold), (Phase.LANDING, _landing), (Phase.DONE, _done))}

    def _finish(self, t_s: float) -> None:
        self.t_end_s = t_s
        self._enter(t_s, Phase.DONE, self.reason.value if self.reason else "")

    def _fly(self, t_s: float, est: Estimate | None, obstacles: Sequence[Obstacle],
             track: bool) -> SupervisorOutput:
        lost_land_s = self.timeouts.lost_land_s
        blind_s = self._tracking.blind_s(t_s, est)
        if blind_s is not None or est is None:
            if (lost_land_s is not None and blind_s is not None and blind_s > lost_land_s
                    and self.phase in (Phase.MISSION, Phase.HOLD)):
                self._land(t_s, ExitReason.TRACKING_LOST)
            return SupervisorOutput(LinkCommand(LinkAction.HOVER))
        if regained := self._tracking.regained(t_s):
            self.controller.reset()
        fence = self.geofence
        if fence is not None and fence.breached(est.p_w_m):
            self.events.append(Event(t_s, EventKind.GEOFENCE,
                                     f"breach: {fence.crossing(est.p_w_m)}; hover, then land"))
            self._land(t_s, ExitReason.GEOFENCE_BREACH)
            return SupervisorOutput(LinkCommand(LinkAction.HOVER))
        if self.manual:
            return self._manual(t_s, est, obstacles)
        if track:
            reached = self.navigator.update(est)
            if reached is not None:
                self.events.append(Event(t_s, EventKind.WAYPOINT_REACHED, str(reached)))
        sp = self.navigator.setpoint
        ctl = self.lead if self.lead is not None and self.lead.t_s == est.t_s else est
        cmd = self.controller.update(sp, ctl, integrate_xy=not self._repelled)
        av = self.avoider.update(t_s, est.p_w_m, est.yaw_w_rad, sp.p_w_m, cmd, obstacles)
        self._repelled = av.steered
        lc = bounded(self.envelope, est, fenced_fly(ctl, av.command, self.geofence), obstacles, av)
        if problem := self._checks.heading_problem(est, lc, steered=self._repelled, rearm=(
                est.coasting or regained), response=self.response):
            return self._abort_in_air(t_s, ExitReason.HEADING_MISMATCH, problem)
        return SupervisorOutput(lc, sp, av)

    def _manual(self, t_s: float, est: Estimate, obstacles: Sequence[Obstacle]
                ) -> SupervisorOutput:
        """The pilot's body-frame velocity, still through the obstacle field (the goal is where
        the stick points, a metre ahead): a pilot cannot fly into an obstacle by mistake. A lost
        device leaves the drone hovering."""
        if not self.operator_connected:
            return SupervisorOutput(LinkCommand(LinkAction.HOVER))
        cmd = self.manual_twist_b
        av = self.avoider.update(t_s, est.p_w_m, est.yaw_w_rad, stick_goal_w_m(est, cmd), cmd,
                                 obstacles, route=False)
        return SupervisorOutput(bounded(self.envelope, est, fenced_fly(est, av.command,
                                                                       self.geofence),
                                        obstacles, av), None, av)


def vehicle_own_end(failsafe: str | None) -> tuple[ExitReason, str]:
    """Why the mission ends on the vehicle's word: its own failsafe (``failsafe``, what it
    did, from a link that can tell it from a reset), else a reset (a reboot, a fresh vehicle
    on the same address, or a landing the link cannot attribute)."""
    if failsafe is not None:
        own = "" if failsafe == "landed itself" else " on its own"
        return ExitReason.VEHICLE_FAILSAFE, (f"vehicle failsafe: the vehicle {failsafe}{own}: "
                                             f"the mission ends, landing")
    return ExitReason.VEHICLE_RESET, ("the vehicle reports landed mid-mission (a reset, a fresh "
                                      "boot or its own landing): the mission ends, no new "
                                      "take-off")


def bounded(envelope: WatchdogEnvelope | None, est: Estimate, lc: LinkCommand,
            obstacles: Sequence[Obstacle], av: AvoidanceOutput) -> LinkCommand:
    """The final command: one the vehicle could fly as its last (core/envelope.py), unless
    the obstacle field is dodging a moving obstacle (a threat): that dodge comes first."""
    if envelope is None:
        return lc
    if av.threats and any(th.w > 0.0 for th in av.threats):
        envelope.passed(est, lc)      # what goes out, for the AR.Drone's history
        return lc
    return envelope.bound(est, lc, obstacles)


def fenced_fly(est: Estimate, cmd: VelocityCommand, fence: Geofence | None) -> LinkCommand:
    """FLY ``cmd`` (body frame) through the virtual walls' push and cut, applied last (nothing
    may point out of the fence), with the estimate's body-frame velocity for the velocity loop
    (None while coasting on a predicted velocity: ``core/estimation.velocity_measured``) and
    its yaw."""
    twist = cmd if fence is None else fence.limit(est.p_w_m, est.yaw_w_rad, cmd)
    v_b_est: tuple[float, float, float] | None = None
    if velocity_measured(est):
        vbx, vby = world_to_body_xy(est.v_w_mps[0], est.v_w_mps[1], est.yaw_w_rad)
        v_b_est = (vbx, vby, est.v_w_mps[2])
    return new_link_command(LinkAction.FLY, twist, v_b_est, est.yaw_w_rad)


def stick_goal_w_m(est: Estimate, twist_b: VelocityCommand) -> tuple[float, float, float]:
    """Where the pilot's stick points, a metre ahead of the drone (world frame): the goal the
    obstacle field steers toward in manual flight (the drone itself when the stick is
    centred)."""
    vx_w, vy_w = body_to_world_xy(twist_b.v_b_mps[0], twist_b.v_b_mps[1], est.yaw_w_rad)
    speed = math.hypot(vx_w, vy_w)
    p = est.p_w_m
    return p if speed < 1e-6 else (p[0] + vx_w / speed, p[1] + vy_w / speed, p[2])
