"""When the flight's control step runs for a link that sends on a cycle of its own.

The AR.Drone link sends REF/PCMD on a fixed 30 Hz cycle (the in-memory simulator link every
30 ms): a command computed for every 120 Hz estimate would be sent one time in four, the rest
computed for nothing, and the one sent would wait 17 ms on average after its frame. So such a
link asks for the command when it sends: :class:`CycleSteps` sets ``DroneLink.on_cycle`` to
the control step (the flight's control hand-off's ``put``: a failure is the control task's),
and while the link says it cycles the estimates step nothing (docs/architecture.md, "When the
supervisor steps"). Before it streams, after it lost the vehicle, and for any link that never
calls the hook (MAVLink) every estimate is stepped as before.
"""

from __future__ import annotations

from collections.abc import Callable

from mocapnav.interfaces import DroneLink


class CycleSteps:
    """The link's hook (:meth:`tick`), whether it now replaces the per-estimate steps
    (:meth:`ticking`), and a step at once for what must not wait a cycle (:meth:`now`)."""

    __slots__ = ("_done", "_step", "hooked", "link")

    def __init__(self, link: DroneLink, step: Callable[[], None], done: Callable[[], bool]
                 ) -> None:
        self.link, self._step, self._done = link, step, done
        self.hooked = False

    def install(self) -> None:
        """The flight starts: the link's hook is :meth:`tick` (a test's stand-in link may
        have none: it never ticks)."""
        self.hooked = hasattr(self.link, "on_cycle")
        if self.hooked:
            self.link.on_cycle = self.tick

    def ticking(self) -> bool:
        """Whether the link now asks for the command at each of its send cycles."""
        return self.hooked and self.link.cycling

    def tick(self) -> None:
        """Right before a cycle reads the mailbox: the control step on the newest estimate at
        this instant, its command the one the cycle carries (none once the flight is done:
        its last command, an emergency stop, stays)."""
        if not self._done():
            self._step()

    def now(self) -> None:
        """A pilot's request or a signal while the link ticks: step at once, so that a change
        of the REF level (land, emergency) goes out with the link's early wake, not a cycle
        later (a link that does not tick steps at the next estimate, as before)."""
        if self.ticking():
            self.tick()

    def close(self) -> None:
        """The flight is over: the link's hook is taken away."""
        if self.hooked:
            self.link.on_cycle = None
            self.hooked = False
