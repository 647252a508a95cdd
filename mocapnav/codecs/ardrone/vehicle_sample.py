"""A navdata packet as the core's :class:`~mocapnav.core.types.VehicleSample`.

Navdata is in the drone's conventions (body front-right-down, theta + nose up, psi +
clockwise); the sample is REP 103 (body front-left-up, yaw + counter-clockwise), so every y and
z component changes sign, and so do pitch and yaw.
"""

from __future__ import annotations

from mocapnav.codecs.ardrone.navdata import NavdataPacket
from mocapnav.core.types import VehicleSample


def _flu(v: tuple[float, float, float]) -> tuple[float, float, float]:
    return (v[0], -v[1], -v[2])


def vehicle_sample_of(packet: NavdataPacket, t_s: float) -> VehicleSample:
    """What ``packet``, received at ``t_s`` (the daemon's clock, s), says about the drone.

    Attitude from the demo option; rates and specific force from the physical measures;
    velocity from the vision option's optical flow when present (the measurement itself), else
    the demo option's estimate; altitude from the altitude option's raw ultrasound reading when
    present, else the demo option's; the drone's own time from the time option."""
    demo, phys, vision, alt = packet.demo, packet.phys, packet.vision, packet.altitude
    velocity = vision.v_b_frd_mps if vision is not None else (
        demo.v_b_frd_mps if demo is not None else None)
    altitude = alt.altitude_raw_m if alt is not None else (
        demo.altitude_m if demo is not None else None)
    return VehicleSample(
        t_s=t_s,
        roll_pitch_yaw_rad=None if demo is None else (demo.phi_rad, -demo.theta_rad,
                                                      -demo.psi_rad),
        rates_b_flu_radps=None if phys is None else _flu(phys.rates_b_frd_radps),
        specific_force_b_flu_mps2=None if phys is None else _flu(phys.specific_force_b_frd_mps2),
        v_b_flu_mps=None if velocity is None else _flu(velocity),
        altitude_m=altitude,
        t_vehicle_s=None if packet.time is None else packet.time.drone_time_s,
    )
