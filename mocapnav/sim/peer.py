"""The simulator as a running peer: advances the physics on the daemon's clock and delivers
mocap frames when their latency has elapsed. Protocol endpoints (in-memory or sockets) attach
to it through ``subscribe`` and ``receive_*``."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from mocapnav.aio.clock import Clock
from mocapnav.aio.net import Network
from mocapnav.core.tilt import TiltCommand
from mocapnav.sim.model.simulator import SimFrame, Simulator


class SimPeer:
    """Runs a :class:`Simulator` in real or simulated time (``run`` is one task)."""

    def __init__(self, sim: Simulator, clock: Clock) -> None:
        self.sim = sim
        self.clock = clock
        self.t0_clock_s = clock.now_s()
        """The clock's seconds at the simulator's t = 0 (read-only)."""
        self._subscribers: list[Callable[[SimFrame, float], None]] = []
        self._networks: list[Network] = []
        self._done: asyncio.Future[None] | None = None
        self._timer: asyncio.TimerHandle | None = None

    def sim_time_s(self) -> float:
        return self.clock.now_s() - self.t0_clock_s

    def to_clock_s(self, t_sim_s: float) -> float:
        """Simulator time -> the daemon clock's seconds."""
        return t_sim_s + self.t0_clock_s

    def subscribe(self, callback: Callable[[SimFrame, float], None],
                  sends_on: Network | None = None) -> None:
        """``callback(frame, t_clock_capture_s)`` is called for every frame at delivery time.
        ``sends_on``: the network the callback sends the frame over (a server endpoint's);
        it is held (:meth:`Network.hold`) while the frame goes to every subscriber, so a
        receiver reads the frame after all of them, whatever their order."""
        self._subscribers.append(callback)
        if sends_on is not None and not any(n is sends_on for n in self._networks):
            self._networks.append(sends_on)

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
        """Capture each frame at its time and deliver it when its latency has elapsed, until
        cancelled. Both are plain timers of the loop (a chain: each schedules the next), not a
        task sleeping twice a frame; an error in the physics or in a subscriber ends ``run``
        with that error."""
        done: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._done = done
        self._timer = self.clock.call_at(self.to_clock_s(self.sim.next_capture_s),
                                         self._capture)
        try:
            await done
        finally:
            if self._timer is not None:
                self._timer.cancel()

    def _capture(self) -> None:
        sim = self.sim
        try:
            t = sim.next_capture_s
            sim.advance_to(t if t > sim.t_s else sim.t_s)   # max(next capture, now)
            frame = sim.capture()
        except Exception as exc:  # noqa: BLE001 - handed to the task awaiting run()
            self._fail(exc)
            return
        self._timer = self.clock.call_at(frame.t_deliver_s + self.t0_clock_s,
                                         self._deliver, frame)

    def _deliver(self, frame: SimFrame) -> None:
        networks = self._networks
        for net in networks:
            net.hold()
        try:
            t_capture = frame.t_capture_s + self.t0_clock_s
            for cb in self._subscribers:
                cb(frame, t_capture)
        except Exception as exc:  # noqa: BLE001 - handed to the task awaiting run()
            self._fail(exc)
            return
        finally:
            for net in networks:
                net.release()
        self._timer = self.clock.call_at(self.sim.next_capture_s + self.t0_clock_s,
                                         self._capture)

    def _fail(self, exc: Exception) -> None:
        if self._done is not None and not self._done.done():
            self._done.set_exception(exc)
