"""Mocap datagram in -> AR.Drone command datagram out: the daemon's latency over real sockets.

A real flight, wired as ``mocapnav fly`` wires one against the built-in simulator
(``runtime/assembly.py``: ``start_simulator``, ``build_source``, ``build_link``, ``Flight``;
the flight log off): the simulator's NatNet 3.0 endpoint and AR.Drone endpoint on
``SocketNetwork``, 127.0.0.1 and ephemeral ports only, and the daemon's NatNet source and
AR.Drone link talking to them. The drone takes off and hovers at 1 m; once it is in the air,
``--settle`` seconds later, ``--seconds`` of wall-clock hover are recorded.

What is timed, with ``time.perf_counter_ns``:

* **processing** (the target's number): for every FRAMEOFDATA datagram the NatNet source
  takes, the time until the next command is ready (put into the commands mailbox the
  AR.Drone link reads): decode, the estimator and the supervisor. Since the AR.Drone link
  runs the control step at its own 30 Hz cycle (docs/architecture.md, "When the supervisor
  steps"), that next command is the next cycle's: this includes the wait for it (up to one
  period) and the per-frame cost is stages 1-2 plus the step's own time. The target is judged
  on that own time: the p99 of frame taken -> estimate (stages 1-2) plus the p99 of the
  command age at send.
* **command age at send**: for every PCMD datagram the link sends, how old the command it
  carries is (send - that command's put). AR.Drone commands go out on a fixed 30 Hz cycle
  (``link.ardrone.command_rate_hz``), computed right before it: this is the control step's
  own time and the encoding (it was up to one period, 33 ms, while commands were computed
  for every frame).
* **frame -> next PCMD**: for every frame taken, the time until the next AT datagram carrying
  a PCMD leaves the AR.Drone link; the two above together, so mostly the wait for the cycle
  (median about half a period). Before the 30 Hz cycle this was the headline. The daemon's
  network is wrapped in ``TapNetwork`` (``aio/net.py``), whose tap sees a datagram at the
  moment the adapter takes it (rx) and at the moment the adapter sends it (tx, just before
  ``sendto``). In between: decode, the mocap -> estimate -> control -> output mailboxes (four
  tasks), the estimator, the supervisor, the tilt mapping and the AT encoding.
* **stages**: the same interval split at the first ``put`` into each of the flight's three
  mailboxes after the frame was taken (the flight's mailboxes are swapped for ones that stamp
  each ``put``).
* **around it**: the simulator's send (its own network is tapped too: the stamp is taken just
  before ``sendto``) and the moment asyncio read the datagram off the socket (the daemon's
  channel ``_deliver``, wrapped here, not changed). ``wire`` = send -> read (kernel loopback
  plus the wait for the loop to poll the socket); ``queue`` = read -> the source's task takes
  it; ``total`` = simulator send -> PCMD send; and the PCMD's own ``sendto`` call, which the
  daemon's number leaves out. Frames are matched by their frame number.
* **baseline**, in the same run before and after the flight: a bare asyncio echo on the same
  loopback (two ``DatagramProtocol`` endpoints, no mocapnav code), paced at the mocap rate as
  frames are: ``hop`` = sendto -> the echo's ``datagram_received``, ``round trip`` = sendto ->
  the echo back. The daemon's numbers are printed as a ratio to both runs of it together.

By default the simulator runs in the daemon's process and event loop, exactly as ``mocapnav
fly`` runs it; its physics, frame encoding and navdata then take turns with the daemon's
tasks. ``--sim-process`` runs it in a child process instead (its own loop and interpreter, the
other core), which is closer to a real flight, where Motive and the drone are other machines.
There the ``wire`` and ``total`` rows need the child's stamps and are left out.

The garbage collector stays on (the daemon runs with it); its pauses inside the recorded window
are counted, and ``--gc-freeze`` shows what ``gc.freeze()`` after start-up does to them.
Percentiles are nearest-rank. The target is printed as met / not met, never asserted.

Run from the repository root::

    python bench/loop_latency.py [--seconds N] [--sim-process] [--gc-freeze] [--json PATH]
    python bench/loop_latency.py --smoke     # a fraction of a second: proves it still runs
"""

from __future__ import annotations

import argparse
import asyncio
import bisect
import collections
import dataclasses
import gc
import json
import math
import multiprocessing
import os
import platform
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox, T
from mocapnav.aio.net import (
    LOOPBACK,
    RX_QUEUE_DATAGRAMS,
    Addr,
    DatagramChannel,
    SocketNetwork,
    TapNetwork,
)
from mocapnav.config import Config
from mocapnav.core.navigator import Waypoint
from mocapnav.core.supervisor import Phase
from mocapnav.core.types import DroneMode
from mocapnav.mission import Mission, load_mission
from mocapnav.runtime.assembly import build_link, build_source, flight_timeouts, start_simulator
from mocapnav.runtime.flight import Flight
from mocapnav.runtime.protocols import Choice

REPO = Path(__file__).resolve().parent.parent
MISSION = REPO / "missions" / "hover.yaml"
SEED = 20261214
TARGET_P99_MS = 0.5          # from the issue (printed, not asserted)
AIRBORNE = (DroneMode.FLYING, DroneMode.HOVERING)
FRAME_ID = b"\x07\x00"       # NatNet FRAMEOFDATA message id, little-endian
PCMD = b"AT*PCMD"
SLOW_NS = 1_000_000          # a frame slower than this is checked against the gc pauses
_FRAME_NUMBER = struct.Struct("<i")
_ECHO = struct.Struct("<qi")  # send stamp (ns), sequence


def frame_number(data: bytes) -> int:
    return _FRAME_NUMBER.unpack_from(data, 4)[0]


def hover_mission(seconds: float) -> Mission:
    """missions/hover.yaml with a hold long enough to outlast the recording, ending in hover."""
    m = load_mission(MISSION)
    wp = m.waypoints[0]
    hold = Waypoint(wp.p_w_m, wp.yaw_w_rad, hold_s=seconds + 120.0)
    return dataclasses.replace(m, waypoints=(hold,), on_finish="hover", timeout_s=None)


# -- the stamps -----------------------------------------------------------------------------

@dataclass
class Stamps:
    """Everything the taps record. All times are ``perf_counter_ns``."""

    recording: bool = False
    sim_sent: dict[int, int] = field(default_factory=dict)          # frame number -> send
    arrivals: collections.deque[int] = field(
        default_factory=lambda: collections.deque(maxlen=RX_QUEUE_DATAGRAMS))
    pending: list[tuple[int, int, int, int]] = field(default_factory=list)
    # (frame number, read off the socket, taken by the adapter, PCMD sent)
    samples: list[tuple[int, int, int, int]] = field(default_factory=list)
    frames_rx: int = 0
    pcmd_tx: int = 0
    pcmd_without_frame: int = 0     # resent by the link's timer, no new frame since the last
    frames_per_pcmd: collections.Counter[int] = field(default_factory=collections.Counter)
    mailboxes: list = field(default_factory=list)   # StampedMailbox: frames, estimates, commands
    sendto_ns: list[int] = field(default_factory=list)  # the PCMD datagrams' sendto calls
    pcmd_sent: list[int] = field(default_factory=list)  # when each PCMD datagram was sent
    gc_pauses: list[tuple[int, int, int]] = field(default_factory=list)  # (gen, start, end)
    _gc_t0: int = 0

    # the daemon's mocap network: rx = the NatNet source took a datagram
    def mocap_tap(self, direction: str, data: bytes, peer: Addr) -> None:
        if direction != "rx":
            return
        t = time.perf_counter_ns()
        t_arr = self.arrivals.popleft() if self.arrivals else t
        if self.recording and data[:2] == FRAME_ID:
            self.pending.append((frame_number(data), t_arr, t, 0))
            self.frames_rx += 1

    # the daemon's link network: tx = the AR.Drone link sent a datagram
    def link_tap(self, direction: str, data: bytes, peer: Addr) -> None:
        if direction != "tx" or PCMD not in data:
            return
        t = time.perf_counter_ns()
        if not self.recording:
            self.pending.clear()
            return
        self.pcmd_tx += 1
        self.pcmd_sent.append(t)
        if not self.pending:
            self.pcmd_without_frame += 1
        self.frames_per_pcmd[len(self.pending)] += 1
        for fn, t_arr, t_rx, _ in self.pending:
            self.samples.append((fn, t_arr, t_rx, t))
        self.pending.clear()

    # the simulator's network: tx of a frame, stamped just before its sendto
    def sim_tap(self, direction: str, data: bytes, peer: Addr) -> None:
        if direction == "tx" and data[:2] == FRAME_ID:
            self.sim_sent[frame_number(data)] = time.perf_counter_ns()

    def gc_callback(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._gc_t0 = time.perf_counter_ns()
        elif self.recording:
            self.gc_pauses.append((info["generation"], self._gc_t0, time.perf_counter_ns()))


class StampedMailbox(Mailbox[T]):
    """A flight mailbox that also stamps every ``put`` while recording: the stage boundaries
    between the mocap, estimate, control and output tasks."""

    __slots__ = ("flag", "stamps")

    def __init__(self, name: str, flag: Stamps) -> None:
        super().__init__(name)
        self.stamps: list[int] = []
        self.flag = flag

    def put(self, value: T) -> None:
        if self.flag.recording:
            self.stamps.append(time.perf_counter_ns())
        super().put(value)


class ArrivalStampedNetwork(SocketNetwork):
    """``SocketNetwork`` whose datagram channels also stamp each datagram as asyncio reads it
    off the socket (in ``_deliver``, before it is queued for the adapter). One FIFO of stamps
    for the one channel the NatNet source opens in unicast, bounded like the channel's queue,
    so a dropped datagram drops its stamp too."""

    def __init__(self, stamps: Stamps) -> None:
        self.stamps = stamps
        self.channels = 0

    async def datagram(self, local: Addr = (LOOPBACK, 0), *, reuse_port: bool = False
                       ) -> DatagramChannel:
        ch = await super().datagram(local, reuse_port=reuse_port)
        self.channels += 1
        deliver, arrivals = ch._deliver, self.stamps.arrivals

        def stamped(data: bytes, addr: Addr) -> None:
            if not ch.closed:
                arrivals.append(time.perf_counter_ns())
            deliver(data, addr)
        ch._deliver = stamped  # type: ignore[method-assign]
        return ch


class SendTimedNetwork(SocketNetwork):
    """``SocketNetwork`` whose datagram channels time each ``send`` of a PCMD datagram: the
    ``sendto`` itself, which the tap's tx stamp (taken just before it) leaves out."""

    def __init__(self, stamps: Stamps) -> None:
        self.stamps = stamps

    async def datagram(self, local: Addr = (LOOPBACK, 0), *, reuse_port: bool = False
                       ) -> DatagramChannel:
        ch = await super().datagram(local, reuse_port=reuse_port)
        send, stamps = ch.send, self.stamps

        def timed(data: bytes, addr: Addr) -> None:
            t0 = time.perf_counter_ns()
            send(data, addr)
            if stamps.recording and PCMD in data:
                stamps.sendto_ns.append(time.perf_counter_ns() - t0)
        ch.send = timed  # type: ignore[method-assign]
        return ch


# -- the baseline ---------------------------------------------------------------------------

class _Echo(asyncio.DatagramProtocol):
    def __init__(self, hops: list[int]) -> None:
        self.hops = hops
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport) -> None:  # type: ignore[override]
        self.transport = transport

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        t = time.perf_counter_ns()
        self.hops.append(t - _ECHO.unpack_from(data)[0])
        assert self.transport is not None
        self.transport.sendto(data, addr)


class _Pinger(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.rtts: list[int] = []
        self.got: asyncio.Future[None] | None = None

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        self.rtts.append(time.perf_counter_ns() - _ECHO.unpack_from(data)[0])
        if self.got is not None and not self.got.done():
            self.got.set_result(None)


async def echo_baseline(seconds: float, rate_hz: float) -> tuple[list[int], list[int]]:
    """(one-way hops, round trips) in ns of a bare asyncio UDP echo on 127.0.0.1."""
    loop = asyncio.get_running_loop()
    hops: list[int] = []
    echo_t, _ = await loop.create_datagram_endpoint(lambda: _Echo(hops),
                                                    local_addr=(LOOPBACK, 0))
    ping_t, ping = await loop.create_datagram_endpoint(_Pinger, local_addr=(LOOPBACK, 0))
    dest = echo_t.get_extra_info("sockname")[:2]
    period, n = 1.0 / rate_hz, max(1, round(seconds * rate_hz))
    try:
        for seq in range(n + 10):
            ping.got = loop.create_future()
            ping_t.sendto(_ECHO.pack(time.perf_counter_ns(), seq), dest)
            async with asyncio.timeout(1.0):
                await ping.got
            await asyncio.sleep(period)
    finally:
        echo_t.close()
        ping_t.close()
    return hops[10:], ping.rtts[10:]   # the first ten warm the path up


# -- the flight -----------------------------------------------------------------------------

def _sim_child(conn, seconds: float, seed: int) -> None:
    """The simulator in a process of its own: send back its addresses, serve until told."""
    async def main() -> None:
        cfg = Config()
        clock = Clock()
        setup = await start_simulator(cfg, hover_mission(seconds), seed, clock, SocketNetwork(),
                                      "natnet", "ardrone")
        conn.send((setup.peers["natnet"], setup.peers["ardrone"]))
        tasks = [asyncio.create_task(f(), name=n) for n, f in setup.tasks.items()]
        await asyncio.get_running_loop().run_in_executor(None, conn.recv)
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    asyncio.run(main())


@dataclass
class FlightInfo:
    takeoff_wall_s: float = math.nan
    recorded_s: float = 0.0
    phase: str = ""
    mode: str = ""
    mocap_frames: int = 0
    source_dropped: int = 0
    heap_objects: int = 0       # objects the gc tracks when the flight starts
    heap_objects_end: int = 0


async def fly_and_record(args, stamps: Stamps) -> FlightInfo:
    cfg = Config()
    mission = hover_mission(args.seconds)
    clock = Clock()
    child = conn = None
    if args.sim_process:
        ctx = multiprocessing.get_context("spawn")
        conn, child_conn = ctx.Pipe()
        child = ctx.Process(target=_sim_child, args=(child_conn, args.seconds, args.seed),
                            daemon=True)
        child.start()
        mocap_peer, link_peer = await asyncio.get_running_loop().run_in_executor(
            None, conn.recv)
        sim_tasks: dict = {}          # the simulator runs in the child process
    else:
        setup = await start_simulator(cfg, mission, args.seed, clock,
                                      TapNetwork(SocketNetwork(), stamps.sim_tap),
                                      "natnet", "ardrone")
        mocap_peer, link_peer = setup.peers["natnet"], setup.peers["ardrone"]
        sim_tasks = setup.tasks
    mnet = TapNetwork(ArrivalStampedNetwork(stamps), stamps.mocap_tap)
    lnet = TapNetwork(SendTimedNetwork(stamps), stamps.link_tap)
    bodies = [cfg.drone.rigid_body, *(o.name for o in mission.obstacles)]
    source = build_source(Choice("natnet"), mnet, clock, cfg, bodies, mocap_peer)
    link = build_link(Choice("ardrone"), lnet, clock, cfg, link_peer)
    timeouts = flight_timeouts(cfg, mission, 0.0)   # as mocapnav fly sets them
    flight = Flight(cfg, mission, source, link, clock, timeouts, sim_tasks, None, None)
    # the tasks read these attributes when they start, so replacing them here is enough
    flight.frames = StampedMailbox("frames", stamps)
    flight.estimates = StampedMailbox("estimates", stamps)
    flight.commands = StampedMailbox("commands", stamps)
    stamps.mailboxes = [flight.frames, flight.estimates, flight.commands]
    info = FlightInfo()
    info.heap_objects = len(gc.get_objects())
    if args.gc_freeze:
        gc.collect()
        gc.freeze()   # what the start-up has built so far is never traversed again
    t_start = time.perf_counter()
    task = asyncio.create_task(flight.run(), name="flight")
    try:
        while not (flight.supervisor.phase in (Phase.MISSION, Phase.HOLD)
                   and link.status.mode in AIRBORNE):
            if task.done():
                task.result()
                raise RuntimeError(f"the flight ended before hovering: {flight.reason}")
            if time.perf_counter() - t_start > 60.0:
                raise RuntimeError(f"not airborne after 60 s: {flight.supervisor.phase}, "
                                   f"{link.status.mode}")
            await asyncio.sleep(0.05)
        info.takeoff_wall_s = time.perf_counter() - t_start
        await asyncio.sleep(args.settle)
        gc.callbacks.append(stamps.gc_callback)
        stamps.recording = True
        t0 = time.perf_counter()
        await asyncio.sleep(args.seconds)
        stamps.recording = False
        info.recorded_s = time.perf_counter() - t0
        gc.callbacks.remove(stamps.gc_callback)
        info.phase, info.mode = flight.supervisor.phase.value, link.status.mode.value
        info.mocap_frames = source.stats.frames
        info.heap_objects_end = len(gc.get_objects())
        cmd = source._cmd
        if cmd is not None:   # the tap wraps the channel that counts the overflow
            info.source_dropped = getattr(cmd, "inner", cmd).dropped
        if task.done():
            task.result()
            raise RuntimeError(f"the flight ended while recording: {flight.reason}")
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        if child is not None and conn is not None:
            conn.send("stop")
            await asyncio.get_running_loop().run_in_executor(None, child.join, 5.0)
            if child.is_alive():
                child.terminate()
    return info


async def run_all(args, stamps: Stamps) -> tuple[dict[str, tuple[list[int], list[int]]],
                                                 FlightInfo]:
    """The echo baseline before and after the flight (the machine may change in between)."""
    rate = Config().sim.mocap.rate_hz
    base = {"before": await echo_baseline(args.echo_seconds, rate)}
    info = await fly_and_record(args, stamps)
    base["after"] = await echo_baseline(args.echo_seconds, rate)
    return base, info


# -- statistics and report ------------------------------------------------------------------

def percentile(sorted_v: list[float], p: float) -> float:
    """Nearest-rank percentile of an ascending list."""
    if not sorted_v:
        return math.nan
    k = max(0, min(len(sorted_v) - 1, math.ceil(p / 100.0 * len(sorted_v)) - 1))
    return sorted_v[k]


def summary_us(ns: list[int]) -> dict:
    v = sorted(x / 1000.0 for x in ns)
    return {"count": len(v), "median_us": percentile(v, 50), "p90_us": percentile(v, 90),
            "p99_us": percentile(v, 99), "max_us": v[-1] if v else math.nan,
            "min_us": v[0] if v else math.nan}


STAGE_NAMES = (
    "  1 taken -> frames mailbox (decode, adapter)",
    "  2 -> estimates mailbox (wake, estimator)",
    "  3 -> commands mailbox (wake, supervisor)",
    "  4 -> PCMD sent (cycle wait, tilt, AT)",
)


def stages(stamps: Stamps) -> list[list[int]]:
    """Each sample split at the first put into each mailbox after the previous boundary; a
    sample whose boundaries do not all fall inside it (a coasted estimate, an idle control
    step) is left out of the split."""
    out: list[list[int]] = [[] for _ in STAGE_NAMES]
    puts = [mb.stamps for mb in stamps.mailboxes]
    if len(puts) != 3:
        return out
    for _, _, rx, tx in stamps.samples:
        t, marks = rx, [rx]
        for p in puts:
            k = bisect.bisect_left(p, t)
            if k == len(p):
                break
            t = p[k]
            marks.append(t)
        if len(marks) != 4 or marks[-1] > tx:
            continue
        marks.append(tx)
        for i in range(4):
            out[i].append(marks[i + 1] - marks[i])
    return out


def processing(stamps: Stamps) -> list[int]:
    """Frame taken -> its command ready: the first put into the commands mailbox after the
    frame's estimate (stages 1 to 3 of :func:`stages`)."""
    return [ready - rx for rx, ready in processing_spans(stamps)]


def processing_spans(stamps: Stamps) -> list[tuple[int, int]]:
    """(frame taken, its command ready) for every frame whose command was put."""
    out: list[tuple[int, int]] = []
    if len(stamps.mailboxes) != 3:
        return out
    puts = [mb.stamps for mb in stamps.mailboxes]
    for _, _, rx, _ in stamps.samples:
        t = rx
        for p in puts:
            k = bisect.bisect_left(p, t)
            if k == len(p):
                break
            t = p[k]
        else:
            out.append((rx, t))
    return out


def command_age(stamps: Stamps) -> list[int]:
    """Each PCMD sent -> how long ago the command it carries was put (the latest put into
    the commands mailbox before the send)."""
    if len(stamps.mailboxes) != 3:
        return []
    puts = stamps.mailboxes[2].stamps
    out = []
    for tx in stamps.pcmd_sent:
        k = bisect.bisect_right(puts, tx)
        if k:
            out.append(tx - puts[k - 1])
    return out


def overlaps_gc(a: int, b: int, pauses: list[tuple[int, int, int]]) -> bool:
    return any(start < b and end > a for _, start, end in pauses)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def loadavg() -> float | None:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0,
                    help="wall-clock seconds of hover recorded (20)")
    ap.add_argument("--settle", type=float, default=2.0,
                    help="seconds after take-off before recording (2)")
    ap.add_argument("--echo-seconds", type=float, default=5.0,
                    help="seconds of the asyncio echo baseline, before and after (5 + 5)")
    ap.add_argument("--sim-process", action="store_true",
                    help="run the simulator in a child process")
    ap.add_argument("--gc-freeze", action="store_true",
                    help="gc.collect() and gc.freeze() once the flight is wired, before it runs")
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--json", metavar="PATH", help="also write the numbers as JSON")
    ap.add_argument("--smoke", action="store_true",
                    help="a tiny run that only proves the script works (CI): 0.3 s recorded, "
                         "no settling, 0.1 s of echo")
    args = ap.parse_args(argv)
    if args.smoke:
        args.seconds, args.settle, args.echo_seconds = 0.3, 0.0, 0.1
    if args.seconds <= 0 or args.settle < 0 or args.echo_seconds <= 0:
        ap.error("need --seconds > 0, --settle >= 0, --echo-seconds > 0")

    info_m = {"python": platform.python_version(), "machine": platform.machine(),
              "cpu": cpu_model(), "cpus": os.cpu_count(), "loadavg_1m_start": loadavg()}
    stamps = Stamps()
    base, fl = asyncio.run(run_all(args, stamps))
    hops = base["before"][0] + base["after"][0]
    rtts = base["before"][1] + base["after"][1]
    info_m["loadavg_1m_end"] = loadavg()

    daemon = [tx - rx for _, _, rx, tx in stamps.samples]
    queue = [rx - arr for _, arr, rx, _ in stamps.samples]
    wire, total = [], []
    if not args.sim_process:
        for fn, arr, _, tx in stamps.samples:
            sent = stamps.sim_sent.get(fn)
            if sent is not None:
                wire.append(arr - sent)
                total.append(tx - sent)
    stage_ns = stages(stamps)
    proc = processing(stamps)
    age = command_age(stamps)
    own = [a + b for a, b in zip(stage_ns[0], stage_ns[1])]   # the same samples, in order
    rows = [("processing: frame taken -> command ready", summary_us(proc))]
    rows.append(("  own: frame taken -> estimate (stages 1-2)", summary_us(own)))
    for name, v in zip(STAGE_NAMES[:3], stage_ns):
        rows.append((name, summary_us(v)))
    rows.append(("command age at PCMD send (30 Hz cycle)", summary_us(age)))
    rows.append(("frame taken -> next PCMD sent", summary_us(daemon)))
    rows.append((STAGE_NAMES[3], summary_us(stage_ns[3])))
    rows.append(("  before it: socket read -> taken (queue)", summary_us(queue)))
    rows.append(("  after it: the PCMD's sendto call", summary_us(stamps.sendto_ns)))
    if wire:
        rows.append(("  before it: sim sendto -> socket read (wire)", summary_us(wire)))
        rows.append(("total: sim sendto -> PCMD sent", summary_us(total)))
    for when, (h, r) in base.items():
        rows.append((f"baseline {when}: asyncio echo, one hop", summary_us(h)))
        rows.append((f"baseline {when}: asyncio echo, round trip", summary_us(r)))
    by = dict(rows)
    d, hop, rtt = by[rows[0][0]], summary_us(hops), summary_us(rtts)

    where = "a child process" if args.sim_process else "the daemon's process and loop"
    print(f"mocapnav loop latency  (python {info_m['python']}, {info_m['machine']}, "
          f"{info_m['cpu']}, {info_m['cpus']} cpus, load {info_m['loadavg_1m_start']:.2f} -> "
          f"{info_m['loadavg_1m_end']:.2f})")
    print(f"NatNet 3.0 + AR.Drone over 127.0.0.1 (SocketNetwork); simulator in {where}; "
          f"airborne after {fl.takeoff_wall_s:.1f} s, then {args.settle:g} s settle, "
          f"{fl.recorded_s:.1f} s recorded in phase {fl.phase}, mode {fl.mode}")
    print(f"frames taken {stamps.frames_rx}, PCMD datagrams {stamps.pcmd_tx} (of them "
          f"{stamps.pcmd_without_frame} timer resends without a new frame); frames per PCMD "
          + ", ".join(f"{k}: {v}" for k, v in sorted(stamps.frames_per_pcmd.items()))
          + f"; datagrams dropped by the source's queue: {fl.source_dropped}")
    gcp = sorted(b - a for _, a, b in stamps.gc_pauses)
    per_gen = collections.Counter(g for g, _, _ in stamps.gc_pauses)
    print(f"gc: {'frozen after start-up, ' if args.gc_freeze else ''}{fl.heap_objects:,} "
          f"tracked objects at the start, {fl.heap_objects_end:,} at the end; "
          f"pauses while recording: {len(gcp)} ("
          + ", ".join(f"gen {g}: {n}" for g, n in sorted(per_gen.items())) + ")"
          + (f", max {gcp[-1] / 1000:.0f} us, total {sum(gcp) / 1e6:.2f} ms" if gcp else ""))
    slow = [(rx, t) for rx, t in processing_spans(stamps) if t - rx > SLOW_NS]
    in_gc = sum(1 for rx, t in slow if overlaps_gc(rx, t, stamps.gc_pauses))
    print(f"frames slower than {SLOW_NS / 1e6:g} ms (taken -> command ready): {len(slow)}, "
          f"of them "
          f"{in_gc} with a gc pause inside")
    print()
    head = (f"{'latency':<46} {'count':>6} {'median us':>10} {'p90 us':>8} {'p99 us':>8} "
            f"{'max us':>8}")
    print(head)
    print("-" * len(head))
    for name, s in rows:
        print(f"{name:<46} {s['count']:>6} {s['median_us']:>10.1f} {s['p90_us']:>8.1f} "
              f"{s['p99_us']:>8.1f} {s['max_us']:>8.1f}")
    print()
    print("both baselines together: "
          f"hop median {hop['median_us']:.1f} us, round trip median {rtt['median_us']:.1f} us")
    print(f"processing / bare asyncio hop: median {d['median_us'] / hop['median_us']:.1f}x, "
          f"p99 {d['p99_us'] / hop['p99_us']:.1f}x; processing / bare round trip: median "
          f"{d['median_us'] / rtt['median_us']:.1f}x, p99 {d['p99_us'] / rtt['p99_us']:.1f}x")
    # The target is the daemon's own time: processing above also holds the wait for the next
    # 30 Hz cycle, at which the control step runs (docs/architecture.md, "When the supervisor
    # steps"); what the daemon spends is a frame's way to its estimate plus the cycle's step and
    # encoding (the command age), bounded here by the sum of their p99s.
    own_p99 = by[rows[1][0]]["p99_us"] + by["command age at PCMD send (30 Hz cycle)"]["p99_us"]
    ok = own_p99 <= 1000.0 * TARGET_P99_MS
    print(f"target p99 <= {TARGET_P99_MS:g} ms (the daemon's own time: frame taken -> estimate "
          f"p99 + command age p99): {'met' if ok else 'NOT met'} ({own_p99 / 1000:.3f} ms)")

    if args.json:
        doc = {
            "date": time.strftime("%Y-%m-%d"),
            "machine": info_m,
            "settings": {"seconds": args.seconds, "settle": args.settle,
                         "echo_seconds": args.echo_seconds, "sim_process": args.sim_process,
                         "gc_freeze": args.gc_freeze,
                         "seed": args.seed},
            "flight": dataclasses.asdict(fl),
            "counts": {"frames": stamps.frames_rx, "pcmd": stamps.pcmd_tx,
                       "pcmd_without_frame": stamps.pcmd_without_frame,
                       "frames_per_pcmd": dict(stamps.frames_per_pcmd),
                       "gc_pauses": [{"generation": g, "us": (b - a) / 1000}
                                     for g, a, b in stamps.gc_pauses],
                       "slow_frames": len(slow), "slow_frames_in_gc": in_gc},
            "rows": {name.strip(): s for name, s in rows},
            "processing_us": [x / 1000 for x in proc],
            "frame_to_pcmd_us": [x / 1000 for x in daemon],
            "target": {"p99_ms": TARGET_P99_MS, "met": ok},
        }
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
