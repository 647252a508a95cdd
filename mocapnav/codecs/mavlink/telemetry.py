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
requests the session warns once per message. Fire-and-forget: the acks are no news.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink.constants import AutopilotFlavour, MavCmd
from mocapnav.codecs.mavlink.deadlines import reached
from mocapnav.codecs.mavlink.events import BatteryStatus, LandedStateReport, LocalPosition
from mocapnav.codecs.mavlink.exchange import CommandExchange
from mocapnav.codecs.mavlink.peers import CompanionEndpoint
from mocapnav.codecs.mavlink.session_events import Outbox

MSG_SYS_STATUS = 1
MSG_LOCAL_POSITION_NED = 32
MSG_EXTENDED_SYS_STATE = 245

WANTED_HZ: Mapping[int, float] = MappingProxyType({
    MSG_SYS_STATUS: 2.0,              # battery, pre-arm check bit
    MSG_LOCAL_POSITION_NED: 30.0,     # the altitude during climb and landing
    MSG_EXTENDED_SYS_STATE: 10.0,     # the landed state; its silence is a lost link
})
"""What the session reads, at the rate (Hz) it asks for."""

NAMES: Mapping[int, str] = MappingProxyType({
    MSG_SYS_STATUS: "SYS_STATUS", MSG_LOCAL_POSITION_NED: "LOCAL_POSITION_NED",
    MSG_EXTENDED_SYS_STATE: "EXTENDED_SYS_STATE"})

DATA_STREAM_OF: Mapping[int, int] = MappingProxyType({
    MSG_SYS_STATUS: mavcommon.MAV_DATA_STREAM_EXTENDED_STATUS,   # SRn_EXT_STAT
    MSG_LOCAL_POSITION_NED: mavcommon.MAV_DATA_STREAM_POSITION,  # SRn_POSITION
})
"""ArduCopter's REQUEST_DATA_STREAM groups (ArduCopter/GCS_Mavlink.cpp
STREAM_EXTENDED_STATUS_msgs, STREAM_POSITION_msgs); EXTENDED_SYS_STATE is in none."""

_EVENT_IDS = {BatteryStatus: MSG_SYS_STATUS, LocalPosition: MSG_LOCAL_POSITION_NED,
              LandedStateReport: MSG_EXTENDED_SYS_STATE}

CHECK_PERIOD_S = 2.0
"""How often the arrivals are checked (and missing messages asked for again)."""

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
        self._heard: dict[int, bool] = {}
        self._asked: dict[int, int] = {}
        self._warned: set[int] = set()
        self.deadline_s = math.inf

    def start(self, now_s: float) -> None:
        """The vehicle's first heartbeat: ask for everything."""
        for msg_id in WANTED_HZ:
            self._ask(msg_id)
        self.deadline_s = now_s + CHECK_PERIOD_S

    def heard(self, event: object) -> None:
        """A message of the target (decoded): note it if it is one asked for."""
        msg_id = _EVENT_IDS.get(type(event))
        if msg_id is not None:
            self._heard[msg_id] = True

    def missing(self) -> list[str]:
        """The names of the messages asked for that have not arrived since."""
        return [NAMES[m] for m in WANTED_HZ if m in self._asked and not self._heard.get(m)]

    def tick(self, now_s: float) -> None:
        if not reached(now_s, self.deadline_s):
            return
        self.deadline_s = now_s + CHECK_PERIOD_S
        for msg_id in WANTED_HZ:
            if self._heard.get(msg_id):
                self._heard[msg_id] = False        # it must come again by the next check
                self._asked[msg_id] = 1
                continue
            if self._asked.get(msg_id, 0) >= WARN_AFTER and msg_id not in self._warned:
                self._warned.add(msg_id)
                self._out.warn(f"the vehicle sends no {NAMES[msg_id]} although asked "
                               f"{self._asked[msg_id]} times at {WANTED_HZ[msg_id]:g} Hz "
                               f"(SET_MESSAGE_INTERVAL); see docs/lab.md, stream rates", now_s)
            self._ask(msg_id, again=True)

    def _ask(self, msg_id: int, again: bool = False) -> None:
        rate = WANTED_HZ[msg_id]
        # param1 message id, param2 interval in microseconds (MAV_CMD_SET_MESSAGE_INTERVAL)
        self._exchange.post(MavCmd.SET_MESSAGE_INTERVAL, (float(msg_id), 1e6 / rate))
        if again and self._ardupilot and msg_id in DATA_STREAM_OF:
            self._out.queue(self._mav.encode_request_data_stream(
                DATA_STREAM_OF[msg_id], max(1, round(rate))))
        self._asked[msg_id] = self._asked.get(msg_id, 0) + 1
