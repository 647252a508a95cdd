"""The COMMAND_LONG / COMMAND_ACK engine: one command at a time, resent until it is answered.

MAVLink's command protocol (mavlink.io, "Command Protocol"): a COMMAND_LONG is resent with
``confirmation`` counting up until a COMMAND_ACK for the same command arrives; IN_PROGRESS
extends the wait for the final answer; TEMPORARILY_REJECTED may succeed when asked again
later. The engine is sans-I/O: :meth:`CommandExchange.send` queues the frame in the
:class:`~mocapnav.codecs.mavlink.session_events.Outbox`, :meth:`CommandExchange.on_ack` takes
the vehicle's answers, and :meth:`CommandExchange.poll` (at or after ``deadline_s``, or after an
answer) resends or returns the final :class:`Answer`. A refusal or silence is typed, as MAVSDK
types an action's failure (``ActionError(result, origin)``): :class:`CommandError` carries a
:class:`CommandResult` and the ``origin`` (what the command was for).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass

from mocapnav.codecs.mavlink.constants import MavCmd, MavResult
from mocapnav.codecs.mavlink.deadlines import reached
from mocapnav.codecs.mavlink.events import CommandAck
from mocapnav.codecs.mavlink.session_events import CommandAnswered, Outbox
from mocapnav.errors import LinkError

ACK_TIMEOUT_S = 0.5
"""PX4 and ArduPilot answer a COMMAND_LONG within milliseconds; MAVSDK waits 0.5 s too."""

ACK_RETRIES = 3
"""Resends of an unanswered command (with confirmation + 1): UDP may lose a datagram."""

IN_PROGRESS_TIMEOUT_S = 5.0
"""After an IN_PROGRESS ack, how long the final ack may take."""

REJECT_RETRY_S = 0.5
"""A TEMPORARILY_REJECTED command is asked again after this (e.g. no position estimate yet)."""

REJECT_RETRIES = 4
"""... this many times, then the refusal stands."""

EncodeCommand = Callable[[int, tuple[float, ...], int], bytes]
"""``(command id, params, confirmation) -> frame``: the companion's COMMAND_LONG encoder."""


class CommandResult(enum.Enum):
    """How a command ended, in the words of MAVSDK's ``ActionResult.Result``."""

    SUCCESS = "success"
    BUSY = "busy"                        # TEMPORARILY_REJECTED, still after every retry
    COMMAND_DENIED = "command_denied"    # DENIED
    UNSUPPORTED = "unsupported"          # UNSUPPORTED, or only as COMMAND_INT
    FAILED = "failed"                    # FAILED
    CANCELLED = "cancelled"              # CANCELLED
    TIMEOUT = "timeout"                  # no COMMAND_ACK after every resend
    UNKNOWN = "unknown"                  # a MAV_RESULT code this codec does not know


_RESULT_OF = {
    MavResult.ACCEPTED: CommandResult.SUCCESS,
    MavResult.TEMPORARILY_REJECTED: CommandResult.BUSY,
    MavResult.DENIED: CommandResult.COMMAND_DENIED,
    MavResult.UNSUPPORTED: CommandResult.UNSUPPORTED,
    MavResult.COMMAND_INT_ONLY: CommandResult.UNSUPPORTED,
    MavResult.COMMAND_LONG_ONLY: CommandResult.UNSUPPORTED,
    MavResult.FAILED: CommandResult.FAILED,
    MavResult.CANCELLED: CommandResult.CANCELLED,
}


def command_result(result: MavResult) -> CommandResult:
    """The typed result of a final COMMAND_ACK."""
    return _RESULT_OF.get(result, CommandResult.UNKNOWN)


class CommandError(LinkError):
    """A command the vehicle refused (``mav_result`` its answer) or never answered
    (``result`` TIMEOUT, ``mav_result`` None); ``origin`` says what it was for."""

    def __init__(self, message: str, *, command: MavCmd, result: CommandResult, origin: str,
                 mav_result: MavResult | None = None) -> None:
        super().__init__(message)
        self.command = command
        self.result = result
        self.origin = origin
        self.mav_result = mav_result


@dataclass(frozen=True, slots=True)
class Answer:
    """The end of one exchange: accepted (``error`` None) or a :class:`CommandError`."""

    command: MavCmd
    what: str
    error: CommandError | None = None

    @property
    def accepted(self) -> bool:
        return self.error is None


@dataclass(slots=True)
class _Pending:
    command: MavCmd
    params: tuple[float, ...]
    what: str
    deadline_s: float = 0.0
    awaiting_ack: bool = True     # False: waiting REJECT_RETRY_S to ask again
    ack: CommandAck | None = None  # the final answer, acted on by poll
    attempts: int = 0
    rejections: int = 0
    confirmation: int = 0


class CommandExchange:
    """At most one COMMAND_LONG in flight until its COMMAND_ACK; ``peer`` names the vehicle in
    error messages. Counts ``commands``, ``resends``, ``rejections`` and ``late_acks`` into
    the outbox's stats."""

    def __init__(self, encode: EncodeCommand, outbox: Outbox, peer: str) -> None:
        self._encode = encode
        self._out = outbox
        self._stats = outbox.stats
        self.peer = peer
        self._pending: _Pending | None = None

    @property
    def busy(self) -> bool:
        """True while a command waits for its answer (or to be asked again)."""
        return self._pending is not None

    @property
    def deadline_s(self) -> float | None:
        """When :meth:`poll` resends or gives up (None: nothing in flight)."""
        return self._pending.deadline_s if self._pending is not None else None

    def send(self, command: MavCmd, params: tuple[float, ...], what: str, now_s: float) -> None:
        """Start an exchange (replacing any in flight: its answer will be a late ack)."""
        self._pending = _Pending(command, params, what)
        self._transmit(self._pending, now_s)

    def post(self, command: MavCmd, params: tuple[float, ...]) -> None:
        """A COMMAND_LONG whose answer nobody waits for (its ack counts as late)."""
        self._out.queue(self._encode(int(command), params, 0))
        self._stats.commands += 1

    def cancel(self) -> None:
        """Forget the command in flight (its answer, if any, will be a late ack)."""
        self._pending = None

    def on_ack(self, ack: CommandAck, now_s: float) -> None:
        """A COMMAND_ACK from the vehicle: kept for :meth:`poll` if it answers the command in
        flight; IN_PROGRESS only extends the wait; anything else is a late ack."""
        p = self._pending
        if p is None or p.command != ack.command or not p.awaiting_ack or p.ack is not None:
            self._stats.late_acks += 1
        elif ack.result is MavResult.IN_PROGRESS:
            p.deadline_s = now_s + IN_PROGRESS_TIMEOUT_S
        else:
            p.ack = ack   # acted on once the whole datagram is read

    def poll(self, now_s: float) -> Answer | None:
        """Act on the kept answer or a reached deadline: the final :class:`Answer`, or None
        while the command is still in flight (resent, or waiting to be asked again)."""
        p = self._pending
        if p is None:
            return None
        ack, p.ack = p.ack, None
        if ack is not None:
            if ack.result is MavResult.ACCEPTED:
                self._out.report(CommandAnswered(now_s, p.command, p.what, ack.result))
                self._pending = None
                return Answer(p.command, p.what)
            if ack.result is MavResult.TEMPORARILY_REJECTED and p.rejections < REJECT_RETRIES:
                p.rejections += 1
                self._stats.rejections += 1
                self._out.report(CommandAnswered(now_s, p.command, p.what, ack.result))
                p.awaiting_ack = False
                p.deadline_s = now_s + REJECT_RETRY_S
                return None
            self._pending = None
            return Answer(p.command, p.what, CommandError(
                f"{p.what}: the vehicle refused {p.command.name} with {ack.result.name} "
                f"(MAV_RESULT {ack.result_code})", command=p.command,
                result=command_result(ack.result), origin=p.what, mav_result=ack.result))
        if not reached(now_s, p.deadline_s):
            return None
        if p.awaiting_ack:
            p.attempts += 1
            if p.attempts > ACK_RETRIES:
                self._pending = None
                return Answer(p.command, p.what, CommandError(
                    f"{p.what}: no COMMAND_ACK for {p.command.name} from {self.peer} after "
                    f"{p.attempts} attempts of {ACK_TIMEOUT_S:g} s", command=p.command,
                    result=CommandResult.TIMEOUT, origin=p.what))
            p.confirmation = min(255, p.confirmation + 1)
            self._stats.resends += 1
        else:
            p.confirmation = 0   # asking again after a rejection is a new request
        self._transmit(p, now_s)
        return None

    def _transmit(self, p: _Pending, now_s: float) -> None:
        p.awaiting_ack = True
        p.deadline_s = now_s + ACK_TIMEOUT_S
        self._stats.commands += 1
        self._out.queue(self._encode(int(p.command), p.params, p.confirmation))
