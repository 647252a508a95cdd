"""The telemetry the session asks the vehicle for, and the check that it arrives.

Neither autopilot is to be trusted to stream what the session reads: ArduCopter's stream rates
all default to 0 (the ``SRn_*`` parameters, GCS_MAVLink ``GCS_MAVLINK_Parameters::var_info``),
so it sends only HEARTBEAT and STATUSTEXT until asked; PX4's rates depend on the MAVLink
instance's mode (``mavlink_main.cpp`` ``Mavlink::configure_streams_to_default``). So on the
first heartbeat :class:`TelemetryRequests` asks for each message of :data:`WANTED_HZ` with
MAV_CMD_SET_MESSAGE_INTERVAL (GCS_Common.cpp ``handle_command_set_message_interval``; PX4
``MavlinkReceiver::set_message_interval``). Every ``CHECK_PERIOD_S`` a message that has not
arrived since it was asked for is asked for again (a rebooted vehicle forgets the intervals),
ArduPilot then also with REQUEST_DATA_STREAM for its group (the deprecated message older
firmware knows, GCS_Common.cpp ``handle_request_data_stream``); after ``WARN_AFTER`` unanswered
requests the session warns once per message. The rate of each message is measured over every
check period (not the first after a request: the stream starts then); one arriving at less
than ``SLOW_FRACTION`` of the rate asked for is warned about once. A vehicle that reboots
(its heartbeat back to MAV_STATE_BOOT after it had left it, or a message's boot time, e.g.
LOCAL_POSITION_NED ``time_boot_ms``, more than ``BOOT_BACK_S`` behind the latest) has
forgotten every interval: all are asked for again at once. Fire-and-forget: the acks are no news.

Besides :data:`WANTED_HZ`, each flavour's estimator report is asked for (:data:`ESTIMATOR_OF`:
PX4's ESTIMATOR_STATUS, ArduPilot's EKF_STATUS_REPORT, in its SRn_EXTRA3 group), read as part
of the readiness to arm; and PX4's events lost on the way are asked for again
(:mod:`.event_requests`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink.constants import AutopilotFlavour, MavCmd
from mocapnav.codecs.mavlink.deadlines import reached
from mocapnav.codecs.mavlink.event_requests import EventGaps
from mocapnav.codecs.mavlink.event_wire import encode_request_event
from mocapnav.codecs.mavlink.events import (
    BatteryStatus,
    CurrentEventSequence,
    EstimatorReport,
    LandedStateReport,
    LocalPosition,
    VehicleEventMessage,
)
from mocapnav.codecs.mavlink.exchange import CommandExchange
from mocapnav.codecs.mavlink.peers import CompanionEndpoint
from mocapnav.codecs.mavlink.session_events import Outbox

MSG_SYS_STATUS = 1
MSG_LOCAL_POSITION_NED = 32
MSG_EXTENDED_SYS_STATE = 245
MSG_ESTIMATOR_STATUS = 230
MSG_EKF_STATUS_REPORT = 193

WANTED_HZ: Mapping[int, float] = MappingProxyType({
    MSG_SYS_STATUS: 2.0,              # battery, pre-arm check bit
    MSG_LOCAL_POSITION_NED: 30.0,     # the altitude during climb and landing
    MSG_EXTENDED_SYS_STATE: 10.0,     # the landed state; its silence is a lost link
})
"""What the session reads, at the rate (Hz) it asks for."""

ESTIMATOR_HZ = 2.0
ESTIMATOR_OF: Mapping[AutopilotFlavour, int] = MappingProxyType({
    AutopilotFlavour.PX4: MSG_ESTIMATOR_STATUS,          # EKF2's solution status flags
    AutopilotFlavour.ARDUPILOT: MSG_EKF_STATUS_REPORT,   # EKF3's filter status flags
})
"""Each flavour's estimator report, asked for at ``ESTIMATOR_HZ`` with the rest."""

NAMES: Mapping[int, str] = MappingProxyType({
    MSG_SYS_STATUS: "SYS_STATUS", MSG_LOCAL_POSITION_NED: "LOCAL_POSITION_NED",
    MSG_EXTENDED_SYS_STATE: "EXTENDED_SYS_STATE", MSG_ESTIMATOR_STATUS: "ESTIMATOR_STATUS",
    MSG_EKF_STATUS_REPORT: "EKF_STATUS_REPORT"})

DATA_STREAM_OF: Mapping[int, int] = MappingProxyType({
    MSG_SYS_STATUS: mavcommon.MAV_DATA_STREAM_EXTENDED_STATUS,   # SRn_EXT_STAT
    MSG_LOCAL_POSITION_NED: mavcommon.MAV_DATA_STREAM_POSITION,  # SRn_POSITION
    MSG_EKF_STATUS_REPORT: mavcommon.MAV_DATA_STREAM_EXTRA3,     # SRn_EXTRA3
})
"""ArduCopter's REQUEST_DATA_STREAM groups (ArduCopter/GCS_Mavlink.cpp
STREAM_EXTENDED_STATUS_msgs, STREAM_POSITION_msgs, STREAM_EXTRA3_msgs); EXTENDED_SYS_STATE
is in none."""

_EVENT_IDS = {BatteryStatus: MSG_SYS_STATUS, LocalPosition: MSG_LOCAL_POSITION_NED,
              LandedStateReport: MSG_EXTENDED_SYS_STATE}
_ESTIMATOR_IDS = {"ESTIMATOR_STATUS": MSG_ESTIMATOR_STATUS,
                  "EKF_STATUS_REPORT": MSG_EKF_STATUS_REPORT}

CHECK_PERIOD_S = 2.0
"""How often the arrivals are checked (and missing messages asked for again)."""

SLOW_FRACTION = 0.5
"""A message measured below this fraction of the rate asked for is too slow (warned once)."""

MAV_STATE_BOOT = 1

BOOT_BACK_S = 1.0
"""A boot time this far behind the latest one is a new boot, not a reordered datagram."""

WARN_AFTER = 3
"""Requests without an answer before the session warns that a message does not come."""


class TelemetryRequests:
    """Asks for :data:`WANTED_HZ` through ``exchange.post`` and checks they arrive."""

    def __init__(self, exchange: CommandExchange, mav: CompanionEndpoint, outbox: Outbox,
                 flavour: AutopilotFlavour) -> None:
        self._exchange = exchange
        self._mav = mav
        self._out = outbox
        self._ardupilot = flavour is AutopilotFlavour.ARDUPILOT
        self.wanted_hz: dict[int, float] = dict(WANTED_HZ)
        if flavour in ESTIMATOR_OF:
            self.wanted_hz[ESTIMATOR_OF[flavour]] = ESTIMATOR_HZ
        self.events = EventGaps()
        self._heard: dict[int, bool] = {}
        self._asked: dict[int, int] = {}
        self._warned: set[int] = set()
        self._count: dict[int, int] = {}       # arrivals in this check period
        self._fresh: set[int] = set()          # asked for in this period: its rate not judged
        self._slow: set[int] = set()           # warned as too slow
        self._booted = False                   # a heartbeat past MAV_STATE_BOOT was heard
        self._boot_s: float | None = None      # the latest boot time a message carried, s
        self.rates_hz: dict[int, float] = {}   # the latest measured rate of each message
        self.deadline_s = math.inf
        self._period_s = 0.0                   # when this check period started

    def start(self, now_s: float) -> None:
        """The vehicle's first heartbeat (or its reboot): ask for everything."""
        for msg_id in self.wanted_hz:
            self._ask(msg_id)
        self.deadline_s = now_s + CHECK_PERIOD_S
        self._period_s = now_s
        self._count.clear()

    def heartbeat(self, system_status: int, now_s: float) -> None:
        """The target's heartbeat: back in MAV_STATE_BOOT after it had left it, it rebooted."""
        if system_status > MAV_STATE_BOOT:
            self._booted = True
        elif self._booted:
            self._booted = False
            self._rebooted("its heartbeat says BOOT again", now_s)

    def _rebooted(self, why: str, now_s: float) -> None:
        self._out.stats.reboots += 1
        self._out.warn(f"the vehicle rebooted ({why}): asking again for every telemetry "
                       f"stream", now_s)
        self._warned.clear()
        self._slow.clear()
        self.start(now_s)

    def heard(self, event: object, now_s: float) -> None:
        """A message of the target (decoded): note it if it is one asked for; a boot time
        gone back is a reboot."""
        boot_s = getattr(event, "t_boot_s", None)
        if boot_s is not None:
            last, self._boot_s = self._boot_s, boot_s
            if last is not None and boot_s < last - BOOT_BACK_S:
                self._rebooted(f"its boot time went back from {last:.1f} s to {boot_s:.1f} s",
                               now_s)
        if isinstance(event, (VehicleEventMessage, CurrentEventSequence)):
            self._check_events(event)
            return
        msg_id = (_ESTIMATOR_IDS.get(event.source) if isinstance(event, EstimatorReport)
                  else _EVENT_IDS.get(type(event)))
        if msg_id is not None:
            self._heard[msg_id] = True
            self._count[msg_id] = self._count.get(msg_id, 0) + 1

    def _check_events(self, event: VehicleEventMessage | CurrentEventSequence) -> None:
        """Ask again for the events a sequence number says were lost."""
        if isinstance(event, VehicleEventMessage):
            gap = self.events.on_event(event.sequence)
        else:
            gap = self.events.on_current(event.sequence, event.reset)
        if gap is not None:
            self._out.queue(encode_request_event(self._mav, event.sys_id, event.comp_id, *gap))
            self._out.stats.events_requested += 1

    def missing(self) -> list[str]:
        """The names of the messages asked for that have not arrived since."""
        return [NAMES[m] for m in self.wanted_hz if m in self._asked and not self._heard.get(m)]

    def tick(self, now_s: float) -> None:
        if not reached(now_s, self.deadline_s):
            return
        self.deadline_s = now_s + CHECK_PERIOD_S
        elapsed_s, self._period_s = now_s - self._period_s, now_s
        fresh, self._fresh = self._fresh, set()
        for msg_id in self.wanted_hz:
            count = self._count.pop(msg_id, 0)
            if msg_id not in fresh and elapsed_s > 0.0:
                self._judge_rate(msg_id, count / elapsed_s, now_s)
            if self._heard.get(msg_id):
                self._heard[msg_id] = False        # it must come again by the next check
                self._asked[msg_id] = 1
                continue
            if self._asked.get(msg_id, 0) >= WARN_AFTER and msg_id not in self._warned:
                self._warned.add(msg_id)
                self._out.warn(f"the vehicle sends no {NAMES[msg_id]} although asked "
                               f"{self._asked[msg_id]} times at {self.wanted_hz[msg_id]:g} Hz "
                               f"(SET_MESSAGE_INTERVAL); see docs/lab.md, stream rates", now_s)
            self._ask(msg_id, again=True)

    def _judge_rate(self, msg_id: int, rate_hz: float, now_s: float) -> None:
        self.rates_hz[msg_id] = rate_hz
        wanted = self.wanted_hz[msg_id]
        if 0.0 < rate_hz < SLOW_FRACTION * wanted and msg_id not in self._slow:
            self._slow.add(msg_id)
            self._out.warn(f"{NAMES[msg_id]} arrives at {rate_hz:.1f} Hz, less than half the "
                           f"{wanted:g} Hz asked for: the link or the vehicle is overloaded "
                           f"(see docs/lab.md, stream rates)", now_s)

    def _ask(self, msg_id: int, again: bool = False) -> None:
        rate = self.wanted_hz[msg_id]
        # param1 message id, param2 interval in microseconds (MAV_CMD_SET_MESSAGE_INTERVAL)
        self._exchange.post(MavCmd.SET_MESSAGE_INTERVAL, (float(msg_id), 1e6 / rate))
        if again and self._ardupilot and msg_id in DATA_STREAM_OF:
            self._out.queue(self._mav.encode_request_data_stream(
                DATA_STREAM_OF[msg_id], max(1, round(rate))))
        self._asked[msg_id] = self._asked.get(msg_id, 0) + 1
        self._fresh.add(msg_id)
