"""The simulated ArduCopter's parameters: ArduCopter 4.5's names, types and defaults for every
parameter docs/lab.md or mocapnav touches, the ones that drive the model, and the stream
rates of the ports (``SRn_*``); plus :data:`LAB_PARAMS`, what docs/lab.md tells a lab to set,
with which the simulated vehicle boots (as the real SITL it was compared with was started
with exactly those).

Each default is ArduPilot's own, from the ``var_info`` table that declares it (cited beside
it); units as ArduPilot has them (cm, cm/s). A parameter that drives the model (``field``)
sets it at boot from its default, so the simulated vehicle flies with ArduCopter's speeds.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.sim.autopilot.params import ParamSpec

_INT8, _INT16 = mavcommon.MAV_PARAM_TYPE_INT8, mavcommon.MAV_PARAM_TYPE_INT16
_INT32, _REAL32 = mavcommon.MAV_PARAM_TYPE_INT32, mavcommon.MAV_PARAM_TYPE_REAL32

STREAM_GROUPS = ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1",
                 "EXTRA2", "EXTRA3", "PARAMS", "ADSB")
"""GCS_Common.cpp ``GCS_MAVLINK_Parameters::var_info``: SRn_<group>, AP_Int16, default 0
(``streamRates[i]``, 0): nothing streams until asked."""

SERIAL_PORTS = 4
"""SR0..SR3: the USB/console port and TELEM1-3 (ArduCopter SITL serves SERIAL0 on TCP
5760, the port the simulator plays)."""

_STREAMS = tuple(ParamSpec(f"SR{n}_{g}", _INT16, 0) for n in range(SERIAL_PORTS)
                 for g in STREAM_GROUPS)

ARDUPILOT_PARAMS: tuple[ParamSpec, ...] = (
    # libraries/AP_Arming/AP_Arming.cpp: "CHECK", default ARMING_CHECK_ALL (1)
    ParamSpec("ARMING_CHECK", _INT32, 1),
    # libraries/AP_NavEKF/AP_NavEKF_Source.cpp var_info: POSXY GPS (3), VELXY GPS (3),
    # POSZ BARO (1), VELZ GPS (3), YAW COMPASS (1)
    ParamSpec("EK3_SRC1_POSXY", _INT8, 3),
    ParamSpec("EK3_SRC1_POSZ", _INT8, 1),
    ParamSpec("EK3_SRC1_VELXY", _INT8, 3),
    ParamSpec("EK3_SRC1_VELZ", _INT8, 3),
    ParamSpec("EK3_SRC1_YAW", _INT8, 1),
    # libraries/AP_NavEKF3/AP_NavEKF3.cpp: POS_I_GATE and HGT_I_GATE 500 (5 sd, in percent)
    ParamSpec("EK3_POS_I_GATE", _INT16, 500),
    ParamSpec("EK3_HGT_I_GATE", _INT16, 500),
    # libraries/AP_GPS/AP_GPS_Params.cpp "TYPE": HAL_GPS1_TYPE_DEFAULT, 1 (Auto); 4.5 name
    ParamSpec("GPS1_TYPE", _INT8, 1),
    # libraries/AP_Compass/AP_Compass.cpp "USE", "USE2", "USE3": 1
    ParamSpec("COMPASS_USE", _INT8, 1),
    ParamSpec("COMPASS_USE2", _INT8, 1),
    ParamSpec("COMPASS_USE3", _INT8, 1),
    # libraries/AP_VisualOdom/AP_VisualOdom.cpp "TYPE" 0 (None), "POS_X/Y/Z" 0 m
    ParamSpec("VISO_TYPE", _INT8, 0),
    ParamSpec("VISO_POS_X", _REAL32, 0.0),
    ParamSpec("VISO_POS_Y", _REAL32, 0.0),
    ParamSpec("VISO_POS_Z", _REAL32, 0.0),
    # libraries/AP_VisualOdom/AP_VisualOdom.cpp "POS_M_NSE" 0.2 m
    ParamSpec("VISO_POS_M_NSE", _REAL32, 0.2),
    # ArduCopter/Parameters.cpp: FS_EKF_ACTION FS_EKF_ACTION_DEFAULT (1, Land), FS_EKF_THRESH
    # FS_EKF_THRESHOLD_DEFAULT (0.8), FRAME_CLASS 0 (Undefined), SYSID_THISMAV 1,
    # PILOT_TKOFF_ALT PILOT_TKOFF_ALT_DEFAULT (0 cm: the pilot's take-off; NAV_TAKEOFF
    # carries its own altitude), DISARM_DELAY AUTO_DISARMING_DELAY (10 s),
    # GUID_TIMEOUT 3 s, LAND_SPEED LAND_SPEED (50 cm/s)
    ParamSpec("FS_EKF_ACTION", _INT8, 1),
    ParamSpec("FS_EKF_THRESH", _REAL32, 0.8),
    ParamSpec("FRAME_CLASS", _INT8, 0),
    ParamSpec("SYSID_THISMAV", _INT16, 1),
    ParamSpec("PILOT_TKOFF_ALT", _REAL32, 0.0),
    ParamSpec("DISARM_DELAY", _INT8, 10, field="disarm_preflight_s", boot=True),
    ParamSpec("GUID_TIMEOUT", _REAL32, 3.0, field="offboard_loss_s", boot=True),
    ParamSpec("LAND_SPEED", _INT16, 50, field="land_speed_mps", scale=0.01, boot=True),
    # libraries/AC_WPNav/AC_WPNav.cpp: WPNAV_WP_SPEED (1000 cm/s), WPNAV_WP_SPEED_UP
    # (250 cm/s), WPNAV_WP_SPEED_DOWN (150 cm/s)
    ParamSpec("WPNAV_SPEED", _REAL32, 1000.0, field="v_max_xy_mps", scale=0.01, boot=True),
    ParamSpec("WPNAV_SPEED_DN", _REAL32, 150.0, field="v_max_down_mps", scale=0.01, boot=True),
    ParamSpec("WPNAV_SPEED_UP", _REAL32, 250.0, field="v_max_up_mps", scale=0.01, boot=True),
    *_STREAMS,
)
"""The simulated ArduCopter's table (a real one has about 1340 parameters)."""

LAB_PARAMS: Mapping[str, float] = MappingProxyType({
    "VISO_TYPE": 1,          # MAVLink vision
    "EK3_SRC1_POSXY": 6,     # ExternalNav
    "EK3_SRC1_POSZ": 6,
    "EK3_SRC1_VELXY": 0,     # None: mocapnav sends no velocity
    "EK3_SRC1_VELZ": 0,
    "EK3_SRC1_YAW": 6,
    "GPS1_TYPE": 0,
    "COMPASS_USE": 0,
    "COMPASS_USE2": 0,
    "COMPASS_USE3": 0,
})
"""docs/lab.md's ArduPilot table (tests/cli/test_docs_agree.py keeps the two equal): the
simulated ArduCopter boots with these set, the rest at ArduPilot's defaults."""
