"""An obstacle body the mocap does not track (``tracking_valid`` false) is not an obstacle where
the frame puts it: the last tracked position is kept, and a body never tracked is none."""

from __future__ import annotations

import asyncio
from pathlib import Path

from mocapnav.aio.clock import Clock
from mocapnav.config import Config
from mocapnav.core.supervisor import Timeouts
from mocapnav.core.types import BodyPose, MocapFrame
from mocapnav.interfaces import VehicleStatus
from mocapnav.mission import load_mission
from mocapnav.runtime.flight import Flight

ROOT = Path(__file__).resolve().parents[2]
LEVEL = (0.0, 0.0, 0.0, 1.0)


class _StatusOnly:
    status = VehicleStatus()


def _box(x: float, tracked: bool) -> BodyPose:
    return BodyPose("box1", (x, 0.0, 0.5), LEVEL, 0.0, tracking_valid=tracked)


def test_untracked_obstacle_bodies_are_not_used_as_obstacles() -> None:
    loop = asyncio.new_event_loop()
    try:
        mission = load_mission(ROOT / "missions" / "obstacle_in_path.yaml")
        f = Flight(Config(), mission, None, _StatusOnly(), Clock(loop),  # type: ignore[arg-type]
                   Timeouts())
        f._track_obstacles(MocapFrame(0.0, 1, (_box(2.0, tracked=False),)))
        assert f.current_obstacles(0.0) == []            # never tracked: no obstacle
        f._track_obstacles(MocapFrame(0.1, 2, (_box(0.3, tracked=True),)))
        f._track_obstacles(MocapFrame(0.2, 3, (_box(2.0, tracked=False),)))
        (ob,) = f.current_obstacles(0.2)
        assert ob.name == "box1" and ob.c_w_m == (0.3, 0.0)   # where it was last tracked
    finally:
        loop.close()


def test_a_walking_obstacle_body_gets_its_velocity() -> None:
    loop = asyncio.new_event_loop()
    try:
        mission = load_mission(ROOT / "missions" / "obstacle_in_path.yaml")
        f = Flight(Config(), mission, None, _StatusOnly(), Clock(loop),  # type: ignore[arg-type]
                   Timeouts())
        for k in range(240):                          # 2 s at 120 Hz, walking +x at 0.3 m/s
            f._track_obstacles(MocapFrame(k / 120.0, k, (_box(0.3 * k / 120.0, True),)))
        (ob,) = f.current_obstacles(2.0)
        assert abs(ob.v_w_mps[0] - 0.3) < 0.01 and abs(ob.v_w_mps[1]) < 1e-9
        (ob,) = f.current_obstacles(3.0)              # not seen for a second: no prediction
        assert ob.v_w_mps == (0.0, 0.0)
    finally:
        loop.close()


def test_the_tracks_take_the_configs_moving_threshold() -> None:
    """``avoidance.moving_min_mps`` is what both the field and the tracks call moving: a box
    walking at 0.08 m/s keeps a direction of motion (and so its turns) only when the
    threshold is below its speed."""
    import dataclasses

    loop = asyncio.new_event_loop()
    try:
        mission = load_mission(ROOT / "missions" / "obstacle_in_path.yaml")
        for threshold, moving in ((0.05, True), (0.2, False)):
            cfg = Config()
            cfg = dataclasses.replace(cfg, avoidance=dataclasses.replace(
                cfg.avoidance, moving_min_mps=threshold))
            f = Flight(cfg, mission, None, _StatusOnly(), Clock(loop),  # type: ignore[arg-type]
                       Timeouts())
            assert f.obstacles.p.moving_min_mps == threshold
            for k in range(240):                      # 2 s at 120 Hz, +x at 0.08 m/s
                f._track_obstacles(MocapFrame(k / 120.0, k, (_box(0.08 * k / 120.0, True),)))
            (track,) = f.obstacles._tracks.values()
            assert (track.u != (0.0, 0.0)) is moving
    finally:
        loop.close()
