"""The engine that runs a flavour's :class:`~mocapnav.codecs.mavlink.sequences.FlightTable`.

It holds where the session is (``state``, the public :class:`SessionState`, and ``phase``, the
table's finer position), starts each phase's step, and when the step ends looks up the one
row for ``(phase, outcome)``: its actions, then the next phase. Nothing else moves it. The
actions reach the session's parts through the attributes below (``view``, ``exchange``,
``streams``, ``outbox``, ``mav``) and the few flags the sequences set for the setpoint stream.
"""

from __future__ import annotations

import enum
import math

from mocapnav.codecs.mavlink.deadlines import reached
from mocapnav.codecs.mavlink.exchange import CommandExchange
from mocapnav.codecs.mavlink.peers import CompanionEndpoint
from mocapnav.codecs.mavlink.sequences import (
    CLIMB_GAIN_PER_S,
    CLIMB_MIN_SPEED_MPS,
    CLIMB_SPEED_MPS,
    LAND_FALLBACK_SPEED_MPS,
    REQUEST_ROWS,
    TAKEOFF,
    Check,
    Command,
    FlightTable,
    Outcome,
    Wait,
)
from mocapnav.codecs.mavlink.session_events import (
    Outbox,
    SessionFailed,
    SessionState,
    StateChanged,
)
from mocapnav.codecs.mavlink.streams import ZERO_SETPOINT, Setpoint, Streams
from mocapnav.codecs.mavlink.vehicle_view import VehicleView
from mocapnav.core.types import LinkAction
from mocapnav.errors import LinkError


class Sequencer:
    """Runs ``table`` for one vehicle: :meth:`request` starts a sequence, :meth:`advance`
    (after every input) ends whatever step the inputs finished, ``deadline_s`` is when it
    must be called again without one."""

    def __init__(self, table: FlightTable, *, view: VehicleView, exchange: CommandExchange,
                 streams: Streams, outbox: Outbox, mav: CompanionEndpoint,
                 takeoff_alt_m: float, peer: str,
                 ekf_origin_deg_m: tuple[float, ...]) -> None:
        self.table = table
        self.view = view
        self.exchange = exchange
        self.streams = streams
        self.outbox = outbox
        self.mav = mav
        self.takeoff_alt_m = takeoff_alt_m
        self.peer = peer
        self.ekf_origin_deg_m = ekf_origin_deg_m
        self.state = SessionState.IDLE
        self.phase: enum.Enum | None = None      # None: no sequence has run yet
        self.error: LinkError | None = None      # the last failure, for the row reporting it
        self.climbing = False                    # PX4: the setpoints climb
        self.land_by_velocity = False            # NAV_LAND refused: the setpoints descend
        self.origin_deadline_s = math.inf        # ArduPilot: the EKF origin's time is up
        self._wait_until_s = math.inf

    # -- the interface ----------------------------------------------------------------------
    def request(self, action: LinkAction, now_s: float) -> None:
        """A new action: if the current state takes it, abandon the running sequence and
        start the action's (see REQUEST_ROWS)."""
        for asked, states, first in REQUEST_ROWS:
            if asked is action:
                if self.state in states:
                    self.abandon()
                    self._enter(self.table.takeoff if first == TAKEOFF else first, now_s)
                return

    def advance(self, now_s: float) -> None:
        """End every step the inputs finished (the next may end at once, too)."""
        while (outcome := self._poll(now_s)) is not None:
            self._take(outcome, now_s)

    @property
    def step(self) -> Command | Wait | Check | None:
        return None if self.phase is None else self.table.phases[self.phase].step

    @property
    def deadline_s(self) -> float | None:
        """When the running step times out or resends (None: nothing is waiting)."""
        step = self.step
        if isinstance(step, Command):
            return self.exchange.deadline_s
        if isinstance(step, Wait):
            return self._wait_until_s
        return None

    def abandon(self) -> None:
        """Leave the running sequence: its step and what it set for the setpoint stream."""
        self.phase = None
        self.exchange.cancel()
        self.clear_flags()

    def clear_flags(self) -> None:
        """Forget what the running sequence set for the setpoint stream."""
        self.climbing = False
        self.streams.paused = False
        self.land_by_velocity = False

    def report_failure(self, error: LinkError, now_s: float) -> None:
        self.outbox.report(SessionFailed(now_s, error))

    def setpoint(self, action: LinkAction | None, fly: Setpoint) -> Setpoint:
        """What the setpoint stream carries now: the take-off climb, the fallback descent,
        FLY's velocity (airborne, or after a failure in the air), else zero."""
        st = self.state
        if st is SessionState.TAKING_OFF:
            if not self.climbing:
                return ZERO_SETPOINT
            remaining = self.takeoff_alt_m - self.view.altitude_m()
            return (0.0, 0.0, min(CLIMB_SPEED_MPS, max(CLIMB_MIN_SPEED_MPS,
                                                       CLIMB_GAIN_PER_S * remaining))), 0.0
        if st is SessionState.LANDING and self.land_by_velocity:
            return (0.0, 0.0, -LAND_FALLBACK_SPEED_MPS), 0.0
        if action is LinkAction.FLY and st in (SessionState.AIRBORNE, SessionState.FAILED):
            return fly
        return ZERO_SETPOINT

    # -- the engine -------------------------------------------------------------------------
    def _enter(self, phase: enum.Enum, now_s: float) -> None:
        spec = self.table.phases[phase]
        self.phase = phase
        if spec.reports is not None and spec.reports is not self.state:
            self.state = spec.reports
            self.outbox.report(StateChanged(now_s, spec.reports))
        for action in spec.entry:
            action(self, now_s)
        step = spec.step
        if isinstance(step, Check):
            self._take(Outcome.YES if step.holds(self, now_s) else Outcome.NO, now_s)
        elif isinstance(step, Command):
            params = step.params if isinstance(step.params, tuple) else step.params(self)
            self.exchange.send(step.command, params, step.what, now_s)
        elif isinstance(step, Wait):
            self._wait_until_s = step.until(self, now_s)

    def _take(self, outcome: Outcome, now_s: float) -> None:
        assert self.phase is not None
        actions, nxt = self.table.transitions[(self.phase, outcome)]
        for action in actions:
            action(self, now_s)
        self._enter(nxt, now_s)

    def _poll(self, now_s: float) -> Outcome | None:
        step = self.step
        if isinstance(step, Command):
            answer = self.exchange.poll(now_s)
            if answer is None:
                return None
            if answer.error is None:
                return Outcome.ACCEPTED
            self.error = answer.error
            return Outcome.REFUSED
        if isinstance(step, Wait):
            if step.done is not None and step.done(self, now_s):
                return Outcome.DONE
            if reached(now_s, self._wait_until_s):
                return Outcome.ELAPSED
        return None
