"""Frozen events of the events protocol (EVENT, CURRENT_EVENT_SEQUENCE, REQUEST_EVENT,
RESPONSE_EVENT_ERROR) and of the estimators' status reports (PX4's ESTIMATOR_STATUS,
ArduPilot's EKF_STATUS_REPORT), with their decoders from pymavlink / :mod:`.dialect`
messages."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

from mocapnav.codecs.mavlink.px4_events import describe


@dataclass(frozen=True, slots=True)
class VehicleEventMessage:
    """EVENT: ``event_id`` (PX4: a hashed name, see :mod:`.px4_events`), the vehicle's boot
    time of it (s), its ``sequence`` (uint16, one per event of the sender), ``log_levels``
    (internal << 4 | external) and the raw ``arguments``; ``text`` says it in words."""

    sys_id: int
    comp_id: int
    event_id: int
    t_boot_s: float
    sequence: int
    log_levels: int
    arguments: bytes
    destination_system: int = 0
    destination_component: int = 0

    @property
    def text(self) -> str:
        return describe(self.event_id, self.arguments)


@dataclass(frozen=True, slots=True)
class CurrentEventSequence:
    """CURRENT_EVENT_SEQUENCE: the sender's latest event sequence; ``reset`` after a reboot."""

    sys_id: int
    comp_id: int
    sequence: int
    reset: bool


@dataclass(frozen=True, slots=True)
class RequestEvent:
    """REQUEST_EVENT: resend events first..last (inclusive, may wrap)."""

    sys_id: int
    comp_id: int
    target_system: int
    target_component: int
    first_sequence: int
    last_sequence: int


@dataclass(frozen=True, slots=True)
class EventUnavailable:
    """RESPONSE_EVENT_ERROR: the event ``sequence`` is gone; the oldest after it still kept."""

    sys_id: int
    comp_id: int
    sequence: int
    oldest_available: int
    reason: int


POSITION_FLAGS_PX4: Final = 0x01 | 0x02 | 0x08   # ATTITUDE | VELOCITY_HORIZ | POS_HORIZ_REL
"""ESTIMATOR_STATUS flags that together mean "local position and velocity usable": PX4's
mavlink/streams/ESTIMATOR_STATUS.hpp sends EKF2's ``solution_status_flags``, from
ekf2/EKF ``Ekf::get_ekf_soln_status``: attitude = tilt and yaw aligned (no fault), horizontal
velocity and relative position while an aiding source (GPS, external vision position, flow)
is fused, const_pos_mode = no horizontal velocity aiding."""

CONST_POS_MODE: Final = 0x80
"""ESTIMATOR_CONST_POS_MODE / EKF_CONST_POS_MODE: no aiding, the position is only held."""
POS_HORIZ_REL: Final = 0x08
POS_HORIZ_ABS: Final = 0x10
PRED_POS_HORIZ_REL: Final = 0x100
PRED_POS_HORIZ_ABS: Final = 0x200


@dataclass(frozen=True, slots=True)
class EstimatorReport:
    """ESTIMATOR_STATUS (PX4) or EKF_STATUS_REPORT (ArduPilot): the estimator's flags
    (ESTIMATOR_STATUS_FLAGS / EKF_STATUS_FLAGS, the same bits up to 0x200) and ``source``
    (the message name). ``position_ok(armed)`` says whether the flags mean a position the
    vehicle will fly by (see :func:`estimator_position_ok`)."""

    sys_id: int
    comp_id: int
    flags: int
    source: str

    def position_ok(self, armed: bool = False) -> bool:
        return estimator_position_ok(self.source, self.flags, armed)


def estimator_position_ok(source: str, flags: int, armed: bool) -> bool:
    """ArduCopter (EKF_STATUS_REPORT): ``Copter::position_ok`` (ArduCopter/system.cpp), an
    absolute or a relative position: disarmed the predicted one will do
    (``ekf_has_absolute_position``: horiz_pos_abs or pred_horiz_pos_abs;
    ``ekf_has_relative_position``: horiz_pos_rel or pred_horiz_pos_rel), armed only the
    current one, not in constant-position mode. PX4 (ESTIMATOR_STATUS): attitude, horizontal
    velocity and relative horizontal position all good (:data:`POSITION_FLAGS_PX4`), not in
    constant-position mode."""
    if source == "EKF_STATUS_REPORT":
        if armed:
            return bool(flags & (POS_HORIZ_ABS | POS_HORIZ_REL)) and not flags & CONST_POS_MODE
        return bool(flags & (POS_HORIZ_ABS | PRED_POS_HORIZ_ABS | POS_HORIZ_REL
                             | PRED_POS_HORIZ_REL))
    return flags & POSITION_FLAGS_PX4 == POSITION_FLAGS_PX4 and not flags & CONST_POS_MODE


def _decode_event(m: object, s: int, c: int) -> VehicleEventMessage:
    args = m.arguments  # type: ignore[attr-defined]
    return VehicleEventMessage(
        s, c, int(m.id), m.event_time_boot_ms / 1e3, int(m.sequence),  # type: ignore
        int(m.log_levels), bytes(args) if not isinstance(args, bytes) else args,  # type: ignore
        int(m.destination_system), int(m.destination_component))  # type: ignore[attr-defined]


def _decode_current_sequence(m: object, s: int, c: int) -> CurrentEventSequence:
    return CurrentEventSequence(s, c, int(m.sequence), bool(m.flags & 1))  # type: ignore


def _decode_request_event(m: object, s: int, c: int) -> RequestEvent:
    return RequestEvent(s, c, int(m.target_system), int(m.target_component),  # type: ignore
                        int(m.first_sequence), int(m.last_sequence))  # type: ignore


def _decode_event_error(m: object, s: int, c: int) -> EventUnavailable:
    return EventUnavailable(s, c, int(m.sequence), int(m.sequence_oldest_available),  # type: ignore
                            int(m.reason))  # type: ignore[attr-defined]


def _decode_estimator_status(m: object, s: int, c: int) -> EstimatorReport:
    return EstimatorReport(s, c, int(m.flags), "ESTIMATOR_STATUS")  # type: ignore


def _decode_ekf_status(m: object, s: int, c: int) -> EstimatorReport:
    return EstimatorReport(s, c, int(m.flags), "EKF_STATUS_REPORT")  # type: ignore


DECODERS: Final = {
    "EVENT": _decode_event,
    "CURRENT_EVENT_SEQUENCE": _decode_current_sequence,
    "REQUEST_EVENT": _decode_request_event,
    "RESPONSE_EVENT_ERROR": _decode_event_error,
    "ESTIMATOR_STATUS": _decode_estimator_status,
    "EKF_STATUS_REPORT": _decode_ekf_status,
}
