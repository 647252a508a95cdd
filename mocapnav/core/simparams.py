"""The simulated world's parameters, as plain validated dataclasses: the vehicle model's
constants, the mocap cameras, the wind, obstacles and occlusions.

``config.py`` and ``mission.py`` fill them in from YAML; the simulator's pure model
(``sim/model/``) reads them and so needs neither the config nor YAML. Units are in the names;
the model behind them is docs/simulator.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from mocapnav.core.checked import (
    DAY_S,
    DELAY_MAX_S,
    GAIN_MAX,
    LENGTH_MAX_M,
    PERIOD_MIN_S,
    RATE_MAX_RADPS,
    ROOM_Z_M,
    SPEED_MAX_MPS,
    Checked,
    num,
)
from mocapnav.core.types import Obstacle


@dataclass(frozen=True, slots=True)
class VehicleParams(Checked):
    """AR.Drone model constants (docs/simulator.md); SI units in the names."""

    tilt_max_rad: float = num(0.209, gt=0, lt=math.pi / 2)
    vz_max_mps: float = num(0.7, gt=0, le=SPEED_MAX_MPS)
    yaw_rate_max_radps: float = num(1.75, gt=0, le=RATE_MAX_RADPS)
    tau_tilt_s: float = num(0.10, ge=PERIOD_MIN_S, le=DAY_S)
    tau_vz_s: float = num(0.71, ge=PERIOD_MIN_S, le=DAY_S)
    tau_yaw_s: float = num(0.10, ge=PERIOD_MIN_S, le=DAY_S)
    drag_per_s: float = num(0.58, ge=0, le=GAIN_MAX)
    command_delay_s: float = num(0.10, ge=0, le=DELAY_MAX_S)
    hover_brake_s: float = num(0.5, ge=PERIOD_MIN_S, le=DAY_S)
    hover_bias_mps: float = num(0.03, ge=0, le=SPEED_MAX_MPS)
    hover_bias_period_s: float = num(5.0, ge=PERIOD_MIN_S, le=DAY_S)
    hover_noise_mps: float = num(0.05, ge=0, le=SPEED_MAX_MPS)
    takeoff_altitude_m: float = num(0.8, gt=0, le=ROOM_Z_M)
    land_speed_mps: float = num(0.5, gt=0, le=SPEED_MAX_MPS)
    altitude_max_m: float = num(3.0, gt=0, le=ROOM_Z_M)
    link_timeout_s: float = num(2.0, gt=0, le=DAY_S)
    battery_drain_pct_per_s: float = num(0.083333, ge=0, le=100)   # about 20 minutes of flight
    substep_s: float = num(0.01, ge=PERIOD_MIN_S, le=DAY_S)   # AR.Drone: longest exact step


@dataclass(frozen=True, slots=True)
class MocapParams(Checked):
    rate_hz: float = num(120.0, ge=100, le=360)
    latency_s: float = num(0.005, ge=0, le=DELAY_MAX_S)
    latency_jitter_s: float = num(0.001, ge=0, le=DELAY_MAX_S)
    pos_noise_m: float = num(0.00015, ge=0, le=LENGTH_MAX_M)
    pos_bias_sigma_m: float = num(0.0001, ge=0, le=LENGTH_MAX_M)
    pos_bias_tau_s: float = num(1.0, ge=PERIOD_MIN_S, le=DAY_S)
    yaw_noise_rad: float = num(0.001, ge=0, le=math.pi)
    burst_p_lose: float = num(0.0, ge=0, le=1)      # random occlusion chain, per frame (0: off)
    burst_p_recover: float = num(0.2, gt=0, le=1)
    outlier_p: float = num(0.0, ge=0, le=1)         # rare jumps per frame (0: off)
    outlier_m: float = num(0.5, ge=0, le=LENGTH_MAX_M)
    # faults of a lab's set-up, for testing the daemon's checks: the simulated Motive streams
    # with this up axis (null: as the daemon's mocap.up_axis expects), and the drone's rigid
    # body is defined with its x axis this far off the nose (counter-clockwise, degrees)
    stream_up_axis: Literal["y", "z"] | None = None
    body_yaw_offset_deg: float = num(0.0, ge=-180, le=180)


@dataclass(frozen=True, slots=True)
class WindParams(Checked):
    """Ornstein-Uhlenbeck wind per horizontal axis (world frame)."""

    sigma_mps: float = num(0.1, ge=0, le=SPEED_MAX_MPS)
    tau_s: float = num(2.0, ge=PERIOD_MIN_S, le=DAY_S)
    mean_w_mps: tuple[float, float] = num((0.0, 0.0), ge=-SPEED_MAX_MPS, le=SPEED_MAX_MPS)



@dataclass(frozen=True, slots=True)
class ObstacleSpec:
    """A box: static at ``path_m[0]`` or moving back and forth along ``path_m`` at
    ``speed_mps`` (world frame, metres); with ``stops``, along it once, then still at its
    last point."""

    name: str
    size_m: tuple[float, float]
    path_m: tuple[tuple[float, float], ...]
    speed_mps: float = 0.0
    yaw_w_rad: float = 0.0
    stops: bool = False

    @property
    def still_at_end(self) -> bool:
        """It ends still: it never moves, or it stops at the end of its path."""
        return len(self.path_m) == 1 or self.speed_mps <= 0.0 or self.stops

    def at(self, t_s: float) -> Obstacle:
        return Obstacle(self.name, self.position(t_s), self.size_m, self.yaw_w_rad)

    def position(self, t_s: float) -> tuple[float, float]:
        pts = self.path_m
        if len(pts) == 1 or self.speed_mps <= 0.0:
            return pts[0]
        legs = [math.dist(a, b) for a, b in zip(pts, pts[1:])]
        length = sum(legs)
        if length <= 0.0:
            return pts[0]
        if self.stops:
            s = min(self.speed_mps * max(0.0, t_s), length)
        else:
            s = math.fmod(self.speed_mps * max(0.0, t_s), 2.0 * length)
            if s > length:  # ping-pong: come back along the same path
                s = 2.0 * length - s
        for (a, b), leg in zip(zip(pts, pts[1:]), legs):
            if s <= leg or leg == legs[-1]:
                f = 0.0 if leg == 0.0 else min(1.0, s / leg)
                return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
            s -= leg
        return pts[-1]


@dataclass(frozen=True, slots=True)
class Occlusion:
    """The drone's rigid body is lost from ``start_s`` for ``duration_s`` (seconds since the
    simulator started). ``mode`` "absent": missing from the frame; "untracked": present with
    the tracking-valid flag cleared, as Motive does."""

    start_s: float
    duration_s: float
    mode: str = "absent"

    def covers(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.start_s + self.duration_s
