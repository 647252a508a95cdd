"""Encoders of the events protocol and the estimators' status reports, for either side of a
link (:class:`~mocapnav.codecs.mavlink.wire.MavlinkEndpoint`): the simulated PX4 sends EVENT,
CURRENT_EVENT_SEQUENCE, RESPONSE_EVENT_ERROR and ESTIMATOR_STATUS, the simulated ArduCopter
EKF_STATUS_REPORT, the session asks for lost events with REQUEST_EVENT. Frames carry the
endpoint's ids and next sequence number, as its own encoders' do."""

from __future__ import annotations

import math

from mocapnav.codecs.mavlink.dialect import (
    CURRENT_EVENT_SEQUENCE,
    EKF_STATUS_REPORT,
    EVENT,
    MAV_EVENT_CURRENT_SEQUENCE_FLAGS_RESET,
    MAV_EVENT_ERROR_REASON_UNAVAILABLE,
    REQUEST_EVENT,
    RESPONSE_EVENT_ERROR,
    ExtraMessage,
)
from mocapnav.codecs.mavlink.wire import MavlinkEndpoint, _int_in

EVENT_ARGUMENT_BYTES = 40


def encode_event(ep: MavlinkEndpoint, event_id: int, t_boot_s: float, sequence: int,
                 log_levels: int, arguments: bytes = b"") -> bytes:
    """EVENT, broadcast (destination 0/0, as PX4's ``SendProtocol::send_event``); the
    arguments are padded to 40 bytes (more is an error)."""
    args = bytes(arguments)
    if len(args) > EVENT_ARGUMENT_BYTES:
        raise ValueError(f"arguments: at most {EVENT_ARGUMENT_BYTES} bytes, got {len(args)}")
    return ep._emit(ExtraMessage(
        EVENT, id=_int_in(event_id, "event_id", 0, 2**32 - 1),
        event_time_boot_ms=_int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3),
        sequence=_int_in(sequence, "sequence", 0, 65535),
        destination_component=0, destination_system=0,
        log_levels=_int_in(log_levels, "log_levels", 0, 255),
        arguments=args.ljust(EVENT_ARGUMENT_BYTES, b"\0")))


def encode_current_event_sequence(ep: MavlinkEndpoint, sequence: int, reset: bool) -> bytes:
    """CURRENT_EVENT_SEQUENCE (``reset``: MAV_EVENT_CURRENT_SEQUENCE_FLAGS_RESET)."""
    return ep._emit(ExtraMessage(
        CURRENT_EVENT_SEQUENCE, sequence=_int_in(sequence, "sequence", 0, 65535),
        flags=MAV_EVENT_CURRENT_SEQUENCE_FLAGS_RESET if reset else 0))


def encode_request_event(ep: MavlinkEndpoint, target_system: int, target_component: int,
                         first_sequence: int, last_sequence: int) -> bytes:
    """REQUEST_EVENT: resend first..last (inclusive; may wrap)."""
    return ep._emit(ExtraMessage(
        REQUEST_EVENT, target_system=_int_in(target_system, "target_system", 0, 255),
        target_component=_int_in(target_component, "target_component", 0, 255),
        first_sequence=_int_in(first_sequence, "first_sequence", 0, 65535),
        last_sequence=_int_in(last_sequence, "last_sequence", 0, 65535)))


def encode_response_event_error(ep: MavlinkEndpoint, target_system: int,
                                target_component: int, sequence: int,
                                oldest_available: int) -> bytes:
    """RESPONSE_EVENT_ERROR, reason MAV_EVENT_ERROR_REASON_UNAVAILABLE."""
    return ep._emit(ExtraMessage(
        RESPONSE_EVENT_ERROR, target_system=_int_in(target_system, "target_system", 0, 255),
        target_component=_int_in(target_component, "target_component", 0, 255),
        sequence=_int_in(sequence, "sequence", 0, 65535),
        sequence_oldest_available=_int_in(oldest_available, "oldest_available", 0, 65535),
        reason=MAV_EVENT_ERROR_REASON_UNAVAILABLE))


def encode_estimator_status(ep: MavlinkEndpoint, t_s: float, flags: int,
                            pos_horiz_accuracy_m: float = 0.0,
                            pos_vert_accuracy_m: float = 0.0) -> bytes:
    """ESTIMATOR_STATUS (PX4) with ESTIMATOR_STATUS_FLAGS ``flags``; test ratios 0."""
    return ep._emit(ep._tx.estimator_status_encode(
        _int_in(t_s, "t_s", 0, 2**64 - 1, 1e6), _int_in(flags, "flags", 0, 65535),
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, float(pos_horiz_accuracy_m), float(pos_vert_accuracy_m)))


def encode_ekf_status_report(ep: MavlinkEndpoint, flags: int, velocity_variance: float = 0.0,
                             pos_horiz_variance: float = 0.0, pos_vert_variance: float = 0.0,
                             compass_variance: float = 0.0) -> bytes:
    """EKF_STATUS_REPORT (ArduPilot) with EKF_STATUS_FLAGS ``flags``; the variances are the
    innovation test ratios ArduPilot sends (0 good, 1 the failsafe threshold)."""
    values = (velocity_variance, pos_horiz_variance, pos_vert_variance, compass_variance)
    if not all(math.isfinite(v) for v in values):
        raise ValueError("EKF_STATUS_REPORT variances must be finite")
    return ep._emit(ExtraMessage(
        EKF_STATUS_REPORT, flags=_int_in(flags, "flags", 0, 65535),
        velocity_variance=float(velocity_variance), pos_horiz_variance=float(pos_horiz_variance),
        pos_vert_variance=float(pos_vert_variance), compass_variance=float(compass_variance),
        terrain_alt_variance=0.0, airspeed_variance=0.0))
