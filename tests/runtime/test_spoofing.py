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

