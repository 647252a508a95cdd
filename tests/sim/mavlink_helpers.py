"""A ground station on the wire for the simulated vehicles' tests: every byte packed and
parsed by pymavlink (an independent reference for what the endpoint sends)."""

from __future__ import annotations

import asyncio
import math

import numpy as np
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.aio.net import Addr, Network
from mocapnav.codecs.mavlink import enu_to_ned
from mocapnav.config import WindParams
from mocapnav.sim.servers.mavlink import MavlinkVehicleEndpoint
from mocapnav.sim.model.ardupilot import ArduCopterVehicle
from mocapnav.sim.model.px4 import Px4Vehicle
from mocapnav.sim.model.simulator import SimScenario, Simulator
from mocapnav.sim.peer import SimPeer


def make_sim(flavour: str = "px4") -> Simulator:
    vehicle = ArduCopterVehicle() if flavour == "ardupilot" else Px4Vehicle()
    return Simulator(SimScenario((0.0, 0.0, 0.0), 0.0, wind=WindParams(sigma_mps=0.0)),
                     np.random.default_rng(0), vehicle)


async def serve(sim: Simulator, net: Network, clock=None, **kw):
    """The endpoint on an ephemeral port and its tasks (cancel them at the end)."""
    from mocapnav.aio.clock import Clock
    peer = SimPeer(sim, clock or Clock())
    kw.setdefault("destinations", ())
    ep = MavlinkVehicleEndpoint(peer, sim.vehicle, net, port=0, **kw)
    await ep.bind()
    loop = asyncio.get_running_loop()
    return ep, [loop.create_task(peer.run()), loop.create_task(ep.run())]


class Gcs:
    """A pymavlink ground station (sysid 255) on ``net``, talking to ``remote``."""

    def __init__(self, net: Network, remote: Addr, system_id: int = 255) -> None:
        self.net, self.remote = net, remote
        self.mav = mavcommon.MAVLink(None, srcSystem=system_id, srcComponent=190)
        self.rx = mavcommon.MAVLink(None)
        self.rx.robust_parsing = True
        self.msgs: list[tuple[float, object]] = []

    async def __aenter__(self) -> Gcs:  # noqa: PYI034
        self.chan = await self.net.datagram()
        self.task = asyncio.get_running_loop().create_task(self._rx())
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.task.cancel()
        self.chan.close()

    async def _rx(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            data, _ = await self.chan.recv()
            for m in self.rx.parse_buffer(data) or []:
                self.msgs.append((loop.time(), m))

    def of(self, kind: str) -> list:
        return [m for _, m in self.msgs if m.get_type() == kind]

    def send(self, msg) -> None:
        self.chan.send(msg.pack(self.mav), self.remote)

    async def wait_for(self, kind: str, cond=lambda m: True, timeout_s: float = 2.0,
                       since: int | None = None):
        """The first ``kind`` message meeting ``cond`` from message number ``since`` on
        (None: from now)."""
        n0 = len(self.msgs) if since is None else since
        async with asyncio.timeout(timeout_s):
            while True:
                for _, m in self.msgs[n0:]:
                    if m.get_type() == kind and cond(m):
                        return m
                n0 = len(self.msgs)
                await asyncio.sleep(0.005)

    async def command(self, command: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        n = len(self.msgs)
        self.send(self.mav.command_long_encode(1, 1, command, 0, *p))
        ack = await self.wait_for("COMMAND_ACK", lambda m: m.command == command, since=n)
        return ack.result

    def vision(self, p_w_m=(0.0, 0.0, 0.0), yaw_w_rad: float = 0.0, t_s: float = 0.0) -> None:
        """VISION_POSITION_ESTIMATE of a world-ENU position (sent NED)."""
        x, y, z = enu_to_ned(p_w_m)
        self.send(self.mav.vision_position_estimate_encode(
            round(t_s * 1e6), x, y, z, 0.0, 0.0, math.pi / 2 - yaw_w_rad,
            [0.01] + [0.0] * 20, 0))

    def mocap(self, p_w_m=(0.0, 0.0, 0.0)) -> None:
        x, y, z = enu_to_ned(p_w_m)
        self.send(self.mav.att_pos_mocap_encode(0, [1.0, 0.0, 0.0, 0.0], x, y, z,
                                                [math.nan] + [0.0] * 20))


async def feed_vision(gcs: Gcs, vehicle: Px4Vehicle, rate_hz: float = 30.0) -> None:
    """A mocap bridge: the vehicle's true pose as VISION_POSITION_ESTIMATE, until cancelled."""
    while True:
        gcs.vision((vehicle.x_w_m, vehicle.y_w_m, vehicle.z_w_m), vehicle.yaw_w_rad)
        await asyncio.sleep(1.0 / rate_hz)
