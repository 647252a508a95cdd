"""The built-in simulator as a mocap source and as an AR.Drone link, in memory.

These hand objects across instead of bytes; the wire-protocol adapters put the codecs in the
same place. The link speaks AR.Drone semantics: REF as a level, PCMD resent every 30 ms.
"""

from __future__ import annotations

import asyncio

from mocapnav.aio.mailbox import Mailbox
from mocapnav.core.schedule import next_due_s
from mocapnav.core.tilt import TiltParams, ardrone_inputs, ardrone_level
from mocapnav.core.types import LinkCommand, MocapFrame, VehicleSample
from mocapnav.interfaces import DroneLink, MocapSource, VehicleStatus
from mocapnav.sim.model.simulator import SimFrame
from mocapnav.sim.peer import SimPeer

ARDRONE_RESEND_S = 0.03   # a command at least every ~30 ms (docs/protocols.md section 3)


class SimMocapSource(MocapSource):
    name = "sim-mocap"

    def __init__(self, peer: SimPeer) -> None:
        super().__init__()
        self.peer = peer

    async def run(self, out: Mailbox[MocapFrame]) -> None:
        def deliver(frame: SimFrame, t_capture_clock_s: float) -> None:
            self.stats.frames += 1
            out.put(MocapFrame(t_capture_clock_s, frame.frame_number, frame.bodies))

        self.peer.subscribe(deliver)
        await asyncio.Event().wait()  # frames arrive through the callback until cancelled


class SimArdroneLink(DroneLink):
    """Turns :class:`LinkCommand` into AR.Drone REF/PCMD inputs of the simulated vehicle.

    Without :attr:`on_cycle` every new command goes to the vehicle at once and the newest is
    resent after ``ARDRONE_RESEND_S`` without one. With it (a flight's control step), the link
    sends on a fixed drift-free cycle of ``ARDRONE_RESEND_S``, as the wire link does, calling
    the hook right before each send; a command that changes the REF level (take off, land,
    emergency) still goes at once, and the cycle restarts from it."""

    name = "sim-ardrone"

    def __init__(self, peer: SimPeer, tilt: TiltParams) -> None:
        super().__init__()
        self.peer = peer
        self.tilt = tilt
        self._next_cycle_s: float | None = None   # cycling: when the next cycle is due
        self._level: tuple[bool, bool] | None = None   # the REF level last sent

    @property
    def cycling(self) -> bool:
        return self._next_cycle_s is not None

    def next_send_s(self, now_s: float) -> float:
        """When a command put now reaches the vehicle: the next cycle while cycling, else at
        once (as the latency compensation asks)."""
        nxt = self._next_cycle_s
        return now_s if nxt is None else max(now_s, nxt)

    def _send(self, cmd: LinkCommand | None) -> None:
        inputs = ardrone_inputs(cmd, self.tilt)
        self._level = (inputs.fly, inputs.emergency)
        self.peer.receive_ref(inputs.fly, emergency=inputs.emergency)
        self.peer.receive_pcmd(inputs.tilt)
        self.stats.sent += 1
        v = self.peer.sim.vehicle
        now = self.peer.clock.now_s()
        v_b = v.measured_velocity_b()
        self.status = VehicleStatus(v.mode, v.battery_pct, now, True, v_b, now)
        # what demo navdata would carry: attitude (REP 103: roll + right side down, pitch +
        # nose down), the optical-flow velocity and the height
        self.deliver_sample(VehicleSample(
            now, (-v.roll_left_rad, v.pitch_fwd_rad, v.yaw_w_rad), v_b_flu_mps=v_b,
            altitude_m=v.z_w_m))

    def _changes_level(self, cmd: LinkCommand | None) -> bool:
        return ardrone_level(cmd) != self._level

    async def run(self, commands: Mailbox[LinkCommand]) -> None:
        seen = 0
        clock = self.peer.clock
        v = self.peer.sim.vehicle
        self.status = VehicleStatus(v.mode, v.battery_pct, clock.now_s(), True)
        if self.on_cycle is None:
            while True:
                await commands.wait_newer(seen, ARDRONE_RESEND_S)
                seen = commands.version
                self._send(commands.value)
        self._next_cycle_s = due = clock.now_s()
        try:
            while True:
                wait_s = max(0.0, due - clock.now_s())
                if await commands.wait_newer(seen, wait_s, self._changes_level):
                    seen = commands.version          # a new REF level: at once
                    self._send(commands.value)
                    self._next_cycle_s = due = clock.now_s() + ARDRONE_RESEND_S
                    continue
                hook = self.on_cycle
                if hook is not None:
                    hook()                           # the command this cycle carries
                seen = commands.version
                self._send(commands.value)
                self._next_cycle_s = due = next_due_s(due, ARDRONE_RESEND_S, clock.now_s())
        finally:
            self._next_cycle_s = None
