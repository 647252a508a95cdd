"""The simulated room: obstacles (static or moving), wind, the mocap model, collisions.

Pure and deterministic; time is an argument (seconds since the simulator started).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mocapnav.core.avoidance import clearance_m
from mocapnav.core.checked import Checked, num
from mocapnav.core.types import Obstacle


@dataclass(frozen=True, slots=True)
class ObstacleSpec:
    """A box: static at ``path_m[0]`` or moving back and forth along ``path_m`` at
    ``speed_mps`` (world frame, metres)."""

    name: str
    size_m: tuple[float, float]
    path_m: tuple[tuple[float, float], ...]
    speed_mps: float = 0.0
    yaw_w_rad: float = 0.0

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


@dataclass(frozen=True, slots=True)
class MocapParams(Checked):
    rate_hz: float = num(120.0, ge=100, le=360)
    latency_s: float = num(0.005, ge=0)
    latency_jitter_s: float = num(0.001, ge=0)
    pos_noise_m: float = num(0.00015, ge=0)
    pos_bias_sigma_m: float = num(0.0001, ge=0)
    pos_bias_tau_s: float = num(1.0, gt=0)
    yaw_noise_rad: float = num(0.001, ge=0)
    burst_p_lose: float = num(0.0, ge=0, le=1)      # random occlusion chain, per frame (0: off)
    burst_p_recover: float = num(0.2, gt=0, le=1)
    outlier_p: float = num(0.0, ge=0, le=1)         # rare jumps per frame (0: off)
    outlier_m: float = num(0.5, ge=0)


@dataclass(frozen=True, slots=True)
class WindParams(Checked):
    """Ornstein-Uhlenbeck wind per horizontal axis (world frame)."""

    sigma_mps: float = num(0.1, ge=0)
    tau_s: float = num(2.0, gt=0)
    mean_w_mps: tuple[float, float] = num((0.0, 0.0))


class OrnsteinUhlenbeck:
    """Exact discretisation of an OU process per axis: x' = -x / tau + noise, stationary
    standard deviation ``sigma``."""

    def __init__(self, sigma: float, tau_s: float, n: int, rng: np.random.Generator) -> None:
        self.sigma, self.tau_s, self.rng = sigma, tau_s, rng
        self.x = np.zeros(n) if sigma <= 0.0 else rng.normal(0.0, sigma, n)

    def step(self, dt_s: float) -> np.ndarray:
        if self.sigma <= 0.0 or dt_s <= 0.0:
            return self.x
        a = math.exp(-dt_s / self.tau_s)
        self.x = a * self.x + self.sigma * math.sqrt(1.0 - a * a) * self.rng.standard_normal(
            self.x.shape[0])
        return self.x


@dataclass
class CollisionMonitor:
    """Ground truth clearance of the hull to every obstacle; counts contacts (rising edges)."""

    hull_radius_m: float = 0.3
    collisions: int = 0
    min_clearance_m: float = math.inf
    _in_contact: set[str] = field(default_factory=set)
    events: list[tuple[float, str]] = field(default_factory=list)

    def check(self, t_s: float, x: float, y: float, obstacles: Sequence[Obstacle]) -> None:
        for ob in obstacles:
            c = clearance_m(x, y, ob, self.hull_radius_m)
            self.min_clearance_m = min(self.min_clearance_m, c)
            if c < 0.0:
                if ob.name not in self._in_contact:
                    self._in_contact.add(ob.name)
                    self.collisions += 1
                    self.events.append((t_s, ob.name))
            else:
                self._in_contact.discard(ob.name)
