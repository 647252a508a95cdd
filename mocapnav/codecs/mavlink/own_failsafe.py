"""What the vehicle did on its own while the session flew it: its own failsafe, told apart from
a reboot.

While the session is AIRBORNE (following FLY / HOVER in OFFBOARD or GUIDED) the vehicle may
take over by itself: PX4's commander leaves OFFBOARD on an offboard or position loss (Hold or
AUTO.LAND, commander/failsafe/failsafe.cpp), ArduCopter's failsafes switch to LAND or RTL.
:class:`OwnFailsafe` records that once, as ``what`` ("left OFFBOARD for AUTO.LAND", "landed
itself"), for the flight's exit reason ``vehicle_failsafe``. A vehicle that rebooted (the
telemetry counts it in ``stats.reboots``: its heartbeat back in BOOT, its boot time gone back)
or that is heard again only after more than ``CONNECTED_TIMEOUT_S`` of silence (it may be a
fresh vehicle on the same address) is a reset, not a failsafe: ``what`` stays None and the
flight ends ``vehicle_reset`` as before.
"""

from __future__ import annotations

from mocapnav.codecs.mavlink.session_events import SessionStats
from mocapnav.codecs.mavlink.vehicle_view import CONNECTED_TIMEOUT_S, VehicleView


class OwnFailsafe:
    """Watches the view while the session flies; ``what`` the vehicle did (None: nothing)."""

    def __init__(self, stats: SessionStats) -> None:
        self._stats = stats
        self._reboots = stats.reboots
        self._heartbeat_t_s: float | None = None
        self._after_gap = False       # heard again after a silence: maybe another vehicle
        self.what: str | None = None

    def observe(self, airborne: bool, view: VehicleView) -> None:
        """After an input, before the sequences act on it: ``airborne`` while the session
        follows FLY / HOVER (our own LAND or IDLE has left that state first)."""
        if self._stats.reboots != self._reboots:
            self._reboots = self._stats.reboots
            self.what = None          # it was a reset: whatever it did, it did it rebooting
            return
        t = view.heartbeat_t_s
        if t is not None and t != self._heartbeat_t_s:
            last, self._heartbeat_t_s = self._heartbeat_t_s, t
            if last is not None and t - last > CONNECTED_TIMEOUT_S:
                self._after_gap = True
            elif view.guided():
                self._after_gap = False   # still in OFFBOARD/GUIDED: the same vehicle
        hb = view.heartbeat
        if not airborne or self.what is not None or hb is None or self._after_gap:
            return
        if not view.guided():
            name = "GUIDED" if view.ardupilot() else "OFFBOARD"
            self.what = f"left {name} for {hb.mode_name}"
        elif view.on_ground():
            self.what = "landed itself"
