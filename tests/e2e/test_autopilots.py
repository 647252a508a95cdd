"""The MAVLink link against the simulated PX4 and the simulated ArduCopter over loopback
sockets on the wall clock, as ``mocapnav fly --link mavlink[?flavour=...]`` wires them: the
square flown to the end with the vehicle fusing the VISION_POSITION_ESTIMATE the link sends,
and refused when only ATT_POS_MOCAP (which EKF2 does not fuse) arrives."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mocapnav.analysis.metrics import truth_arrays
from mocapnav.config import Config
from mocapnav.mission import load_mission
from mocapnav.runtime.protocols import configured, parse
from mocapnav.runtime.assembly import FlightOptions, fly
from mocapnav.sim.model.ardupilot import ArduCopterVehicle
from mocapnav.sim.model.px4 import Px4Vehicle

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _fly(link: str, cfg: Config | None = None, mission: str = "square_xy.yaml",
         fast: bool = False):
    """``fast``: the same codecs on the simulated clock over the in-memory network."""
    choice = parse(link, "link")
    cfg = configured(choice, cfg or Config())
    m = load_mission(MISSIONS / mission, cfg)
    return fly(cfg, m, FlightOptions(link=choice, fast=fast, seed=0))


@pytest.mark.parametrize("link,model", [("mavlink", Px4Vehicle),
                                        ("mavlink?flavour=ardupilot", ArduCopterVehicle)])
def test_square_xy_over_loopback_with_vision_fused(link: str, model: type) -> None:
    r = _fly(link)
    s = r.summary()
    assert s["completed"] and s["reason"] == "completed" and s["final_state"] == "landed", s
    assert s["waypoints_reached"] == s["waypoints_total"] == 5 and s["collisions"] == 0
    assert type(r.sim.vehicle) is model
    link_ = r.flight.link
    assert link_.errors == [] and link_.session.position_message.value == \
        "vision_position_estimate"
    # the steady 30 Hz: about a quarter of the 120 Hz mocap frames
    assert 0.2 * s["mocap_frames"] < link_.stats.poses < 0.3 * s["mocap_frames"]
    tr = truth_arrays(r.sim)
    assert np.max(tr["p_w_m"][:, 2]) > 0.8          # it really flew


def test_ardupilot_needed_the_origin_and_got_it() -> None:
    r = _fly("mavlink?flavour=ardupilot", mission="hover.yaml", fast=True)
    assert r.summary()["completed"]
    assert r.flight.link.session.view.origin_known
    assert r.flight.link.session.flavour.value == "ardupilot"


def test_att_pos_mocap_alone_is_not_fused_and_the_take_off_is_refused() -> None:
    cfg = Config()
    cfg = dataclasses.replace(cfg, link=dataclasses.replace(
        cfg.link, mavlink=dataclasses.replace(cfg.link.mavlink,
                                              position_message="att_pos_mocap")))
    r = _fly("mavlink", cfg, mission="hover.yaml", fast=True)
    s = r.summary()
    assert not s["completed"] and s["final_state"] == "landed", s
    errors = [str(e) for e in r.flight.link.errors]
    assert errors and "arm" in errors[0] and "TEMPORARILY_REJECTED" in errors[0], errors
    assert not r.sim.vehicle.armed and np.max(truth_arrays(r.sim)["p_w_m"][:, 2]) < 0.05
