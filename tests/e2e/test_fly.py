"""End to end on the simulated clock: missions flown through the whole daemon (runtime, core,
the simulator as a peer) and judged against the simulator's ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mocapnav.analysis.metrics import rms, truth_arrays
from mocapnav.cli import main
from mocapnav.config import Config
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import fly_simulated

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "missions"
SETTLE_S = 10.0


def _fly(name: str, seed: int = 0, **kw):
    cfg = Config()
    return fly_simulated(cfg, load_mission(MISSIONS / name, cfg), fast=True, seed=seed, **kw)


def test_hover_holds_position() -> None:
    r = _fly("hover.yaml")
    s = r.summary()
    assert s["completed"] and s["final_state"] == "landed"
    tr = truth_arrays(r.sim)
    t0 = r.flight.supervisor.t_mission_s + SETTLE_S
    sel = (tr["t_s"] >= t0) & (tr["t_s"] <= t0 + 45.0)
    assert sel.sum() > 45 * 110                       # ~120 Hz truth over the window
    err = tr["p_w_m"][sel] - np.array([0.0, 0.0, 1.0])
    rms3 = rms(np.linalg.norm(err, axis=1))
    assert rms3 < 0.05, rms3
    assert np.max(np.abs(tr["yaw_w_rad"][sel])) < 0.05
    assert 60.0 <= s["duration_s"] < 75.0             # 60 s hold + take-off and landing


@pytest.mark.parametrize("mission", ["square_xy.yaml", "obstacle_in_path.yaml"])
def test_missions_complete_without_collision(mission: str) -> None:
    r = _fly(mission)
    s = r.summary()
    assert s["completed"], s
    assert s["collisions"] == 0
    assert s["waypoints_reached"] == s["waypoints_total"]
    assert s["final_state"] == "landed"
    assert r.exit_code == 0


def test_obstacle_in_path_goes_around_and_keeps_clearance() -> None:
    r = _fly("obstacle_in_path.yaml")
    s = r.summary()
    # dead ahead there and back: a route round it each way, planned before any stall
    assert s["stalls_escaped"] == 0
    assert s["min_clearance_m"] >= 0.15
    tr = truth_arrays(r.sim)
    # reached both ends of the 3 m path, passing beside (not through) the box at the origin
    assert tr["p_w_m"][:, 1].max() > 1.3 and tr["p_w_m"][:, 1].min() < -1.3
    beside = np.abs(tr["p_w_m"][:, 1]) < 0.05
    assert np.all(np.abs(tr["p_w_m"][beside, 0]) > 0.5)


def test_flights_are_deterministic() -> None:
    a = _fly("square_xy.yaml", seed=3)
    b = _fly("square_xy.yaml", seed=3)
    assert a.summary() == b.summary()
    assert np.array_equal(truth_arrays(a.sim)["p_w_m"], truth_arrays(b.sim)["p_w_m"])


def test_cli_fly_writes_summary(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    code = main(["fly", str(MISSIONS / "square_xy.yaml"), "--fast", "--headless",
                 "--summary-json", str(out), "--log", str(tmp_path / "flight.mcap")])
    s = json.loads(out.read_text())
    assert code == 0
    for key in ("completed", "waypoints_reached", "waypoints_total", "collisions",
                "min_clearance_m", "duration_s", "final_state"):
        assert key in s
    assert s["completed"] is True and s["collisions"] == 0 and s["min_clearance_m"] is None
    assert (tmp_path / "flight.mcap").stat().st_size > 0


def test_cli_bad_mission_exit_2_names_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: b\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, yaw_deg: north}\n")
    assert main(["fly", str(bad), "--fast", "--headless"]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml: waypoints[0].yaw_deg: expected a number, got 'north'" in err
    assert main(["check", str(bad)]) == 2


def test_cli_check_ok(capsys) -> None:
    assert main(["check", str(MISSIONS / "obstacle_in_path.yaml")]) == 0
    assert "ok" in capsys.readouterr().out


def test_timeout_lands_and_exits_1(tmp_path: Path) -> None:
    m = tmp_path / "far.yaml"
    m.write_text("name: far\ntimeout_s: 5\nwaypoints:\n  - {x_m: 3, y_m: 0, z_m: 1}\n")
    out = tmp_path / "s.json"
    assert main(["fly", str(m), "--fast", "--headless", "--summary-json", str(out),
                 "--log", str(tmp_path / "flight.mcap")]) == 1
    s = json.loads(out.read_text())
    assert s["completed"] is False and s["reason"] == "timeout"
    assert s["final_state"] == "landed"


def test_occlusion_is_coasted_through(tmp_path: Path) -> None:
    m = tmp_path / "occ.yaml"
    m.write_text("name: occ\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, hold_s: 8}\n"
                 "sim: {occlusions: [{start_s: 5, duration_s: 2}]}\n")
    cfg = Config()
    r = fly_simulated(cfg, load_mission(m, cfg), fast=True, seed=0)
    s = r.summary()
    assert s["completed"]
    # one prediction per coasting period across the 2 s gap (0.03 s), give or take the edges
    assert 60 <= s["coasted_estimates"] <= 70


def test_interrupt_lands_and_exits_130() -> None:
    """Ctrl-C (the SIGINT handler calls Flight.interrupt) lands the drone, then exits 130."""
    flights = []

    def on_snapshot(snap) -> None:
        if snap.t_s > 6.0 and flights[0].interrupted == 0:
            flights[0].interrupt()

    cfg = Config()
    mission = load_mission(MISSIONS / "hover.yaml", cfg)
    r = fly_simulated(cfg, mission, fast=True, seed=0, on_snapshot=on_snapshot,
                      on_start=flights.append)
    s = r.summary()
    assert s["reason"] == "interrupted" and not s["completed"]
    assert s["final_state"] == "landed"
    assert s["duration_s"] < 15.0                      # it did not fly the 60 s hold
    assert r.exit_code == 130
