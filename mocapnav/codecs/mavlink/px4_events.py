"""PX4's events (MAVLink EVENT, id 410) in words: which arming check failed, or why arming was
denied, from the event id and its arguments.

PX4 reports its health and arming checks, and most of what its commander says, as events
rather than STATUSTEXT (a ground station shows them from PX4's event metadata). An event's id
is its name hashed: ``events::ID(name)`` is the 32-bit FNV-1a hash of the name, its low 24
bits, with the component id 1 (autopilot) in the top byte (PX4
platforms/common/include/px4_platform_common/events.h ``events::ID``,
``util::hash_32_fnv1a_const``). The arguments are packed little-endian one after the other
(``util::fillEventArguments``); a health or arming check event
(``Report::armingCheckFailure`` in commander/HealthAndArmingChecks/Common.hpp) carries first
the navigation modes it fails (uint32) and the health component index (uint8), then its own.
``log_levels``: internal level in the high 4 bits, external in the low 4 (Emergency 0 ..
Debug 7, Protocol 8, Disabled 9; MAVLink common.xml EVENT).

:data:`KNOWN` holds the events met when arming a PX4 indoors, with PX4's own names and
messages (the file each comes from beside it); anything else is shown as
``PX4 event 0x<id>(<argument bytes>)``, never dropped.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

AUTOPILOT_COMPONENT: Final = 1
"""The top byte of PX4's own event ids (events.h: ``component_id = 1u << 24``)."""


def fnv1a_32(text: str) -> int:
    """32-bit FNV-1a of ``text``'s bytes (offset basis 0x811c9dc5, prime 0x01000193)."""
    h = 0x811C9DC5
    for b in text.encode("ascii"):
        h = ((h ^ b) * 0x01000193) & 0xFFFFFFFF
    return h


def px4_event_id(name: str) -> int:
    """The id PX4 gives the event ``name`` (events.h ``events::ID``)."""
    return (fnv1a_32(name) & 0xFFFFFF) | (AUTOPILOT_COMPONENT << 24)


@dataclass(frozen=True, slots=True)
class EventInfo:
    """A known event: PX4's name and message; ``arming_check`` when it is a health or arming
    check report (modes and health component first in its arguments); ``refusal`` when it
    explains why the vehicle will not arm."""

    name: str
    message: str
    arming_check: bool = True
    refusal: bool = True


_TABLE: Final = (
    # commander/HealthAndArmingChecks/checks/estimatorCheck.cpp EstimatorChecks::checkAndReport
    EventInfo("check_estimator_missing_data", "Waiting for estimator to initialize"),
    # ... EstimatorChecks::checkEstimatorStatus (pre_flt_fail_innov_*; PX4 v1.14-v1.15 say
    # "Heading estimate not stable", later main "Heading estimate invalid")
    EventInfo("check_estimator_heading_not_stable", "Heading estimate not stable"),
    EventInfo("check_estimator_hor_vel_not_stable", "Horizontal velocity unstable"),
    EventInfo("check_estimator_vert_vel_not_stable", "Vertical velocity unstable"),
    EventInfo("check_estimator_hor_pos_not_stable", "Horizontal position unstable"),
    EventInfo("check_estimator_hgt_not_stable", "Height estimate not stable"),
    EventInfo("check_estimator_mag_interference", "Strong magnetic interference"),
    # commander/HealthAndArmingChecks/checks/modeCheck.cpp ModeChecks::checkAndReport
    EventInfo("check_modes_angular_velocity", "Angular velocity not valid"),
    EventInfo("check_modes_attitude", "No valid attitude estimate"),
    EventInfo("check_modes_local_pos", "No valid local position estimate"),
    EventInfo("check_modes_global_pos", "No valid global position estimate"),
    EventInfo("check_modes_local_alt", "No valid altitude estimate"),
    EventInfo("check_modes_mission", "No mission available"),
    EventInfo("check_modes_offboard_signal", "No offboard signal"),
    EventInfo("check_modes_home_position", "Home position not set"),
    # ... ModeChecks::checkArmingRequirement
    EventInfo("check_modes_cannot_takeoff", "Mode not suitable for arming"),
    # commander/Commander.cpp Commander::arm (the checks above failed for the current mode)
    EventInfo("commander_arm_denied_resolve_failures",
              "Arming denied: Resolve system health failures first", arming_check=False),
)

KNOWN: Mapping[int, EventInfo] = MappingProxyType({px4_event_id(e.name): e for e in _TABLE})
"""The events this module puts in words, by id."""

ID_OF: Mapping[str, int] = MappingProxyType({e.name: px4_event_id(e.name) for e in _TABLE})
"""... and their ids by name (what the simulated PX4 sends)."""

MODE_LOITER: Final = 1 << 4
MODE_OFFBOARD: Final = 1 << 14
ARMING_MODES: Final = MODE_LOITER | MODE_OFFBOARD
"""navigation_mode_group_t bits (src/lib/events/enums.json; group n = nav_state n) of the
modes the session arms in: Hold (PX4 boots in it) and OFFBOARD (chosen before ARM)."""

HEALTH_LOCAL_POSITION: Final = 17
HEALTH_SYSTEM: Final = 20
"""health_component_t bit indices (enums.json: local_position_estimate 1 << 17, system
1 << 20): the health component argument of an arming check event."""

ERROR_LEVEL: Final = 3
"""events::Log::Error (the external level of most failed arming checks)."""

_SEVERITY_WORDS: Final = ("emergency", "alert", "critical", "error", "warning", "notice",
                          "info", "debug", "protocol", "disabled")


def external_level(log_levels: int) -> int:
    """The external log level (low 4 bits): 0 emergency .. 7 debug, 8 protocol, 9 disabled."""
    return log_levels & 0x0F


def level_word(log_levels: int) -> str:
    level = external_level(log_levels)
    return _SEVERITY_WORDS[level] if level < len(_SEVERITY_WORDS) else f"level {level}"


def describe(event_id: int, arguments: bytes) -> str:
    """The event in words: PX4's message for a known id, else ``PX4 event 0x...(args)``
    with the argument bytes in hex (trailing zeros dropped, as MAVLink 2 drops them)."""
    info = KNOWN.get(event_id)
    if info is not None:
        return info.message
    shown = bytes(arguments).rstrip(b"\0").hex(" ")
    return f"PX4 event 0x{event_id:08x}({shown})"


def affected_modes(arguments: bytes) -> int:
    """A health or arming check event's first argument: the navigation-mode groups it fails
    (``navigation_mode_group_t``, bit n = PX4 nav_state n)."""
    raw = bytes(arguments).ljust(4, b"\0")
    return int.from_bytes(raw[:4], "little")


def is_refusal(event_id: int, log_levels: int, arguments: bytes) -> bool:
    """Whether the event explains why the vehicle will not arm for us: a known arming check
    that fails in a mode the session arms in (:data:`ARMING_MODES`; PX4 reports every check
    always, e.g. "No mission available" for Mission mode alone), a known denial, or an
    unknown event reported as an error or worse (shown by its id rather than lost)."""
    info = KNOWN.get(event_id)
    if info is None:
        return external_level(log_levels) <= ERROR_LEVEL
    if info.arming_check:
        return bool(affected_modes(arguments) & ARMING_MODES)
    return info.refusal


def arming_check_arguments(modes: int, health_component: int, *extra: bytes) -> bytes:
    """The arguments of an arming check event as PX4 packs them (uint32 modes, uint8 health
    component index, then the event's own)."""
    return modes.to_bytes(4, "little") + bytes([health_component]) + b"".join(extra)
