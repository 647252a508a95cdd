"""``mocapnav sim`` in one process and ``mocapnav fly`` in another, over real loopback
datagrams (and TCP for VRPN), exactly as the daemon would fly a lab's drone."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import ROOT, SimProcess, free_port_base, free_udp_port

FLIGHT_TIMEOUT_S = 90.0


def _mission(tmp_path: Path) -> Path:
    m = tmp_path / "hover_short.yaml"
    m.write_text("name: hover_short\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, yaw_deg: 0, "
                 "hold_s: 2}\non_finish: land\n", encoding="utf-8")
    return m


def _fly(tmp_path: Path, argv: list[str]) -> dict:
    """``mocapnav fly ARGV --headless`` (its log and summary in tmp_path) -> the summary."""
    summary = tmp_path / "s.json"
    fly = subprocess.run(
        [sys.executable, "-m", "mocapnav", "fly", *argv, "--headless", "--summary-json",
         str(summary), "--log", str(tmp_path / "flight.mcap")],
        capture_output=True, text=True, cwd=ROOT, timeout=FLIGHT_TIMEOUT_S)
    assert fly.returncode == 0, fly.stdout + fly.stderr
    assert (tmp_path / "flight.mcap").stat().st_size > 0
    return json.loads(summary.read_text())


def _landed_after_one_waypoint(s: dict, mocap: str) -> None:
    assert s["completed"] and s["final_state"] == "landed"
    assert s["waypoints_reached"] == 1
    assert s["collisions"] is None          # the daemon has no ground truth of a real peer
    assert s["mocap_frames"] > 100 * s["duration_s"] * 0.8 or mocap == "vrpn"
    assert s["mocap_malformed"] == 0


def test_the_printed_fly_command_flies_the_simulator(tmp_path: Path) -> None:
    """NatNet and AR.Drone on ports the system chose: the command mocapnav sim prints, run as
    printed, flies it."""
    mission = _mission(tmp_path)
    with SimProcess(tmp_path, "--mission", str(mission), "--mocap", "natnet",
                    "--link", "ardrone") as sim:
        argv = shlex.split(sim.info["fly"])
        assert argv[:3] == ["mocapnav", "fly", str(mission)]
        ports = sim.info["ports"]
        assert sim.info["mocap"] == f"natnet://127.0.0.1:{ports['natnet']['command']}"
        assert f"ardrone://127.0.0.1:{ports['ardrone']['at']}" in sim.info["link"]
        assert f"fly with: {sim.info['fly']}" in sim.text
        _landed_after_one_waypoint(_fly(tmp_path, argv[2:]), "natnet")


def test_fly_vrpn_and_mavlink_against_a_separate_simulator(tmp_path: Path) -> None:
    """VRPN (TCP, the device named in the URL) and a simulated PX4 over udpout, on ports the
    system chose; with --ports auto the vehicle streams to nobody unprompted."""
    mission = _mission(tmp_path)
    with SimProcess(tmp_path, "--mission", str(mission), "--mocap", "vrpn",
                    "--link", "mavlink") as sim:
        ports = sim.info["ports"]
        assert sim.info["streams_to"] == {} and "streams to" not in sim.text
        s = _fly(tmp_path, [str(mission),
                            "--mocap", f"vrpn://drone@tcp://127.0.0.1:{ports['vrpn']['tcp']}",
                            "--link", f"mavlink://udpout:127.0.0.1:{ports['mavlink']['udp']}"])
        _landed_after_one_waypoint(s, "vrpn")


def test_port_base_puts_every_port_at_its_offset_and_udpin_flies(tmp_path: Path) -> None:
    """--port-base N: NatNet N, MAVLink N+5 streaming to N+6 and N+7; the daemon, bound on
    N+6 (mavlink://udpin:), flies whoever streams to it first, as it flies PX4 SITL on 14540."""
    base = free_port_base()
    mission = _mission(tmp_path)
    with SimProcess(tmp_path, "--mission", str(mission), "--mocap", "natnet", "--link",
                    "mavlink", ports=("--port-base", str(base))) as sim:
        assert sim.info["ports"] == {"natnet": {"command": base}, "mavlink": {"udp": base + 5}}
        assert sim.info["streams_to"] == {"mavlink": [base + 6, base + 7]}
        assert (f"mavlink on 127.0.0.1 (udp {base + 5}; streams to 127.0.0.1 ports "
                f"{base + 6}, {base + 7})") in sim.text
        s = _fly(tmp_path, [str(mission), "--mocap", sim.info["mocap"],
                            "--link", f"mavlink://udpin:127.0.0.1:{base + 6}"])
        _landed_after_one_waypoint(s, "natnet")


def test_sim_serves_a_mission_seed_of_zero(tmp_path: Path) -> None:
    """``seed: 0`` in the mission wins over the config's ``sim.seed`` (0 is not "unset")."""
    mission = tmp_path / "seeded.yaml"
    mission.write_text("name: seeded\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1}\n"
                       "sim: {seed: 0}\n", encoding="utf-8")
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("sim: {seed: 7}\n", encoding="utf-8")
    with SimProcess(tmp_path, "--mission", str(mission), "--mocap", "natnet", "--link",
                    "ardrone", "--config", str(cfg)) as sim:
        assert "mission 'seeded', seed 0" in sim.text, sim.text
        assert f"--mocap {sim.info['mocap']} --link " in sim.text


def test_listen_prints_the_simulators_poses(tmp_path: Path) -> None:
    with SimProcess(tmp_path, "--mission", str(_mission(tmp_path)), "--mocap", "natnet",
                    "--link", "ardrone") as sim:
        out = subprocess.run(
            [sys.executable, "-m", "mocapnav", "listen", "--mocap", sim.info["mocap"],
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
    port = free_udp_port()                      # nobody's: not a simulator's standard port
    proc = subprocess.Popen(
        [sys.executable, "-m", "mocapnav", "listen", "--mocap", f"natnet://127.0.0.1:{port}",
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


def _docs_mavsdk_script(port: int) -> str:
    """The MAVSDK script of docs/lab.md, on loopback and ``port`` (the docs bind 0.0.0.0:14540,
    as for SITL)."""
    text = (ROOT / "docs" / "lab.md").read_text(encoding="utf-8")
    start = text.index("```python", text.index("mocapnav sim --link mavlink --vision"))
    body = text[start + len("```python"):text.index("```", start + 9)]
    assert "udpin://0.0.0.0:14540" in body
    return body.replace("udpin://0.0.0.0:14540", f"udpin://127.0.0.1:{port}")


def test_the_docs_mavsdk_script_flies_mocapnav_sim(tmp_path: Path) -> None:
    """The script as the docs give it, on the port the simulated PX4 streams to (--port-base
    N: N+6, where the standard layout has 14540)."""
    pytest.importorskip("mavsdk.asyncio")
    base = free_port_base()
    script = tmp_path / "mavsdk_takeoff.py"
    script.write_text(_docs_mavsdk_script(base + 6), encoding="utf-8")
    with SimProcess(tmp_path, "--mission", str(_mission(tmp_path)), "--mocap", "natnet",
                    "--link", "mavlink", "--vision", ports=("--port-base", str(base))):
        out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                             timeout=60, cwd=tmp_path)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    lines = out.stdout.splitlines()
    (down,) = [float(x.split()[1]) for x in lines if x.startswith("down_m ")]
    assert -1.2 < down < -0.8 and "landed and disarmed" in lines
