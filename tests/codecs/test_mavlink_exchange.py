"""The COMMAND_LONG / COMMAND_ACK engine alone, without a session or an event loop.

Its frames are decoded by pymavlink (the independent reference); the vehicle's answers are
encoded by the codec's own VehicleEndpoint and decoded by the DatagramParser, as a session
would receive them."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import CompanionEndpoint, MavCmd, MavResult, VehicleEndpoint
from mocapnav.codecs.mavlink.events import CommandAck
from mocapnav.codecs.mavlink.exchange import (
    ACK_RETRIES,
    ACK_TIMEOUT_S,
    IN_PROGRESS_TIMEOUT_S,
    REJECT_RETRIES,
    REJECT_RETRY_S,
    CommandError,
    CommandExchange,
    CommandResult,
    command_result,
)
from mocapnav.codecs.mavlink.session_events import CommandAnswered, Outbox, SessionStats
from mocapnav.codecs.mavlink.wire import DatagramParser
from mocapnav.errors import LinkError

ARM = MavCmd.COMPONENT_ARM_DISARM


class Bench:
    """An exchange, its outbox, and a vehicle that answers when told."""

    def __init__(self) -> None:
        self.out = Outbox(SessionStats())
        self.out.live = True
        mav = CompanionEndpoint(255, 191)
        mav.target_system, mav.target_component = 1, 1
        self.ex = CommandExchange(mav.encode_command_long, self.out, "the bench")
        self.vehicle = VehicleEndpoint(1, 1)
        self.parser = DatagramParser()

    def sent(self) -> list[mavcommon.MAVLink_message]:
        parser = mavcommon.MAVLink(None)
        msgs = []
        for data in self.out.take_frames():
            (msg,) = parser.parse_buffer(data)
            msgs.append(msg)
        return msgs

    def ack(self, command: int, result: MavResult, now_s: float) -> None:
        data = self.vehicle.encode_command_ack(command, result, target_system=255,
                                               target_component=191)
        (msg,), junk = self.parser.feed(data)
        assert isinstance(msg, CommandAck) and not junk
        self.ex.on_ack(msg, now_s)

    def run_until(self, t_end_s: float) -> list:
        """poll at every deadline up to ``t_end_s``; the answers it gave."""
        answers = []
        while (d := self.ex.deadline_s) is not None and d <= t_end_s:
            if (a := self.ex.poll(d)) is not None:
                answers.append(a)
        return answers


def test_an_accepted_command_is_sent_once_and_answered() -> None:
    b = Bench()
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    (msg,) = b.sent()
    assert (msg.get_type(), msg.command, msg.param1, msg.confirmation) == (
        "COMMAND_LONG", int(ARM), 1.0, 0)
    assert b.ex.busy and b.ex.deadline_s == pytest.approx(ACK_TIMEOUT_S)
    b.ack(ARM, MavResult.ACCEPTED, 0.02)
    answer = b.ex.poll(0.02)
    assert answer is not None and answer.accepted and answer.what == "arm"
    assert not b.ex.busy and b.ex.deadline_s is None
    (event,) = b.out.take_events()
    assert isinstance(event, CommandAnswered) and event.result is MavResult.ACCEPTED
    assert b.out.stats.commands == 1 and b.out.stats.resends == 0


def test_silence_is_resent_with_the_confirmation_counter_then_a_typed_timeout() -> None:
    b = Bench()
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    (answer,) = b.run_until(10.0)
    msgs = b.sent()
    assert [m.confirmation for m in msgs] == list(range(ACK_RETRIES + 1))
    assert answer.error is not None and not answer.accepted
    err = answer.error
    assert isinstance(err, CommandError) and isinstance(err, LinkError)
    assert (err.result, err.origin, err.command, err.mav_result) == (
        CommandResult.TIMEOUT, "arm", ARM, None)
    assert str(err) == (f"arm: no COMMAND_ACK for COMPONENT_ARM_DISARM from the bench after "
                        f"{ACK_RETRIES + 1} attempts of {ACK_TIMEOUT_S:g} s")
    assert b.out.stats.resends == ACK_RETRIES and b.out.stats.commands == ACK_RETRIES + 1
    assert not b.ex.busy


def test_the_deadline_is_not_early_and_each_resend_restarts_it() -> None:
    b = Bench()
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    assert b.ex.poll(ACK_TIMEOUT_S - 0.01) is None and b.sent()    # the first send only
    assert b.ex.poll(ACK_TIMEOUT_S) is None
    (resend,) = b.sent()
    assert resend.confirmation == 1
    assert b.ex.deadline_s == pytest.approx(2 * ACK_TIMEOUT_S)


@pytest.mark.parametrize(("mav_result", "typed"), [
    (MavResult.FAILED, CommandResult.FAILED),
    (MavResult.DENIED, CommandResult.COMMAND_DENIED),
    (MavResult.UNSUPPORTED, CommandResult.UNSUPPORTED),
    (MavResult.CANCELLED, CommandResult.CANCELLED),
])
def test_a_refusal_is_typed(mav_result: MavResult, typed: CommandResult) -> None:
    b = Bench()
    b.ex.send(MavCmd.NAV_LAND, (0.0,), "land", 0.0)
    b.ack(MavCmd.NAV_LAND, mav_result, 0.1)
    answer = b.ex.poll(0.1)
    assert answer is not None and answer.error is not None
    err = answer.error
    assert (err.result, err.origin, err.command, err.mav_result) == (
        typed, "land", MavCmd.NAV_LAND, mav_result)
    assert str(err) == (f"land: the vehicle refused NAV_LAND with {mav_result.name} "
                        f"(MAV_RESULT {int(mav_result)})")
    assert b.out.take_events() == []          # a refusal is the caller's to report


def test_an_unknown_result_code_is_typed_unknown() -> None:
    assert command_result(MavResult.UNKNOWN) is CommandResult.UNKNOWN
    assert command_result(MavResult.ACCEPTED) is CommandResult.SUCCESS


def test_an_ack_for_another_command_is_ignored_and_counted() -> None:
    b = Bench()
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    b.ack(MavCmd.NAV_TAKEOFF, MavResult.ACCEPTED, 0.1)
    assert b.ex.poll(0.1) is None and b.ex.busy
    assert b.out.stats.late_acks == 1
    b.ack(ARM, MavResult.ACCEPTED, 0.2)
    answer = b.ex.poll(0.2)
    assert answer is not None and answer.accepted


def test_an_ack_after_the_timeout_is_late() -> None:
    b = Bench()
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    (answer,) = b.run_until(10.0)
    assert answer.error is not None and answer.error.result is CommandResult.TIMEOUT
    b.ack(ARM, MavResult.ACCEPTED, 10.0)
    assert b.ex.poll(10.0) is None and b.out.stats.late_acks == 1


def test_an_ack_to_a_resend_still_counts() -> None:
    """The vehicle may answer the first copy after the resend left: still the same command."""
    b = Bench()
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    assert b.ex.poll(ACK_TIMEOUT_S) is None                    # resent
    b.ack(ARM, MavResult.ACCEPTED, ACK_TIMEOUT_S + 0.1)
    answer = b.ex.poll(ACK_TIMEOUT_S + 0.1)
    assert answer is not None and answer.accepted and b.out.stats.late_acks == 0


def test_a_second_ack_after_the_answer_is_late() -> None:
    b = Bench()
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    b.ack(ARM, MavResult.ACCEPTED, 0.1)
    b.ack(ARM, MavResult.DENIED, 0.1)          # before poll: the first answer stands
    answer = b.ex.poll(0.1)
    assert answer is not None and answer.accepted and b.out.stats.late_acks == 1


def test_in_progress_extends_the_wait_without_a_resend() -> None:
    b = Bench()
    b.ex.send(MavCmd.NAV_TAKEOFF, (0.0,), "take off", 0.0)
    b.sent()
    b.ack(MavCmd.NAV_TAKEOFF, MavResult.IN_PROGRESS, 0.2)
    assert b.ex.deadline_s == pytest.approx(0.2 + IN_PROGRESS_TIMEOUT_S)
    assert b.ex.poll(1.0) is None and b.sent() == []
    b.ack(MavCmd.NAV_TAKEOFF, MavResult.ACCEPTED, 3.0)
    answer = b.ex.poll(3.0)
    assert answer is not None and answer.accepted


def test_temporary_rejections_are_asked_again_then_the_refusal_is_busy() -> None:
    b = Bench()
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    t = 0.0
    for i in range(REJECT_RETRIES):
        t += 0.1
        b.ack(ARM, MavResult.TEMPORARILY_REJECTED, t)
        assert b.ex.poll(t) is None
        assert b.ex.deadline_s == pytest.approx(t + REJECT_RETRY_S)
        t += REJECT_RETRY_S
        assert b.ex.poll(t) is None                 # asked again, as a new request
    msgs = b.sent()
    assert len(msgs) == REJECT_RETRIES + 1 and all(m.confirmation == 0 for m in msgs)
    events = b.out.take_events()
    assert [e.result for e in events] == [MavResult.TEMPORARILY_REJECTED] * REJECT_RETRIES
    b.ack(ARM, MavResult.TEMPORARILY_REJECTED, t + 0.1)
    answer = b.ex.poll(t + 0.1)
    assert answer is not None and answer.error is not None
    assert answer.error.result is CommandResult.BUSY
    assert b.out.stats.rejections == REJECT_RETRIES


def test_cancel_forgets_the_command_and_its_answer_is_late() -> None:
    b = Bench()
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    b.ex.cancel()
    assert not b.ex.busy and b.ex.deadline_s is None and b.ex.poll(5.0) is None
    b.ack(ARM, MavResult.ACCEPTED, 0.1)
    assert b.out.stats.late_acks == 1


def test_a_posted_command_is_sent_once_and_waits_for_nothing() -> None:
    b = Bench()
    b.ex.post(MavCmd.REQUEST_MESSAGE, (49.0,))
    (msg,) = b.sent()
    assert (msg.command, msg.param1) == (int(MavCmd.REQUEST_MESSAGE), 49.0)
    assert not b.ex.busy and b.out.stats.commands == 1


def test_nothing_is_queued_while_the_outbox_is_not_live() -> None:
    b = Bench()
    b.out.live = False
    b.ex.send(ARM, (1.0, 0.0), "arm", 0.0)
    assert b.out.take_frames() == [] and b.out.stats.sent == 0 and b.out.stats.commands == 1
