"""``mocapnav sim`` (the simulator alone, serving the standard ports or others) and
``mocapnav listen`` (print what a mocap system streams)."""

from __future__ import annotations

import asyncio
import errno
import json
import math
import re
import sys
from collections.abc import Callable
from typing import TextIO

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import NetError, Network, SocketNetwork
from mocapnav.config import Config
from mocapnav.core.types import MocapFrame
from mocapnav.errors import ConfigError, LinkError
from mocapnav.interfaces import SourceStats
from mocapnav.mission import Mission
from mocapnav.runtime.protocols import Choice, Peer
from mocapnav.runtime.assembly import Ports, build_source, standard_ports, start_simulator
from mocapnav.sim.model.px4 import Px4Vehicle
from mocapnav.sim.peer import SimPeer


async def serve_simulator(cfg: Config, mission: Mission, seed: int, mocap_kind: str,
                          link_kind: str, host: str, net: Network | None = None,
                          ports: Ports | None = None,
                          on_ready: Callable[[dict[str, Peer]], None] | None = None,
                          vision: bool = False) -> None:
    """Run the simulator as a peer until cancelled, on ``ports`` (per protocol and port
    name, 0 for one the system chooses, see assembly.auto_ports and based_ports; default: the
    standard ones, NatNet 1510, VRPN 3883, AR.Drone 5556/5554, MAVLink 14580 streaming to
    14540 and 14550). ``on_ready`` gets the peers it serves, by protocol, once bound. ``vision``: a
    MAVLink vehicle fuses its own true position as external vision at 30 Hz (the lab's mocap bridge
    built in, so a ground station alone can fly it, as PX4 SITL flies on its simulated GPS)."""
    clock = Clock()
    try:
        setup = await start_simulator(cfg, mission, seed, clock, net or SocketNetwork(),
                                      mocap_kind, link_kind, host,
                                      standard_ports() if ports is None else ports)
    except NetError as e:
        raise _port_taken(e) from e
    if vision:
        vehicle = setup.sim.vehicle
        if not hasattr(vehicle, "receive_vision"):
            raise ConfigError(f"--vision: the {link_kind} vehicle takes no external vision")
        setup.tasks["sim-vision"] = lambda: _vision_bridge(setup.peer, vehicle, clock)
    if on_ready is not None:
        on_ready(setup.peers)
    async with asyncio.TaskGroup() as tg:
        for name, factory in setup.tasks.items():
            tg.create_task(factory(), name=name)  # type: ignore[arg-type]


def _port_taken(e: NetError) -> NetError:
    """A bind error, with who probably holds the port when it is in use."""
    cause = e.__cause__
    if not isinstance(cause, OSError) or cause.errno != errno.EADDRINUSE:
        return e
    m = re.search(r"(?:UDP|TCP) (\S+):(\d+)", str(e))
    port = m.group(2) if m else "the port"
    kind = "UDP" if "UDP" in str(e) else "TCP"
    return NetError(f"{e}: another 'mocapnav sim' (or another program) is probably serving "
                    f"port {port}; stop it (find it with: ss -{kind[0].lower()}lnp | "
                    f"grep :{port})")


VISION_BRIDGE_HZ = 30.0


async def _vision_bridge(peer: SimPeer, vehicle: Px4Vehicle, clock: Clock) -> None:
    """Tell the simulated autopilot, at VISION_BRIDGE_HZ, that external vision arrived."""
    while True:
        peer.catch_up()
        vehicle.receive_vision(peer.sim.t_s)
        await asyncio.sleep(1.0 / VISION_BRIDGE_HZ)


def _pose_line(frame: MocapFrame, as_json: bool) -> list[str]:
    out = []
    for b in frame.bodies:
        if as_json:
            out.append(json.dumps({
                "name": b.name, "id": b.id, "frame": frame.frame_number, "t_s": round(frame.t_s, 6),
                "p_w_m": [round(v, 6) for v in b.p_w_m],
                "q_wb_xyzw": [round(v, 7) for v in b.q_wb_xyzw],
                "yaw_w_rad": round(b.yaw_w_rad, 6), "tracking_valid": b.tracking_valid}))
        else:
            x, y, z = b.p_w_m
            out.append(f"{frame.t_s:10.4f}  frame {frame.frame_number:8d}  {b.name:<16} "
                       f"id {b.id:3d}  "
                       f"p_w ({x:+.4f}, {y:+.4f}, {z:+.4f}) m  "
                       f"yaw {math.degrees(b.yaw_w_rad):+7.2f} deg  "
                       f"{'tracked' if b.tracking_valid else 'NOT TRACKED'}")
    return out


SILENCE_NOTICE_S = 3.0   # nothing received this long: say so (then every 10 s)
LISTEN_TIMEOUT_S = 10.0  # nothing received this long: give up (listen --timeout-s)


async def listen(cfg: Config, choice: Choice, bodies: list[str] | None, as_json: bool,
                 count: int | None, out: TextIO | None = None,
                 net: Network | None = None, err: TextIO | None = None,
                 timeout_s: float = LISTEN_TIMEOUT_S) -> int:
    """Print each rigid-body pose received, in the world frame; stop after ``count`` frames.
    While nothing arrives, say so on ``err`` after SILENCE_NOTICE_S and every 10 s; after
    ``timeout_s`` without a frame (from the start or since the last one) raise LinkError.
    ``out``/``err`` default to the process's stdout/stderr as they are at the call."""
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    clock = Clock()
    names = list(bodies or [])
    if choice.device:
        names = [choice.device, *names]
    source = build_source(choice, net or SocketNetwork(), clock, cfg, names or None)
    frames: Mailbox[MocapFrame] = Mailbox("frames")
    printed = 0
    task = asyncio.create_task(source.run(frames), name="mocap")
    seen = 0
    where = (choice.path if choice.path is not None else f"{choice.protocol}://{choice.host}"
             + "".join(f":{port}" for _, port in choice.ports))
    notice_s = clock.now_s() + SILENCE_NOTICE_S
    last_s = clock.now_s()      # the start, then the last frame
    try:
        while count is None or printed < count:
            if task.done():
                break
            await frames.wait_newer(seen, min(0.5, timeout_s))
            if frames.version == seen:
                if clock.now_s() - last_s >= timeout_s:
                    raise LinkError(_silence(where, source.stats, timeout_s, printed,
                                             choice.protocol))
                if clock.now_s() >= notice_s:
                    stats = source.stats
                    print(f"mocapnav listen: no frames from {where} after "
                          f"{clock.now_s():.0f} s (received: {stats.frames} frames, "
                          f"{stats.malformed} malformed, {stats.foreign} from other senders); "
                          f"is the server streaming to this machine?", file=err, flush=True)
                    notice_s = clock.now_s() + 10.0
                continue
            seen = frames.version
            last_s = clock.now_s()
            assert frames.value is not None
            for line in _pose_line(frames.value, as_json):
                print(line, file=out, flush=True)
            printed += 1
    finally:
        task.cancel()
        try:
            await task
        except asyncio.CancelledError:
            pass
    if task.done() and not task.cancelled() and task.exception() is not None:
        raise task.exception()  # type: ignore[misc]
    return 0


def _silence(where: object, stats: SourceStats, timeout_s: float, printed: int,
             protocol: str) -> str:
    """Why ``listen`` gave up: the URL, what came, and what to check."""
    what = (f"no frames from {where} in {timeout_s:g} s" if not printed
            else f"no frames from {where} for {timeout_s:g} s (after {printed})")
    check = ("is Motive running with Broadcast Frame Data on and its Local Interface facing "
             "this machine (Edit > Settings > Streaming), and does the firewall let UDP "
             "1510/1511 in?" if protocol == "natnet" else
             "is the VRPN server running on that host and port, and is the tracker name "
             "right?" if protocol == "vrpn" else "is the server streaming to this machine?")
    return (f"{what} (received: {stats.frames} frames, {stats.malformed} malformed, "
            f"{stats.foreign} from other senders): {check} (listen --timeout-s waits longer)")
