"""SET_POSITION_TARGET_LOCAL_NED as each firmware reads it: which masks and frames it flies, and
the target it hands the vehicle model.

Velocity (+ yaw or yaw rate), position (+ yaw or yaw rate) and position + velocity
feed-forward. PX4 takes LOCAL_NED and BODY_NED (velocity only; the yaw stays absolute), as
its mavlink_receiver does (src/modules/mavlink/mavlink_receiver.cpp
handle_message_set_position_target_local_ned); ArduCopter LOCAL_NED, LOCAL_OFFSET_NED,
BODY_NED and BODY_OFFSET_NED (body yaw relative; ArduCopter/GCS_Mavlink.cpp
handle_message_set_position_target_local_ned). Other masks and frames are ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import VelocitySetpoint
from mocapnav.core.frames import body_to_world_xy, wrap_to_pi
from mocapnav.sim.model.multicopter import MulticopterDynamics

_M = mavcommon
_TM = 0x0007, 0x0038, 0x01C0   # position, velocity, acceleration bits of the type_mask
_YAW_IGNORE, _YAW_RATE_IGNORE, _FORCE = 0x0400, 0x0800, 0x0200
_PX4_FRAMES = frozenset({_M.MAV_FRAME_LOCAL_NED, _M.MAV_FRAME_BODY_NED})
_APM_FRAMES = frozenset({_M.MAV_FRAME_LOCAL_NED, _M.MAV_FRAME_LOCAL_OFFSET_NED,
                         _M.MAV_FRAME_BODY_NED, _M.MAV_FRAME_BODY_OFFSET_NED})
_BODY = frozenset({_M.MAV_FRAME_BODY_NED, _M.MAV_FRAME_BODY_OFFSET_NED})


@dataclass(frozen=True, slots=True)
class Reading:
    """What of a setpoint the firmware flies."""

    use_p: bool
    use_v: bool
    body: bool


def read_setpoint(sp: VelocitySetpoint, *, ardupilot: bool) -> Reading | None:
    """How the firmware reads ``sp``'s mask and frame (None: it ignores the message)."""
    mask = sp.type_mask
    use_p = mask & _TM[0] == 0
    use_v = mask & _TM[1] == 0
    use_a = mask & _TM[2] != _TM[2]
    frames = _APM_FRAMES if ardupilot else _PX4_FRAMES
    body = sp.frame in _BODY
    partial = mask & _TM[0] not in (0, _TM[0]) or mask & _TM[1] not in (0, _TM[1])
    if (sp.frame not in frames or partial or (use_a and mask & _FORCE)
            or not (use_p or use_v) or (use_a and not (use_p or use_v))):
        return None
    if not ardupilot and body:
        use_p = False                 # PX4 ignores a position in BODY_NED
        if not use_v:
            return None
    return Reading(use_p, use_v, body)


def fly_setpoint(vehicle: MulticopterDynamics, sp: VelocitySetpoint, how: Reading, t_s: float,
                 *, ardupilot: bool) -> None:
    """Hand ``vehicle`` the target ``sp`` read as ``how``, at simulator time ``t_s``."""
    v = vehicle
    mask = sp.type_mask
    body = how.body
    yaw = math.nan
    if not mask & _YAW_IGNORE:
        if body and ardupilot:
            yaw = wrap_to_pi(v.yaw_w_rad + sp.yaw_w_rad)          # relative
        elif body:
            yaw = wrap_to_pi(math.pi / 2 + sp.yaw_w_rad)          # PX4: absolute NED yaw
        else:
            yaw = sp.yaw_w_rad
    rate = 0.0 if mask & _YAW_RATE_IGNORE else sp.yaw_rate_radps
    vel = (0.0, 0.0, 0.0)
    if how.use_v:
        if body:
            assert sp.v_b_mps is not None
            bx, by, bz = sp.v_b_mps
            wx, wy = body_to_world_xy(bx, by, v.yaw_w_rad)
            vel = (wx, wy, bz)
        else:
            assert sp.v_w_mps is not None
            vel = sp.v_w_mps
    if not how.use_p:
        v.receive_velocity(t_s, v_w_mps=vel, yaw_rate_radps=rate, yaw_w_rad=yaw)
        return
    assert sp.p_w_m is not None
    px, py, pz = sp.p_w_m
    if body:
        px, py = body_to_world_xy(px, py, v.yaw_w_rad)
    if sp.frame != _M.MAV_FRAME_LOCAL_NED:           # offsets from where it is
        px, py, pz = px + v.x_w_m, py + v.y_w_m, pz + v.z_w_m
    v.receive_position(t_s, (px, py, pz), v_ff_w_mps=vel, yaw_w_rad=yaw, yaw_rate_radps=rate)
