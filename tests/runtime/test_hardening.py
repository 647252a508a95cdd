"""What crosses into the core is physically plausible, and a lost link ends the flight as the
failsafe says: flights on the simulated clock with faults injected at the boundary."""

from __future__ import annotations

import asyncio
import dataclasses
import math
from pathlib import Path

import numpy as np

from mocapnav.analysis.metrics import truth_arrays
from mocapnav.config import Config
from mocapnav.core.supervisor import EventKind, Phase
from mocapnav.core.types import BodyPose, DroneMode, MocapFrame
from mocapnav.interfaces import VehicleStatus
from mocapnav.mission import load_mission
from mocapnav.runtime.flight import Flight
from mocapnav.runtime.assembly import FlightOptions, fly, fly_simulated
from mocapnav.sim.direct import SimMocapSource

ROOT = Path(__file__).resolve().parents[2]


def _mission(tmp_path: Path, hold_s: float = 4.0):
    m = tmp_path / "hold.yaml"
    m.write_text(f"name: hold\nwaypoints:\n  - {{x_m: 0.5, y_m: 0, z_m: 1, hold_s: {hold_s}}}\n",
                 encoding="utf-8")
    return load_mission(m)


def test_absurd_poses_never_reach_the_estimator(tmp_path: Path, monkeypatch) -> None:
    """Every 25th frame the drone 'jumps' 2 000 km away or turns to NaN: those poses are dropped
    and counted per reason, and the flown path is that of a few missing frames."""
    real_run = SimMocapSource.run
    injected = {"outside_room": 0, "non_finite": 0}

    async def run(self, out) -> None:
        class Corrupting:
            def put(self, frame: MocapFrame) -> None:
                if frame.frame_number % 25 == 0 and frame.body("drone") is not None:
                    bad = (2.0e6, 0.0, 1.0) if frame.frame_number % 50 else (math.nan, 0.0, 1.0)
                    injected["outside_room" if bad[0] == 2.0e6 else "non_finite"] += 1
                    frame = MocapFrame(frame.t_s, frame.frame_number, tuple(
                        BodyPose(b.name, bad, b.q_wb_xyzw, b.yaw_w_rad) if b.name == "drone"
                        else b for b in frame.bodies))
                out.put(frame)
        await real_run(self, Corrupting())

    monkeypatch.setattr(SimMocapSource, "run", run)
    r = fly_simulated(Config(), _mission(tmp_path), fast=True, direct=True, seed=3)
    s = r.summary()
    assert s["completed"]
    assert s["rejected"] == {f"pose:{k}": v for k, v in injected.items()}
    assert min(injected.values()) > 10
    est = r.flight.estimates.value
    assert all(math.isfinite(c) and abs(c) < 5 for c in est.p_w_m)
    tr = truth_arrays(r.sim)
    assert np.max(np.abs(tr["p_w_m"][:, 0])) < 1.0     # it never chased the ghost


class _FakeLink:
    def __init__(self, status: VehicleStatus) -> None:
        self.status = status


def test_implausible_vehicle_reports_are_dropped_and_counted(tmp_path: Path) -> None:
    loop = asyncio.new_event_loop()
    try:
        from mocapnav.aio.clock import Clock
        from mocapnav.core.supervisor import Timeouts

        clock = Clock(loop)
        link = _FakeLink(VehicleStatus(DroneMode.FLYING, 140.0, 1.0, True, (150.0, 0.0, 0.0),
                                       1.0))
        f = Flight(Config(), _mission(tmp_path), None, link, clock, Timeouts())  # type: ignore
        st = f.vehicle_status()
        assert st.battery_pct is None and st.v_b_mps is None and st.t_v_b_s is None
        assert st.mode is DroneMode.FLYING and st.connected
        assert f.vehicle_status() is st                      # one report, counted once
        link.status = VehicleStatus(DroneMode.FLYING, math.nan, 2.0, True,
                                    (0.1, math.inf, 0.0), 2.0)
        f.vehicle_status()
        link.status = VehicleStatus(DroneMode.FLYING, 55.0, 3.0, True, (0.2, 0.1, 0.0), 3.0)
        good = f.vehicle_status()
        assert good is link.status                           # a sane report passes untouched
        assert dict(f.rejected) == {"battery:battery_range": 1, "velocity:too_fast": 1,
                                    "battery:non_finite": 1, "velocity:non_finite": 1}
    finally:
        loop.close()


def test_a_lost_link_is_detected_and_ends_the_flight(tmp_path: Path) -> None:
    """The simulated AR.Drone goes silent 6 s into the flight (its endpoint stops answering):
    the daemon notices within a second, asks for a hover, after link_lost_end_s queues a
    landing, and when that has waited land_retry_s with no answer ends the flight with reason
    link_lost, saying the end could not be confirmed (exit 1); the drone is left hovering by its
    own watchdog."""
    went_silent: list[float] = []

    def on_start(flight: Flight) -> None:
        serve = flight.extra_tasks["sim-ardrone"]

        async def dies_quietly() -> None:
            try:
                async with asyncio.timeout(6.0):
                    await serve()
            except TimeoutError:
                went_silent.append(flight.clock.now_s())
                await asyncio.Event().wait()          # no error: just silence

        flight.extra_tasks["sim-ardrone"] = dies_quietly

    mission = _mission(tmp_path, hold_s=60.0)
    r = fly(Config(), mission, FlightOptions(fast=True, seed=1), on_start=on_start)
    s = r.summary()
    assert s["reason"] == "link_lost" and not s["completed"] and r.exit_code == 1
    assert s["end_confirmed"] is False and "could not be confirmed" in s["error"]
    (t_silent,) = went_silent
    lost = [e for e in r.flight.supervisor.events if e.kind is EventKind.LINK_LOST]
    end, to = r.flight.supervisor.t_end_s, r.flight.supervisor.timeouts
    # lost failsafe.link_timeout_s after the last navdata (15 Hz: up to 1/15 s before the
    # silence), seen at the next control step; it took 1.5 s, the session's 0.5 s navdata
    # timeout before the 1 s began
    assert len(lost) == 1 and t_silent < lost[0].t_s <= t_silent + to.link_timeout_s + 0.1
    assert abs(end - lost[0].t_s - to.link_lost_end_s - to.land_retry_s) < 0.1
    assert r.sim.vehicle.mode is DroneMode.HOVERING          # the AR.Drone's own watchdog
    assert r.sim.vehicle.z_w_m > 0.5


def test_the_link_coming_back_resumes_the_mission(tmp_path: Path) -> None:
    """A 3 s silence: detected, then regained; the mission completes."""
    def on_start(flight: Flight) -> None:
        serve = flight.extra_tasks["sim-ardrone"]
        endpoint = serve.__self__          # the simulated drone's AT/navdata endpoint

        async def pauses() -> None:
            # the drone answers, is silent for 3 s, then answers again on the same ports
            try:
                async with asyncio.timeout(5.0):
                    await serve()
            except TimeoutError:
                pass
            await asyncio.sleep(3.0)
            endpoint.at_port, endpoint.navdata_port = endpoint.at_addr[1], endpoint.navdata_addr[1]
            endpoint._at = endpoint._nav = None
            await serve()

        flight.extra_tasks["sim-ardrone"] = pauses

    r = fly(Config(), _mission(tmp_path, hold_s=8.0), FlightOptions(fast=True, seed=1),
            on_start=on_start)
    kinds = [e.kind for e in r.flight.supervisor.events]
    assert EventKind.LINK_LOST in kinds and EventKind.LINK_REGAINED in kinds
    assert r.summary()["completed"], r.summary()


def test_gates_do_not_touch_a_clean_flight() -> None:
    cfg = Config()
    mission = load_mission(ROOT / "missions" / "square_xy.yaml", cfg)
    r = fly_simulated(cfg, mission, fast=True, seed=0)
    assert r.summary()["rejected"] == {} and r.summary()["completed"]
    assert dataclasses.asdict(r.flight.plausibility)["room_xy_m"] == 50.0


def test_a_flood_from_another_host_is_counted_not_logged(tmp_path: Path) -> None:
    """2 000 datagrams from a stranger at the NatNet socket: counted as foreign in the summary,
    none of them in the flight log (which records only the peer's traffic)."""
    from mocapnav.flightlog.reader import read_log

    def on_start(flight: Flight) -> None:
        async def flood() -> None:
            while flight.source.local_addr is None:
                await asyncio.sleep(0.01)
            ch = await flight.source.net.inner.datagram(("127.0.0.2", 0))
            for _ in range(2000):
                ch.send(b"\x07\x00junk", flight.source.local_addr)
                await asyncio.sleep(0.001)
            await asyncio.Event().wait()

        flight.extra_tasks["flood"] = flood

    log = tmp_path / "f.mcap"
    r = fly(Config(), _mission(tmp_path), FlightOptions(fast=True, seed=1, log_path=log),
            on_start=on_start)
    s = r.summary()
    assert s["completed"] and s["mocap_foreign"] == 2000
    peers = {tuple(rec.payload["peer"].rsplit(":", 1))[0] for rec in read_log(log)
             if rec.channel == "/mocap/raw"}
    assert peers == {"127.0.0.1"}


def _jumping(monkeypatch, frames: set[int]) -> dict:
    """Make the drone's pose jump 1 m sideways in the given frame numbers."""
    real_run = SimMocapSource.run
    seen = {"jumps": 0}

    async def run(self, out) -> None:
        class Jumping:
            def put(self, frame: MocapFrame) -> None:
                d = frame.body("drone")
                if frame.frame_number in frames and d is not None:
                    seen["jumps"] += 1
                    x, y, z = d.p_w_m
                    frame = MocapFrame(frame.t_s, frame.frame_number, tuple(
                        BodyPose(b.name, (x, y + 1.0, z), b.q_wb_xyzw, b.yaw_w_rad)
                        if b.name == "drone" else b for b in frame.bodies))
                out.put(frame)
        await real_run(self, Jumping())

    monkeypatch.setattr(SimMocapSource, "run", run)
    return seen


def test_pose_jumps_are_rejected_and_do_not_move_the_drone(tmp_path: Path, monkeypatch) -> None:
    """Single-frame 1 m jumps and a burst of 6: all refused by the outlier gate; the flown
    path stays within 5 cm of the same flight without them."""
    mission = _mission(tmp_path, hold_s=6.0)
    clean = fly_simulated(Config(), mission, fast=True, direct=True, seed=5)
    jumps = set(range(400, 1300, 97)) | set(range(1000, 1006))
    seen = _jumping(monkeypatch, jumps)
    r = fly_simulated(Config(), mission, fast=True, direct=True, seed=5)
    assert seen["jumps"] == len(jumps) and r.summary()["completed"]
    assert r.summary()["rejected"] == {"pose:outlier": len(jumps)}
    def until_landing(res):          # afterwards the drone lands on its own, drifting
        t_land = next(e.t_s for e in res.flight.supervisor.events
                      if e.phase is Phase.LANDING)
        tr = truth_arrays(res.sim)
        return tr["p_w_m"][tr["t_s"] < t_land]

    a, b = until_landing(clean), until_landing(r)
    n = min(len(a), len(b))
    assert n > 1000 and float(np.max(np.linalg.norm(a[:n] - b[:n], axis=1))) < 0.05
    assert r.flight.estimator.resets == 0


def test_a_long_run_of_refusals_reinitialises_the_filter(tmp_path: Path, monkeypatch) -> None:
    """The body really is elsewhere (40 frames in a row 1 m off): after reset_after_rejections
    refusals the filter starts over at the new pose instead of refusing forever, and again
    when the pose comes back."""
    mission = _mission(tmp_path, hold_s=6.0)
    _jumping(monkeypatch, set(range(900, 940)))
    r = fly_simulated(Config(), mission, fast=True, direct=True, seed=5)
    n = r.flight.estimator.params.reset_after_rejections
    assert r.flight.estimator.resets == 2
    assert r.summary()["rejected"]["pose:outlier"] == 2 * n


def test_an_obstacle_pushing_toward_the_fence_never_gets_it_past(tmp_path: Path) -> None:
    """A box just off the path pushes the drone sideways toward a virtual wall 0.45 m away:
    the soft wall and the cut hold it; it never gets more than 0.1 m past the wall."""
    from mocapnav.core.geofence import GeofenceParams

    m = tmp_path / "squeeze.yaml"
    m.write_text("name: squeeze\nwaypoints:\n  - {x_m: -1.5, y_m: 0.55, z_m: 1}\n"
                 "  - {x_m: 1.5, y_m: 0.55, z_m: 1}\n"
                 "obstacles:\n  - {name: box, x_m: 0.0, y_m: 0.2, size_m: [0.4, 0.4]}\n"
                 "sim: {start: {x_m: -1.5, y_m: 0.55}}\n", encoding="utf-8")
    cfg = dataclasses.replace(Config(), geofence=GeofenceParams(y_max_m=1.0))
    r = fly_simulated(cfg, load_mission(m, cfg), fast=True, seed=2)
    tr = truth_arrays(r.sim)
    assert r.summary()["collisions"] == 0
    assert float(np.max(tr["p_w_m"][:, 1])) < 1.0 + 0.1
    assert r.summary()["reason"] != "geofence_breach"
