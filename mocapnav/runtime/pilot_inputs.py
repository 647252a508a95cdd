"""The pilot's inputs into the supervisor: each device (joystick, keyboard) publishes its
changes into one mailbox (requests are edges, counted by ``request_seq``); the device of the
latest request flies, a device that is lost leaves the drone hovering while the pilot flies
it, and requests a device sent that never arrived are a warning."""

from __future__ import annotations

from collections.abc import Callable

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.core.events import Event, EventKind
from mocapnav.core.supervisor import Supervisor
from mocapnav.operator.input import OperatorInput


class PilotInputs:
    """:attr:`inputs` is the devices' mailbox; :meth:`run` (the flight's ``operator`` task)
    hands each input to ``supervisor`` at ``clock``'s time, then ``on_request()`` after any
    request (the link's cycle steps at once); :attr:`device` is the device of the pilot's
    latest input (None: none yet)."""

    def __init__(self, supervisor: Supervisor, clock: Clock,
                 on_request: Callable[[], None]) -> None:
        self.supervisor, self.clock, self.on_request = supervisor, clock, on_request
        self.inputs: Mailbox[OperatorInput] = Mailbox("operator")
        self.device: str | None = None

    async def run(self) -> None:
        """The pilot's inputs into the supervisor, until cancelled."""
        seen = 0
        seqs: dict[str, int] = {}
        sup = self.supervisor
        while True:
            await self.inputs.wait_newer(seen)
            seen = self.inputs.version
            inp = self.inputs.value
            assert inp is not None
            now = self.clock.now_s()
            missed = inp.request_seq - seqs.get(inp.device, 0) - len(inp.requests)
            seqs[inp.device] = inp.request_seq
            if missed > 0:
                sup.events.append(Event(now, EventKind.WARNING,
                                        f"{missed} request(s) from {inp.device} missed"))
            if not inp.connected:
                sup.events.append(Event(now, EventKind.WARNING, f"{inp.device} lost"))
                if inp.device == self.device or self.device is None:
                    sup.operator_connected = False
                continue
            if inp.requests or self.device is None:
                self.device = inp.device
            if inp.device == self.device:
                sup.operator_connected = True
                sup.manual_twist_b = inp.twist_b
            for request in inp.requests:
                sup.operator(now, request)
            if inp.requests:
                self.on_request()
