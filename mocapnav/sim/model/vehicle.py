"""What every simulated vehicle is to the simulator: its state, and how time advances it.

State is world frame ENU (x east/forward, y north/left, z up; the ground is z = 0), metres,
radians, seconds. A model fills in how one substep integrates (:meth:`VehicleModel._integrate`)
and what its mode is (or replaces the substep grid with :meth:`VehicleModel._integrate_span`);
the battery drain is the same for all.
"""

from __future__ import annotations

import abc
import math

from mocapnav.core.frames import world_to_body_xy, wrap_to_pi
from mocapnav.core.types import DroneMode


class VehicleModel(abc.ABC):
    """A vehicle the :class:`~mocapnav.sim.model.simulator.Simulator` flies. Subclasses set
    ``p`` (parameters with ``substep_s`` and ``battery_drain_pct_per_s``) and provide ``mode``
    (a :class:`DroneMode`, attribute or property)."""

    mode: DroneMode


    def __init__(self, p_w_m: tuple[float, float, float], yaw_w_rad: float) -> None:
        self.t_s = 0.0
        self.x_w_m, self.y_w_m, self.z_w_m = (float(c) for c in p_w_m)
        self.vx_w_mps = self.vy_w_mps = self.vz_w_mps = 0.0
        self.roll_left_rad = self.pitch_fwd_rad = 0.0   # tilt: + rolls left, + noses down
        self.yaw_w_rad = wrap_to_pi(yaw_w_rad)
        self.yaw_rate_radps = 0.0                       # + counter-clockwise from above
        self.battery_pct = 100.0
        self.wind_xy_w = (0.0, 0.0)                     # m/s, set by the simulator

    @property
    def airborne(self) -> bool:
        return self.z_w_m > 0.0 and self.mode is not DroneMode.LANDED

    def v_body(self) -> tuple[float, float]:
        """Horizontal velocity in the body frame (x forward, y left), m/s."""
        return world_to_body_xy(self.vx_w_mps, self.vy_w_mps, self.yaw_w_rad)

    def step_to(self, t_s: float) -> None:
        """Integrate from the current time to ``t_s`` (seconds); the battery drains while
        :attr:`draining`."""
        span = t_s - self.t_s
        if span <= 0.0:
            return
        self._integrate_span(t_s, span)
        if self.draining:
            self.battery_pct = max(0.0, self.battery_pct
                                   - self.p.battery_drain_pct_per_s * span)  # type: ignore

    def _integrate_span(self, t_s: float, span_s: float) -> None:
        """Advance the state by ``span_s`` to ``t_s``. By default in equal substeps of at most
        ``substep_s`` (:meth:`_integrate`); a model with an exact discretisation overrides
        this."""
        n = max(1, math.ceil(span_s / self.p.substep_s - 1e-9))  # type: ignore[attr-defined]
        self._integrate(t_s, n, span_s / n)

    @property
    @abc.abstractmethod
    def draining(self) -> bool:
        """Whether the motors draw current."""

    def _integrate(self, t_s: float, n: int, dt_s: float) -> None:
        """``n`` substeps of ``dt_s`` from ``self.t_s`` to ``t_s`` (models that keep the
        default :meth:`_integrate_span`)."""
        raise NotImplementedError
