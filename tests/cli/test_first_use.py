"""What a new user trips on, each met the way a user meets it: a wrong rigid-body name, a
mocap server that never answers, a joystick that is not one, the experiments run from
another folder, a second ``mocapnav sim``. Real sockets on ports chosen at run time."""

from __future__ import annotations

import asyncio
import json
import os
import re
import socket
import threading
from pathlib import Path

import pytest
from helpers import free_udp_port

from mocapnav.cli import _experiment_missions, main
from mocapnav.config import Config, load_config
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import standard_ports
from mocapnav.runtime.protocols import PROTOCOLS
from mocapnav.runtime.standalone import serve_simulator

ROOT = Path(__file__).resolve().parents[2]
HOVER = str(ROOT / "missions" / "hover.yaml")


def _write(path: Path, text: str) -> str:
    path.write_text(text, encoding="utf-8")
    return str(path)


class SimThread:
    """``serve_simulator`` (what ``mocapnav sim`` runs) on ephemeral ports in a thread."""

    def __init__(self, cfg: Config, mission_path: str) -> None:
        self.cfg, self.mission = cfg, load_mission(mission_path, cfg)
        self.peers: dict = {}
        self._ready = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task | None = None
        self._thread = threading.Thread(target=self._main, daemon=True)

    def _main(self) -> None:
        async def serve() -> None:
            self._loop = asyncio.get_running_loop()
            self._task = asyncio.current_task()
            ports = {name: {k: 0 for k in p} for name, p in standard_ports().items()}

            def ready(peers: dict) -> None:
                self.peers = peers
                self._ready.set()
            try:
                await serve_simulator(self.cfg, self.mission, 0, "natnet", "ardrone",
                                      "127.0.0.1", ports=ports, on_ready=ready)
            except asyncio.CancelledError:
                pass
        asyncio.run(serve())

    def __enter__(self) -> SimThread:
        self._thread.start()
        assert self._ready.wait(10.0), "the simulator did not start"
        return self

    def url(self, protocol: str) -> str:
        """The URL of this simulator's ``protocol`` server (its ports, not the standard ones a
        ``mocapnav sim`` beside the suite may serve)."""
        return PROTOCOLS[protocol].url(self.peers[protocol])  # type: ignore[misc]

    def __exit__(self, *exc) -> None:
        assert self._loop is not None and self._task is not None
        self._loop.call_soon_threadsafe(self._task.cancel)
        self._thread.join(10.0)


# -- 1: no pose of the drone: say what was heard ------------------------------------------------
def test_a_wrong_rigid_body_names_the_bodies_seen(tmp_path: Path, capsys) -> None:
    """The simulator streams 'Drone1' and 'box'; the flight expects 'drone' (the default)."""
    mission = _write(tmp_path / "m.yaml",
                     "name: boxed\nobstacles:\n  - {name: box, size_m: [0.4, 0.4], x_m: 2.0, "
                     "y_m: 2.0}\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, hold_s: 2}\n")
    sim_cfg = load_config(_write(tmp_path / "sim.yaml", "drone: {rigid_body: Drone1}\n"))
    fly_cfg = _write(tmp_path / "fly.yaml", "navigator: {first_pose_timeout_s: 1.5}\n")
    summary = tmp_path / "s.json"
    with SimThread(sim_cfg, mission) as sim:
        port = sim.peers["natnet"].ports["command"]
        code = main(["fly", mission, "--headless", "--no-log", "--config", fly_cfg,
                     "--mocap", f"natnet://127.0.0.1:{port}", "--link", sim.url("ardrone"),
                     "--summary-json", str(summary)])
    captured = capsys.readouterr()
    assert code == 1
    s = json.loads(summary.read_text())
    assert s["reason"] == "no_pose" and s["mocap_frames"] > 0
    # the frames heard by the step that decided it: the AR.Drone link's cycle steps the
    # supervisor, and a frame may still come before the flight's end (the summary's count)
    heard = re.search(r"in 1\.5 s: (\d+) frames from", s["error"] or "")
    assert heard is not None and s["mocap_frames"] - 2 <= int(heard[1]) <= s["mocap_frames"]
    expected = (f"no pose of rigid body 'drone' in 1.5 s: {heard[1]} frames from "
                f"127.0.0.1:{port} carried bodies 'Drone1', 'box'; set drone.rigid_body")
    assert expected in s["error"]
    assert f"mocapnav: error: {expected}" in captured.err
    assert "Traceback" not in captured.err
    assert any(e["kind"] == "warning" and expected in e["detail"] for e in s["events"])


def test_no_answer_at_all_says_so(tmp_path: Path, capsys) -> None:
    """A silent address: no frames, and the message names it and what to check."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        fly_cfg = _write(tmp_path / "fly.yaml", "navigator: {first_pose_timeout_s: 0.5}\n")
        at, navdata = free_udp_port(), free_udp_port()   # no drone there either
        code = main(["fly", HOVER, "--headless", "--no-log", "--config", fly_cfg, "--mocap",
                     f"natnet://127.0.0.1:{port}", "--link",
                     f"ardrone://127.0.0.1:{at}?navdata_port={navdata}"])
    err = capsys.readouterr().err
    assert code == 1
    assert (f"mocapnav: error: no pose of rigid body 'drone' in 0.5 s: no frames from "
            f"127.0.0.1:{port} (no answer: is the mocap system running") in err


def test_a_body_seen_but_never_tracked_is_said_so(tmp_path: Path, capsys) -> None:
    """The drone's body is in every frame but untracked (the simulator occludes it from the
    start): the message says it was carried, not that the name is wrong."""
    mission = _write(tmp_path / "m.yaml",
                     "name: hidden\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1}\nsim:\n"
                     "  occlusions: [{start_s: 0.0, duration_s: 100.0, mode: untracked}]\n")
    fly_cfg = _write(tmp_path / "fly.yaml", "navigator: {first_pose_timeout_s: 1.0}\n")
    assert main(["fly", mission, "--fast", "--headless", "--no-log", "--config", fly_cfg]) == 1
    err = capsys.readouterr().err
    assert "mocapnav: error: no pose of rigid body 'drone' in 1.0 s: " in err
    assert "carried it, but never tracked" in err and "set drone.rigid_body" not in err


def test_the_dashboard_says_what_is_heard_while_waiting(tmp_path: Path) -> None:
    """Before the first pose, the dashboard's failsafe line names the body awaited and the
    bodies heard from whom."""
    from mocapnav.runtime.assembly import FlightOptions, fly
    from mocapnav.runtime.protocols import parse

    mission = _write(tmp_path / "m.yaml", "name: h\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1}\n")
    sim_cfg = load_config(_write(tmp_path / "sim.yaml", "drone: {rigid_body: Drone1}\n"))
    cfg = load_config(_write(tmp_path / "fly.yaml", "navigator: {first_pose_timeout_s: 1.0}\n"))
    stages: list[str] = []
    with SimThread(sim_cfg, mission) as sim:
        port = sim.peers["natnet"].ports["command"]
        opts = FlightOptions(parse(f"natnet://127.0.0.1:{port}", "mocap"),
                             parse(sim.url("ardrone"), "link"))
        result = fly(cfg, load_mission(mission, cfg), opts,
                     on_snapshot=lambda snap: stages.append(snap.stage))
    assert result.summary()["reason"] == "no_pose"
    waiting = [st for st in stages if st.startswith("waiting for rigid body 'drone': ")]
    assert waiting[-1].endswith(f" frames from 127.0.0.1:{port}, bodies 'Drone1'")
    assert stages[-1] == result.summary()["error"]
    assert stages[-1].startswith("no pose of rigid body 'drone' in 1.0 s: ")


# -- 2: listen gives up ---------------------------------------------------------------------
def test_listen_without_a_server_gives_up_naming_the_url(capsys) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        code = main(["listen", "--mocap", f"natnet://127.0.0.1:{port}", "--timeout-s", "1"])
    err = capsys.readouterr().err
    assert code == 1
    assert err.startswith(f"mocapnav: error: no frames from natnet://127.0.0.1:{port} in 1 s")
    assert "Broadcast Frame Data" in err and "--timeout-s" in err and "Traceback" not in err


@pytest.mark.parametrize("value", ["0", "-1", "inf", "nan"])
def test_listen_refuses_a_timeout_that_is_not_one(value: str, capsys) -> None:
    assert main(["listen", "--mocap", "natnet://127.0.0.1", "--timeout-s", value]) == 2
    assert capsys.readouterr().err.startswith("mocapnav: error: --timeout-s: ")


# -- 3: a joystick that is not one ------------------------------------------------------------
@pytest.mark.parametrize(("device", "message"), [
    ("/dev/null", "/dev/null is not a joystick: a character device, but not an input device"),
    ("/nonexistent/js0", "/nonexistent/js0: no such device"),
    ("/", "/ is not a joystick: a folder"),
    (HOVER, "is not a joystick: not a character device"),
])
def test_a_joystick_that_is_not_one_is_refused_up_front(device: str, message: str,
                                                        capsys) -> None:
    assert main(["fly", HOVER, "--fast", "--headless", "--no-log", "--joystick", device]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mocapnav: error: --joystick: ") and message in err, err
    assert main(["joystick", device]) == 2
    assert message in capsys.readouterr().err


def test_operator_joystick_in_the_config_is_checked_at_check_time(tmp_path: Path,
                                                                  capsys) -> None:
    cfg = _write(tmp_path / "lab.yaml", "operator: {joystick: /dev/null}\n")
    assert main(["check", HOVER, "--config", cfg]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: {cfg}: operator.joystick: /dev/null is not a "
                          f"joystick"), err
    assert main(["fly", HOVER, "--fast", "--headless", "--no-log", "--config", cfg]) == 2
    assert f"{cfg}: operator.joystick" in capsys.readouterr().err


def test_a_fifo_still_serves_as_a_recorded_joystick(tmp_path: Path) -> None:
    from mocapnav.operator.joystick import joystick_problem

    fifo = tmp_path / "js0"
    os.mkfifo(fifo)
    assert joystick_problem(fifo) is None


# -- 4: experiments from another folder ---------------------------------------------------------
def test_experiments_find_their_missions_from_another_folder(tmp_path: Path,
                                                             monkeypatch) -> None:
    """From another folder the clone's missions are found (repo_root is the clone mocapnav
    runs from; with ``pip install .`` it is site-packages, which holds no missions, so the
    clone is passed as it would be for a run from the clone)."""
    monkeypatch.chdir(tmp_path)
    assert _experiment_missions(None, repo_root=ROOT) == ROOT / "missions" / "thesis"


def test_experiments_say_honestly_what_is_missing(tmp_path: Path, monkeypatch,
                                                  capsys) -> None:
    monkeypatch.chdir(tmp_path)
    from mocapnav.errors import ConfigError

    with pytest.raises(ConfigError, match="the thesis's missions are not in") as e:
        _experiment_missions(None, repo_root=tmp_path / "not-a-clone")
    assert "--only" not in str(e.value) and "--missions DIR" in str(e.value)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["experiments", "--missions", str(empty), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: --missions: {empty} lacks the experiments' "
                          f"missions hover_60s.yaml") and "--only" not in err
    assert main(["experiments", "--missions", str(tmp_path / "nope")]) == 2
    assert "--missions: " in capsys.readouterr().err


# -- 5: a second mocapnav sim ---------------------------------------------------------------
def test_a_second_simulator_names_the_port_and_the_likely_holder(capsys) -> None:
    """Two simulators on the same ports (a second ``mocapnav sim``): the second names the
    port and says another mocapnav sim probably holds it; the CLI's boundary makes it one
    line and exit 1."""
    from mocapnav.aio.net import NetError
    from mocapnav.cli import _error
    from mocapnav.mission import Mission

    with SimThread(Config(), HOVER) as first:
        ports = {name: dict(peer.ports) for name, peer in first.peers.items()}
        port = ports["natnet"]["command"]
        with pytest.raises(NetError) as e:
            asyncio.run(serve_simulator(Config(), Mission.hover(name="sim"), 0, "natnet",
                                        "ardrone", "127.0.0.1", ports=ports))
    assert str(e.value).startswith(f"cannot bind UDP 127.0.0.1:{port}: ")
    assert f"another 'mocapnav sim' (or another program) is probably serving port {port}" \
        in str(e.value)
    assert _error(e.value, debug=False) == 1
    err = capsys.readouterr().err
    assert err.startswith("mocapnav: error: cannot bind") and "Traceback" not in err
