"""What every pilot input device is to the flight (:class:`InputDevice`) and what it
publishes (:class:`OperatorInput`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from mocapnav.aio.mailbox import Mailbox
from mocapnav.core.pilot import OperatorRequest
from mocapnav.core.types import ZERO_COMMAND, VelocityCommand


@dataclass(frozen=True, slots=True)
class OperatorInput:
    """One change of a pilot input device, as put into its ``Mailbox[OperatorInput]``.

    ``requests``: the requests made by this change only (edge-triggered; empty when only the
    velocity or the connection changed). ``twist_b``: the manual velocity the device commands
    now (body frame x forward, y left, z up, yaw rate + CCW); zero when disconnected.
    ``device``: the device path or "keyboard"; ``connected``: False once, when the device is
    lost (its reader then ends). ``t_s``: the daemon's clock at publication.
    ``request_seq``: requests published so far by this reader, these included; the mailbox
    keeps only the newest value, so a consumer that does not wait on every version can tell
    from a jump that it missed an edge.
    """

    requests: tuple[OperatorRequest, ...]
    twist_b: VelocityCommand
    device: str
    connected: bool
    t_s: float
    request_seq: int = 0


def disconnected(device: str, t_s: float, request_seq: int = 0) -> OperatorInput:
    """The last value a reader publishes: no requests, zero velocity, ``connected=False``."""
    return OperatorInput((), ZERO_COMMAND, device, False, t_s, request_seq)


class InputDevice(Protocol):
    """A pilot's input device (the joystick and keyboard readers) as the flight uses it: the
    flight asks these, never which class a device is."""

    @property
    def takes_off_on_request(self) -> bool:
        """True: with this device attached the flight waits on the ground for the pilot's
        take-off request (a joystick's combo); False: the mission takes off by itself."""
        ...

    def dashboard_keys(self) -> tuple[str, ...]:
        """Lines the dashboard shows to explain the device's controls (empty: none)."""
        ...

    async def run(self, out: Mailbox[OperatorInput]) -> None:
        """Publish the device's inputs into ``out`` until it is lost or cancelled."""
        ...
