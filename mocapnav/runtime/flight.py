"""The flight: one asyncio TaskGroup of named tasks around the pure core.

    mocap    source.run(frames), filter    frames   -> Mailbox[Estimate]
             and the control step          estimate -> Mailbox[LinkCommand]
    estimate coasting, no frame for a while         -> Mailbox[Estimate]
    control  supervisor (nav, PID, field)  no estimate for a while, or a coasted one
    output   link.run(commands)            commands -> the vehicle; a link on a cycle of
             its own (AR.Drone) runs the control step right before each cycle instead
    sim      the built-in simulator        (only when it is the peer)
    ui       dashboard at 10 Hz            (optional)

Values pass through latest-value mailboxes; no task can pile up work for another.
"""

from __future__ import annotations

import asyncio
import math
import signal
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.tasks import first_leaf
from mocapnav.config import Config
from mocapnav.core.avoidance import ACTIVE_WEIGHT, AvoidanceOutput, PotentialField
from mocapnav.core.envelope import WatchdogEnvelope, for_link
from mocapnav.core.estimation import make_estimator
from mocapnav.core.geofence import Geofence
from mocapnav.core.navigator import Navigator
from mocapnav.core.oscillation import LimitCycleWatch
from mocapnav.core.pid import PositionController
from mocapnav.core.response import for_link as response_for
from mocapnav.core.route import fence_room
from mocapnav.core.supervisor import (
    Event,
    EventKind,
    ExitReason,
    Phase,
    Supervisor,
    SupervisorOutput,
    Timeouts,
)
from mocapnav.core.tracks import ObstacleTracks, TrackParams
from mocapnav.core.types import (
    DroneMode,
    Estimate,
    LinkAction,
    LinkCommand,
    MocapFrame,
    Obstacle,
    Setpoint,
)
from mocapnav.interfaces import DroneLink, MocapSource, VehicleStatus
from mocapnav.mission import Mission
from mocapnav.operator.input import InputDevice
from mocapnav.runtime.cycle_steps import CycleSteps
from mocapnav.runtime.gates import InputGate
from mocapnav.runtime.handoff import FrameHandoff, Handoff
from mocapnav.runtime.heard import HeardBodies
from mocapnav.runtime.lead import CommandLead
from mocapnav.runtime.link_reports import LinkReports
from mocapnav.runtime.pilot_inputs import PilotInputs
from mocapnav.runtime.pilot_view import pilot_view
from mocapnav.runtime.trust import MocapTrust
from mocapnav.runtime.vehicle_feed import VehicleFeed

if TYPE_CHECKING:
    from mocapnav.flightlog.writer import FlightLog

CONTROL_IDLE_S = 0.05   # the supervisor steps at least this often without estimates
# After an emergency stop the link gets this long to put it on the wire before its task is
# cancelled: several of its resend periods.
FINAL_COMMAND_FLUSH_S = 0.15
# Tasks without which the vehicle cannot be commanded or the supervisor cannot step.
ESSENTIAL_TASKS = ("estimate", "control", "output")
POSE_RATE_WINDOW = 4096   # poses kept for the rate shown: a second of even a 4 kHz stream
# The signals that land the drone, and the exit code each gives (128 + the signal): SIGHUP is
# the terminal closing or the SSH session dropping, which must not leave the drone flying.
SIGNALS = ((signal.SIGINT, ExitReason.INTERRUPTED), (signal.SIGTERM, ExitReason.TERMINATED),
           (signal.SIGHUP, ExitReason.HANGUP))
EXIT_CODES = {reason: 128 + int(signum) for signum, reason in SIGNALS}


class FlightEnded(Exception):
    """Raised by the control task when the supervisor is done; ends the TaskGroup."""


@dataclass(frozen=True)
class TaskFailure:
    """A flight task that raised: its name and the exception."""

    task: str
    error: BaseException

    def __str__(self) -> str:
        return f"flight task {self.task!r} failed: {type(self.error).__name__}: {self.error}"


@dataclass
class Snapshot:
    """What the dashboard and the log see, refreshed by the control task."""

    t_s: float = 0.0
    phase: Phase = Phase.WAIT_POSE
    mode: DroneMode = DroneMode.UNKNOWN
    estimate: Estimate | None = None
    setpoint: Setpoint | None = None
    command: LinkCommand | None = None
    avoidance: AvoidanceOutput | None = None
    waypoint_index: int = 0
    waypoints_total: int = 0
    battery_pct: float | None = None
    mocap_frames: int = 0
    coasted: int = 0
    events: list = field(default_factory=list)
    # for the pilot (docs/safety.md, "The dashboard")
    control_mode: str = "autonomous"        # or "manual"
    input_device: str | None = None         # the pilot's device in use (None: none)
    link_age_s: float | None = None         # since the vehicle was last heard
    mocap_rate_hz: float = 0.0              # drone poses received over the last second
    frame_age_s: float | None = None        # since the last drone pose was captured
    sigma_p_m: float | None = None          # the estimate's horizontal position sigma
    stage: str = "ok"                       # the failsafe ladder's stage
    fence_m: float | None = None            # distance to the nearest virtual wall (<0: past)
    rejected: int = 0                       # implausible or outlier inputs dropped
    keys: tuple[str, ...] = ()              # the pilot's keys, when the keyboard is live
    obstacles: Sequence[Obstacle] = ()      # tracked, with velocities, as the field saw them


def watchdog_envelope(cfg: Config, link: DroneLink, fence: Geofence | None
                      ) -> WatchdogEnvelope | None:
    """The flight's watchdog envelope for ``link`` (core/envelope.py; None: off by
    ``failsafe.watchdog_envelope``, or a link that has none)."""
    if not cfg.failsafe.watchdog_envelope:
        return None
    name = getattr(link, "name", "link")   # a test's stand-in may have none
    return for_link(name, getattr(link, "flavour", None), cfg.velocity_loop,
                    cfg.sim.vehicle, cfg.avoidance.hull_radius_m, fence)


class Flight:
    """Owns the tasks of one flight. ``extra_tasks`` (name -> coroutine factory) run beside
    them, e.g. the built-in simulator."""

    def __init__(self, cfg: Config, mission: Mission, source: MocapSource, link: DroneLink,
                 clock: Clock, timeouts: Timeouts,
                 extra_tasks: dict[str, Callable[[], object]] | None = None,
                 on_snapshot: Callable[[Snapshot], None] | None = None,
                 log: FlightLog | None = None,
                 operators: Sequence[InputDevice] = ()) -> None:
        self.cfg = cfg
        self.mission = mission
        self.source = source
        self.link, self.clock = link, clock
        self.extra_tasks = extra_tasks or {}
        self.operators = list(operators)          # the pilot's devices (joystick, keyboard)
        self.on_snapshot = on_snapshot
        self.frames: Mailbox[MocapFrame] = Mailbox("frames")
        self.estimates: Mailbox[Estimate] = Mailbox("estimates")
        self.commands: Mailbox[LinkCommand] = Mailbox("commands")
        self.estimator = make_estimator(cfg.estimator.kind, cfg.estimator.params(),
                                        cfg.estimator.ekf)
        gains = cfg.controller
        self.supervisor = Supervisor(
            Navigator(mission.waypoints, mission.tolerance),
            PositionController(gains.x.gains(), gains.y.gains(), gains.z.gains(),
                               gains.yaw.gains()),
            PotentialField(cfg.avoidance, fence_room(cfg.geofence)),
            timeouts, mission.on_finish,
            geofence=Geofence(cfg.geofence) if cfg.geofence.enabled else None,
            preflight=cfg.preflight,
            takeoff_on_request=any(d.takes_off_on_request for d in operators),
        )
        self.lead = CommandLead(cfg, link)   # the state when the drone obeys (latency.py)
        self.supervisor.envelope = watchdog_envelope(cfg, link, self.supervisor.geofence)
        self.supervisor.response = response_for(getattr(link, "name", "link"), getattr(
            link, "flavour", None), cfg.velocity_loop, cfg.sim.vehicle)
        # positions and filtered velocities, "moving" by the field's own threshold
        self.obstacles = ObstacleTracks(TrackParams(moving_min_mps=cfg.avoidance.moving_min_mps))
        self._sizes = {o.name: o.size_m for o in mission.obstacles}
        self.snapshot = Snapshot(waypoints_total=len(mission.waypoints))
        self.log = log
        self._events_logged = 0
        self._log_failed = False
        self.min_clearance_est_m = math.inf
        self.interrupted = 0
        self.signalled: ExitReason | None = None   # the first signal's reason (exit code)
        self.failure: TaskFailure | None = None
        self.plausibility = cfg.plausibility   # the gate's bounds (the summary shows them)
        self.rejected: Counter[str] = Counter()   # "pose:outside_room" -> count, per reason
        self.gate = InputGate(cfg.plausibility, self.rejected)
        self.feed = VehicleFeed(link, self.estimator, self.gate, log,
                                cfg.estimator.fuse_vehicle_velocity, cfg.estimator.kind == "ekf")
        self.reports = LinkReports(link, cfg.failsafe.link_timeout_s)   # mode, silence
        # capture times of the drone's poses over about the last second, for the dashboard's
        # rate (bounded: trimmed only when someone looks at the snapshot)
        self._pose_times: deque[float] = deque(maxlen=POSE_RATE_WINDOW)
        self._keys = tuple(dict.fromkeys(k for d in self.operators for k in d.dashboard_keys()))
        self.trust = MocapTrust(source, cfg, self.rejected, self.supervisor)   # forged frames
        self.cycles = LimitCycleWatch()
        self._cycles = CycleSteps(link, lambda: self._control.put(None),   # at a link's cycles
                                  lambda: self.supervisor.done)
        # what the mocap carried before the first estimate, to say why none came (no_pose)
        self.heard = HeardBodies(cfg.drone.rigid_body, source, self.rejected,
                                 timeouts.first_pose_s)
        # the pilot's inputs into the supervisor (the operator task, with any device)
        self.pilot = PilotInputs(self.supervisor, clock, self._cycles.now)
        self._operator_task = self.pilot.run

    # -- tasks ------------------------------------------------------------------------------
    async def _estimate_task(self) -> None:
        """Coasting only: each frame goes through _frame_step in the mocap task (handoff.py)."""
        period = self.cfg.estimator.coast_period_s
        while True:
            await self._handoff.quiet(period)
            self._frame_step(None)
            self._estimated()

    def _estimated(self) -> None:
        """After a frame step: the new estimate through the control step (unless it ticks)."""
        if self.estimates.version != self._stepped and not self._cycles.ticking():
            self._control.put(None)

    def _frame_step(self, raw: MocapFrame | None) -> None:
        """One frame into the estimate (None: none came; coast if it is time)."""
        self.feed.step()
        trust = self.trust
        t_s, reason, problem = trust.motion(self.clock.now_s(), self.estimates.value,
                                            self.vehicle_status())
        if problem is not None:     # the mocap against the vehicle's own motion
            self._abort(t_s, reason, problem)
        if raw is not None:
            if (problem := trust.frame(raw, self.clock.now_s())) is not None:
                self._abort(raw.t_s, ExitReason.MOCAP_CONFLICT, problem)
            raw = trust.timed or raw    # a late frame at its stamp's capture time
            frame = self.gate.frame(raw)
            if self.log is not None:
                self.log.frame(frame)
            if self._sizes:                     # the mission has boxes to track
                self._track_obstacles(frame)
            body = frame.body(trust.body)       # cfg.drone.rigid_body
            if self.estimates.version == 0:     # no pose yet: note what was heard
                self.heard.note(raw)
            if body is not None and body.tracking_valid and not trust.refused:
                estimator, t_frame_s = self.estimator, frame.t_s
                resets = estimator.resets
                est = estimator.measurement(t_frame_s, (*body.p_w_m, body.yaw_w_rad))
                if estimator.resets != resets:   # a warning; in the air, a conflict
                    self._abort(t_frame_s, ExitReason.MOCAP_CONFLICT, *trust.reanchored())
                self._pose_times.append(t_frame_s)
                if est is not None:
                    self._publish(est)
                    self.link.on_pose(body, t_frame_s)
                    return
                self.rejected["pose:outlier"] += 1
        est = self.estimator.poll(self.clock.now_s())
        if est is not None:
            self._publish(est)

    def _abort(self, t_s: float, reason: ExitReason, problem: str | None,
               land: bool = True) -> None:
        """A mocap conflict (core/consistency.py) or a limit cycle (core/oscillation.py):
        say why and land (before the take-off: do not take off), once; else a warning."""
        sup = self.supervisor
        if problem is None or sup.phase in (Phase.LANDING, Phase.DONE) or sup.problem:
            return
        sup.events.append(Event(t_s, EventKind.WARNING, problem))
        if land:
            sup.problem = problem
            sup.request_abort(reason)

    def _publish(self, est: Estimate) -> None:
        self.estimates.put(est)
        if self.log is not None:
            self.log.estimate(est)

    def vehicle_status(self) -> VehicleStatus:
        """The link's status with implausible fields dropped (each new report counted once)."""
        return self.gate.status(self.link.status)

    def _track_obstacles(self, frame: MocapFrame) -> None:
        for b in frame.bodies:
            size = self._sizes.get(b.name)
            if size is not None and b.tracking_valid:
                self.obstacles.update(frame.t_s, b.name, b.p_w_m[:2], size, b.yaw_w_rad)

    def current_obstacles(self, now_s: float) -> list[Obstacle]:
        """The tracked obstacles (a stale one where last seen, no velocity), kept for the map."""
        self.snapshot.obstacles = found = self.obstacles.obstacles(now_s)
        return found

    async def _control_task(self) -> None:
        """The supervisor's step when no estimate came for CONTROL_IDLE_S (each estimate is
        stepped at once by the task that made it: _estimated); the flight's end."""
        try:
            while True:
                await self._control.quiet(CONTROL_IDLE_S)
                self._control_step(None)
        except FlightEnded:
            if self.commands.value is not None and \
                    self.commands.value.action is LinkAction.EMERGENCY:
                # let the link put the emergency stop on the wire before it is cancelled
                await asyncio.sleep(FINAL_COMMAND_FLUSH_S)
            raise

    def _control_step(self, _: None) -> None:
        """One supervisor step on the newest estimate; FlightEnded when it is done."""
        self._stepped = self.estimates.version
        sup = self.supervisor
        snap = self.snapshot
        now = self.clock.now_s()
        status = self.vehicle_status()
        mode = status.mode
        link_up = self.reports.step(now, status, sup)
        sup.lead = self.lead.before(self.estimates.value, now)
        out = sup.step(now, self.estimates.value, mode, self.current_obstacles(now), link_up,
                       status.battery_pct,
                       self.feed.readiness((status.ready_to_arm is not False, status.refusal)),
                       status.failsafe)
        self.lead.after(out.command)
        if sup.done and sup.reason is ExitReason.NO_POSE and sup.problem is None:
            sup.problem = self.heard.no_pose_problem()
            sup.events.append(Event(now, EventKind.WARNING, sup.problem))
        self.commands.put(out.command)
        av = out.avoidance
        if (found := self.cycles.step(now, self.estimates.value, out.setpoint, sup.manual or (
                av is not None and av.weight >= ACTIVE_WEIGHT))) is not None:
            self._abort(now, ExitReason.LIMIT_CYCLE, found[1], land=found[0])
        if out.avoidance is not None and out.avoidance.min_clearance_m < \
                self.min_clearance_est_m:
            self.min_clearance_est_m = out.avoidance.min_clearance_m
        if self.log is not None:
            self._log_step(now, out)
        snap.t_s, snap.phase, snap.mode = now, sup.phase, mode
        snap.estimate, snap.command = self.estimates.value, out.command
        snap.setpoint, snap.avoidance = out.setpoint, out.avoidance
        snap.waypoint_index = sup.navigator.reached
        snap.battery_pct = status.battery_pct
        snap.mocap_frames = self.source.stats.frames
        snap.coasted = self.estimator.coasted_outputs
        snap.events = sup.events
        if self.on_snapshot is not None:      # the pilot's view: only if someone looks
            pilot_view(snap, now, status, link_up, sup, self._pose_times, self.reports.seen_s,
                       self.pilot.device, self.rejected, self.heard, self._keys)
        if self.on_snapshot is not None:
            self._show(now, snap)
        if sup.done:
            raise FlightEnded

    def _show(self, now: float, snap: Snapshot) -> None:
        """The dashboard's update; a terminal that is gone (SIGHUP, a closed SSH session) is a
        warning, not the end of the control task: the flight goes on and lands."""
        assert self.on_snapshot is not None
        try:
            self.on_snapshot(snap)
        except OSError as e:
            self.on_snapshot = None
            self.supervisor.events.append(Event(now, EventKind.WARNING,
                                                f"dashboard stopped: {e}"))

    def _log_step(self, now: float, out: SupervisorOutput) -> None:
        log = self.log
        assert log is not None
        log.command(now, out.command)
        if out.setpoint is not None:
            log.setpoint(now, out.setpoint, self.supervisor.navigator.index)
        events = self.supervisor.events
        for e in events[self._events_logged:]:
            log.event(e.t_s, e.label, e.detail)
        self._events_logged = len(events)
        if log.error is not None and not self._log_failed:   # the disk is full, ...: say so
            self._log_failed = True
            events.append(Event(now, EventKind.WARNING, f"flight log incomplete: {log.error}; "
                                                        f"the flight goes on"))

    # -- the flight -------------------------------------------------------------------------
    def interrupt(self, reason: ExitReason = ExitReason.INTERRUPTED) -> None:
        """SIGINT, SIGTERM or SIGHUP: land (a landing under way goes on). A second one:
        emergency stop (motors off) and end. The first one's exit code is the flight's."""
        self.interrupted += 1
        if self.signalled is None:
            self.signalled = reason
        if self.interrupted == 1:
            self.supervisor.request_abort(reason)
        else:
            self.supervisor.request_emergency(reason)
        self._cycles.now()

    async def _guard(self, name: str, factory: Callable[[], object]) -> None:
        """Run one task; an exception becomes the flight's failure: the supervisor lands (the
        vehicle's own failsafes act if the link itself is what failed)."""
        try:
            await factory()  # type: ignore[misc]
        except (FlightEnded, asyncio.CancelledError):
            raise
        except Exception as exc:  # noqa: BLE001 - any task's failure ends the flight safely
            if self.failure is None:   # the failure itself, not the group around it
                self.failure = TaskFailure(name, first_leaf(exc, Exception) or exc)
            self.supervisor.events.append(Event(self.clock.now_s(), EventKind.WARNING,
                                                str(self.failure)))
            self.supervisor.request_abort(ExitReason.TASK_FAILED)
            if name in ESSENTIAL_TASKS:
                # nothing left that could land it from here, nor step the supervisor to take
                # the abort: the reason is the failure's (else the summary says "unknown")
                if self.supervisor.reason is None:
                    self.supervisor.reason = ExitReason.TASK_FAILED
                raise FlightEnded from exc

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        installed = []   # (signal, the Python handler before: put back after the flight)
        for signum, reason in SIGNALS:
            try:
                before = signal.getsignal(signum)
                loop.add_signal_handler(signum, self.interrupt, reason)
                installed.append((signum, before))
            except (NotImplementedError, RuntimeError, ValueError):
                pass  # not the main thread (tests): signal handling is the caller's
        self._stepped = 0     # the estimates' version the control step last saw
        self._control: Handoff[None] = Handoff(self._control_step)
        self._handoff = FrameHandoff(self.frames, self._frame_step, self._estimated)
        self._cycles.install()
        tasks = {"mocap": lambda: self.source.run(self._handoff),
                 "estimate": self._estimate_task, "control": self._control_task,
                 "output": lambda: self.link.run(self.commands), **self.extra_tasks}
        if self.operators:
            tasks["operator"] = self._operator_task
            for i, device in enumerate(self.operators):
                tasks[f"operator-{i}"] = (lambda d=device: d.run(self.pilot.inputs))
        try:
            async with asyncio.TaskGroup() as tg:
                for name, factory in tasks.items():
                    tg.create_task(self._guard(name, factory), name=name)
        except* FlightEnded:
            pass
        finally:
            self._cycles.close()
            for signum, before in installed:
                loop.remove_signal_handler(signum)   # leaves SIG_DFL: the caller's comes back
                signal.signal(signum, before if before is not None else signal.SIG_DFL)

    @property
    def reason(self) -> ExitReason | None:
        return self.supervisor.reason


def mission_timeout_s(cfg: Config, mission: Mission) -> float:
    return mission.timeout_s if mission.timeout_s is not None else mission.default_timeout_s(cfg)

