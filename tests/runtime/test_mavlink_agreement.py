"""The vehicle's own motion against the mocap on a MAVLink flight (issue 16 item 3): the
simulated PX4's EKF2 gates each vision sample's innovation as the firmware does
(sim/autopilot/vision_fusion.py), so a forged teleport leaves its LOCAL_POSITION_NED (and the
velocity its IMU measures) with the real drone; the link hands both to core/agreement.py.
On the simulated clock over the in-memory network, the real codecs on both sides."""

from __future__ import annotations

import asyncio
import dataclasses
from pathlib import Path

import numpy as np

from mocapnav.adapters.natnet import NatNetSource
from mocapnav.aio.mailbox import Mailbox
from mocapnav.analysis.metrics import truth_arrays
from mocapnav.config import Config
from mocapnav.core.types import BodyPose, MocapFrame
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import FlightOptions, fly
from mocapnav.runtime.protocols import configured, parse
from mocapnav.sim.autopilot import autopilot as autopilot_module

# a first leg of 1 m, on which the heading check (judged once) passes; then a hold near the wall
NEAR_WALL = ("name: near_wall\nwaypoints:\n  - {x_m: 0, y_m: 1, z_m: 1, yaw_deg: 0, hold_s: 1}\n"
             "  - {x_m: 0, y_m: 2, z_m: 1, yaw_deg: 0, hold_s: 25}\n"
             "on_finish: land\nsim:\n  start: {x_m: 0.0, y_m: 1.0, z_m: 0.0, yaw_deg: 0}\n")


def _teleported(monkeypatch, t0_s: float = 12.0, rate_mps: float = 4.0,
                shift_m: float = -2.5) -> None:
    """A man in the middle of the NatNet stream: from ``t0_s`` (the frames' capture time)
    every frame the flight reads is the real one with the drone's body moved along y by
    ``rate_mps`` up to ``shift_m``: a teleport spread over 0.6 s, each frame's step (3 cm at
    120 Hz) small enough for the daemon's own outlier gate to follow (at 8 m/s it refuses
    12 in a row: the teleport check), frame numbers, stamps and rate untouched: none of the
    stream checks can tell. PX4's gate, 0.52 m, refuses it (its IMU felt nothing)."""
    real_run = NatNetSource.run

    async def run(self, out) -> None:
        inner: Mailbox[MocapFrame] = Mailbox("inner")

        async def shift() -> None:
            seen = 0
            while True:
                await inner.wait_newer(seen)
                seen = inner.version
                f = inner.value
                dy = max(shift_m, -rate_mps * (f.t_s - t0_s)) if f.t_s > t0_s else 0.0
                out.put(dataclasses.replace(f, bodies=tuple(
                    BodyPose(b.name, (b.p_w_m[0], b.p_w_m[1] + dy, b.p_w_m[2]), b.q_wb_xyzw,
                             b.yaw_w_rad, b.tracking_valid) for b in f.bodies)))

        task = asyncio.ensure_future(shift())
        try:
            await real_run(self, inner)
        finally:
            task.cancel()

    monkeypatch.setattr(NatNetSource, "run", run)


def _fly_px4(mission: Path, seed: int, link: str = "mavlink"):
    choice = parse(link, "link")
    cfg = configured(choice, Config())
    return fly(cfg, load_mission(mission, cfg), FlightOptions(link=choice, fast=True,
                                                              seed=seed))


def _autopilots(monkeypatch) -> list:
    """The simulated autopilots built from now on (their estimators' counts)."""
    made: list = []
    real_init = autopilot_module.SimAutopilot.__init__

    def init(self, *a, **k) -> None:
        real_init(self, *a, **k)
        made.append(self)

    monkeypatch.setattr(autopilot_module.SimAutopilot, "__init__", init)
    return made


def test_a_forged_teleport_on_a_px4_flight_is_a_conflict_by_the_vehicles_own_motion(
        tmp_path: Path, monkeypatch) -> None:
    """Finding 4's -2.5 m in y near the y = 3 m wall, as a seamless takeover of the stream:
    the daemon's own checks follow it, the simulated PX4's innovation gate refuses it (its
    estimate stays with the IMU). Without the agreement check the real drone is pulled 2.5 m
    toward +y, through the wall; with it the mocap and the vehicle's own motion part,
    mocap_conflict, and the drone lands inside."""
    from mocapnav.core.agreement import MotionAgreement

    mission = tmp_path / "m.yaml"
    mission.write_text(NEAR_WALL, encoding="utf-8")
    _teleported(monkeypatch)
    aps = _autopilots(monkeypatch)
    with monkeypatch.context() as m:                   # the same flight, the check blinded
        m.setattr(MotionAgreement, "judge", lambda self, t_s: None)
        m.setattr(MotionAgreement, "dead_reckoned", lambda self, t_s: None)
        before = _fly_px4(mission, 5)
    y_before = truth_arrays(before.sim)["p_w_m"][:, 1]
    sb = before.summary()
    assert np.max(y_before) > 3.5 and sb["reason"] != "mocap_conflict", (sb["reason"],
                                                                          np.max(y_before))
    assert aps[0].fusion.rejected > 10               # EKF2's gate refused the teleport

    r = _fly_px4(mission, 5)
    s = r.summary()
    y = truth_arrays(r.sim)["p_w_m"][:, 1]
    assert s["reason"] == "mocap_conflict" and s["final_state"] == "landed", (s["reason"],
                                                                            s.get("error"))
    assert "its own" in s["error"], s["error"]
    assert not any("re-anchored" in e["detail"] for e in s["events"])   # not the teleport check
    assert np.max(y) < 3.0, np.max(y)                  # never past the wall

