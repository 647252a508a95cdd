"""The simulated autopilots' parameters: a small table of each firmware's real names, types and
units, and how each one reads and drives the vehicle model (ArduCopter's table, with its real
defaults, is :mod:`.arducopter_params`).

Several drive the model (MIS_TAKEOFF_ALT the takeoff altitude, MPC_XY_VEL_MAX the speed limit,
COM_OF_LOSS_T the offboard loss time, ...); the others are plain stored values a ground station
may read and write. Integers travel bytewise for PX4 and cast for ArduPilot (as
AUTOPILOT_VERSION announces: MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE / _C_CAST).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import param_from_wire
from mocapnav.sim.model.multicopter import MulticopterDynamics

_INT32, _REAL32 = mavcommon.MAV_PARAM_TYPE_INT32, mavcommon.MAV_PARAM_TYPE_REAL32
_INT8, _INT16 = mavcommon.MAV_PARAM_TYPE_INT8, mavcommon.MAV_PARAM_TYPE_INT16


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One autopilot parameter: name, MAV_PARAM_TYPE, and how it reads and drives the model
    (``field`` of :class:`~mocapnav.sim.model.multicopter.MulticopterParams`, times ``scale``
    = the parameter's unit; None: a plain stored value with ``default``)."""

    name: str
    param_type: int
    default: float = 0.0
    field: str | None = None
    scale: float = 1.0
    boot: bool = False
    """A ``field`` parameter whose ``default`` is the firmware's: the model takes it at
    boot (False: the model's own value stands until a PARAM_SET)."""


PX4_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("COM_ARM_WO_GPS", _INT32, 1),
    ParamSpec("COM_DISARM_LAND", _REAL32, field="disarm_after_landing_s"),
    ParamSpec("COM_DISARM_PRFLT", _REAL32, field="disarm_preflight_s"),
    ParamSpec("COM_OBL_RC_ACT", _INT32, field="offboard_loss_lands"),   # 4 Land, 5 Hold
    ParamSpec("COM_OF_LOSS_T", _REAL32, field="offboard_loss_s"),
    ParamSpec("COM_RC_IN_MODE", _INT32, 4),                             # 4: no RC
    ParamSpec("EKF2_EV_CTRL", _INT32, 15),                              # hpos|vpos|vel|yaw
    ParamSpec("EKF2_EV_DELAY", _REAL32, 0.0),
    ParamSpec("EKF2_EVP_GATE", _REAL32, 5.0),                           # SD (vision_fusion)
    ParamSpec("EKF2_EVP_NOISE", _REAL32, 0.1),                          # m
    ParamSpec("EKF2_HGT_REF", _INT32, 3),                               # 3: vision
    ParamSpec("MC_YAWRATE_MAX", _REAL32, field="yaw_rate_max_radps", scale=math.pi / 180),
    ParamSpec("MIS_TAKEOFF_ALT", _REAL32, field="takeoff_altitude_m"),
    ParamSpec("MPC_LAND_SPEED", _REAL32, field="land_speed_mps"),
    ParamSpec("MPC_TKO_SPEED", _REAL32, field="takeoff_speed_mps"),
    ParamSpec("MPC_XY_VEL_MAX", _REAL32, field="v_max_xy_mps"),
    ParamSpec("MPC_Z_VEL_MAX_DN", _REAL32, field="v_max_down_mps"),
    ParamSpec("MPC_Z_VEL_MAX_UP", _REAL32, field="v_max_up_mps"),
    ParamSpec("MAV_SYS_ID", _INT32, 1),
    ParamSpec("SYS_AUTOSTART", _INT32, 4001),                           # SITL x500
)
"""A small, real PX4 parameter table (names, types and units as PX4 v1.14 has them)."""



_LOSS_ACTION_LAND, _LOSS_ACTION_HOLD = 4.0, 5.0
"""COM_OBL_RC_ACT's values for the two offboard-loss actions the model has."""


class ParamTable:
    """One autopilot's parameters over ``vehicle``: sorted by name (the index a ground
    station's PARAM_REQUEST_LIST sees), read in their own units, set from the wire."""

    def __init__(self, specs: tuple[ParamSpec, ...], vehicle: MulticopterDynamics, *,
                 bytewise: bool, boot_values: Mapping[str, float] | None = None) -> None:
        """``boot_values``: parameters set before boot (a lab's parameter file), by name."""
        self.vehicle = vehicle
        self.bytewise = bytewise
        self._specs = {s.name: s for s in specs}
        self.names = sorted(self._specs)
        self._stored = {s.name: float(s.default) for s in specs if not s.field}
        for s in specs:
            if s.field and s.boot:
                self.vehicle.set_params(**{s.field: s.default * s.scale})
        for name, value in (boot_values or {}).items():
            spec = self._specs[name]
            if spec.field is None:
                self._stored[name] = float(value)
            else:
                self.vehicle.set_params(**{spec.field: float(value) * spec.scale})

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __len__(self) -> int:
        return len(self.names)

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def stored(self, name: str, default: float) -> float:
        """A plain stored parameter's value (``default`` when this table has no such name)."""
        return self._stored.get(name, default)

    def value(self, name: str) -> float:
        """The parameter's current value in its own unit."""
        spec = self._specs[name]
        if spec.field is None:
            return self._stored[name]
        raw = getattr(self.vehicle.p, spec.field)
        if spec.field == "offboard_loss_lands":
            return _LOSS_ACTION_LAND if raw else _LOSS_ACTION_HOLD
        return float(raw) / spec.scale

    def wire_value(self, name: str) -> float:
        """What PARAM_VALUE carries: integers rounded (the codec packs or casts them)."""
        value = self.value(name)
        return value if self._specs[name].param_type == _REAL32 else float(round(value))

    def set_from_wire(self, name: str, wire: float) -> bool:
        """PARAM_SET: True if the value was taken; a non-finite or out-of-range value leaves
        the old one standing (both firmwares then answer with the unchanged value)."""
        spec = self._specs[name]
        value = float(param_from_wire(wire, spec.param_type, bytewise=self.bytewise))
        if not math.isfinite(value):
            return False
        try:
            if spec.field is None:
                self._stored[spec.name] = value
            elif spec.field == "offboard_loss_lands":
                self.vehicle.set_params(offboard_loss_lands=round(value) == 4)
            else:
                self.vehicle.set_params(**{spec.field: value * spec.scale})
        except (ValueError, TypeError):
            return False
        return True
