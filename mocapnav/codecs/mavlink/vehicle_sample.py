"""ATTITUDE and LOCAL_POSITION_NED as the core's :class:`~mocapnav.core.types.VehicleSample`.

The decoders (:mod:`mocapnav.codecs.mavlink.events`) have already turned the wire's NED/FRD
into ENU/FLU: ``Attitude`` carries the ZYX Euler angles of the FLU body in the vehicle's ENU
local frame and the FLU body rates, ``LocalPosition`` the position and velocity in that ENU
frame. One message is one sample, each with only the parts its message carries:

- ATTITUDE -> ``roll_pitch_yaw_rad`` (roll + right side down, pitch + nose down, yaw + counter-
  clockwise from east) and ``rates_b_flu_radps``;
- LOCAL_POSITION_NED -> ``v_b_flu_mps``: the ENU velocity turned into the heading frame by the
  newest ATTITUDE's yaw (x forward, y left, z the climb rate, as the AR.Drone's optical flow
  is; none before an ATTITUDE came), and ``altitude_m``: the local frame's up coordinate (m,
  above the vehicle's EKF origin, not above what is below it).

The newest LOCAL_POSITION_NED is also kept whole (:attr:`VehicleSamples.own`: its arrival
time, the position in the ENU local frame and the heading-frame velocity) for the check of the
vehicle's own motion against the mocap (core/agreement.py).

``t_vehicle_s`` is the message's ``time_boot_ms`` in seconds. HIGHRES_IMU / SCALED_IMU are not
asked for (the session's telemetry requests do not include them), so no sample carries a
specific force yet.
"""

from __future__ import annotations

import math

from mocapnav.codecs.mavlink.events import Attitude, LocalPosition
from mocapnav.core.types import VehicleSample


def heading_frame_of_enu(v_enu_mps: tuple[float, float, float], yaw_enu_rad: float
                         ) -> tuple[float, float, float]:
    """An ENU vector (m/s) in the heading frame of yaw ``yaw_enu_rad`` (x forward, y left, z
    up): ``Rz(yaw)^T v``."""
    c, s = math.cos(yaw_enu_rad), math.sin(yaw_enu_rad)
    return (c * v_enu_mps[0] + s * v_enu_mps[1], -s * v_enu_mps[0] + c * v_enu_mps[1],
            v_enu_mps[2])


class VehicleSamples:
    """Turns the target vehicle's ATTITUDE and LOCAL_POSITION_NED into samples, kept until
    :meth:`take` (the link hands them on after every session call)."""

    def __init__(self) -> None:
        self._yaw_enu_rad: float | None = None
        self._new: list[VehicleSample] = []
        self.own: tuple[float, tuple[float, float, float], tuple[float, float, float]] | None
        self.own = None
        """The newest LOCAL_POSITION_NED after an ATTITUDE: (arrival time s, daemon clock;
        position m, ENU local frame; velocity m/s, heading frame FLU)."""

    def on_message(self, msg: object, now_s: float) -> None:
        """One decoded message of the target system, received at ``now_s`` (daemon clock)."""
        if isinstance(msg, Attitude):
            self._yaw_enu_rad = msg.yaw_w_rad
            self._new.append(VehicleSample(
                now_s, (msg.roll_rad, msg.pitch_rad, msg.yaw_w_rad),
                rates_b_flu_radps=msg.omega_b_radps, t_vehicle_s=msg.t_boot_s))
        elif isinstance(msg, LocalPosition):
            yaw = self._yaw_enu_rad
            v_h = None if yaw is None else heading_frame_of_enu(msg.v_w_mps, yaw)
            self._new.append(VehicleSample(now_s, v_b_flu_mps=v_h, altitude_m=msg.p_w_m[2],
                                           t_vehicle_s=msg.t_boot_s))
            if v_h is not None:
                self.own = (now_s, msg.p_w_m, v_h)

    def take(self) -> list[VehicleSample]:
        """The samples made since the last call, oldest first."""
        new, self._new = self._new, []
        return new
