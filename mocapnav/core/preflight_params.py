"""The preflight gate's and the checks in the air's parameters (:mod:`mocapnav.core.preflight`),
apart from the checks so that the config can check them without the vehicle's response model
and the watchdog envelope those import."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mocapnav.core.checked import LENGTH_MAX_M, Checked, num


@dataclass(frozen=True, slots=True)
class PreflightParams(Checked):
    """Seconds, metres, hertz, percent, radians."""

    enabled: bool = True
    window_s: float = num(1.0, ge=0.1, le=60.0)
    rate_min_hz: float = num(20.0, gt=0, le=10_000)
    steady_m: float = num(0.05, gt=0, le=LENGTH_MAX_M)
    floor_z_max_m: float = num(0.3, gt=0, le=LENGTH_MAX_M)
    battery_takeoff_pct: float = num(30.0, ge=0, le=100)
    climb_check_m: float = num(0.3, gt=0, le=LENGTH_MAX_M)
    heading_tolerance_rad: float = num(math.radians(30.0), gt=0, le=math.pi)
    heading_check_m: float = num(0.3, gt=0, le=LENGTH_MAX_M)
    heading_min_mps: float = num(0.2, gt=0, le=20.0)
