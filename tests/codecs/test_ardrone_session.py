"""The AR.Drone client session driven by hand: no event loop, time is a number the test picks.

Navdata is built with the codec's encoder (its bytes are checked against struct and a real
capture in test_ardrone.py) or is the real capture of tests/fixtures/node-ar-drone-0.3.3; the
AT bytes expected are spelled out literally. A small driver below merges the session's own
deadlines with navdata the test schedules, the way the adapter's tasks would.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pytest

from mocapnav.codecs.ardrone import (
    COMMAND_RATE_HZ,
    CONFIG_TRIES,
    NAVDATA_TIMEOUT_S,
    STARTUP_RESEND_S,
    TRANSITIONS,
    WAKEUP_RESEND_S,
    ArdroneSession,
    ControlState,
    DroneStateBit,
    Input,
    NavdataDemo,
    NavdataPacket,
    NoNavdata,
    Origin,
    Port,
    SessionEvent,
    SessionFailed,
    SessionState,
    SessionUsageError,
    SettingNotAcknowledged,
    StateChanged,
    StatusChanged,
    Step,
    encode_navdata,
)
from mocapnav.codecs.ardrone.session import FLY_NAVDATA_MAX_AGE_S
from mocapnav.core.tilt import TiltParams
from mocapnav.core.types import DroneMode, LinkAction, LinkCommand, VelocityCommand
from mocapnav.errors import LinkError

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "node-ar-drone-0.3.3" / "navdata.bin"
WAKEUP = b"\x01\x00\x00\x00"
REF_LAND, REF_TAKEOFF, REF_EMERGENCY = 290717696, 290718208, 290717952
BOOT = int(DroneStateBit.NAVDATA_BOOTSTRAP)
DEMO = int(DroneStateBit.NAVDATA_DEMO)
ACK = int(DroneStateBit.COMMAND_ACK)
EMERGENCY = int(DroneStateBit.EMERGENCY)
IDS = '"c6f52afb","43106e2c","eb987cec"'
SETTINGS = [("custom:session_id", "c6f52afb"), ("custom:profile_id", "43106e2c"),
            ("custom:application_id", "eb987cec"), ("control:euler_angle_max", "0.209"),
            ("control:control_vz_max", "700"), ("control:control_yaw", "1.75")]
PERIOD_S = 1.0 / COMMAND_RATE_HZ
S = SessionState


def cycle(seq: int, ref: int, pcmd: str = "0,0,0,0,0") -> bytes:
    return f"AT*REF={seq},{ref}\rAT*PCMD={seq + 1},{pcmd}\r".encode()


def setting(seq: int, key: str, value: str) -> bytes:
    return f'AT*CONFIG_IDS={seq},{IDS}\rAT*CONFIG={seq + 1},"{key}","{value}"\r'.encode()


def demo(ctrl: ControlState = ControlState.LANDED, battery: int = 87,
         v_frd_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> NavdataDemo:
    return NavdataDemo(ctrl, 0, battery, 0.0, 0.0, 0.0, 0.0, v_frd_mps, 0)


class Drone:
    """Numbers navdata packets as a drone does."""

    def __init__(self) -> None:
        self.seq = 0

    def packet(self, state: int, navdemo: NavdataDemo | None = None) -> bytes:
        self.seq += 1
        return encode_navdata(NavdataPacket(state, self.seq, 0, navdemo))

    def demo(self, extra: int = 0, **kw) -> bytes:
        return self.packet(DEMO | extra, demo(**kw))


def sent(session: ArdroneSession) -> list[tuple[Port, bytes]]:
    return session.datagrams_to_send()


def at(session: ArdroneSession) -> list[bytes]:
    out = session.datagrams_to_send()
    assert all(port is Port.AT for port, _ in out), out
    return [data for _, data in out]


def states(events: Iterable[SessionEvent]) -> list[tuple[SessionState, SessionState]]:
    return [(e.old, e.new) for e in events if isinstance(e, StateChanged)]


def streaming(limits: bool = False, **kw) -> tuple[ArdroneSession, Drone, float]:
    """A session brought to STREAMING at t = 0.1 (bootstrap, CONFIG, ACK, CTRL, demo); the
    first cycle (seq 3, or 21 with the limits) is taken."""
    session, drone = ArdroneSession(send_control_limits=limits, **kw), Drone()
    session.start(0.0)
    sent(session)
    session.feed(drone.packet(BOOT), 0.02)
    session.feed(drone.packet(BOOT | ACK), 0.04)
    t = 0.1
    session.feed(drone.demo(), t)
    if limits:
        for k in range(len(SETTINGS)):
            session.feed(drone.demo(ACK), t)
            session.feed(drone.demo(), t)
    data = at(session)
    assert data[-1] == cycle(21 if limits else 3, REF_LAND)
    assert session.state is S.STREAMING
    return session, drone, t


class Run:
    """What :func:`drive` saw: (t, port, datagram) sent and (t, event) reported."""

    def __init__(self) -> None:
        self.datagrams: list[tuple[float, Port, bytes]] = []
        self.events: list[tuple[float, SessionEvent]] = []

    def of(self, kind: type) -> list:
        return [e for _, e in self.events if isinstance(e, kind)]


def drive(session: ArdroneSession, t_end_s: float,
          navdata: Callable[[float], bytes] | None = None, navdata_period_s: float = 1 / 15,
          t_navdata_s: float = 0.0) -> Run:
    """Run the session until ``t_end_s``: every deadline gets handle_timer, and (if
    ``navdata``) a packet ``navdata(t)`` is fed every ``navdata_period_s`` from
    ``t_navdata_s``, as the adapter's tasks would."""
    run = Run()
    k_nav = 0
    while True:
        t_timer = session.next_deadline_s()
        t_nav = t_navdata_s + k_nav * navdata_period_s if navdata else math.inf
        t = min(t_timer, t_nav)
        if t > t_end_s or session.state is S.FAILED:
            return run
        if navdata is not None and t_nav <= t_timer:
            k_nav += 1
            events = session.feed(navdata(t), t)
        else:
            events = session.handle_timer(t)
        run.events += [(t, e) for e in events]
        run.datagrams += [(t, port, data) for port, data in session.datagrams_to_send()]


# -- the table ---------------------------------------------------------------------------------
def test_the_table_names_only_real_states_and_every_state_but_failed_can_be_left() -> None:
    for (state, event), (new, step) in TRANSITIONS.items():
        assert isinstance(state, S) and isinstance(event, Input)
        assert isinstance(new, S) and isinstance(step, Step)
        assert state is not S.FAILED and new is not S.FAILED   # FAILED only by the tries rule
    leaving = {state for (state, _), (new, _) in TRANSITIONS.items() if new is not state}
    assert leaving == set(S) - {S.FAILED}
    # the navdata timeout restarts from every state that has heard the drone
    assert {state for (state, event) in TRANSITIONS if event is Input.LOST} == \
        set(S) - {S.WAKING, S.FAILED}
    assert all(TRANSITIONS[(state, Input.LOST)] == (S.WAKING, Step.RECONNECT)
               for state in S if (state, Input.LOST) in TRANSITIONS)


# -- start-up ----------------------------------------------------------------------------------
def test_startup_transcript_is_byte_exact() -> None:
    session, drone = ArdroneSession(), Drone()
    events = session.start(0.0)
    assert sent(session) == [(Port.NAVDATA, WAKEUP)] and events == []
    assert session.next_deadline_s() == pytest.approx(WAKEUP_RESEND_S)
    assert session.handle_timer(0.1) == [] and sent(session) == []       # nothing due yet
    session.handle_timer(WAKEUP_RESEND_S)
    assert sent(session) == [(Port.NAVDATA, WAKEUP)]                    # resent, unanswered

    events = session.feed(drone.packet(BOOT), 0.25)
    assert at(session) == [b'AT*CONFIG=1,"general:navdata_demo","TRUE"\r']
    assert states(events) == [(S.WAKING, S.CONFIGURING)]
    assert session.feed(drone.packet(BOOT), 0.27) == [] and sent(session) == []  # no ACK yet
    events = session.feed(drone.packet(BOOT | ACK), 0.29)
    assert at(session) == [b"AT*CTRL=2,5,0\r"]
    assert states(events) == [(S.CONFIGURING, S.ACKNOWLEDGING)]

    # demo navdata: the settings, each CONFIG_IDS + CONFIG, its ACK answered with CTRL 5, the
    # bit clearing; no REF and no status before the last one
    events = session.feed(drone.demo(), 0.31)
    assert at(session) == [setting(3, *SETTINGS[0])]
    assert states(events) == [(S.ACKNOWLEDGING, S.LIMITS)]
    seq, t = 3, 0.31
    all_events: list[SessionEvent] = []
    for k, (key, value) in enumerate(SETTINGS):
        if k:
            all_events += session.feed(drone.demo(), t)
            assert at(session) == [setting(seq, key, value)]
        assert session.feed(drone.demo(), t) == [] and sent(session) == []   # not acked yet
        all_events += session.feed(drone.demo(ACK), t)
        assert at(session) == [f"AT*CTRL={seq + 2},5,0\r".encode()]
        assert session.feed(drone.demo(ACK), t) == [] and sent(session) == []  # CTRL unread
        seq, t = seq + 3, t + 0.01
    assert not any(isinstance(e, StatusChanged) for e in all_events)
    assert states(all_events) == [(S.LIMITS, S.LIMITS_ACKNOWLEDGING),
                                  (S.LIMITS_ACKNOWLEDGING, S.LIMITS)] * 5 + \
        [(S.LIMITS, S.LIMITS_ACKNOWLEDGING)]
    events = session.feed(drone.demo(v_frd_mps=(0.5, 0.25, -0.125)), t)
    assert at(session) == [cycle(21, REF_LAND)]                   # IDLE: land, PCMD hover
    assert states(events) == [(S.LIMITS_ACKNOWLEDGING, S.STREAMING)]
    # navdata is front-right-down; the status is in the daemon's body frame (FLU)
    assert [e for e in events if isinstance(e, StatusChanged)] == [
        StatusChanged(t, DroneMode.LANDED, 87.0, True, (0.5, -0.25, 0.125), t)]
    assert session.stats.config_sent == len(SETTINGS)
    assert session.stats.sent == 2 + 2 + 2 * len(SETTINGS) + 1
    assert session.next_deadline_s() == pytest.approx(t + PERIOD_S)


def test_no_settings_streams_on_the_first_demo_packet() -> None:
    session, drone = ArdroneSession(send_control_limits=False), Drone()
    session.start(0.0)
    sent(session)
    events = session.feed(drone.demo(), 0.05)            # demo mode already on
    assert at(session) == [cycle(1, REF_LAND)]
    assert states(events) == [(S.WAKING, S.STREAMING)]


def test_altitude_max_is_the_last_setting_in_millimetres() -> None:
    session = ArdroneSession(TiltParams(), altitude_max_m=2.5)
    assert session.settings == [*SETTINGS, ("control:altitude_max", "2500")]


def test_a_lost_config_is_sent_again_and_an_ack_that_clears_without_demo_configures_again(
        ) -> None:
    session, drone = ArdroneSession(send_control_limits=False), Drone()
    session.start(0.0)
    sent(session)
    session.feed(drone.packet(BOOT), 0.0)
    assert at(session) == [b'AT*CONFIG=1,"general:navdata_demo","TRUE"\r']
    session.handle_timer(STARTUP_RESEND_S)
    assert at(session) == [b'AT*CONFIG=2,"general:navdata_demo","TRUE"\r']
    session.feed(drone.packet(BOOT | ACK), 0.25)
    assert at(session) == [b"AT*CTRL=3,5,0\r"]
    session.handle_timer(0.25 + STARTUP_RESEND_S)       # the bit still up: CTRL again
    assert at(session) == [b"AT*CTRL=4,5,0\r"]
    session.feed(drone.packet(BOOT), 0.5)                # cleared, but still bootstrap
    events = session.handle_timer(0.45 + STARTUP_RESEND_S)
    assert at(session) == [b'AT*CONFIG=5,"general:navdata_demo","TRUE"\r']
    assert states(events) == [(S.ACKNOWLEDGING, S.CONFIGURING)]


# -- an unacknowledged setting ----------------------------------------------------------------
def _at_limits() -> tuple[ArdroneSession, Drone]:
    session, drone = ArdroneSession(), Drone()
    session.start(0.0)
    assert sent(session) == [(Port.NAVDATA, WAKEUP)]
    session.feed(drone.demo(), 0.0)        # demo mode on: straight to the settings
    assert at(session) == [setting(1, *SETTINGS[0])]
    return session, drone


def test_an_unacknowledged_setting_fails_naming_it_after_config_tries_sends() -> None:
    session, drone = _at_limits()
    run = drive(session, 5.0, navdata=lambda t: drone.demo(), t_navdata_s=0.0)
    sends = [(t, d) for t, _, d in run.datagrams]
    assert len(sends) == CONFIG_TRIES - 1                   # the first went out above
    assert all(b'"custom:session_id","c6f52afb"' in d for _, d in sends)
    assert [t for t, _ in sends] == pytest.approx(
        [k * STARTUP_RESEND_S for k in range(1, CONFIG_TRIES)])
    assert session.state is S.FAILED and session.next_deadline_s() == math.inf
    error = session.error
    assert isinstance(error, SettingNotAcknowledged) and isinstance(error, LinkError)
    assert error.origin is Origin.REMOTE and error.key == "custom:session_id"
    assert error.tries == CONFIG_TRIES
    assert "did not acknowledge the setting custom:session_id = 'c6f52afb'" in str(error)
    assert "after 5 tries (1.0 s)" in str(error)
    assert session.stats.config_sent == CONFIG_TRIES


def test_the_failure_is_one_event_at_the_deadline_and_the_session_then_refuses_input() -> None:
    session, drone = _at_limits()
    for k in range(1, CONFIG_TRIES):
        session.feed(drone.demo(), k * STARTUP_RESEND_S - 0.01)   # the drone is there
        session.handle_timer(k * STARTUP_RESEND_S)
        assert at(session) == [setting(1 + 2 * k, *SETTINGS[0])]   # resent, new seq
        assert session.state is S.LIMITS
    session.feed(drone.demo(), CONFIG_TRIES * STARTUP_RESEND_S - 0.01)
    events = session.handle_timer(CONFIG_TRIES * STARTUP_RESEND_S)
    assert [type(e) for e in events] == [StateChanged, SessionFailed]
    assert events[1] == SessionFailed(CONFIG_TRIES * STARTUP_RESEND_S, session.error)
    assert states(events) == [(S.LIMITS, S.FAILED)]
    with pytest.raises(SessionUsageError, match="after the session failed") as misuse:
        session.feed(drone.demo(ACK), 1.1)
    assert misuse.value.origin is Origin.LOCAL
    with pytest.raises(SessionUsageError):
        session.request(LinkCommand(LinkAction.TAKEOFF), 1.1)
    assert session.handle_timer(10.0) == [] and sent(session) == []   # nothing more, ever


def test_an_acknowledgement_that_never_clears_fails_too() -> None:
    session, drone = _at_limits()
    session.feed(drone.demo(ACK), 0.05)
    assert at(session) == [b"AT*CTRL=3,5,0\r"]
    run = drive(session, 5.0, navdata=lambda t: drone.demo(ACK), t_navdata_s=0.1)
    assert [d for _, _, d in run.datagrams] == [f"AT*CTRL={n},5,0\r".encode() for n in range(4, 8)]
    assert session.state is S.FAILED
    assert "did not clear its acknowledgement of the setting custom:session_id" in str(
        session.error)


# -- the navdata watchdog --------------------------------------------------------------------
def test_navdata_timeout_reports_the_drone_lost_and_starts_over_with_seq_1() -> None:
    session, drone, t0 = streaming()
    run = drive(session, t0 + NAVDATA_TIMEOUT_S)
    cycles = [t for t, port, _ in run.datagrams if port is Port.AT]
    assert len(cycles) == round(NAVDATA_TIMEOUT_S / PERIOD_S) - 1   # until the timeout
    t_lost, port, data = run.datagrams[-1]
    assert (port, data) == (Port.NAVDATA, WAKEUP)
    assert t_lost == pytest.approx(t0 + NAVDATA_TIMEOUT_S)
    assert run.events == [(t_lost, StatusChanged(t_lost)),
                          (t_lost, StateChanged(S.STREAMING, S.WAKING, t_lost))]
    assert session.stats.timeouts == 1
    run = drive(session, t_lost + 0.5)
    assert {p for _, p, _ in run.datagrams} == {Port.NAVDATA}         # no steering blind
    drone.seq = 0                                                     # a rebooted drone
    session.feed(drone.packet(BOOT), t_lost + 0.6)
    assert at(session) == [b'AT*CONFIG=1,"general:navdata_demo","TRUE"\r']


def test_no_navdata_for_2_s_warns_once_naming_host_and_port() -> None:
    session = ArdroneSession("192.168.1.1", navdata_port=15554)
    session.start(0.0)
    sent(session)
    run = drive(session, 10.0)
    assert len(run.datagrams) == round(10.0 / WAKEUP_RESEND_S)     # it kept asking
    message = "no navdata from 192.168.1.1:15554 — is the drone's Wi-Fi joined?"
    assert run.of(NoNavdata) == [NoNavdata(pytest.approx(2.0), message)]


def test_the_warning_counts_from_the_last_packet_and_comes_again_after_navdata() -> None:
    session, drone = ArdroneSession(send_control_limits=False, no_navdata_warn_s=1.0), Drone()
    session.start(0.0)
    sent(session)
    assert drive(session, 0.9).events == []
    session.feed(drone.demo(), 0.9)                                   # just in time
    run = drive(session, 5.0)
    assert [e.t_s for e in run.of(NoNavdata)] == [pytest.approx(1.9)]


# -- the command cycle ------------------------------------------------------------------------
@pytest.mark.parametrize("rate_hz", [30.0, 50.0, 12.5])
def test_exactly_n_cycles_over_t_seconds(rate_hz: float) -> None:
    session, drone, t0 = streaming(command_rate_hz=rate_hz)
    session.request(LinkCommand(LinkAction.TAKEOFF), t0)   # take off: at once, the period anew
    assert at(session) == [cycle(5, REF_TAKEOFF)]
    duration_s = 4.0
    run = drive(session, t0 + duration_s + 1e-9, navdata=lambda t: drone.demo(),
                t_navdata_s=t0 + 0.03)
    assert run.events and all(isinstance(e, StatusChanged) for e in run.of(object))
    times = [t for t, _, data in run.datagrams if data.startswith(b"AT*REF")]
    assert len(times) == round(duration_s * rate_hz)
    assert np.diff([t0, *times]) == pytest.approx(1.0 / rate_hz, abs=1e-9)
    assert session.stats.cycles == 2 + len(times)
    seqs = [int(data.split(b"=")[1].split(b",")[0]) for _, _, data in run.datagrams]
    assert seqs == list(range(7, 7 + 2 * len(times), 2))   # one sequence, no gap


def test_a_late_timer_skips_ahead_without_a_burst() -> None:
    session, _drone, t0 = streaming()
    session.handle_timer(t0 + 1.3 * PERIOD_S)              # a little late: the grid holds
    assert at(session) == [cycle(5, REF_LAND)]
    assert session.next_deadline_s() == pytest.approx(t0 + 2 * PERIOD_S)
    session.handle_timer(t0 + 4.5 * PERIOD_S)              # very late: one cycle, not three
    assert at(session) == [cycle(7, REF_LAND)]
    assert session.next_deadline_s() == pytest.approx(t0 + 5.5 * PERIOD_S)


def test_cycle_due_says_when_the_timer_would_send_a_cycle() -> None:
    """What a caller that computes each cycle's command at its instant asks first: True
    exactly when handle_timer sends a scheduled REF/PCMD (not before STREAMING, not before the
    cycle's time, not when the navdata timeout comes first)."""
    fresh = ArdroneSession()
    assert not fresh.cycle_due(1.0)
    fresh.start(0.0)
    assert not fresh.cycle_due(1.0)                         # WAKING
    session, _drone, t0 = streaming()
    assert not session.cycle_due(t0 + 0.5 * PERIOD_S)
    due = session.next_deadline_s()
    assert session.cycle_due(due) and session.cycle_due(due - 1e-7)   # an ulp-early timer
    before = session.stats.cycles
    session.handle_timer(due)
    assert session.stats.cycles == before + 1 and not session.cycle_due(due)
    lost = t0 + NAVDATA_TIMEOUT_S                            # silent since t0: lost
    assert not session.cycle_due(lost)
    session.handle_timer(lost)
    assert session.state is S.WAKING and not session.cycle_due(lost + PERIOD_S)


def test_an_emergency_mid_cycle_goes_out_at_once_and_restarts_the_period() -> None:
    session, drone, t0 = streaming()
    t_cmd = t0 + 0.4 * PERIOD_S
    events = session.request(LinkCommand(LinkAction.EMERGENCY), t_cmd)
    assert events == [] and at(session) == [cycle(5, REF_EMERGENCY)]
    assert session.next_deadline_s() == pytest.approx(t_cmd + PERIOD_S)
    session.request(LinkCommand(LinkAction.EMERGENCY), t_cmd + 0.01)   # the same level
    assert sent(session) == []
    session.handle_timer(t_cmd + PERIOD_S)
    assert at(session) == [cycle(7, REF_EMERGENCY)]        # held until navdata shows it
    events = session.feed(drone.packet(DEMO | EMERGENCY, demo(ControlState.DEFAULT)),
                          t_cmd + 1.5 * PERIOD_S)
    assert events[-1].mode is DroneMode.EMERGENCY
    session.handle_timer(t_cmd + 2 * PERIOD_S)
    assert at(session) == [cycle(9, REF_LAND)]             # toggling again would clear it


def test_a_new_velocity_waits_for_the_cycle_and_before_streaming_only_the_newest_is_kept(
        ) -> None:
    session, drone, t0 = streaming()
    session.feed(drone.demo(ctrl=ControlState.HOVERING), t0)   # in the air
    session.request(LinkCommand(LinkAction.HOVER), t0 + 0.001)
    assert at(session) == [cycle(5, REF_TAKEOFF)]
    fly = LinkCommand(LinkAction.FLY, VelocityCommand((0.4, 0.0, 0.0), 0.0), (0.0, 0.0, 0.0))
    assert session.request(fly, t0 + 0.01) == [] and sent(session) == []  # same level: wait
    session.handle_timer(t0 + 0.001 + PERIOD_S)
    (data,) = at(session)
    assert data.startswith(f"AT*REF=7,{REF_TAKEOFF}\rAT*PCMD=8,1,".encode())

    waking = ArdroneSession(send_control_limits=False)
    waking.start(0.0)
    sent(waking)
    waking.request(LinkCommand(LinkAction.TAKEOFF), 0.01)
    waking.request(LinkCommand(LinkAction.LAND), 0.02)
    assert sent(waking) == []                               # nothing before navdata
    waking.feed(Drone().demo(), 0.03)
    assert at(waking) == [cycle(1, REF_LAND)]               # the newest one


# -- the REF fly bit: only a TAKEOFF takes a landed drone off (issue 16, finding 1) ---------------
FLY = LinkCommand(LinkAction.FLY, VelocityCommand((0.4, 0.0, 0.0), 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("command", [LinkCommand(LinkAction.HOVER), FLY], ids=["hover", "fly"])
def test_a_velocity_command_never_takes_a_landed_drone_off(command: LinkCommand) -> None:
    """A drone that reports landed mid-flight (a reset, its own landing) gets FLY and HOVER
    without the fly bit; TAKEOFF still sets it."""
    session, drone, t0 = streaming()
    session.feed(drone.demo(ctrl=ControlState.HOVERING), t0)
    session.request(command, t0)
    assert f"AT*REF=5,{REF_TAKEOFF}".encode() in at(session)[0]          # in the air: flies
    session.feed(drone.demo(ctrl=ControlState.LANDED), t0 + 0.05)         # reset: landed
    session.request(command, t0 + 0.05)
    assert at(session)[0].startswith(f"AT*REF=7,{REF_LAND}\r".encode())
    session.handle_timer(t0 + 0.05 + PERIOD_S)
    assert at(session)[0].startswith(f"AT*REF=9,{REF_LAND}\r".encode())
    session.request(LinkCommand(LinkAction.TAKEOFF), t0 + 0.1)
    assert at(session) == [cycle(11, REF_TAKEOFF)]


def test_stale_navdata_sends_no_ref_so_a_fresh_drone_on_a_dead_ones_address_stays_down(
        ) -> None:
    """The drone stops answering mid-flight; before the navdata timeout its address may
    already be a fresh drone's. Past FLY_NAVDATA_MAX_AGE_S the cycle carries PCMD only: no fly
    bit (a take-off for a landed drone), and no REF without it (a landing for a flying one)."""
    session, drone, t0 = streaming()
    session.feed(drone.demo(ctrl=ControlState.FLYING), t0)
    session.request(FLY, t0)
    assert f"AT*REF=5,{REF_TAKEOFF}".encode() in at(session)[0]
    t = t0 + FLY_NAVDATA_MAX_AGE_S + 0.01                                 # silent since t0
    session.handle_timer(t)
    (data,) = at(session)
    assert data.startswith(b"AT*PCMD=7,1,") and b"AT*REF" not in data
    session.feed(drone.demo(ctrl=ControlState.FLYING), t + 0.01)          # it answers again
    session.handle_timer(t + 0.01 + PERIOD_S)
    assert f"AT*REF=8,{REF_TAKEOFF}".encode() in at(session)[-1]


def test_the_com_watchdog_is_answered_in_the_same_datagram_as_a_first_cycle() -> None:
    session, drone = ArdroneSession(send_control_limits=False), Drone()
    session.start(0.0)
    sent(session)
    session.feed(drone.demo(int(DroneStateBit.COM_WATCHDOG)), 0.01)
    assert at(session) == [b"AT*COMWDG=1\r" + cycle(2, REF_LAND)]
    assert session.stats.comwdg == 1


# -- navdata as it arrives: real, truncated, garbage ------------------------------------------
def test_the_real_capture_fed_whole_acknowledges_and_answers_the_watchdog() -> None:
    data = FIXTURE.read_bytes()           # state 0x4f8000d0: command ACK and com watchdog set
    session = ArdroneSession()
    session.start(0.0)
    sent(session)
    events = session.feed(data, 0.01)
    assert at(session) == [b"AT*COMWDG=1\rAT*CTRL=2,5,0\r"]
    assert states(events) == [(S.WAKING, S.ACKNOWLEDGING)]
    assert session.stats.received == 1 and session.stats.last_navdata.sequence == 300711


def test_truncated_and_garbage_navdata_only_count_as_malformed() -> None:
    data = FIXTURE.read_bytes()
    rng = np.random.default_rng(14)
    junk = [data[:n] for n in range(len(data))]                       # every truncation
    junk += [data + b"\x00", b"", WAKEUP]
    for _ in range(200):                                              # bit flips
        flipped = bytearray(data)
        flipped[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
        junk.append(bytes(flipped))
    junk += [rng.bytes(int(rng.integers(1, 300))) for _ in range(200)]
    session, _drone, t0 = streaming()
    before = session.next_deadline_s()
    for k, bad in enumerate(junk):
        assert session.feed(bad, t0 + 1e-6 * k) == []
    assert sent(session) == [] and session.state is S.STREAMING
    assert session.stats.malformed == len(junk) and session.stats.received == 3
    assert session.next_deadline_s() == before                         # no sign of life


def test_a_stale_packet_is_dropped_and_a_packet_after_the_watchdog_restarts_the_count() -> None:
    session, drone, t0 = streaming()
    assert session.feed(encode_navdata(NavdataPacket(DEMO, 2, 0, demo())), t0) == []
    assert session.stats.dropped_sequence == 1
    events = session.feed(encode_navdata(NavdataPacket(
        DEMO | int(DroneStateBit.COM_WATCHDOG), 1, 0, demo())), t0 + 0.01)
    assert events and at(session) == [b"AT*COMWDG=5\r"]


def test_usage_errors_are_the_callers() -> None:
    with pytest.raises(ValueError, match="command_rate_hz"):
        ArdroneSession(command_rate_hz=0.0)
    with pytest.raises(ValueError, match="no_navdata_warn_s"):
        ArdroneSession(no_navdata_warn_s=-1.0)
    session = ArdroneSession()
    with pytest.raises(SessionUsageError, match="before start"):
        session.feed(Drone().demo(), 0.0)
    session.start(0.0)
    with pytest.raises(SessionUsageError, match="twice"):
        session.start(0.1)


# -- against the simulated drone ---------------------------------------------------------------
def test_the_session_flies_the_simulated_drone_over_its_real_datagrams() -> None:
    """The simulator's AR.Drone (its own event loop, the codec's navdata on a memory network)
    and the session with a hand-written loop in place of the adapter: the start-up completes,
    the drone takes the limits, and a take-off is flown from the navdata it reports."""
    import asyncio

    from mocapnav.aio.clock import Clock, VirtualTimeLoop
    from mocapnav.aio.net import LOOPBACK, MemoryNetwork
    from mocapnav.codecs.ardrone import AT_PORT, NAVDATA_PORT
    from mocapnav.config import WindParams
    from mocapnav.sim.model.simulator import SimScenario, Simulator
    from mocapnav.sim.peer import SimPeer
    from mocapnav.sim.servers.ardrone import ArdroneEndpoint

    async def scenario() -> tuple[Run, ArdroneEndpoint]:
        net, clock = MemoryNetwork(), Clock()
        sim = Simulator(SimScenario(wind=WindParams(sigma_mps=0.0)), np.random.default_rng(1))
        peer = SimPeer(sim, clock)
        endpoint = ArdroneEndpoint(peer, net)
        tasks = [asyncio.create_task(peer.run()), asyncio.create_task(endpoint.run())]
        at_ch, nav_ch = await net.datagram((LOOPBACK, 0)), await net.datagram((LOOPBACK, 0))
        session, run = ArdroneSession(LOOPBACK), Run()

        async def pump(t_end_s: float) -> None:
            while clock.now_s() < t_end_s - 1e-9:   # the clock's own rounding: done
                for port, data in session.datagrams_to_send():
                    ch, drone_port = (at_ch, AT_PORT) if port is Port.AT else (nav_ch,
                                                                                NAVDATA_PORT)
                    ch.send(data, (LOOPBACK, drone_port))
                    run.datagrams.append((clock.now_s(), port, data))
                wait_s = min(session.next_deadline_s(), t_end_s) - clock.now_s()
                try:
                    data, _ = await asyncio.wait_for(nav_ch.recv(), max(0.0, wait_s))
                    events = session.feed(data, clock.now_s())
                except TimeoutError:
                    events = session.handle_timer(clock.now_s())
                run.events += [(clock.now_s(), e) for e in events]

        run.events += [(0.0, e) for e in session.start(clock.now_s())]
        await pump(2.0)
        assert session.state is S.STREAMING
        run.events += [(clock.now_s(), e) for e in
                       session.request(LinkCommand(LinkAction.TAKEOFF), clock.now_s())]
        await pump(7.0)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        return run, endpoint

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
        run, endpoint = runner.run(scenario())
    assert [e.new for e in run.of(StateChanged)] == [
        S.CONFIGURING, S.ACKNOWLEDGING, *[S.LIMITS, S.LIMITS_ACKNOWLEDGING] * len(SETTINGS),
        S.STREAMING]
    assert endpoint.limits == dict(SETTINGS[3:]) and endpoint.config_ids == tuple(
        v for _, v in SETTINGS[:3])
    assert endpoint.stats.malformed == 0 and endpoint.decoder.dropped_count == 0
    modes = [e.mode for e in run.of(StatusChanged)]
    assert modes[0] is DroneMode.LANDED and DroneMode.TAKING_OFF in modes
    assert modes[-1] in (DroneMode.FLYING, DroneMode.HOVERING)
    assert not run.of(NoNavdata) and not run.of(SessionFailed)
