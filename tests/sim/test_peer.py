"""SimPeer hands each frame to every subscriber before a receiver reads what they sent."""

from __future__ import annotations

import asyncio

import numpy as np

from mocapnav.aio.clock import Clock
from mocapnav.aio.net import MemoryNetwork
from mocapnav.sim.model.simulator import SimScenario, Simulator
from mocapnav.sim.peer import SimPeer

from helpers import run_virtual


def test_a_frame_goes_to_every_subscriber_before_a_receiver_reads_what_one_sent() -> None:
    async def main() -> list[tuple[str, int]]:
        net = MemoryNetwork()
        peer = SimPeer(Simulator(SimScenario(), np.random.default_rng(0)), Clock())
        server, client = await net.datagram(), await net.datagram()
        order: list[tuple[str, int]] = []
        peer.subscribe(lambda f, t: server.send(b"%d" % f.frame_number, client.local_addr),
                       sends_on=net)
        peer.subscribe(lambda f, t: order.append(("observer", f.frame_number)))
        loop = asyncio.get_running_loop()
        reader = loop.create_task(client.each(lambda d, s: order.append(("read", int(d)))))
        run = loop.create_task(peer.run())
        await asyncio.sleep(3.95 * peer.sim.period_s)   # 3 frames delivered
        run.cancel()
        reader.cancel()
        return order

    order = run_virtual(main())
    assert order == [("observer", 1), ("read", 1), ("observer", 2), ("read", 2),
                     ("observer", 3), ("read", 3)]
