"""``mocapnav sim`` in one process and ``mocapnav fly`` in another, over real loopback
datagrams (and TCP for VRPN), exactly as the daemon would fly a lab's drone."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 20.0
FLIGHT_TIMEOUT_S = 90.0


def _mission(tmp_path: Path) -> Path:
    m = tmp_path / "hover_short.yaml"
    m.write_text("name: hover_short\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, yaw_deg: 0, "
                 "hold_s: 2}\non_finish: land\n", encoding="utf-8")
    return m


def _start_sim(mission: Path, mocap: str, link: str, *extra: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mocapnav", "sim", "--mission", str(mission), "--mocap", mocap,
         "--link", link, *extra], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.monotonic() + START_TIMEOUT_S
    lines = []
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if "fly with:" in line:
            proc.startup = lines  # type: ignore[attr-defined]
            return proc
    proc.kill()
    raise AssertionError("mocapnav sim did not start:\n" + "".join(lines))


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize(("sim_mocap", "sim_link", "mocap_url", "link_url"), [
    ("natnet", "ardrone", "natnet://127.0.0.1", "ardrone://127.0.0.1"),
    ("vrpn", "mavlink", "vrpn://drone@tcp://127.0.0.1:3883", "mavlink://udpout:127.0.0.1:14580"),
], ids=["natnet+ardrone", "vrpn+mavlink"])
def test_fly_against_a_separate_simulator(tmp_path: Path, sim_mocap: str, sim_link: str,
                                          mocap_url: str, link_url: str) -> None:
    mission = _mission(tmp_path)
    sim = _start_sim(mission, sim_mocap, sim_link)
    try:
        summary = tmp_path / "s.json"
        fly = subprocess.run(
            [sys.executable, "-m", "mocapnav", "fly", str(mission), "--mocap", mocap_url,
             "--link", link_url, "--headless", "--summary-json", str(summary),
             "--log", str(tmp_path / "flight.mcap")],
            capture_output=True, text=True, cwd=ROOT, timeout=FLIGHT_TIMEOUT_S)
        assert fly.returncode == 0, fly.stdout + fly.stderr
        s = json.loads(summary.read_text())
        assert s["completed"] and s["final_state"] == "landed"
        assert s["waypoints_reached"] == 1
        assert s["collisions"] is None          # the daemon has no ground truth of a real peer
        assert s["mocap_frames"] > 100 * s["duration_s"] * 0.8 or sim_mocap == "vrpn"
        assert s["mocap_malformed"] == 0
        assert (tmp_path / "flight.mcap").stat().st_size > 0
    finally:
        _stop(sim)


def test_sim_serves_a_mission_seed_of_zero(tmp_path: Path) -> None:
    """``seed: 0`` in the mission wins over the config's ``sim.seed`` (0 is not "unset")."""
    mission = tmp_path / "seeded.yaml"
    mission.write_text("name: seeded\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1}\n"
                       "sim: {seed: 0}\n", encoding="utf-8")
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("sim: {seed: 7}\n", encoding="utf-8")
    sim = _start_sim(mission, "natnet", "ardrone", "--config", str(cfg))
    try:
        startup = "".join(sim.startup)  # type: ignore[attr-defined]
        assert "mission 'seeded', seed 0" in startup, startup
        assert "--mocap natnet://127.0.0.1 --link ardrone://127.0.0.1" in startup
    finally:
        _stop(sim)


def test_listen_prints_the_simulators_poses(tmp_path: Path) -> None:
    sim = _start_sim(_mission(tmp_path), "natnet", "ardrone")
    try:
        out = subprocess.run(
            [sys.executable, "-m", "mocapnav", "listen", "--mocap", "natnet://127.0.0.1",
             "--json", "--count", "5"], capture_output=True, text=True, cwd=ROOT, timeout=30)
        assert out.returncode == 0, out.stderr
        lines = [json.loads(x) for x in out.stdout.splitlines()]
        assert len(lines) >= 5
        for rec in lines:
            assert set(rec) >= {"name", "id", "frame", "t_s", "p_w_m", "q_wb_xyzw", "yaw_w_rad",
                                "tracking_valid"}
        drone = [r for r in lines if r["name"] == "drone"]
        assert drone and drone[0]["id"] == 1 and drone[0]["tracking_valid"]
        # on the ground at the origin, in the Z-up world frame (the wire carried Y-up)
        assert abs(drone[0]["p_w_m"][2]) < 0.01 and abs(drone[0]["p_w_m"][0]) < 0.01
        frames = [r["frame"] for r in drone]
        assert frames == sorted(frames) and len(set(frames)) == len(frames)
    finally:
        _stop(sim)


def test_listen_a_motive_csv_take(capsys) -> None:
    from mocapnav.cli import main

    take = ROOT / "tests" / "fixtures" / "motive-csv" / "units_mm.csv"
    assert main(["listen", "--mocap", f"motive-csv:{take}", "--json", "--count", "3"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) >= 3 and all(len(r["p_w_m"]) == 3 for r in lines)


def test_listen_refuses_a_bare_protocol(capsys) -> None:
    from mocapnav.cli import main

    assert main(["listen", "--mocap", "natnet"]) == 2
    assert "listen needs a URL with a host" in capsys.readouterr().err


def test_listen_says_so_when_nothing_answers() -> None:
    """No server: listen keeps waiting, and says after a few seconds that nothing arrives."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "mocapnav", "listen", "--mocap", "natnet://127.0.0.1:1",
         "--count", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()           # blocks until the notice (about 3 s)
        assert line.startswith("mocapnav listen: no frames from natnet://127.0.0.1"), line
        assert proc.poll() is None              # still listening
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=10)


def _docs_mavsdk_script() -> str:
    """The MAVSDK script of docs/lab.md, on loopback (the docs bind 0.0.0.0, as for SITL)."""
    text = (ROOT / "docs" / "lab.md").read_text(encoding="utf-8")
    start = text.index("```python", text.index("mocapnav sim --link mavlink --vision"))
    body = text[start + len("```python"):text.index("```", start + 9)]
    assert "udpin://0.0.0.0:14540" in body
    return body.replace("udpin://0.0.0.0:14540", "udpin://127.0.0.1:14540")


def test_the_docs_mavsdk_script_flies_mocapnav_sim(tmp_path: Path) -> None:
    pytest.importorskip("mavsdk.asyncio")
    script = tmp_path / "mavsdk_takeoff.py"
    script.write_text(_docs_mavsdk_script(), encoding="utf-8")
    sim = _start_sim(_mission(tmp_path), "natnet", "mavlink", "--vision")
    try:
        out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                             timeout=60, cwd=tmp_path)
    finally:
        _stop(sim)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    lines = out.stdout.splitlines()
    (down,) = [float(x.split()[1]) for x in lines if x.startswith("down_m ")]
    assert -1.2 < down < -0.8 and "landed and disarmed" in lines
