"""The messages beyond pymavlink's common dialect (PX4's events protocol, ArduPilot's
EKF_STATUS_REPORT): byte layouts against pymavlink's own generator and ardupilotmega dialect,
PX4's event ids and their words, the lost-event bookkeeping."""

from __future__ import annotations

import importlib.util
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavcommon
from pymavlink.generator import mavgen

from mocapnav.codecs.mavlink import (
    CompanionEndpoint,
    CurrentEventSequence,
    DatagramParser,
    EstimatorReport,
    EventUnavailable,
    RequestEvent,
    VehicleEndpoint,
    VehicleEventMessage,
)
from mocapnav.codecs.mavlink import event_wire as ew
from mocapnav.codecs.mavlink.dialect import SPECS, BadExtraFrame, decode_extra
from mocapnav.codecs.mavlink.event_messages import estimator_position_ok
from mocapnav.codecs.mavlink.event_requests import EventGaps
from mocapnav.codecs.mavlink.px4_events import (
    ID_OF,
    KNOWN,
    MODE_OFFBOARD,
    arming_check_arguments,
    describe,
    is_refusal,
    px4_event_id,
)

# The events protocol and the standard modes' broadcasts as MAVLink's common.xml defines them
# (fields in XML order; the generator sorts them for the wire).
EVENTS_XML = """<?xml version="1.0"?>
<mavlink>
  <version>3</version>
  <dialect>0</dialect>
  <messages>
    <message id="410" name="EVENT">
      <description>Event message.</description>
      <field type="uint8_t" name="destination_component">Component ID</field>
      <field type="uint8_t" name="destination_system">System ID</field>
      <field type="uint32_t" name="id">Event ID</field>
      <field type="uint32_t" name="event_time_boot_ms" units="ms">Timestamp</field>
      <field type="uint16_t" name="sequence">Sequence number.</field>
      <field type="uint8_t" name="log_levels">Log levels</field>
      <field type="uint8_t[40]" name="arguments">Arguments</field>
    </message>
    <message id="411" name="CURRENT_EVENT_SEQUENCE">
      <description>Current sequence.</description>
      <field type="uint16_t" name="sequence">Sequence number.</field>
      <field type="uint8_t" name="flags">Flag bitset.</field>
    </message>
    <message id="412" name="REQUEST_EVENT">
      <description>Request events.</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint16_t" name="first_sequence">First.</field>
      <field type="uint16_t" name="last_sequence">Last.</field>
    </message>
    <message id="413" name="RESPONSE_EVENT_ERROR">
      <description>Error.</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint16_t" name="sequence">Sequence number.</field>
      <field type="uint16_t" name="sequence_oldest_available">Oldest.</field>
      <field type="uint8_t" name="reason">Error reason.</field>
    </message>
    <message id="436" name="CURRENT_MODE">
      <description>Current mode.</description>
      <field type="uint8_t" name="standard_mode">Standard mode.</field>
      <field type="uint32_t" name="custom_mode">Custom mode.</field>
      <field type="uint32_t" name="intended_custom_mode">Intended.</field>
    </message>
    <message id="437" name="AVAILABLE_MODES_MONITOR">
      <description>Modes changed.</description>
      <field type="uint8_t" name="seq">Sequence number.</field>
    </message>
  </messages>
</mavlink>
"""


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory):
    """pymavlink's generator run on EVENTS_XML: an independent encoder and parser."""
    d = tmp_path_factory.mktemp("dialect")
    (d / "events.xml").write_text(EVENTS_XML)
    out = d / "events_dialect.py"
    opts = mavgen.Opts(str(out), wire_protocol="2.0", language="Python3", validate=False)
    assert mavgen.mavgen(opts, [str(d / "events.xml")])
    spec = importlib.util.spec_from_file_location("events_dialect", out)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_crc_extras_are_the_generators(reference) -> None:
    for msg_id, cls in reference.mavlink_map.items():
        assert SPECS[msg_id].crc_extra == cls.crc_extra, cls.msgname
    assert SPECS[193].crc_extra == ardupilotmega.MAVLink_ekf_status_report_message.crc_extra


def test_event_frames_are_byte_for_byte_the_generators(reference) -> None:
    v = VehicleEndpoint()
    args = arming_check_arguments(MODE_OFFBOARD, 17)
    ours = ew.encode_event(v, 0x01FDF2ED, 12.345, 65530, 0x33, args)
    ref = reference.MAVLink(None, srcSystem=1, srcComponent=1)
    ref.seq = 0
    theirs = ref.event_encode(0, 0, 0x01FDF2ED, 12345, 65530, 0x33,
                              list(args.ljust(40, b"\0"))).pack(ref)
    assert ours == theirs
    ours = ew.encode_current_event_sequence(v, 7, reset=True)
    ref.seq = 1
    assert ours == ref.current_event_sequence_encode(7, 1).pack(ref)
    c = CompanionEndpoint(255, 191)
    ref2 = reference.MAVLink(None, srcSystem=255, srcComponent=191)
    assert ew.encode_request_event(c, 1, 1, 65535, 2) == ref2.request_event_encode(
        1, 1, 65535, 2).pack(ref2)
    ref.seq = 2
    assert ew.encode_response_event_error(v, 255, 191, 4, 9) == \
        ref.response_event_error_encode(255, 191, 4, 9, 0).pack(ref)


def test_the_generators_frames_decode_to_our_events(reference) -> None:
    ref = reference.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = (ref.event_encode(0, 0, ID_OF["check_modes_global_pos"], 500, 3, 0x33,
                               list(arming_check_arguments(1 << 4, 20).ljust(40, b"\0"))
                               ).pack(ref)
              + ref.current_event_sequence_encode(3, 0).pack(ref)
              + ref.response_event_error_encode(255, 191, 1, 2, 0).pack(ref))
    ep = CompanionEndpoint()
    ev, cur, err = ep.feed(frames)
    assert isinstance(ev, VehicleEventMessage) and ev.text == "No valid global position estimate"
    assert (ev.sequence, ev.t_boot_s, ev.log_levels) == (3, 0.5, 0x33)
    assert cur == CurrentEventSequence(1, 1, 3, False)
    assert err == EventUnavailable(1, 1, 1, 2, 0)
    assert ep.stats.frames_unknown == 0 and ep.stats.frames_bad == 0
    ref2 = reference.MAVLink(None, srcSystem=255, srcComponent=191)
    (req,) = VehicleEndpoint().feed(ref2.request_event_encode(1, 1, 10, 12).pack(ref2))
    assert req == RequestEvent(255, 191, 1, 1, 10, 12)


def test_ekf_status_report_is_ardupilotmegas() -> None:
    apm = ardupilotmega.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = apm.ekf_status_report_encode(0x1F, 0.1, 0.2, 0.3, 0.4, 0.0).pack(apm)
    (rep,) = CompanionEndpoint().feed(frame)
    assert rep == EstimatorReport(1, 1, 0x1F, "EKF_STATUS_REPORT")
    v = VehicleEndpoint()
    ours = ew.encode_ekf_status_report(v, 0x1F, 0.5, 0.25)
    apm.seq = 0
    assert ours == apm.ekf_status_report_encode(0x1F, 0.5, 0.25, 0.0, 0.0, 0.0, 0.0).pack(apm)


def test_estimator_status_is_common() -> None:
    v = VehicleEndpoint()
    (rep,) = CompanionEndpoint().feed(ew.encode_estimator_status(v, 2.0, 0x0B))
    assert rep == EstimatorReport(1, 1, 0x0B, "ESTIMATOR_STATUS") and rep.position_ok()


def test_a_corrupt_extra_frame_is_bad_and_an_unknown_id_is_unknown_not_malformed() -> None:
    v = VehicleEndpoint()
    bad = bytearray(ew.encode_event(v, 5, 1.0, 1, 0x66, b"\x01"))
    bad[14] ^= 0x01
    with pytest.raises(BadExtraFrame):
        decode_extra(bytes(bad))
    p = DatagramParser()
    assert p.feed(bytes(bad)) == ([], True) and p.unknown == 0
    apm = ardupilotmega.MAVLink(None, 1, 1)
    ahrs = apm.ahrs_encode(0.1, 0.2, 0.3, 0.0, 0.0, 0.01, 0.02).pack(apm)
    assert p.feed(ahrs) == ([], False) and p.unknown == 1     # valid, just not ours


def test_px4_event_ids_are_the_hashed_names() -> None:
    # values a ground station shows for these events (PX4 events.h: FNV-1a, low 24 bits,
    # component 1 on top); mavros prints the low 24 bits alone
    assert px4_event_id("check_estimator_mag_interference") == 0x01EFC45F
    assert px4_event_id("commander_arm_denied_resolve_failures") & 0xFFFFFF == 133277
    assert px4_event_id("check_modes_global_pos") & 0xFFFFFF == 10011251
    assert len(KNOWN) == len(ID_OF)                           # no two names collide


def test_unknown_events_are_shown_by_id_and_arguments() -> None:
    assert describe(0x01ABCDEF, b"\x05\x06" + b"\0" * 38) == "PX4 event 0x01abcdef(05 06)"
    assert describe(ID_OF["check_modes_local_pos"], b"") == "No valid local position estimate"


def test_only_checks_failing_a_mode_we_arm_in_are_refusals() -> None:
    mission = arming_check_arguments(1 << 3, 20)              # Mission mode alone
    offboard = arming_check_arguments(MODE_OFFBOARD | (1 << 3), 20)
    assert not is_refusal(ID_OF["check_modes_mission"], 0x66, mission)
    assert is_refusal(ID_OF["check_modes_local_pos"], 0x33, offboard)
    assert is_refusal(ID_OF["commander_arm_denied_resolve_failures"], 0x62, b"")
    assert is_refusal(0x01ABCDEF, 0x33, b"")                  # unknown error: shown
    assert not is_refusal(0x01ABCDEF, 0x66, b"")              # unknown info: not a refusal


def test_estimator_flags_per_firmware() -> None:
    # PX4: attitude + horizontal velocity + relative position, not const_pos_mode
    assert estimator_position_ok("ESTIMATOR_STATUS", 0x01 | 0x02 | 0x08 | 0x10, False)
    assert not estimator_position_ok("ESTIMATOR_STATUS", 0x02 | 0x08, False)     # no yaw
    assert not estimator_position_ok("ESTIMATOR_STATUS", 0x0B | 0x80, False)
    # ArduCopter: disarmed a predicted position will do, armed only the current one
    assert estimator_position_ok("EKF_STATUS_REPORT", 0x100, False)
    assert not estimator_position_ok("EKF_STATUS_REPORT", 0x100, True)
    assert estimator_position_ok("EKF_STATUS_REPORT", 0x08, True)
    assert not estimator_position_ok("EKF_STATUS_REPORT", 0x08 | 0x80, True)


def test_event_gaps_across_the_wrap() -> None:
    g = EventGaps()
    assert g.on_event(65534) is None
    assert g.on_event(1) == (65535, 0)                         # 65535 and 0 lost
    assert g.lost == 2
    assert g.on_event(65535) is None                           # the resend: old news
    assert g.on_current(4, reset=False) == (2, 4)              # the current is ahead
    assert g.on_current(4, reset=False) is None                # asked once
    assert g.on_current(100, reset=True) is None               # a reboot: count again
    assert g.on_event(200) is None                             # too far: not piecemeal
    assert g.lost == 5


def test_event_arguments_longer_than_the_field_are_refused() -> None:
    with pytest.raises(ValueError):
        ew.encode_event(VehicleEndpoint(), 1, 0.0, 0, 0, b"\0" * 41)
    assert struct.calcsize("<IIHBBB40s") == 53 == SPECS[410].struct.size
    assert mavcommon.MAVLINK_MSG_ID_ESTIMATOR_STATUS == 230


def test_px4s_mode_broadcasts_are_read_not_unknown(reference) -> None:
    ref = reference.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = (ref.current_mode_encode(0, 6 << 16, 6 << 16).pack(ref)
              + ref.available_modes_monitor_encode(3).pack(ref))
    p = DatagramParser()
    msgs, junk = p.feed(frames)
    assert not junk and p.unknown == 0
    assert [m.get_type() for m in msgs] == ["CURRENT_MODE", "AVAILABLE_MODES_MONITOR"]
    assert msgs[0].custom_mode == 6 << 16 and msgs[1].seq == 3
