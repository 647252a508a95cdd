"""Assemble and run one flight against the built-in simulator; produce the summary."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mocapnav.adapters.simulated import SimArdroneLink, SimMocapSource
from mocapnav.config import Config
from mocapnav.core.supervisor import ExitReason, Timeouts
from mocapnav.core.types import DroneMode
from mocapnav.mission import Mission
from mocapnav.runtime.clock import Clock, VirtualTimeLoop
from mocapnav.runtime.flight import Flight, Snapshot, mission_timeout_s
from mocapnav.sim.peer import SimPeer
from mocapnav.sim.simulator import Simulator


@dataclass
class FlightResult:
    """The summary (``summary()`` is what ``--summary-json`` writes) and the simulator, whose
    ground truth tests and experiments measure against."""

    flight: Flight
    sim: Simulator | None
    mission: Mission

    def summary(self) -> dict:
        sup = self.flight.supervisor
        reason = sup.reason
        mode = self.final_mode()
        nav = sup.navigator
        completed = (reason is ExitReason.COMPLETED
                     and mode in (DroneMode.LANDED, DroneMode.HOVERING, DroneMode.FLYING))
        collisions = self.sim.collisions.collisions if self.sim else None
        clearance = None
        if self.sim and self.mission.obstacles:
            clearance = round(self.sim.collisions.min_clearance_m, 4)
        start = sup.t_takeoff_s
        end = sup.t_end_s
        duration = 0.0 if start is None else (end if end is not None else
                                              self.flight.clock.now_s()) - start
        return {
            "mission": self.mission.name,
            "completed": bool(completed),
            "reason": reason.value if reason else "unknown",
            "waypoints_reached": nav.reached,
            "waypoints_total": len(nav.waypoints),
            "collisions": collisions,
            "min_clearance_m": clearance,
            "duration_s": round(duration, 3),
            "final_state": mode.value,
            "mocap_frames": self.flight.source.stats.frames,
            "coasted_estimates": self.flight.estimator.coasted_outputs,
            "stalls_escaped": sup.avoider.stalls,
            "events": [{"t_s": round(e.t_s, 3), "kind": e.kind, "detail": e.detail}
                       for e in sup.events],
        }

    def final_mode(self) -> DroneMode:
        if self.sim is not None:
            return self.sim.vehicle.mode
        return self.flight.link.status.mode

    @property
    def exit_code(self) -> int:
        s = self.summary()
        if self.flight.supervisor.reason is ExitReason.INTERRUPTED:
            return 130
        return 0 if s["completed"] and not s["collisions"] else 1


def truth_arrays(sim: Simulator) -> dict[str, np.ndarray]:
    """Ground truth per mocap frame: t_s, p_w_m (n, 3), yaw_w_rad, occluded."""
    tr = sim.truth
    return {
        "t_s": np.array([s.t_s for s in tr]),
        "p_w_m": np.array([s.p_w_m for s in tr]).reshape(-1, 3),
        "yaw_w_rad": np.array([s.yaw_w_rad for s in tr]),
        "occluded": np.array([s.occluded for s in tr], dtype=bool),
    }


async def _fly_sim(cfg: Config, mission: Mission, seed: int,
                   on_snapshot: Callable[[Snapshot], None] | None,
                   on_start: Callable[[Flight], None] | None) -> FlightResult:
    clock = Clock()
    sim = Simulator(mission.scenario(cfg), np.random.default_rng(seed), cfg.sim.vehicle,
                    cfg.sim.mocap, cfg.drone.hull_radius_m)
    peer = SimPeer(sim, clock)
    source = SimMocapSource(peer)
    link = SimArdroneLink(peer, cfg.velocity_loop)
    nav = cfg.navigator
    timeouts = Timeouts(first_pose_s=nav.first_pose_timeout_s, takeoff_s=nav.takeoff_timeout_s,
                        mission_s=mission_timeout_s(cfg, mission),
                        landing_s=nav.landing_timeout_s,
                        max_coast_s=cfg.estimator.max_coast_s, hold_s=0.0)
    flight = Flight(cfg, mission, source, link, clock, timeouts, {"sim": peer.run}, on_snapshot)
    if on_start is not None:
        on_start(flight)
    await flight.run()
    return FlightResult(flight, sim, mission)


def fly_simulated(cfg: Config, mission: Mission, *, fast: bool, seed: int | None = None,
                  on_snapshot: Callable[[Snapshot], None] | None = None,
                  on_start: Callable[[Flight], None] | None = None) -> FlightResult:
    """Fly ``mission`` against the built-in simulator; ``fast`` runs on the simulated clock.
    ``on_snapshot`` sees every control step; ``on_start`` gets the flight before it runs."""
    if seed is None:
        seed = mission.seed if mission.seed is not None else cfg.sim.seed
    factory = VirtualTimeLoop if fast else None
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(_fly_sim(cfg, mission, seed, on_snapshot, on_start))


def rms(values: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(values)))) if values.size else math.nan
