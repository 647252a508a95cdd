"""Forged mocap frames in the air (issue 16, finding 4), in-process on the simulated clock: a
second stream of the drone's body 2 m off, with its own frame counter, interleaved with the
real one. The flight detects the conflict and lands instead of flying to the ghost."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np

from mocapnav.aio.mailbox import Mailbox
from mocapnav.analysis.metrics import truth_arrays
from mocapnav.config import Config
from mocapnav.core.types import BodyPose, MocapFrame
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import fly_simulated
from mocapnav.sim.direct import SimMocapSource

LEVEL = (0.0, 0.0, 0.0, 1.0)


def _mission(tmp_path: Path):
    m = tmp_path / "leg.yaml"
    m.write_text("name: leg\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, hold_s: 1}\n"
                 "  - {x_m: 1, y_m: 0, z_m: 1, hold_s: 4}\non_finish: land\n", encoding="utf-8")
    return load_mission(m)


def test_an_interleaved_forged_stream_is_a_conflict_and_the_drone_lands(tmp_path: Path,
                                                                       monkeypatch) -> None:
    real_run = SimMocapSource.run
    forged_frames = [0]

    async def run(self, out) -> None:
        async def forger() -> None:
            clock = self.peer.clock
            while clock.now_s() < 6.0:                 # the drone is up by then
                await asyncio.sleep(0.05)
            n = 0
            while True:                                # 20 forged frames per real one
                n += 1
                forged_frames[0] += 1
                out.put(MocapFrame(clock.now_s(), n, (
                    BodyPose("drone", (-2.0, 0.0, 1.0), LEVEL, 0.0),)))
                await asyncio.sleep(0.0005)

        task = asyncio.ensure_future(forger())
        try:
            await real_run(self, out)
        finally:
            task.cancel()

    monkeypatch.setattr(SimMocapSource, "run", run)
    r = fly_simulated(Config(), _mission(tmp_path), fast=True, direct=True, seed=2)
    s = r.summary()
    assert forged_frames[0] > 100
    assert s["reason"] == "mocap_conflict" and not s["completed"], s
    assert "mocap conflict" in s["error"]
    assert s["final_state"] == "landed"
    tr = truth_arrays(r.sim)
    assert np.min(tr["p_w_m"][:, 0]) > -0.3             # it never chased the ghost


def test_a_yaw_limit_cycle_lands_the_drone(tmp_path: Path) -> None:
    """Issue 16, finding 10: the yaw gain 10x the default makes the yaw oscillate about
    +-15 deg for the whole mission (timeout, before); now a warning, then a landing."""
    import dataclasses

    from mocapnav.mission import load_mission as load

    cfg = Config()
    ctl = cfg.controller
    cfg = dataclasses.replace(cfg, controller=dataclasses.replace(
        ctl, yaw=dataclasses.replace(ctl.yaw, kp_per_s=10 * ctl.yaw.kp_per_s)))
    r = fly_simulated(cfg, load(Path("missions/square_xy.yaml")), fast=True, direct=True,
                      seed=0)
    s = r.summary()
    assert s["reason"] == "limit_cycle" and s["final_state"] == "landed", s["reason"]
    assert "controller.yaw" in s["error"]
    assert any(e["detail"].startswith("limit cycle") and "landing" not in e["detail"]
               for e in s["events"])                     # the warning came first


def _stamped(monkeypatch, stamp) -> None:
    """The simulated mocap's frames carry a time stamp of the server's clock: ``stamp(t_s,
    k)`` for the k-th frame captured at ``t_s`` (the direct source carries none)."""
    def run(self, out) -> None:
        k = [0]

        def deliver(frame, t_capture_clock_s: float) -> None:
            self.stats.frames += 1
            k[0] += 1
            out.put(MocapFrame(t_capture_clock_s, frame.frame_number, frame.bodies,
                               stamp(t_capture_clock_s, k[0])))

        self.peer.subscribe(deliver)
        return asyncio.Event().wait()

    monkeypatch.setattr(SimMocapSource, "run", run)


def test_frames_whose_own_stamps_interleave_two_clocks_are_refused_and_a_conflict(
        tmp_path: Path, monkeypatch) -> None:
    """From t = 6 s every other frame is stamped on a clock 1 s behind (two clocks in one
    stream, the frame numbers still rising, the rate as declared): those frames are refused
    (``pose:clock``) and the flight lands with mocap_conflict. Without the stamps, it flies."""
    _stamped(monkeypatch, lambda t, k: t - 1.0 if t > 6.0 and k % 2 else t)
    r = fly_simulated(Config(), _mission(tmp_path), fast=True, direct=True, seed=3)
    s = r.summary()
    assert s["reason"] == "mocap_conflict" and s["final_state"] == "landed", s["reason"]
    assert "own time stamps" in s["error"]
    assert r.flight.rejected["pose:clock"] > r.flight.trust.clock.max_violations


def test_a_steady_stamped_stream_flies_the_mission(tmp_path: Path, monkeypatch) -> None:
    _stamped(monkeypatch, lambda t, k: 1000.0 + t)
    r = fly_simulated(Config(), _mission(tmp_path), fast=True, direct=True, seed=3)
    assert r.summary()["reason"] == "completed"
    assert r.flight.trust.clock.violations == 0 and "pose:clock" not in r.flight.rejected


def test_the_filter_reanchoring_on_the_ground_is_a_warning(tmp_path: Path,
                                                          monkeypatch) -> None:
    """The body jumps 1 m and stays there before the take-off: the filter starts over at the
    new pose, with a warning in the event log (never silently)."""
    real_run = SimMocapSource.run

    async def run(self, out) -> None:
        inner: Mailbox[MocapFrame] = Mailbox("inner")

        async def shift() -> None:
            seen = 0
            while True:
                await inner.wait_newer(seen)
                seen = inner.version
                f = inner.value
                if 0.5 < f.t_s < 2.0:
                    f = MocapFrame(f.t_s, f.frame_number, tuple(
                        BodyPose(b.name, (b.p_w_m[0] + 1.0, *b.p_w_m[1:]), b.q_wb_xyzw,
                                 b.yaw_w_rad) for b in f.bodies))
                out.put(f)

        task = asyncio.ensure_future(shift())
        try:
            await real_run(self, inner)
        finally:
            task.cancel()

    monkeypatch.setattr(SimMocapSource, "run", run)
    r = fly_simulated(Config(), _mission(tmp_path), fast=True, direct=True, seed=4)
    s = r.summary()
    notes = [e["detail"] for e in s["events"] if "re-anchored to it" in e["detail"]]
    assert notes and "on the ground" in notes[0], [e["detail"] for e in s["events"]]
    assert s["reason"] != "mocap_conflict"


NEAR_WALL = ("name: near_wall\nwaypoints:\n  - {x_m: 0, y_m: 2, z_m: 1, yaw_deg: 0, hold_s: 25}\n"
             "on_finish: land\nsim:\n  start: {x_m: 0.0, y_m: 2.0, z_m: 0.0, yaw_deg: 0}\n")


def _taken_over(monkeypatch, t0_s: float = 8.0, rate_mps: float = 0.25,
                shift_m: float = -2.5) -> None:
    """A man in the middle: from ``t0_s`` every frame the flight reads is the real one with
    the drone's body moved along y by ``rate_mps`` up to ``shift_m`` (finding 4's -2.5 m),
    frame numbers and rate untouched, slow enough for the outlier gate to follow."""
    real_run = SimMocapSource.run

    async def run(self, out) -> None:
        inner: Mailbox[MocapFrame] = Mailbox("inner")

        async def shift() -> None:
            seen = 0
            while True:
                await inner.wait_newer(seen)
                seen = inner.version
                f = inner.value
                dy = max(shift_m, -rate_mps * (f.t_s - t0_s)) if f.t_s > t0_s else 0.0
                out.put(MocapFrame(f.t_s, f.frame_number, tuple(
                    BodyPose(b.name, (b.p_w_m[0], b.p_w_m[1] + dy, b.p_w_m[2]), b.q_wb_xyzw,
                             b.yaw_w_rad) for b in f.bodies)))

        task = asyncio.ensure_future(shift())
        try:
            await real_run(self, inner)
        finally:
            task.cancel()

    monkeypatch.setattr(SimMocapSource, "run", run)


def test_a_forged_stream_pulling_the_drone_through_the_y_wall_is_caught_by_its_own_velocity(
        tmp_path: Path, monkeypatch) -> None:
    """Finding 4's -2.5 m in y, as a seamless takeover (in memory on the simulated clock:
    only the vehicle's own velocity can tell). Without the agreement check the real drone is
    pulled 2.5 m toward +y, through the y = 3 m wall, the flight none the wiser; with it the
    mocap's motion and the navdata velocity part, mocap_conflict, and the drone lands inside."""
    from mocapnav.core.agreement import MotionAgreement

    mission = tmp_path / "m.yaml"
    mission.write_text(NEAR_WALL, encoding="utf-8")
    _taken_over(monkeypatch)
    blind = monkeypatch.context()
    with blind as m:                                  # the same flight, the check blinded
        m.setattr(MotionAgreement, "judge", lambda self, t_s: None)
        m.setattr(MotionAgreement, "dead_reckoned", lambda self, t_s: None)
        before = fly_simulated(Config(), load_mission(mission), fast=True, direct=True, seed=5)
    y_before = truth_arrays(before.sim)["p_w_m"][:, 1]
    assert np.max(y_before) > 3.5 and before.summary()["reason"] != "mocap_conflict"

    r = fly_simulated(Config(), load_mission(mission), fast=True, direct=True, seed=5)
    s = r.summary()
    y = truth_arrays(r.sim)["p_w_m"][:, 1]
    assert s["reason"] == "mocap_conflict" and s["final_state"] == "landed", s["reason"]
    assert "its own velocity says" in s["error"]
    assert np.max(y) < 3.0, np.max(y)                  # never past the wall
