"""The flavours' transition tables: complete, every phase reachable, and what runs is what
the table says.

A path through a table is read from the table itself (:func:`walk`: the rows followed for the
outcomes a scenario chooses); the session is then flown against a scripted vehicle, and the
states it reports and the commands it sends must be exactly the path's."""

from __future__ import annotations

import enum
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import (
    COPTER_MODE_GUIDED,
    PX4_CUSTOM_MODE_OFFBOARD,
    MavCmd,
    MavResult,
    VehicleEndpoint,
)
from mocapnav.codecs.mavlink.ardupilot_sequence import ARDUPILOT, ArduPilotPhase
from mocapnav.codecs.mavlink.exchange import CommandError, CommandResult
from mocapnav.codecs.mavlink.px4_sequence import PX4, Px4Phase
from mocapnav.codecs.mavlink.sequences import (
    COMMON_PHASES,
    COMMON_ROWS,
    REQUEST_ROWS,
    TAKEOFF,
    Check,
    Command,
    CommonPhase,
    FlightTable,
    Outcome,
    PhaseSpec,
    Wait,
    stream_off,
)
from mocapnav.codecs.mavlink.session import (
    SessionFailed,
    SessionState,
    StateChanged,
    VehicleSession,
)
from mocapnav.core.types import LinkAction, LinkCommand, VelocityCommand

O = Outcome  # noqa: E741
P = Px4Phase
A = ArduPilotPhase
C = CommonPhase
TABLES = {"px4": (PX4, Px4Phase), "ardupilot": (ARDUPILOT, ArduPilotPhase)}
ALT_M = 1.0


# --- the tables themselves ---------------------------------------------------------------------

@pytest.mark.parametrize("flavour", TABLES)
def test_every_phase_of_the_enums_is_in_the_table_and_in_a_row(flavour: str) -> None:
    """No phase is handled outside the table: each has a spec, and each is a row's source or
    target (a rest phase is only a target)."""
    table, own = TABLES[flavour]
    members = set(own) | set(CommonPhase)
    assert set(table.phases) == members
    sources = {phase for phase, _o, _a, _n in table.rows}
    targets = {nxt for _p, _o, _a, nxt in table.rows}
    for phase in members:
        assert phase in sources | targets, phase
        if table.phases[phase].step is None:
            assert phase not in sources, f"{phase} rests but has rows"
        else:
            assert {o for p, o, _a, _n in table.rows if p is phase} == \
                table.phases[phase].outcomes, phase


@pytest.mark.parametrize("flavour", TABLES)
def test_every_phase_is_reachable_from_a_request(flavour: str) -> None:
    table, _own = TABLES[flavour]
    starts = [table.takeoff if first == TAKEOFF else first for _a, _s, first in REQUEST_ROWS]
    seen, todo = set(starts), list(starts)
    while todo:
        phase = todo.pop()
        for p, _o, _a, nxt in table.rows:
            if p is phase and nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    assert seen == set(table.phases)


def test_every_session_state_is_reported_by_a_phase() -> None:
    reported = {spec.reports for table, _own in TABLES.values() for spec in table.phases.values()}
    assert reported - {None} == set(SessionState)
    px4 = {spec.reports for spec in PX4.phases.values()}
    ardupilot = {spec.reports for spec in ARDUPILOT.phases.values()}
    assert SessionState.ORIGIN in px4 and SessionState.WARMING_UP not in ardupilot


class _Toy(enum.Enum):
    ASK = "ask"
    END = "end"


_TOY_PHASES = {_Toy.ASK: PhaseSpec(None, Check(lambda s, now_s: True)),
               _Toy.END: PhaseSpec(None, None)}


@pytest.mark.parametrize(("rows", "message"), [
    (((_Toy.ASK, O.YES, (), _Toy.END),), "no row for ASK NO"),
    (((_Toy.ASK, O.YES, (), _Toy.END), (_Toy.ASK, O.NO, (), _Toy.END),
      (_Toy.ASK, O.YES, (stream_off,), _Toy.END)), "two rows for ASK YES"),
    (((_Toy.ASK, O.YES, (), _Toy.END), (_Toy.ASK, O.NO, (), _Toy.END),
      (_Toy.ASK, O.ACCEPTED, (), _Toy.END)), "ASK never ends ACCEPTED"),
    (((_Toy.ASK, O.YES, (), _Toy.END), (_Toy.ASK, O.NO, (), C.ARMING)), "no such phase"),
])
def test_a_table_with_a_hole_or_a_clash_is_refused(rows: tuple, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        FlightTable("toy", dict(_TOY_PHASES), rows, takeoff=_Toy.ASK)


def test_the_common_rows_alone_miss_the_take_off() -> None:
    with pytest.raises(ValueError, match="no such phase"):
        FlightTable("common", dict(COMMON_PHASES), COMMON_ROWS + PX4.rows[-1:],
                    takeoff=C.IDLE)


# --- what runs is what the table says ----------------------------------------------------------

def walk(table: FlightTable, start: enum.Enum,
         choose: dict[enum.Enum, Outcome]) -> list[enum.Enum]:
    """The phases entered from ``start``, following the row for the outcome ``choose`` gives
    each phase, until a phase that rests (or AIRBORNE, which waits only for the vehicle's own
    failsafe)."""
    path = [start]
    while table.phases[path[-1]].step is not None and path[-1] is not C.AIRBORNE:
        _actions, nxt = table.transitions[(path[-1], choose[path[-1]])]
        path.append(nxt)
        assert len(path) < 50, path
    return path


def reported_states(table: FlightTable, path: list[enum.Enum]) -> list[SessionState]:
    states: list[SessionState] = [SessionState.IDLE]
    for phase in path:
        r = table.phases[phase].reports
        if r is not None and r is not states[-1]:
            states.append(r)
    return states[1:]


def commands(table: FlightTable, path: list[enum.Enum]) -> list[int]:
    return [int(step.command) for phase in path
            if isinstance(step := table.phases[phase].step, Command)]


class ScriptedVehicle:
    """A vehicle that answers each command as ``answer`` says, arms and changes mode when
    accepted, confirms the EKF origin, and is at the take-off altitude once asked to climb."""

    def __init__(self, flavour: str, answer: Callable[[int], MavResult]) -> None:
        autopilot = (mavcommon.MAV_AUTOPILOT_PX4 if flavour == "px4"
                     else mavcommon.MAV_AUTOPILOT_ARDUPILOTMEGA)
        self.flavour = flavour
        self.ep = VehicleEndpoint(1, 1, autopilot=autopilot)
        self.answer = answer
        self.armed = False
        self.mode = 0
        self.climbing = False
        self.commands: list[int] = []

    def replies(self, frames: list[bytes], t_s: float) -> list[bytes]:
        out = []
        parser = mavcommon.MAVLink(None)
        for data in frames:
            (msg,) = parser.parse_buffer(data)
            kind = msg.get_type()
            if kind == "COMMAND_LONG":
                if msg.confirmation == 0 and msg.command != MavCmd.SET_MESSAGE_INTERVAL:
                    self.commands.append(msg.command)       # the telemetry asked aside
                result = self.answer(msg.command)
                if result is MavResult.ACCEPTED:
                    self._obey(msg)
                out.append(self.ep.encode_command_ack(msg.command, result, target_system=255,
                                                      target_component=191))
            elif kind == "SET_GPS_GLOBAL_ORIGIN":
                out.append(self.ep.encode_gps_global_origin(47.4, 8.5, 488.0))
            elif kind == "HEARTBEAT":
                out.append(self.ep.encode_heartbeat(self.mode, self.armed))
            elif kind == "SET_POSITION_TARGET_LOCAL_NED" and msg.vz < 0:
                self.climbing = True                     # PX4: a climb setpoint
        z_m = ALT_M if self.climbing else 0.0
        out.append(self.ep.encode_local_position_ned(t_s, (0.0, 0.0, z_m), (0.0, 0.0, 0.0)))
        return out

    def _obey(self, msg: mavcommon.MAVLink_command_long_message) -> None:
        if msg.command == MavCmd.COMPONENT_ARM_DISARM:
            self.armed = msg.param1 == 1.0
        elif msg.command == MavCmd.DO_SET_MODE:
            self.mode = (PX4_CUSTOM_MODE_OFFBOARD if self.flavour == "px4"
                         else COPTER_MODE_GUIDED)
        elif msg.command == MavCmd.NAV_TAKEOFF:
            self.climbing = True


def fly(flavour: str, answer: Callable[[int], MavResult], until_s: float = 20.0):
    """Take off against the scripted vehicle; the session's events and the vehicle."""
    s = VehicleSession(flavour, ALT_M, peer="scripted")
    v = ScriptedVehicle(flavour, answer)
    events = list(s.start(0.0))
    events += s.feed(v.ep.encode_heartbeat(0, False), 0.0)
    events += s.request(LinkCommand(LinkAction.TAKEOFF, VelocityCommand((0.0, 0.0, 0.0), 0.0)),
                        0.0)
    t = 0.0
    while t < until_s and s.state not in (SessionState.AIRBORNE, SessionState.FAILED):
        for data in v.replies(s.datagrams_to_send(), t):
            events += s.feed(data, t)
        d = s.next_deadline_s()
        assert d is not None
        t = max(t, d)
        events += s.handle_timer(t)
    return s, v, events


# the scripted vehicle accepts REQUEST_MESSAGE but sends no origin: the session sets one
PX4_TO_OFFBOARD = {P.CONNECTING: O.DONE, P.ORIGIN_CHECK: O.NO, P.ORIGIN_ASK: O.ACCEPTED,
                   P.ORIGIN_HEARD: O.ELAPSED, P.ORIGIN: O.DONE, P.WARMING_UP: O.ELAPSED}
PX4_HAPPY = {**PX4_TO_OFFBOARD, P.OFFBOARD: O.ACCEPTED, P.ARMED_CHECK: O.NO,
             C.READY: O.DONE, C.ARMING: O.ACCEPTED, P.CLIMBING: O.DONE}
ARDUPILOT_HAPPY = {A.CONNECTING: O.DONE, A.ORIGIN_CHECK: O.NO, A.ORIGIN: O.DONE,
                   A.GUIDED: O.ACCEPTED, A.ARMED_CHECK: O.NO, C.READY: O.DONE,
                   C.ARMING: O.ACCEPTED, A.TAKEOFF: O.ACCEPTED, A.CLIMBING: O.DONE}


@pytest.mark.parametrize(("flavour", "choose"), [("px4", PX4_HAPPY),
                                                 ("ardupilot", ARDUPILOT_HAPPY)])
def test_the_happy_take_off_is_the_tables_path(flavour: str, choose: dict) -> None:
    table, _own = TABLES[flavour]
    path = walk(table, table.takeoff, choose)
    assert path[-1] is C.AIRBORNE
    s, v, events = fly(flavour, lambda command: MavResult.ACCEPTED)
    assert [e.state for e in events if isinstance(e, StateChanged)] == \
        reported_states(table, path)
    assert v.commands == commands(table, path)
    assert s.state is SessionState.AIRBORNE and s.streaming
    assert not [e for e in events if isinstance(e, SessionFailed)]


_REFUSED_ARM = {C.FAILED: O.YES, C.FAILED_DISARM_CHECK: O.NO}
_ARM_DENIED = {C.READY: O.DONE, C.ARMING: O.REFUSED, C.ARM_RETRY_CHECK: O.NO,
               C.ARM_GIVE_UP: O.ELAPSED}


@pytest.mark.parametrize(("flavour", "refused", "choose"), [
    ("px4", MavCmd.COMPONENT_ARM_DISARM,   # DENIED is final: not asked again
     {**PX4_TO_OFFBOARD, P.OFFBOARD: O.ACCEPTED, P.ARMED_CHECK: O.NO, **_ARM_DENIED,
      **_REFUSED_ARM}),
    ("px4", MavCmd.DO_SET_MODE,   # OFFBOARD comes before ARM: nothing to disarm
     {**PX4_TO_OFFBOARD, P.OFFBOARD: O.REFUSED, **_REFUSED_ARM}),
    ("ardupilot", MavCmd.DO_SET_MODE,
     {A.CONNECTING: O.DONE, A.ORIGIN_CHECK: O.NO, A.ORIGIN: O.DONE, A.GUIDED: O.REFUSED,
      **_REFUSED_ARM}),
    ("ardupilot", MavCmd.NAV_TAKEOFF,
     {**ARDUPILOT_HAPPY, A.TAKEOFF: O.REFUSED, C.FAILED: O.YES, C.FAILED_DISARM_CHECK: O.YES,
      C.DISARM_AFTER_FAILURE: O.ACCEPTED}),
])
def test_a_refusal_is_the_tables_path(flavour: str, refused: MavCmd, choose: dict) -> None:
    table, _own = TABLES[flavour]
    path = walk(table, table.takeoff, choose)
    assert path[-1] is C.FAILED_REST
    denied = {"done": False}

    def answer(command: int) -> MavResult:
        if command == refused and not denied["done"]:
            denied["done"] = True
            return MavResult.DENIED
        return MavResult.ACCEPTED

    s, v, events = fly(flavour, answer)
    for data in v.replies(s.datagrams_to_send(), 20.0):    # let the disarm be answered
        events += s.feed(data, 20.0)
    assert [e.state for e in events if isinstance(e, StateChanged)] == \
        reported_states(table, path)
    assert v.commands == commands(table, path)
    (failed,) = [e for e in events if isinstance(e, SessionFailed)]
    assert isinstance(failed.error, CommandError)
    assert (failed.error.result, failed.error.command) == (CommandResult.COMMAND_DENIED, refused)
    assert not s.streaming and not v.armed


def test_request_rows_name_each_action_once_and_fly_hover_move_nothing() -> None:
    actions = [a for a, _s, _f in REQUEST_ROWS]
    assert len(actions) == len(set(actions))
    assert LinkAction.FLY not in actions and LinkAction.HOVER not in actions


def test_a_wait_without_a_condition_only_elapses() -> None:
    assert Wait(lambda s, t: t).outcomes == {O.ELAPSED}
    assert Wait(lambda s, t: t, lambda s, t: True).outcomes == {O.DONE, O.ELAPSED}
