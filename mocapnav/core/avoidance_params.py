"""The obstacle field's parameters (:mod:`mocapnav.core.avoidance`), apart from the field, its
routes and its walkers so that the config can check them without those modules."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from mocapnav.core.checked import (
    DAY_S,
    GAIN_MAX,
    LENGTH_MAX_M,
    PERIOD_MIN_S,
    SPEED_MAX_MPS,
    Checked,
    num,
)

if TYPE_CHECKING:
    from mocapnav.core.route import RouteParams


@dataclass(frozen=True, slots=True)
class AvoidanceParams(Checked):
    """Distances are hull-to-surface clearances (metres); velocities m/s; times seconds."""

    hull_radius_m: float = num(0.3, ge=0, le=LENGTH_MAX_M)
    slope_per_m: float = num(10.0, gt=0, le=GAIN_MAX)
    centre_m: float = num(0.45, ge=-LENGTH_MAX_M, le=LENGTH_MAX_M)
    influence_m: float = num(0.9, gt=0, le=LENGTH_MAX_M)
    repulsion_max_mps: float = num(0.8, ge=0, le=SPEED_MAX_MPS)
    blend: float = num(0.65, ge=0, le=1)
    out_max_mps: float = num(0.5, gt=0, le=SPEED_MAX_MPS)
    stall_window_s: float = num(1.0, ge=PERIOD_MIN_S, le=DAY_S)
    stall_progress_m: float = num(0.05, ge=0, le=LENGTH_MAX_M)
    tangent_mps: float = num(0.4, ge=0, le=SPEED_MAX_MPS)
    moving_min_mps: float = num(0.05, ge=0, le=SPEED_MAX_MPS)
    threat_horizon_s: float = num(5.0, gt=0, le=DAY_S)
    threat_full_s: float = num(2.5, ge=0, le=DAY_S)
    threat_horizon_m: float = num(2.0, gt=0, le=LENGTH_MAX_M)
    threat_full_m: float = num(1.0, ge=0, le=LENGTH_MAX_M)
    plan_routes: bool = True
    route_clearance_m: float = num(0.25, ge=0, le=LENGTH_MAX_M)
    route_clearance_min_m: float = num(0.2, ge=0, le=LENGTH_MAX_M)
    free_way_shift_m: float = num(0.35, ge=0, le=LENGTH_MAX_M)
    replan_period_s: float = num(0.25, ge=PERIOD_MIN_S, le=DAY_S)
    route_predict_s: float = num(3.0, ge=0, le=DAY_S)
    route_switch_m: float = num(0.3, ge=0, le=LENGTH_MAX_M)
    yield_walkers: bool = True
    yield_clearance_m: float = num(0.15, ge=0, le=LENGTH_MAX_M)
    yield_margin_s: float = num(0.5, ge=0, le=DAY_S)
    yield_lookahead_m: float = num(3.0, gt=0, le=LENGTH_MAX_M)

    def route(self) -> RouteParams:
        from mocapnav.core.route import RouteParams   # the planner's module: not for the config

        return RouteParams(self.hull_radius_m, self.route_clearance_m,
                           self.route_clearance_min_m, self.replan_period_s,
                           self.route_predict_s, self.moving_min_mps, self.route_switch_m)
