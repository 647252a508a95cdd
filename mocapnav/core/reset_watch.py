"""A vehicle reset during the take-off phase: no second take-off without a new preflight.

The take-off command is a level the link repeats (the AR.Drone's REF "fly" bit): a vehicle
that reboots while it climbs (its motors stop, a fresh firmware answers on the same address,
landed) would be taken off again by the next repetition, in the take-off phase but with no
preflight of the fresh vehicle. Once the take-off command has gone out, a vehicle that reports
landed after it had reported anything in the air, or after the link reported it disconnected
(a reboot is silent, even when shorter than the link-loss timeout; a take-off that never
started cannot be told from one whose vehicle rebooted), has been reset, unless the link
reported its take-off failed meanwhile (a MAVLink link reports TAKING_OFF through its whole
take-off sequence, and a refused arm ends it landed: that is ``takeoff_failed``, by the
take-off timeout as before): the flight ends,
reason ``vehicle_reset``, and the command becomes a landing, never a take-off. Mid-mission
resets are the supervisor's own check (:func:`mocapnav.core.supervisor.vehicle_own_end`).
"""

from __future__ import annotations

from mocapnav.core.types import DroneMode


class TakeoffResetWatch:
    """Fed each control step of the take-off phase (:meth:`problem`); ``link_gap`` is set
    while the link reports the vehicle disconnected in it."""

    __slots__ = ("failed", "lifted", "link_gap")

    def __init__(self) -> None:
        self.lifted = False     # the vehicle reported itself in the air since the take-off
        self.link_gap = False   # the link reported the vehicle disconnected since the take-off
        self.failed = False     # the link reported an error (its take-off failed) since then

    def problem(self, mode: DroneMode) -> str | None:
        """What is wrong with ``mode`` during the take-off (None: nothing)."""
        if mode.airborne:
            self.lifted = True
            return None
        if (mode is not DroneMode.LANDED or not (self.lifted or self.link_gap)
                or self.failed):
            return None
        why = "after it had lifted off" if self.lifted else "after its link was silent"
        return (f"the vehicle reports landed during the take-off {why} (a reset, a fresh boot "
                f"or its own landing): the flight ends, no new take-off without a preflight")
