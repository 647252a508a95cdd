"""The simulated room: obstacles (static or moving), wind, the mocap model, collisions.

Pure and deterministic; time is an argument (seconds since the simulator started).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mocapnav.core.avoidance import clearance_m
from mocapnav.core.types import Obstacle


class OrnsteinUhlenbeck:
    """Exact discretisation of an OU process per axis: x' = -x / tau + noise, stationary
    standard deviation ``sigma``. The state is a list of Python floats (numpy's per-call cost
    on a 2- or 3-vector was most of a step; the arithmetic is the same, bit for bit)."""

    def __init__(self, sigma: float, tau_s: float, n: int, rng: np.random.Generator) -> None:
        self.sigma, self.tau_s, self.rng = sigma, tau_s, rng
        self.x: list[float] = [0.0] * n if sigma <= 0.0 else rng.normal(0.0, sigma, n).tolist()
        self._dt_s = math.nan
        self._a = self._k = 0.0
        self._normals = np.empty(n)   # step's draws, into the same array each time

    def draws(self, dt_s: float) -> int:
        """How many standard normal draws :meth:`step` takes for ``dt_s`` (0 or the axes)."""
        return 0 if self.sigma <= 0.0 or dt_s <= 0.0 else len(self.x)

    def step(self, dt_s: float) -> list[float]:
        if self.sigma <= 0.0 or dt_s <= 0.0:
            return self.x
        # standard_normal(n) and standard_normal(out=) of an n-array draw the same normals
        return self.step_with(dt_s, self.rng.standard_normal(out=self._normals).tolist())

    def step_with(self, dt_s: float, noise: Sequence[float]) -> list[float]:
        """:meth:`step` with its :meth:`draws` standard normals drawn by the caller (one
        generator call for them and the caller's own: numpy's normals come off the stream one
        after another, so the values are the same). ``noise`` may be longer: its first
        normals are taken, one per axis."""
        if not noise:
            return self.x
        if dt_s != self._dt_s:
            a = math.exp(-dt_s / self.tau_s)
            self._dt_s, self._a, self._k = dt_s, a, self.sigma * math.sqrt(1.0 - a * a)
        a, k = self._a, self._k
        x = self.x
        if len(x) == 2:
            self.x = x = [a * x[0] + k * noise[0], a * x[1] + k * noise[1]]
        elif len(x) == 3:
            self.x = x = [a * x[0] + k * noise[0], a * x[1] + k * noise[1],
                          a * x[2] + k * noise[2]]
        else:
            self.x = x = [a * xi + k * e for xi, e in zip(x, noise)]
        return x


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
