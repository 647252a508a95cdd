"""``mocapnav replay LOG``: the recorded inputs through the same pipeline, on the simulated clock.

The log holds every mocap datagram and every link datagram the daemon received, with the time it
took each one, plus the run's config and mission. Replay stands up stand-ins for the peers at the
recorded addresses on an in-memory network, hands the daemon each recorded datagram at its
recorded time, runs the very same flight (codecs, estimator, supervisor, link) and compares the
commands it produces with the recorded ones, field by field.
"""

from __future__ import annotations

import asyncio
import base64
import dataclasses
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mocapnav.aio.clock import Clock, VirtualTimeLoop
from mocapnav.aio.net import Addr, ByteStream, DatagramChannel, MemoryNetwork, Network
from mocapnav.config import Config
from mocapnav.errors import ConfigError
from mocapnav.flightlog.reader import LogRecord, logged_run, read_log
from mocapnav.flightlog.writer import command_payload, vehicle_sample_payload
from mocapnav.runtime.flight import Flight, Snapshot
from mocapnav.runtime.protocols import PROTOCOLS, Choice, Peer, Recorded
from mocapnav.runtime.assembly import build_link, build_source, flight_timeouts

TIME_TOLERANCE_S = 1e-9
AFTER_LAST_INPUT_S = 2.0   # the replay ends this long after the last recorded input


class ReplayError(ConfigError):
    """The log cannot be replayed (no config, no mission, an unknown protocol, a damaged
    packet record): bad input, exit 2 from the CLI. A replay that runs and diverges is not an
    error: :class:`ReplayResult` says so, and the CLI exits 1."""


@dataclass
class Divergence:
    index: int
    t_s: float
    field: str
    recorded: Any
    replayed: Any
    what: str = "command"      # or "vehicle sample"

    def __str__(self) -> str:
        return (f"{self.what} {self.index} at t = {self.t_s:.6f} s: {self.field}: recorded "
                f"{self.recorded!r}, replayed {self.replayed!r}")


@dataclass
class ReplayResult:
    """``samples_*``: the vehicle samples the flight took (``/vehicle/sample``); a log from
    before they were recorded has none, and its samples are not compared."""

    commands_recorded: int
    commands_replayed: int
    divergence: Divergence | None
    samples_recorded: int = 0
    samples_replayed: int = 0

    @property
    def identical(self) -> bool:
        return self.divergence is None


MAX_PORT = 65535


def _addr(peer: str) -> Addr:
    """``"host:port"`` (as the log writes peers; an IPv6 host keeps its colons) -> Addr."""
    host, _, port = peer.rpartition(":") if isinstance(peer, str) else ("", "", "")
    # isascii + isdigit: int() would also take " 1", "1_0" and other scripts' digits
    if not (host and port.isascii() and port.isdigit() and len(port) <= 5
            and int(port) <= MAX_PORT):
        raise ReplayError(f"peer {repr(peer)[:60]} is not 'host:port' with a port "
                          f"0..{MAX_PORT}")
    return (host, int(port))


class _DatagramStandIn:
    """Plays one recorded peer address: learns the daemon's address from what it sends, and
    sends it the recorded datagrams at their recorded times, each only once the daemon has sent
    this peer as many datagrams as it had when the peer sent it (a reply recorded at the very
    instant of its request, as an in-memory peer's is, comes after the request)."""

    def __init__(self, ch: DatagramChannel, records: list[tuple[float, bytes, int]],
                 clock: Clock) -> None:
        self.ch, self.records, self.clock = ch, records, clock
        self.client: Addr | None = None
        self.received = 0
        self._arrived = asyncio.Event()

    async def listen(self) -> None:
        while True:
            _, addr = await self.ch.recv()
            self.client = addr
            self.received += 1
            self._arrived.set()

    async def play(self) -> None:
        for t, data, sent_before in self.records:
            await self.clock.sleep_until(t)
            while self.client is None or self.received < sent_before:
                self._arrived.clear()
                await self._arrived.wait()
            self.ch.send(data, self.client)


class _StreamStandIn:
    """Plays a recorded TCP server: each connection gets the recorded bytes at their times."""

    def __init__(self, records: list[tuple[float, bytes, int]], clock: Clock) -> None:
        self.records, self.clock = records, clock

    async def handle(self, stream: ByteStream) -> None:
        async def drain() -> None:
            while await stream.read():
                pass

        reader = asyncio.create_task(drain())
        try:
            for t, data, _ in self.records:
                await self.clock.sleep_until(t)
                stream.write(data)
            await asyncio.Event().wait()
        finally:
            reader.cancel()


RAW_CHANNELS = ("/mocap/raw", "/link/rx", "/link/tx")


def _split(records: list[LogRecord], log_path: Path | str = "<log>"
           ) -> tuple[dict, dict, dict, list[LogRecord]]:
    """Per peer address: what it sent the daemon (time, bytes, how many datagrams the daemon
    had sent it by then), and the peers the daemon sent to; the recorded commands. A raw
    packet record that is not as the writer makes them raises ReplayError naming it."""
    mocap_rx: dict[str, list[tuple[float, bytes, int]]] = defaultdict(list)
    link_rx: dict[str, list[tuple[float, bytes, int]]] = defaultdict(list)
    tx_peers: dict[str, set[str]] = defaultdict(set)
    sent: dict[tuple[str, str], int] = defaultdict(int)
    commands = []
    for i, r in enumerate(records):
        if r.channel in RAW_CHANNELS:
            try:
                direction, peer, t, data = _raw_packet(r)
            except ReplayError as e:
                raise ReplayError(f"{log_path}: message {i} ({r.channel} at log time "
                                  f"{r.t_s:.9f} s): {e}") from None
            side = "mocap" if r.channel == "/mocap/raw" else "link"
            if direction == "rx":
                target = mocap_rx if side == "mocap" else link_rx
                target[peer].append((t, data, sent[side, peer]))
            else:
                tx_peers[r.channel].add(peer)
                sent[side, peer] += 1
        elif r.channel == "/command":
            commands.append(r)
    return mocap_rx, link_rx, tx_peers, commands


def _raw_packet(r: LogRecord) -> tuple[str, str, float, bytes]:
    """(direction, peer, wire time, datagram) of a raw packet record, checked."""
    p = r.payload
    direction, peer, data = p.get("direction"), p.get("peer"), p.get("data")
    if direction not in ("rx", "tx"):
        raise ReplayError(f"direction {repr(direction)[:40]}, expected 'rx' or 'tx'")
    _addr(peer)
    t = p.get("t_wire_s")
    if t is None:   # absent in older logs, null when the daemon's clock gave no finite time
        t = r.t_s
    try:
        ok = not isinstance(t, bool) and isinstance(t, (int, float)) and math.isfinite(t)
    except OverflowError:   # an integer no double holds
        ok = False
    if not ok:
        raise ReplayError(f"t_wire_s {repr(t)[:40]}, expected a finite number of seconds")
    if not isinstance(data, str):
        raise ReplayError(f"data is {type(data).__name__}, expected base64 text")
    try:
        raw = base64.b64decode(data, validate=True)
    except ValueError as e:  # binascii.Error; non-ASCII text
        raise ReplayError(f"data is not base64 ({e})") from None
    return direction, peer, float(t), raw


def _flat(payload: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(payload, dict):
        out: dict[str, Any] = {}
        for k, v in payload.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else k))
        return out
    if isinstance(payload, list):
        out = {}
        for i, v in enumerate(payload):
            out.update(_flat(v, f"{prefix}[{i}]"))
        return out
    return {prefix: payload}


def compare(recorded: list[tuple[float, dict]], replayed: list[tuple[float, dict]]
            ) -> Divergence | None:
    """The first difference between two command streams (time, then every field)."""
    for i, ((tr, pr), (tp, pp)) in enumerate(zip(recorded, replayed)):
        if abs(tr - tp) > TIME_TOLERANCE_S:
            return Divergence(i, tr, "t_s", tr, tp)
        fr, fp = _flat(pr), _flat(pp)
        for k in sorted(set(fr) | set(fp)):
            a, b = fr.get(k), fp.get(k)
            if a != b and not (isinstance(a, float) and isinstance(b, float)
                               and math.isnan(a) and math.isnan(b)):
                return Divergence(i, tr, k, a, b)
    if len(recorded) != len(replayed):
        i = min(len(recorded), len(replayed))
        t = (recorded[i] if i < len(recorded) else replayed[i])[0]
        return Divergence(i, t, "count", len(recorded), len(replayed))
    return None


async def _run(log_path: Path, cfg_override: Config | None) -> ReplayResult:
    run = logged_run(log_path, cfg_override)
    cfg, mission, meta = run.config, run.mission, run.meta
    records = list(read_log(log_path))
    mocap_rx, link_rx, tx_peers, cmd_records = _split(records, log_path)
    sample_records = [r for r in records if r.channel == "/vehicle/sample"]
    recorded = [(r.t_s, r.payload) for r in cmd_records]
    rows = [PROTOCOLS.get(meta.get("mocap")), PROTOCOLS.get(meta.get("link"))]  # type: ignore
    if any(row is None or row.stand_in is None for row in rows):
        raise ReplayError(f"{log_path}: cannot replay mocap {meta.get('mocap')!r} / link "
                          f"{meta.get('link')!r}")
    mocap_row, link_row = rows
    assert mocap_row is not None and link_row is not None
    if not mocap_rx:
        raise ReplayError(f"{log_path}: no recorded mocap input")

    clock = Clock()
    net: Network = MemoryNetwork()
    tasks: dict[str, Any] = {}
    peers: dict[str, Peer] = {}
    for row, rx, tx in ((mocap_row, mocap_rx, tx_peers.get("/mocap/raw", set())),
                        (link_row, link_rx, tx_peers.get("/link/tx", set()))):
        assert row.recorded_peer is not None
        try:
            peers[row.name] = row.recorded_peer(Recorded([_addr(a) for a in rx],
                                                         [_addr(a) for a in sorted(tx)]))
        except ConfigError as e:
            raise ReplayError(f"{log_path}: {row.name}: {e}") from None
        # a stand-in at every recorded address of the peer (AR.Drone: AT and navdata ports)
        for addr in sorted(set(rx) | set(tx)):
            records = rx.get(addr, [])
            if row.stand_in == "stream":
                await net.serve(_addr(addr), _StreamStandIn(records, clock).handle)
                continue
            si = _DatagramStandIn(await net.datagram(_addr(addr)), records, clock)
            tasks[f"replay-{row.role}-listen-{addr}"] = si.listen
            tasks[f"replay-{row.role}-{addr}"] = si.play
    bodies = [cfg.drone.rigid_body, *(o.name for o in mission.obstacles)]
    source = build_source(Choice(mocap_row.name), net, clock, cfg, bodies, peers[mocap_row.name])
    link = build_link(Choice(link_row.name), net, clock, cfg, peers[link_row.name])
    last_input = max([t for v in (*mocap_rx.values(), *link_rx.values()) for t, _, _ in v],
                     default=0.0)

    async def deadline() -> None:
        await clock.sleep_until(last_input + AFTER_LAST_INPUT_S)
        flight.supervisor.request_abort()
        await clock.sleep_until(last_input + 2 * AFTER_LAST_INPUT_S)
        raise _Ended

    tasks["replay-deadline"] = deadline
    replayed: list[tuple[float, dict]] = []

    def on_snapshot(snap: Snapshot) -> None:
        assert snap.command is not None
        replayed.append((snap.t_s, command_payload(snap.command)))

    flight = Flight(cfg, mission, source, link, clock,
                    flight_timeouts(cfg, mission, meta.get("timeouts_hold_s")), tasks,
                    on_snapshot)
    samples: list[tuple[float, dict]] = []
    flight.feed.on_sample = lambda s: samples.append((s.t_s, vehicle_sample_payload(s)))
    try:
        await flight.run()
    except* _Ended:
        pass
    replayed = [(t, _roundtrip(p)) for t, p in replayed]
    divergence = compare(recorded, replayed)
    if divergence is None and sample_records:   # the same samples reached the estimator
        recorded_samples = [(r.t_s, r.payload) for r in sample_records]
        replayed_samples = [(t, _roundtrip(p)) for t, p in samples]
        # a sample's log time is rounded to ns: compare its exact time, in the payload
        divergence = compare([(0.0, p) for _, p in recorded_samples],
                             [(0.0, p) for _, p in replayed_samples])
        if divergence is not None:
            i = divergence.index
            t = recorded_samples[i][0] if i < len(recorded_samples) else replayed_samples[i][0]
            divergence = dataclasses.replace(divergence, t_s=t, what="vehicle sample")
    return ReplayResult(len(recorded), len(replayed), divergence, len(sample_records),
                        len(samples))


class _Ended(Exception):
    pass


def _roundtrip(payload: dict) -> dict:
    """What the log would hold for this payload (JSON: tuples become lists, NaN null)."""
    import json

    from mocapnav.flightlog.writer import encode_payload

    return json.loads(encode_payload(payload))


def replay(log_path: Path, cfg: Config | None = None) -> ReplayResult:
    with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
        return runner.run(_run(log_path, cfg))
