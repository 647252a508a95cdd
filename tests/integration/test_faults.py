"""Faults in the air (issue 16), each in the set-up where it was found: ``mocapnav sim`` in one
process, ``mocapnav fly`` in another over loopback sockets on ports chosen at run time, the
fault injected while the drone flies (the simulator killed and restarted, real signals)."""

from __future__ import annotations

import base64
import fcntl
import json
import os
import resource
import select
import shlex
import signal
import socket
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import pytest

from helpers import ROOT, SimProcess, free_port_base, write_file
from mocapnav.flightlog.reader import read_log

AIRBORNE_TIMEOUT_S = 40.0
EXIT_TIMEOUT_S = 60.0
REF_FLY_BIT = 1 << 9         # AT*REF: take off / stay in the air
REF_EMERGENCY_BIT = 1 << 8   # AT*REF: toggles the emergency state (motors cut)
# a long leg, so that the drone is mid-mission whenever the fault comes
MISSION = ("name: long_leg\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, yaw_deg: 0, hold_s: 0}\n"
           "  - {x_m: 1.5, y_m: 0, z_m: 1, yaw_deg: 0, hold_s: 4}\n"
           "  - {x_m: 0, y_m: 0, z_m: 1, yaw_deg: 0, hold_s: 4}\n"
           "on_finish: land\ntimeout_s: 120\n")


_read: dict[Path, tuple[int, list]] = {}     # a log's size when last read, and its records


def _records(log: Path) -> list:
    """What the (maybe still growing) log holds so far. The writer adds whole chunks, a few
    a second: a log read again at the same size is not parsed again (the tests poll it every
    0.1 s, and parsing all of a growing log each time was most of their own CPU)."""
    try:
        size = log.stat().st_size
    except OSError:
        return []
    seen = _read.get(log)
    if seen is not None and seen[0] == size:
        return seen[1]
    try:
        records = list(read_log(log))
    except Exception:   # noqa: BLE001 - the file may not hold a whole record yet
        return []
    _read[log] = (size, records)
    return records


def _events(log: Path) -> list[tuple[float, str, str]]:
    return [(r.t_s, r.payload["kind"], r.payload.get("detail", ""))
            for r in _records(log) if r.channel == "/event"]


class Fly:
    """``mocapnav fly`` (headless, its log and summary in ``tmp``) against ``sim``'s printed
    command, with ``config`` (YAML text) as its --config."""

    def __init__(self, tmp: Path, sim: SimProcess, config: str = "") -> None:
        self.log, self.summary_path = tmp / "flight.mcap", tmp / "s.json"
        argv = shlex.split(sim.info["fly"])[2:]
        cfg = write_file(tmp, "fly.yaml", config or "{}\n")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mocapnav", "fly", *argv, "--config", str(cfg),
             "--headless", "--log", str(self.log), "--summary-json", str(self.summary_path)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.out = self.err = ""

    def wait_for(self, kind: str, after_s: float = 0.0) -> None:
        """Until the log holds an event ``kind``, then ``after_s`` more seconds."""
        deadline = time.monotonic() + AIRBORNE_TIMEOUT_S
        while not any(k == kind for _, k, _ in _events(self.log)):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.proc.kill()
                out, err = self.proc.communicate()
                raise AssertionError(f"the flight never logged {kind}:\n{out}\n{err}")
            time.sleep(0.1)
        time.sleep(after_s)

    def finish(self) -> int:
        try:
            self.out, self.err = self.proc.communicate(timeout=EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.out, self.err = self.proc.communicate()
            raise AssertionError(f"the flight did not end:\n{self.out}\n{self.err}") from None
        assert "Traceback" not in self.err, self.err
        return self.proc.returncode

    @property
    def summary(self) -> dict:
        return json.loads(self.summary_path.read_text())


def _sim(tmp: Path, mission: Path, base: int, *args: str) -> SimProcess:
    tmp.mkdir(exist_ok=True)
    return SimProcess(tmp, "--mission", str(mission), *args,
                      ports=("--port-base", str(base)))


# -- finding 1: a vehicle reset mid-mission ---------------------------------------------------
def test_a_vehicle_reset_mid_mission_ends_it_without_a_new_take_off(tmp_path: Path) -> None:
    """The simulator killed mid-leg and a fresh one started on the same ports: its drone sits
    landed. The flight ends (``vehicle_reset``, exit 1) and the fresh drone never takes off:
    the link sends no REF fly bit to a drone that reports landed. The failsafe's own deadlines
    are longer than the restart, so that it is the reset that ends the flight."""
    mission = write_file(tmp_path, "m.yaml", MISSION)
    base = free_port_base()
    first = _sim(tmp_path / "a", mission, base)
    try:
        fly = Fly(tmp_path, first, "failsafe: {lost_land_s: 60, link_lost_end_s: 60}\n")
        fly.wait_for("phase:mission", after_s=1.0)
    finally:
        first.proc.kill()          # a reset: no goodbye
        first.close()
    t_killed = time.monotonic()
    with _sim(tmp_path / "b", mission, base):
        code = fly.finish()
    assert time.monotonic() - t_killed < EXIT_TIMEOUT_S
    s = fly.summary
    assert code == 1, fly.out + fly.err
    assert s["reason"] == "vehicle_reset" and not s["completed"]
    assert s["final_state"] == "landed"
    events = _events(fly.log)
    regained = max(t for t, k, _ in events if k == "link_regained")
    after = [d for t, k, d in events if k == "vehicle_mode" and t >= regained]
    assert after and not {"taking_off", "flying", "hovering"} & set(after), after
    # on the wire: from the moment the link was lost, no REF carried the fly bit (bit 9)
    lost = min(t for t, k, _ in events if k == "link_lost")
    refs = [int(cmd.split(b",")[1]) for r in _records(fly.log)
            if r.channel == "/link/tx" and r.t_s >= lost
            for cmd in base64.b64decode(r.payload["data"]).split(b"\r")
            if cmd.startswith(b"AT*REF=")]
    assert refs and not any(ref & REF_FLY_BIT for ref in refs)


# -- item 4: the vehicle's own failsafe --------------------------------------------------------
def test_the_vehicles_own_failsafe_ends_the_flight_with_its_own_reason(tmp_path: Path) -> None:
    """A simulated PX4 (``mocapnav sim --link mavlink``) and ``mocapnav fly``; the fly process
    frozen (SIGSTOP) for 1.5 s mid-mission: no setpoints and no vision, so the vehicle's own
    failsafe takes it out of OFFBOARD (its position lost after 0.5 s without vision: "Failsafe:
    no local position, descending", AUTO.LAND). Once the daemon runs again it sees
    that the vehicle left OFFBOARD on its own: the flight lands and ends ``vehicle_failsafe``
    naming the mode (exit 1), not ``vehicle_reset``: nothing rebooted."""
    mission = write_file(tmp_path, "m.yaml", MISSION)
    with _sim(tmp_path / "a", mission, free_port_base(), "--link", "mavlink") as sim:
        fly = Fly(tmp_path, sim, "failsafe: {lost_land_s: 60, link_lost_end_s: 60}\n")
        fly.wait_for("phase:mission", after_s=1.0)
        fly.proc.send_signal(signal.SIGSTOP)
        try:
            time.sleep(1.5)
        finally:
            fly.proc.send_signal(signal.SIGCONT)
        code = fly.finish()
    s = fly.summary
    assert code == 1, fly.out + fly.err
    assert s["reason"] == "vehicle_failsafe" and not s["completed"], (s["reason"], s.get("error"))
    assert s["error"].startswith("vehicle failsafe: the vehicle left OFFBOARD for AUTO.LAND on "
                                 "its own"), s["error"]
    assert s["final_state"] == "landed"
    assert any(d.startswith("vehicle failsafe") for _, k, d in _events(fly.log)
               if k == "warning")


# -- finding 2: SIGHUP, and signals during the landing ----------------------------------------
SHORT = ("name: short\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, yaw_deg: 0, hold_s: 1}\n"
         "on_finish: land\n")


class Terminal:
    """A pseudo-terminal that ``mocapnav fly`` has as its controlling terminal (stdin, stdout,
    stderr), its output drained by a thread; :meth:`hang_up` closes it as a terminal window
    or a dropped SSH session does (the kernel then sends SIGHUP)."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        self.output = bytearray()
        self._open = True
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        while self._open:
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if ready and self._open:
                try:
                    self.output += os.read(self.master, 65536)
                except OSError:
                    return

    def popen(self, argv: list[str]) -> subprocess.Popen:
        def controlling_terminal() -> None:      # in the child, a session leader already
            fcntl.ioctl(0, termios.TIOCSCTTY, 0)

        proc = subprocess.Popen(argv, stdin=self.slave, stdout=self.slave, stderr=self.slave,
                                cwd=ROOT, start_new_session=True,
                                preexec_fn=controlling_terminal,
                                env={**os.environ, "PYTHONUNBUFFERED": "1", "TERM": "xterm"})
        os.close(self.slave)
        return proc

    def hang_up(self) -> None:
        self._open = False
        self._reader.join()
        os.close(self.master)


def test_the_terminal_closing_lands_the_drone(tmp_path: Path) -> None:
    """``mocapnav fly`` with its dashboard on a terminal that closes mid-mission (SIGHUP, and
    every later write to it fails): the drone lands, the summary and the log are written, exit
    129 (128 + SIGHUP), no traceback."""
    mission = write_file(tmp_path, "m.yaml", MISSION)
    with _sim(tmp_path / "a", mission, free_port_base()) as sim:
        log, summary = tmp_path / "flight.mcap", tmp_path / "s.json"
        term = Terminal()
        proc = term.popen([sys.executable, "-m", "mocapnav", "fly",
                           *shlex.split(sim.info["fly"])[2:], "--log", str(log),
                           "--summary-json", str(summary)])
        try:
            deadline = time.monotonic() + AIRBORNE_TIMEOUT_S
            while not any(k == "phase:mission" for _, k, _ in _events(log)):
                assert time.monotonic() < deadline and proc.poll() is None, term.output[-2000:]
                time.sleep(0.1)
            time.sleep(1.0)
            assert b"mocapnav" in term.output           # the dashboard was drawn
        finally:
            term.hang_up()
        code = proc.wait(EXIT_TIMEOUT_S)
    assert code == 129, code
    s = json.loads(summary.read_text())
    assert s["reason"] == "hangup" and s["signal"] == "hangup"
    assert s["final_state"] == "landed"
    records = _records(log)
    phases = [r.payload["kind"] for r in records if r.channel == "/event"
              and r.payload["kind"].startswith("phase:")]
    assert phases[-2:] == ["phase:landing", "phase:done"]
    assert any(r.channel == "/summary" for r in records)        # the log closed whole


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143),
                                              (signal.SIGHUP, 129)],
                         ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_during_the_final_landing_keeps_its_exit_code(tmp_path: Path, signum: int,
                                                               code: int) -> None:
    """The mission completed and the drone is landing when the signal comes: the landing goes
    on, and the exit code is the signal's, not 0."""
    mission = write_file(tmp_path, "m.yaml", SHORT)
    with _sim(tmp_path / "a", mission, free_port_base()) as sim:
        fly = Fly(tmp_path, sim)
        fly.wait_for("phase:landing")
        fly.proc.send_signal(signum)
        assert fly.finish() == code, fly.out + fly.err
    s = fly.summary
    assert s["reason"] == "completed" and s["final_state"] == "landed"
    assert s["signal"] is not None


# -- finding 3: Ctrl-C and the emergency stop while the link is down ----------------------------
OUTAGE = "failsafe: {link_lost_end_s: 3.0}\n"   # past it the old code gave up without landing


def _outage(tmp_path: Path, signals: int, outage_s: float, config: str = OUTAGE
            ) -> tuple[Fly, float]:
    """The simulator frozen (SIGSTOP: no mocap, no navdata) mid-mission for ``outage_s``;
    ``signals`` SIGINTs to the flight 1.5 s into it. Returns the flight (ended) and the
    log time at which the simulator was frozen (about: the last navdata received)."""
    mission = write_file(tmp_path, "m.yaml", MISSION)
    with _sim(tmp_path / "a", mission, free_port_base()) as sim:
        fly = Fly(tmp_path, sim, config)
        fly.wait_for("phase:mission", after_s=1.0)
        sim.proc.send_signal(signal.SIGSTOP)
        try:
            time.sleep(1.5)
            for _ in range(signals):
                fly.proc.send_signal(signal.SIGINT)
                time.sleep(0.3)
            time.sleep(max(0.0, outage_s - 1.5 - 0.3 * signals))
        finally:
            sim.proc.send_signal(signal.SIGCONT)
        fly.finish()
    rx = [r.t_s for r in _records(fly.log) if r.channel == "/link/rx"]
    lost = min(t for t, k, _ in _events(fly.log) if k == "link_lost")
    return fly, max(t for t in rx if t < lost)


def _refs_after(log: Path, t_s: float) -> list[tuple[float, int]]:
    """(log time, REF argument) of every AT*REF sent after ``t_s``."""
    return [(r.t_s, int(cmd.split(b",")[1])) for r in _records(log)
            if r.channel == "/link/tx" and r.t_s > t_s
            for cmd in base64.b64decode(r.payload["data"]).split(b"\r")
            if cmd.startswith(b"AT*REF=")]


def _first_rx_after(log: Path, t_s: float) -> float:
    return min(r.t_s for r in _records(log) if r.channel == "/link/rx" and r.t_s > t_s)


def test_ctrl_c_during_a_link_outage_lands_the_drone_when_it_answers(tmp_path: Path) -> None:
    """A 6 s outage (longer than link_lost_end_s, 3 s here), Ctrl-C 1.5 s into it: the landing
    is queued and goes out with the first navdata after the outage (no fly bit); the drone
    lands; exit 130. Before: the flight ended at link_lost_end_s (link_lost, exit 1) with the
    drone in the air and nobody in control."""
    fly, frozen = _outage(tmp_path, signals=1, outage_s=6.0)
    s = fly.summary
    assert fly.proc.returncode == 130, fly.out + fly.err
    assert s["reason"] == "interrupted" and s["final_state"] == "landed", s
    assert s["end_confirmed"] is True
    assert any("landing queued" in d for _, k, d in _events(fly.log))
    back = _first_rx_after(fly.log, frozen + 3.0)
    refs = _refs_after(fly.log, back - 1e-3)
    assert refs and refs[0][0] - back < 0.1                    # with the first navdata
    assert not any(ref & REF_FLY_BIT for _, ref in refs)        # a landing, from then on


def test_an_emergency_stop_during_a_link_outage_goes_out_when_it_answers(tmp_path: Path
                                                                         ) -> None:
    """Two Ctrl-Cs during the outage: the motor cut goes out with the first navdata after it
    (REF emergency bit), exit 130, the drone in emergency. Before: nothing was sent and the
    flight ended at link_lost_end_s."""
    fly, frozen = _outage(tmp_path, signals=2, outage_s=6.0)
    s = fly.summary
    assert fly.proc.returncode == 130, fly.out + fly.err
    assert s["reason"] == "interrupted" and s["final_state"] == "emergency", s
    back = _first_rx_after(fly.log, frozen + 3.0)
    refs = _refs_after(fly.log, back - 1e-3)
    assert refs and refs[0][0] - back < 0.1 and refs[0][1] & REF_EMERGENCY_BIT


def test_a_landing_the_vehicle_never_confirms_ends_with_a_message_and_exit_1(tmp_path: Path
                                                                            ) -> None:
    """The outage outlasts the retry (failsafe.land_retry_s, 2 s here): the flight ends saying
    the landing could not be confirmed, exit 1 (not 130), summary end_confirmed false."""
    fly, _ = _outage(tmp_path, signals=1, outage_s=7.0,
                     config="failsafe: {link_lost_end_s: 3.0, land_retry_s: 2.0}\n")
    s = fly.summary
    assert fly.proc.returncode == 1, fly.out + fly.err
    assert s["end_confirmed"] is False and "could not be confirmed" in s["error"]
    assert "could not be confirmed" in fly.err


# -- finding 6: a flood from the same host ------------------------------------------------------
def _udp_ports(pid: int) -> set[int]:
    """The local ports of the UDP sockets process ``pid`` holds (IPv4, from /proc)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:["):-1])
    with open("/proc/net/udp", encoding="ascii") as f:
        rows = [line.split() for line in f.readlines()[1:]]
    return {int(r[1].split(":")[1], 16) for r in rows if r[9] in inodes}


def test_a_flood_from_the_same_host_is_counted_and_never_logged(tmp_path: Path) -> None:
    """Datagrams from 127.0.0.1 on a port that is neither the mocap server's nor the drone's,
    sent to every UDP socket of the flight: all counted as foreign, none written to the log
    (the tap checks address and port before it writes); the flight completes."""
    mission = write_file(tmp_path, "m.yaml", SHORT.replace("hold_s: 1", "hold_s: 6"))
    with _sim(tmp_path / "a", mission, free_port_base()) as sim:
        fly = Fly(tmp_path, sim)
        fly.wait_for("phase:mission")
        ports = _udp_ports(fly.proc.pid)
        assert len(ports) >= 3, ports                 # NatNet, navdata, AT
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as flood:
            flood.bind(("127.0.0.1", 0))
            flooder = flood.getsockname()[1]
            sent = 0
            for _ in range(40):                          # ~4 s, 8 000 datagrams a port
                for _ in range(200):
                    for port in ports:
                        try:
                            flood.sendto(b"\x07\x00" + b"x" * 200, ("127.0.0.1", port))
                            sent += 1
                        except OSError:
                            pass
                time.sleep(0.1)
        code = fly.finish()
    s = fly.summary
    assert code == 0 and s["completed"], fly.out + fly.err
    foreign = s["mocap_foreign"] + s["link_foreign"]
    assert foreign > sent // 10, (foreign, sent)       # the kernel may drop some of them
    peers = {r.payload["peer"] for r in _records(fly.log)
             if r.channel in ("/mocap/raw", "/link/rx") and r.payload["direction"] == "rx"}
    assert peers and f"127.0.0.1:{flooder}" not in peers, peers


# -- finding 4: forged Motive frames from the server's own address and port ---------------------
def _raw_udp_socket() -> socket.socket | None:
    """A raw IPv4 socket (to forge a datagram's source address and port), or None without
    the privilege (CAP_NET_RAW)."""
    try:
        return socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW)
    except PermissionError:
        return None


def _spoofed(src: tuple[str, int], dst: tuple[str, int], payload: bytes) -> bytes:
    """An IPv4 + UDP datagram from ``src`` to ``dst`` (the kernel fills the IP checksum; a
    zero UDP checksum means none)."""
    udp = struct.pack("!HHHH", src[1], dst[1], 8 + len(payload), 0) + payload
    ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0x4000, 64,
                     socket.IPPROTO_UDP, 0, socket.inet_aton(src[0]), socket.inet_aton(dst[0]))
    return ip + udp


def test_forged_frames_from_the_servers_address_are_a_conflict_and_the_drone_lands(
        tmp_path: Path) -> None:
    """20 forged NatNet frames per real one from the server's own address and port (a raw
    socket), the body 2 m away, with their own frame counter: the flight reports
    mocap_conflict and lands (exit 1). Before: the drone flew to the ghost and the flight
    reported completed, exit 0."""
    from mocapnav.codecs import natnet as N

    raw = _raw_udp_socket()
    if raw is None:
        pytest.skip("forging a source address needs a raw socket (CAP_NET_RAW)")
    mission = write_file(tmp_path, "m.yaml", MISSION)
    with raw, _sim(tmp_path / "a", mission, free_port_base()) as sim:
        server = ("127.0.0.1", sim.info["ports"]["natnet"]["command"])
        fly = Fly(tmp_path, sim)
        fly.wait_for("waypoint_reached")
        targets = _udp_ports(fly.proc.pid)
        n, t_end = 0, time.monotonic() + 6.0
        while time.monotonic() < t_end and fly.proc.poll() is None:
            n += 1
            frame = N.Frame(n, (N.RigidBody(1, (-2.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)),))
            payload = N.encode(frame, (3, 0))
            for port in targets:
                raw.sendto(_spoofed(server, ("127.0.0.1", port), payload), ("127.0.0.1", 0))
            time.sleep(0.0005)
        code = fly.finish()
    s = fly.summary
    assert n > 200
    assert code == 1 and s["reason"] == "mocap_conflict", (code, s["reason"], fly.err)
    assert s["final_state"] == "landed" and "mocap conflict" in fly.err


def test_forged_frames_on_a_px4_flight_are_a_conflict_and_the_drone_lands(
        tmp_path: Path) -> None:
    """The same forgery against a simulated PX4 (``mocapnav sim --link mavlink``): 20 forged
    frames per real one, the body 2 m away; its EKF2 gates the vision innovations (the
    simulator's sim/autopilot/vision_fusion.py), the link reports LOCAL_POSITION_NED into the
    agreement check. The flight reports mocap_conflict and the vehicle lands (exit 1)."""
    from mocapnav.codecs import natnet as N

    raw = _raw_udp_socket()
    if raw is None:
        pytest.skip("forging a source address needs a raw socket (CAP_NET_RAW)")
    mission = write_file(tmp_path, "m.yaml", MISSION)
    with raw, _sim(tmp_path / "a", mission, free_port_base(), "--link", "mavlink") as sim:
        server = ("127.0.0.1", sim.info["ports"]["natnet"]["command"])
        fly = Fly(tmp_path, sim)
        fly.wait_for("waypoint_reached")
        targets = _udp_ports(fly.proc.pid)
        n, t_end = FORGED_FRAME_BASE, time.monotonic() + 6.0
        while time.monotonic() < t_end and fly.proc.poll() is None:
            n += 1
            frame = N.Frame(n, (N.RigidBody(1, (-2.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)),))
            payload = N.encode(frame, (3, 0))
            for port in targets:
                raw.sendto(_spoofed(server, ("127.0.0.1", port), payload), ("127.0.0.1", 0))
            time.sleep(0.0005)
        code = fly.finish()
    s = fly.summary
    assert n > FORGED_FRAME_BASE + 200
    assert code == 1 and s["reason"] == "mocap_conflict", (code, s["reason"], fly.err)
    assert s["final_state"] == "landed" and "mocap conflict" in fly.err


NEAR_WALL = ("name: near_wall\nwaypoints:\n  - {x_m: 0, y_m: 2, z_m: 1, yaw_deg: 0, hold_s: 25}\n"
             "on_finish: land\ntimeout_s: 120\nsim:\n"
             "  start: {x_m: 0.0, y_m: 2.0, z_m: 0.0, yaw_deg: 0}\n")
FORGED_FRAME_BASE = 10_000_000   # the forger's frame numbers: none of the simulator's


def test_a_forged_stream_2_5_m_off_in_y_never_pulls_the_drone_through_the_wall(
        tmp_path: Path) -> None:
    """Finding 4's second forgery: for 12 s, 20 frames per real one from the server's own
    address and port with the drone's body 2.5 m toward -y of where it hovers (y = 2 m, the
    wall at y = 3 m). Before, the real drone went 0.6 m past the wall for 8 s and the breach
    fired only when the forgery stopped. Now the flight lands (mocap_conflict) and the real
    drone, as its own frames in the log show, never reaches the wall."""
    from mocapnav.codecs import natnet as N

    raw = _raw_udp_socket()
    if raw is None:
        pytest.skip("forging a source address needs a raw socket (CAP_NET_RAW)")
    mission = write_file(tmp_path, "m.yaml", NEAR_WALL)
    with raw, _sim(tmp_path / "a", mission, free_port_base()) as sim:
        server = ("127.0.0.1", sim.info["ports"]["natnet"]["command"])
        fly = Fly(tmp_path, sim)
        fly.wait_for("phase:mission", after_s=3.0)        # holding at y = 2 m
        targets = _udp_ports(fly.proc.pid)
        n, t_end = FORGED_FRAME_BASE, time.monotonic() + 12.0
        # Motive's Y-up frame: world (0, -0.5, 1) is (x, y_up, z) = (0, 1, 0.5)
        body = N.RigidBody(1, (0.0, 1.0, 0.5), (0.0, 0.0, 0.0, 1.0))
        while time.monotonic() < t_end and fly.proc.poll() is None:
            n += 1
            payload = N.encode(N.Frame(n, (body,)), (3, 0))
            for port in targets:
                raw.sendto(_spoofed(server, ("127.0.0.1", port), payload), ("127.0.0.1", 0))
            time.sleep(0.0005)
        code = fly.finish()
    s = fly.summary
    real_y = [b["p_w_m"][1] for r in _records(fly.log) if r.channel == "/mocap/frame"
              and r.payload["frame"] < FORGED_FRAME_BASE for b in r.payload["bodies"]
              if b["name"] == "drone"]
    assert n > FORGED_FRAME_BASE + 200
    assert code == 1 and s["reason"] == "mocap_conflict", (code, s["reason"], fly.err)
    assert s["final_state"] == "landed"
    assert len(real_y) > 500 and max(real_y) < 3.0, max(real_y)


# -- finding 9: disk faults ---------------------------------------------------------------------
def test_a_full_disk_mid_flight_is_reported_and_the_flight_lands(tmp_path: Path) -> None:
    """The fly process may write at most 300 kB per file (RLIMIT_FSIZE, a disk that fills up
    mid-flight: writes fail with EFBIG): the flight goes on and lands, the summary says
    log_complete false and stderr warns; the summary JSON (small) is still written."""
    mission = write_file(tmp_path, "m.yaml", SHORT)
    with _sim(tmp_path / "a", mission, free_port_base()) as sim:
        log, summary = tmp_path / "flight.mcap", tmp_path / "s.json"
        proc = subprocess.run(
            [sys.executable, "-m", "mocapnav", "fly", *shlex.split(sim.info["fly"])[2:],
             "--headless", "--log", str(log), "--summary-json", str(summary)],
            capture_output=True, text=True, cwd=ROOT, timeout=EXIT_TIMEOUT_S,
            preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000)))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    s = json.loads(summary.read_text())
    assert s["completed"] and s["final_state"] == "landed" and s["log_complete"] is False
    assert any(e["detail"].startswith("flight log incomplete") for e in s["events"])
    assert "warning: the flight log" in proc.stderr and "incomplete" in proc.stderr
    assert log.stat().st_size <= 300_000


def test_a_summary_json_that_cannot_be_written_still_prints_the_summary(tmp_path: Path
                                                                        ) -> None:
    """--summary-json on a full device (/dev/full): the summary still reaches stdout, the
    error is one line, exit 1, no traceback."""
    mission = write_file(tmp_path, "m.yaml", SHORT)
    with _sim(tmp_path / "a", mission, free_port_base()) as sim:
        proc = subprocess.run(
            [sys.executable, "-m", "mocapnav", "fly", *shlex.split(sim.info["fly"])[2:],
             "--headless", "--no-log", "--summary-json", "/dev/full"],
            capture_output=True, text=True, cwd=ROOT, timeout=EXIT_TIMEOUT_S)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "flight summary" in proc.stdout and "completed" in proc.stdout
    assert "--summary-json: cannot write /dev/full" in proc.stderr


# -- finding 7: a forged HEARTBEAT / EXTENDED_SYS_STATE from the vehicle's address --------------
SIGNED_MISSION = ("name: signed\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, yaw_deg: 0, hold_s: 6}"
                  "\non_finish: land\n")


def _forge_landed(raw: socket.socket, vehicle: tuple[str, int], ports: set[int],
                  seconds: float) -> int:
    """Unsigned HEARTBEAT (PX4, disarmed, Hold) and EXTENDED_SYS_STATE (on the ground) from
    the vehicle's own address and port, to every UDP port of the flight, 50 a second."""
    from mocapnav.codecs.mavlink import LandedState, VehicleEndpoint

    forger = VehicleEndpoint(1, 1)
    n, t_end = 0, time.monotonic() + seconds
    while time.monotonic() < t_end:
        for data in (forger.encode_heartbeat(4 << 16 | 3 << 24, False),
                     forger.encode_extended_sys_state(LandedState.ON_GROUND)):
            for port in ports:
                raw.sendto(_spoofed(vehicle, ("127.0.0.1", port), data), ("127.0.0.1", 0))
                n += 1
        time.sleep(0.02)
    return n


@pytest.mark.parametrize("signed", [True, False], ids=["signing", "no-signing"])
def test_a_forged_landed_from_the_vehicles_address(tmp_path: Path, signed: bool) -> None:
    """Finding 7 with MAVLink 2 signing on (the same key for ``mocapnav sim
    --mavlink-signing-key-file`` and ``link.mavlink.signing_key_file``): 3 s of forged
    "disarmed, on the ground" from the vehicle's address and port mid-mission are refused and
    counted (``link_unsigned``), the flight completes (exit 0). Signing off, the documented
    behaviour: the forgery is the vehicle's word and ends the mission (not completed)."""
    raw = _raw_udp_socket()
    if raw is None:
        pytest.skip("forging a source address needs a raw socket (CAP_NET_RAW)")
    key = tmp_path / "key.hex"
    key.write_text(bytes(range(1, 33)).hex() + "\n")
    mission = write_file(tmp_path, "m.yaml", SIGNED_MISSION)
    sim_args = ("--link", "mavlink", *(("--mavlink-signing-key-file", str(key)) if signed
                                       else ()))
    config = f"link: {{mavlink: {{signing_key_file: {key}}}}}\n" if signed else ""
    with raw, _sim(tmp_path / "a", mission, free_port_base(), *sim_args) as sim:
        vehicle = ("127.0.0.1", sim.info["ports"]["mavlink"]["udp"])
        fly = Fly(tmp_path, sim, config)
        fly.wait_for("phase:mission", after_s=1.0)        # holding the waypoint for 6 s
        sent = _forge_landed(raw, vehicle, _udp_ports(fly.proc.pid), 3.0)
        code = fly.finish()
    s = fly.summary
    assert sent > 100
    if signed:
        assert code == 0 and s["completed"] and s["reason"] == "completed", (code, s["reason"],
                                                                            fly.err)
        assert s["link_unsigned"] > 50 and s["final_state"] == "landed"
    else:
        assert code == 1 and not s["completed"], (code, s["reason"])
        assert s["reason"] in ("vehicle_failsafe", "vehicle_reset") and s["link_unsigned"] is None


# -- finding 10: a controller that limit-cycles ------------------------------------------------
def test_a_yaw_limit_cycle_is_noticed_and_the_drone_landed(tmp_path: Path) -> None:
    """The yaw gain 10x the default (``controller.yaw.kp_per_s`` 15 against 1.5) makes the yaw
    oscillate for the whole mission; before, it reported completed after turning the yaw tens
    of thousands of degrees. Now the flight warns, then lands with reason ``limit_cycle``,
    naming the axis; exit 1."""
    with SimProcess(tmp_path, "--mission", str(ROOT / "missions" / "square_xy.yaml")) as sim:
        fly = Fly(tmp_path, sim, "controller: {yaw: {kp_per_s: 15.0}}\n")
        code = fly.finish()
    s = fly.summary
    assert code == 1, fly.out + fly.err
    assert s["reason"] == "limit_cycle" and not s["completed"], s["reason"]
    assert s["final_state"] == "landed"
    assert "controller.yaw" in (s["error"] or "")
