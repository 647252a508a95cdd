"""What the AR.Drone client session reports, and its errors and counters.

The events :class:`~mocapnav.codecs.ardrone.session.ArdroneSession` returns, the
:class:`Port` a queued datagram is for, the errors (each saying whose fault it is,
:class:`Origin`) and :class:`SessionStats`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from mocapnav.codecs.ardrone.navdata import NavdataPacket
from mocapnav.codecs.ardrone.startup import SessionState
from mocapnav.core.types import DroneMode
from mocapnav.errors import LinkError, MocapnavError

__all__ = ["NoNavdata", "Origin", "Port", "SessionEvent", "SessionFailed", "SessionStats",
           "SessionUsageError", "SettingNotAcknowledged", "StateChanged", "StatusChanged"]


class Port(enum.Enum):
    """The drone's port a datagram goes to."""

    AT = "at"              # 5556: AT commands
    NAVDATA = "navdata"    # 5554: the wake-up (send it from the socket that reads navdata)


class Origin(enum.Enum):
    """Whose fault an error is."""

    LOCAL = "local"        # the caller used the session wrongly
    REMOTE = "remote"      # the drone (or the Wi-Fi on the way) did not do its part


class SettingNotAcknowledged(LinkError):
    """The drone did not acknowledge a setting (or did not clear its acknowledgement) after
    ``tries`` sends: the drone's doing (``origin`` REMOTE)."""

    origin = Origin.REMOTE

    def __init__(self, message: str, key: str, value: str, tries: int) -> None:
        super().__init__(message)
        self.key, self.value, self.tries = key, value, tries


class SessionUsageError(MocapnavError, RuntimeError):
    """The session was called in a way it does not allow (``origin`` LOCAL)."""

    origin = Origin.LOCAL


@dataclass(frozen=True, slots=True)
class StateChanged:
    """The session went from ``old`` to ``new`` at ``t_s``."""

    old: SessionState
    new: SessionState
    t_s: float


@dataclass(frozen=True, slots=True)
class StatusChanged:
    """What navdata says about the drone, at ``t_s``: the vehicle mode, battery, whether it is
    connected (STREAMING), its velocity estimate in the daemon's body frame (FLU, m/s) and when
    that was measured. Reported on every packet while STREAMING and when the drone is lost."""

    t_s: float
    mode: DroneMode = DroneMode.UNKNOWN
    battery_pct: float | None = None
    connected: bool = False
    v_b_mps: tuple[float, float, float] | None = None
    t_v_b_s: float | None = None


@dataclass(frozen=True, slots=True)
class NoNavdata:
    """No navdata for ``no_navdata_warn_s``; ``message`` names the drone's host and port."""

    t_s: float
    message: str


@dataclass(frozen=True, slots=True)
class SessionFailed:
    """The session is FAILED since ``t_s`` because of ``error``."""

    t_s: float
    error: SettingNotAcknowledged


SessionEvent = StateChanged | StatusChanged | NoNavdata | SessionFailed


@dataclass
class SessionStats:
    """``sent``: datagrams queued (AT and wake-ups); ``received``: navdata packets accepted;
    ``malformed``: undecodable navdata; ``dropped_sequence``: navdata not newer than the last;
    ``timeouts``: navdata timeouts (each one a restart of the start-up); ``cycles``: REF + PCMD
    pairs; ``config_sent``: AT*CONFIG of the settings, resends included."""

    sent: int = 0
    received: int = 0
    malformed: int = 0
    at_commands: int = 0
    wakeups: int = 0
    dropped_sequence: int = 0
    timeouts: int = 0
    comwdg: int = 0
    cycles: int = 0
    config_sent: int = 0
    last_navdata: NavdataPacket | None = None
