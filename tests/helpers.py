"""Helpers shared by the test files (imported as ``helpers``: tests/conftest.py puts this
folder on the path). One copy of each: running a scenario on virtual time, stopping tasks,
polling a condition, a mailbox that records what it was given, a simulated flight with its
mocap over a wire protocol, free loopback ports, the pcapng reader beside the codec tests, the
files of the repository, a value's text for the bit-for-bit digests, and ``mocapnav sim`` as a
separate process on ports chosen at run time."""

from __future__ import annotations

import asyncio
import dataclasses
import importlib.util
import inspect
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Awaitable, Callable
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from mocapnav.aio.clock import Clock, VirtualTimeLoop
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK
from mocapnav.config import Config
from mocapnav.core.supervisor import Timeouts
from mocapnav.core.types import MocapFrame
from mocapnav.interfaces import MocapSource
from mocapnav.mission import Mission
from mocapnav.runtime.flight import Flight, mission_timeout_s
from mocapnav.sim.direct import SimArdroneLink
from mocapnav.sim.model.simulator import Simulator
from mocapnav.sim.scenario import scenario_of
from mocapnav.sim.peer import SimPeer

ROOT = Path(__file__).resolve().parents[1]
"""The repository (the working directory of every ``mocapnav`` process a test starts)."""


# -- asyncio -------------------------------------------------------------------------------------

def run_virtual(main: Callable[[], Awaitable[Any]] | Awaitable[Any]) -> Any:
    """Run ``main`` (a coroutine, or a function returning one) on a virtual-time loop: every
    sleep ends at once, the loop's clock jumps to it."""
    with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
        return runner.run(main if inspect.isawaitable(main) else main())  # type: ignore


async def stop(*tasks: asyncio.Task) -> None:
    """Cancel ``tasks`` and wait for them; a task that died of something other than our
    cancel re-raises its error here (a test must not pass over a crashed task)."""
    for t in tasks:
        t.cancel()
    results = await asyncio.gather(*tasks, return_exceptions=True)
    for r in results:
        if isinstance(r, BaseException) and not isinstance(r, asyncio.CancelledError):
            raise r


async def stop_cancelled(task: asyncio.Task) -> None:
    """Cancel ``task`` and check that it ends *by* the cancel (it does not swallow
    ``CancelledError``, nor end first of something else)."""
    task.cancel()
    try:
        await task
    except asyncio.CancelledError:
        return
    raise AssertionError(f"task {task.get_name()!r} swallowed its cancellation")


async def until(cond: Callable[[], bool], timeout_s: float, what: str = "",
                poll_s: float = 0.002) -> None:
    """Poll ``cond`` every ``poll_s`` on the running loop's clock (virtual or wall); an
    AssertionError naming ``what`` after ``timeout_s``."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while not cond():
        if loop.time() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what or cond}")
        await asyncio.sleep(poll_s)


class Recorder(Mailbox[MocapFrame]):
    """A mailbox that also keeps every frame and the clock time it was put (0 without a
    clock)."""

    def __init__(self, clock: Clock | None = None) -> None:
        super().__init__("frames")
        self.clock = clock
        self.frames: list[MocapFrame] = []
        self.put_s: list[float] = []

    def put(self, value: MocapFrame) -> None:
        self.frames.append(value)
        self.put_s.append(self.clock.now_s() if self.clock else 0.0)
        super().put(value)

    @property
    def log(self) -> list[tuple[float, MocapFrame]]:
        """(time put, frame), in order."""
        return list(zip(self.put_s, self.frames))

    def of(self, name: str) -> list[MocapFrame]:
        """The frames whose first body is ``name``."""
        return [f for f in self.frames if f.bodies[0].name == name]


# -- a simulated flight with its mocap over a wire protocol --------------------------------------

async def mocap_flight(cfg: Config, mission: Mission, seed: int,
                       serve: Callable[[SimPeer], Awaitable[tuple[MocapSource, Any]]],
                       server_task: str) -> tuple[Flight, Simulator, Any, Any]:
    """runtime/assembly.py's simulated flight with the mocap over a wire protocol, not yet
    run: ``serve(peer)`` starts the simulator's server endpoint and returns the daemon's source
    for it and the endpoint (its ``run`` becomes the flight's task ``server_task``); the link
    is the direct simulator link; coasting is allowed for 3 s and the mission holds 0 s.
    Returns the flight, the simulator, the source and the endpoint."""
    clock = Clock()
    sim = Simulator(scenario_of(mission, cfg), np.random.default_rng(seed), cfg.sim.vehicle,
                    cfg.sim.mocap, cfg.drone.hull_radius_m)
    peer = SimPeer(sim, clock)
    source, endpoint = await serve(peer)
    link = SimArdroneLink(peer, cfg.velocity_loop)
    nav = cfg.navigator
    timeouts = Timeouts(first_pose_s=nav.first_pose_timeout_s, takeoff_s=nav.takeoff_timeout_s,
                        mission_s=mission_timeout_s(cfg, mission),
                        landing_s=nav.landing_timeout_s, max_coast_s=3.0, hold_s=0.0)
    flight = Flight(cfg, mission, source, link, clock, timeouts,
                    {"sim": peer.run, server_task: endpoint.run})
    return flight, sim, source, endpoint


# -- files and ports -----------------------------------------------------------------------------

def write_file(tmp_path: Path, name: str, text: str) -> Path:
    """``text`` written to ``tmp_path/name`` (UTF-8); its path."""
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def short_hover(tmp_path: Path, hold_s: float = 10.0) -> Path:
    """missions/hover.yaml with its 60 s hold cut to ``hold_s``, written in ``tmp_path``: for a
    test that needs a hover flown, not a long one."""
    text = (ROOT / "missions" / "hover.yaml").read_text(encoding="utf-8")
    assert "hold_s: 60.0" in text
    return write_file(tmp_path, f"hover_{hold_s:g}s.yaml",
                      text.replace("hold_s: 60.0", f"hold_s: {hold_s:.1f}"))


TOOL_DIRS = frozenset({".git", ".venv", "venv", "__pycache__", ".pytest_cache", ".hypothesis",
                       ".ruff_cache", ".mypy_cache", "build", "dist"})
"""What the tools keep in a working tree (caches of Python, pytest and hypothesis, the virtual
environment CI makes there, a package build): not a test's output."""
TOOL_SUFFIXES = (".pyc", ".egg-info")


def repository_files(root: Path = ROOT, folders: bool = False) -> set[str]:
    """Every file under ``root`` (paths relative to it) but the tools' own (TOOL_DIRS);
    ``folders``: every folder too, each ending in ``/`` (an empty ``logs/`` a refused run
    made is a trace as well)."""
    found: set[str] = set()
    for folder, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if d not in TOOL_DIRS and not d.endswith(TOOL_SUFFIXES)]
        rel = Path(folder).relative_to(root)
        found.update(str(rel / f) for f in files if not f.endswith(TOOL_SUFFIXES))
        if folders:
            found.update(f"{rel / d}/" for d in dirs)
    return found


def _ephemeral_range() -> tuple[int, int]:
    """The kernel's range for ``bind(port 0)``; Linux's default where it cannot be read."""
    try:
        lo, hi = Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()
        return int(lo), int(hi)
    except (OSError, ValueError):
        return 32768, 60999


_handed_out: set[int] = set()  # never the same port twice in one test process


def _free_port(kind: int, host: str) -> int:
    """A port that was free on ``host`` a moment ago, below the kernel's ephemeral range.

    A port the kernel handed out for ``bind(0)`` and released again can be handed out again at
    once to the next ``bind(0)`` of this or another test process, before the program the test
    starts binds it (seen once in CI: MAVSDK's ``BIND_ERROR``). A port below the ephemeral
    range is never handed out that way; each pytest-xdist worker draws from its own slice, so
    two workers never pick the same one either."""
    lo_eph, _ = _ephemeral_range()
    lo, hi = 20000, min(lo_eph, 32768)
    if hi - lo < 1000:  # an unusual ephemeral range: fall back to bind(0)
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind((host, 0))
            return s.getsockname()[1]
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    slices = 16
    width = (hi - lo) // slices
    start = lo + (index % slices) * width
    rng = np.random.default_rng([os.getpid(), time.monotonic_ns()])
    for _ in range(200):
        port = start + int(rng.integers(width))
        if port in _handed_out:
            continue
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            _handed_out.add(port)
            return port
    raise OSError(f"no free port found in {start}..{start + width - 1} on {host}")


def free_udp_port(host: str = LOOPBACK) -> int:
    """A UDP port free on ``host`` a moment ago, one ``bind(0)`` never hands out."""
    return _free_port(socket.SOCK_DGRAM, host)


def free_tcp_port(host: str = LOOPBACK) -> int:
    """A TCP port free on ``host`` a moment ago, one ``bind(0)`` never hands out."""
    return _free_port(socket.SOCK_STREAM, host)


def free_port_base(host: str = LOOPBACK, tries: int = 50) -> int:
    """A base N for ``mocapnav sim --port-base N`` whose ports N..N+7 were all free, UDP and
    TCP, a moment ago: N is a port from ``free_udp_port``, kept if the seven above it are
    free too."""
    from mocapnav.runtime.protocols import PORT_BASE_SPAN

    for _ in range(tries):
        base = free_udp_port(host)
        if base + PORT_BASE_SPAN - 1 > 65535:
            continue
        try:
            for port in range(base, base + PORT_BASE_SPAN):
                for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
                    with socket.socket(socket.AF_INET, kind) as s:
                        s.bind((host, port))
        except OSError:
            continue
        return base
    raise AssertionError(f"no {PORT_BASE_SPAN} free ports in a row on {host} after {tries} "
                         f"tries")


@cache
def pcapng() -> ModuleType:
    """tests/codecs/pcapng.py (the capture reader), loaded by path: its folder's name,
    ``codecs``, is also the standard library's."""
    path = ROOT / "tests" / "codecs" / "pcapng.py"
    spec = importlib.util.spec_from_file_location("mocapnav_tests_pcapng", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# -- mocapnav sim in its own process -------------------------------------------------------------

SIM_START_TIMEOUT_S = 20.0   # a cold interpreter importing numpy and pymavlink on a busy machine


class SimProcess:
    """``mocapnav sim --ports auto`` in its own process: every port chosen by the system, so
    that it runs beside a ``mocapnav sim`` on the standard ports and beside another test run.
    ``info`` is what it wrote to --ports-json (ports, URLs, the fly command); ``startup`` its
    output up to the fly command. Use as a context manager (Ctrl-C at the end)."""

    def __init__(self, tmp_path: Path, *args: str, ports: tuple[str, ...] = ("--ports", "auto"),
                 ) -> None:
        self.json_path = tmp_path / "sim-ports.json"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mocapnav", "sim", *ports, "--ports-json",
             str(self.json_path), *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.startup: list[str] = []
        self.info: dict[str, Any] = {}
        try:
            self._wait_ready()
        except BaseException:
            self.close()
            raise

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + SIM_START_TIMEOUT_S
        assert self.proc.stdout is not None
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.startup.append(line)
            if "fly with:" in line:
                self.info = json.loads(self.json_path.read_text(encoding="utf-8"))
                return
        raise AssertionError("mocapnav sim did not start:\n" + "".join(self.startup))

    @property
    def text(self) -> str:
        return "".join(self.startup)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()

    def __enter__(self) -> SimProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def bits(x: object, special: Callable[[object], object | None] | None = None,
         records: bool = False) -> str:
    """A value's text for a digest of outputs that must stay the same bit for bit (the
    ``*_same`` tests): floats by their bits (``float.hex``), tuples and lists element by
    element, sets sorted, everything else by ``repr``, recursively. ``special(x)`` may give a
    stand-in to write instead (a tuple of the fields that count, say; None: no stand-in);
    ``records`` writes a dataclass instance as its class name and its fields."""
    def h(v: object) -> str:
        if isinstance(v, float):
            return v.hex()
        if isinstance(v, (tuple, list)):
            return "(" + ",".join(h(e) for e in v) + ")"
        if isinstance(v, (frozenset, set)):
            return "{" + ",".join(sorted(h(e) for e in v)) + "}"
        if special is not None and (stand_in := special(v)) is not None:
            return h(stand_in)
        if records and dataclasses.is_dataclass(v) and not isinstance(v, type):
            return type(v).__name__ + h(tuple(getattr(v, f.name) for f in dataclasses.fields(v)))
        return repr(v)
    return h(x)
