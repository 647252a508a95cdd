"""The simulated autopilots' MAVLink side, sans-I/O: :class:`SimAutopilot` is fed datagrams
and the time and returns datagrams; the asyncio UDP server around it is
:mod:`mocapnav.sim.servers.mavlink`."""

from mocapnav.sim.autopilot.autopilot import (
    CLIENT_TIMEOUT_S,
    MAX_CLIENTS,
    Datagram,
    EndpointStats,
    SimAutopilot,
)
from mocapnav.sim.autopilot.arducopter_params import ARDUPILOT_PARAMS, LAB_PARAMS
from mocapnav.sim.autopilot.params import PX4_PARAMS, ParamSpec, ParamTable
from mocapnav.sim.autopilot.streams import MAX_SLEEP_S, StreamSchedule
from mocapnav.sim.autopilot.telemetry import (
    ARDUPILOT_CAPABILITIES,
    DEFAULT_RATES_HZ,
    MSG_LOCAL_POSITION_NED,
    PX4_CAPABILITIES,
    PX4_SITL_ORIGIN,
    Telemetry,
)

__all__ = ["ARDUPILOT_CAPABILITIES", "ARDUPILOT_PARAMS", "CLIENT_TIMEOUT_S", "DEFAULT_RATES_HZ",
           "LAB_PARAMS",
           "MAX_CLIENTS", "MAX_SLEEP_S", "MSG_LOCAL_POSITION_NED", "PX4_CAPABILITIES",
           "PX4_PARAMS", "PX4_SITL_ORIGIN", "Datagram", "EndpointStats", "ParamSpec",
           "ParamTable", "SimAutopilot", "StreamSchedule", "Telemetry"]
