"""Replay: the committed flight log's inputs through today's pipeline give the recorded
commands exactly; a changed gain does not."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from mocapnav.cli import main
from mocapnav.config import Config
from mocapnav.flightlog.reader import log_header
from mocapnav.mission import load_mission
from mocapnav.runtime.protocols import Choice
from mocapnav.runtime.replay import compare, replay
from mocapnav.runtime.session import FlightOptions, fly, fly_simulated
from mocapnav.schema import Builder

DATA = Path(__file__).resolve().parents[1] / "data"
LOG = DATA / "replay_hover.mcap"


def test_committed_log_replays_identically(capsys) -> None:
    assert main(["replay", str(LOG)]) == 0
    out = capsys.readouterr().out
    assert "replay identical" in out


def test_changed_gain_diverges(tmp_path: Path, capsys) -> None:
    cfg_file = tmp_path / "gain.yaml"
    cfg_file.write_text("controller: {x: {kp_per_s: 1.4}}\n")
    assert main(["replay", str(LOG), "--config", str(cfg_file)]) == 1
    out = capsys.readouterr().out
    assert "replay diverges: command" in out and "recorded" in out and "replayed" in out
    logged = Builder("log").build(Config, log_header(LOG)["config"])
    changed = dataclasses.replace(logged, controller=dataclasses.replace(
        logged.controller, x=dataclasses.replace(logged.controller.x, kp_per_s=1.4)))
    r = replay(LOG, changed)
    assert not r.identical and r.divergence.field.startswith("v_b_mps")


def test_a_fresh_flight_replays_identically(tmp_path: Path) -> None:
    """Record now, replay now: with an occlusion, obstacles and the escape in play."""
    log = tmp_path / "f.mcap"
    cfg = Config()
    mission = load_mission(Path(__file__).resolve().parents[2] / "missions" /
                           "obstacle_in_path.yaml", cfg)
    fly_simulated(cfg, mission, fast=True, seed=2, log_path=log)
    r = replay(log)
    assert r.identical, str(r.divergence)
    assert r.commands_recorded > 1000


@pytest.mark.parametrize(("mocap", "link"), [("vrpn", "mavlink"), ("natnet", "mavlink"),
                                             ("vrpn", "ardrone")])
def test_every_protocol_pair_replays_identically(tmp_path: Path, mocap: str, link: str) -> None:
    """MAVLink logs once crashed replay; a vehicle's reply recorded at the very instant of its
    request must also reach the replayed link after the request, as it did in flight."""
    log = tmp_path / f"{mocap}-{link}.mcap"
    cfg = Config()
    mission = load_mission(Path(__file__).resolve().parents[2] / "missions" / "square_xy.yaml",
                           cfg)
    flown = fly(cfg, mission, FlightOptions(Choice(mocap), Choice(link), fast=True,
                                            log_path=log))
    assert flown.summary()["completed"]
    r = replay(log)
    assert r.identical, str(r.divergence)
    assert r.commands_recorded == r.commands_replayed > 1000


def test_compare_reports_first_divergence() -> None:
    a = [(0.0, {"action": "fly", "v": [1.0, 2.0]}), (0.1, {"action": "fly", "v": [1.0, 2.0]})]
    b = [(0.0, {"action": "fly", "v": [1.0, 2.0]}), (0.1, {"action": "fly", "v": [1.0, 2.5]})]
    d = compare(a, b)
    assert d is not None and d.index == 1 and d.field == "v[1]"
    assert d.recorded == 2.0 and d.replayed == 2.5
    assert compare(a, a) is None
    assert compare(a, a[:1]).field == "count"
