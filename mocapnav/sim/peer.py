"""The simulator as a running peer: advances the physics on the daemon's clock and delivers
mocap frames when their latency has elapsed. Protocol endpoints (in-memory or sockets) attach
to it through ``subscribe`` and ``receive_*``."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from mocapnav.aio.clock import Clock
from mocapnav.core.tilt import TiltCommand
from mocapnav.sim.model.simulator import SimFrame, Simulator


class SimPeer:
    """Runs a :class:`Simulator` in real or simulated time (``run`` is one task)."""

    def __init__(self, sim: Simulator, clock: Clock) -> None:
        self.sim = sim
        self.clock = clock
        self._t0_s = clock.now_s()
        self._subscribers: list[Callable[[SimFrame, float], None]] = []

    def sim_time_s(self) -> float:
        return self.clock.now_s() - self._t0_s

    def to_clock_s(self, t_sim_s: float) -> float:
        """Simulator time -> the daemon clock's seconds."""
        return t_sim_s + self._t0_s

    def subscribe(self, callback: Callable[[SimFrame, float], None]) -> None:
        """``callback(frame, t_clock_capture_s)`` is called for every frame at delivery time."""
        self._subscribers.append(callback)

    def catch_up(self) -> None:
        """Advance the physics to now (call before handing the vehicle a command)."""
        t = self.sim_time_s()
        if t > self.sim.t_s:
            self.sim.advance_to(t)

    def receive_pcmd(self, cmd: TiltCommand) -> None:
        self.catch_up()
        self.sim.receive_pcmd(cmd)

    def receive_ref(self, fly: bool, emergency: bool = False) -> None:
        self.catch_up()
        self.sim.receive_ref(fly, emergency)

    async def run(self) -> None:
        while True:
            t_cap = self.sim.next_capture_s
            await self.clock.sleep_until(self.to_clock_s(t_cap))
            self.sim.advance_to(max(t_cap, self.sim.t_s))
            frame = self.sim.capture()
            await self.clock.sleep_until(self.to_clock_s(frame.t_deliver_s))
            for cb in self._subscribers:
                cb(frame, self.to_clock_s(frame.t_capture_s))
            await asyncio.sleep(0)
