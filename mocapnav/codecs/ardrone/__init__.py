"""Parrot AR.Drone 2.0 codec: AT commands (to the drone) and navdata (from the drone).

Sans-I/O: commands in -> bytes out, bytes in -> frozen events out. The caller owns the UDP
sockets (AT commands to drone port 5556, navdata from drone port 5554) and the clock. Both
directions are here, so the simulator can play the drone with the same code the link uses.

AT commands are ASCII, ``AT*NAME=<seq>[,arg...]`` each ended by CR (0x0D). Floats travel as
their float32 bit pattern read as a little-endian int32, printed signed. Navdata is
little-endian: a 16-byte header, then options ``uint16 tag, uint16 size`` (size counts the
4-byte option header), last a checksum option. Values stay in the drone's own body frame
(front-right-down signs); only units are converted to SI here.

Every failure on any input, local misuse or remote garbage, raises :class:`ArdroneError`.

The package: :mod:`.common` (ports, limits, the error, argument checks),
:mod:`.at_encoder` (:class:`AtEncoder`, :func:`pack_datagrams`), :mod:`.at_decoder` (the
:class:`AtCommand` events and :class:`AtDecoder`), :mod:`.navdata` (navdata packets, their
decoder, encoder and :class:`NavdataReceiver`), :mod:`.session` (:class:`ArdroneSession`, the
client's start-up, navdata watchdog and command cycle as a sans-I/O state machine) and
:mod:`.startup` (its states and every transition, in one table). Import the names from here;
the split into modules is not part of the API.
"""

from __future__ import annotations

from mocapnav.codecs.ardrone.at_decoder import (
    AtCalib,
    AtCommand,
    AtComwdg,
    AtConfig,
    AtConfigIds,
    AtCtrl,
    AtDecoder,
    AtFtrim,
    AtPcmd,
    AtPcmdMag,
    AtRef,
    AtUnknown,
)
from mocapnav.codecs.ardrone.at_encoder import AtEncoder, pack_datagrams
from mocapnav.codecs.ardrone.common import (
    ALTITUDE_MAX_KEY,
    APPLICATION_ID_KEY,
    AT_PORT,
    CONTROL_VZ_MAX_KEY,
    CONTROL_YAW_KEY,
    CTRL_MODE_ACK,
    CTRL_MODE_CFG_GET,
    DEFAULT_CONFIG_ID,
    EULER_ANGLE_MAX_KEY,
    MAX_DATAGRAM_BYTES,
    MULTICONFIG_KEYS,
    NAVDATA_PORT,
    NAVDATA_WAKEUP,
    PROFILE_ID_KEY,
    REF_BASE,
    REF_EMERGENCY,
    REF_LAND,
    REF_TAKEOFF,
    SESSION_ID_KEY,
    ArdroneError,
    at_int_to_float,
    config_float,
    config_id,
    float_to_at_int,
)
from mocapnav.codecs.ardrone.navdata import (
    NAVDATA_DEMO_KEY,
    NAVDATA_MAGIC,
    NAVDATA_MAGIC_ALT,
    NAVDATA_MAX_BYTES,
    ControlState,
    DroneStateBit,
    NavdataDemo,
    NavdataPacket,
    NavdataReceiver,
    control_state_of_mode,
    decode_navdata,
    encode_navdata,
    mode_of_control_state,
)
from mocapnav.codecs.ardrone.session import (
    COMMAND_RATE_HZ,
    CONFIG_IDS,
    CONFIG_TRIES,
    NAVDATA_TIMEOUT_S,
    NO_NAVDATA_WARN_S,
    STARTUP_RESEND_S,
    WAKEUP_RESEND_S,
    ArdroneSession,
    NoNavdata,
    Origin,
    Port,
    SessionEvent,
    SessionFailed,
    SessionState,
    SessionStats,
    SessionUsageError,
    SettingNotAcknowledged,
    StateChanged,
    StatusChanged,
    control_limits,
    mode_from_navdata,
)
from mocapnav.codecs.ardrone.startup import TRANSITIONS, Input, Step

__all__ = [
    "ALTITUDE_MAX_KEY",
    "APPLICATION_ID_KEY",
    "CONTROL_VZ_MAX_KEY",
    "CONTROL_YAW_KEY",
    "DEFAULT_CONFIG_ID",
    "EULER_ANGLE_MAX_KEY",
    "MULTICONFIG_KEYS",
    "PROFILE_ID_KEY",
    "SESSION_ID_KEY",
    "config_float",
    "config_id",
    "NAVDATA_DEMO_KEY",
    "control_state_of_mode",
    "mode_of_control_state",
    "AT_PORT",
    "CTRL_MODE_ACK",
    "CTRL_MODE_CFG_GET",
    "MAX_DATAGRAM_BYTES",
    "NAVDATA_MAGIC",
    "NAVDATA_MAGIC_ALT",
    "NAVDATA_MAX_BYTES",
    "NAVDATA_PORT",
    "NAVDATA_WAKEUP",
    "REF_BASE",
    "REF_EMERGENCY",
    "REF_LAND",
    "REF_TAKEOFF",
    "ArdroneError",
    "AtCalib",
    "AtCommand",
    "AtComwdg",
    "AtConfig",
    "AtConfigIds",
    "AtCtrl",
    "AtDecoder",
    "AtEncoder",
    "AtFtrim",
    "AtPcmd",
    "AtPcmdMag",
    "AtRef",
    "AtUnknown",
    "ControlState",
    "DroneStateBit",
    "NavdataDemo",
    "NavdataPacket",
    "NavdataReceiver",
    "at_int_to_float",
    "decode_navdata",
    "encode_navdata",
    "float_to_at_int",
    "pack_datagrams",
    # the client session
    "COMMAND_RATE_HZ",
    "CONFIG_IDS",
    "CONFIG_TRIES",
    "NAVDATA_TIMEOUT_S",
    "NO_NAVDATA_WARN_S",
    "STARTUP_RESEND_S",
    "TRANSITIONS",
    "WAKEUP_RESEND_S",
    "ArdroneSession",
    "Input",
    "NoNavdata",
    "Origin",
    "Port",
    "SessionEvent",
    "SessionFailed",
    "SessionState",
    "SessionStats",
    "SessionUsageError",
    "SettingNotAcknowledged",
    "StateChanged",
    "StatusChanged",
    "Step",
    "control_limits",
    "mode_from_navdata",
]
