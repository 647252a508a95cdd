"""The built-in simulator as a mocap source and as an AR.Drone link, in memory.

These hand objects across instead of bytes; the wire-protocol adapters put the codecs in the
same place. The link speaks AR.Drone semantics: REF as a level, PCMD resent every 30 ms.
"""

from __future__ import annotations

import asyncio

from mocapnav.aio.mailbox import Mailbox
from mocapnav.core.tilt import TiltParams, ardrone_inputs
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
    """Turns :class:`LinkCommand` into AR.Drone REF/PCMD inputs of the simulated vehicle."""

    name = "sim-ardrone"

    def __init__(self, peer: SimPeer, tilt: TiltParams) -> None:
        super().__init__()
        self.peer = peer
        self.tilt = tilt

    def next_send_s(self, now_s: float) -> float:
        """A new command goes to the vehicle at once (as the latency compensation asks)."""
        return now_s

    def _send(self, cmd: LinkCommand | None) -> None:
        inputs = ardrone_inputs(cmd, self.tilt)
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

    async def run(self, commands: Mailbox[LinkCommand]) -> None:
        seen = 0
        v = self.peer.sim.vehicle
        self.status = VehicleStatus(v.mode, v.battery_pct, self.peer.clock.now_s(), True)
        while True:
            await commands.wait_newer(seen, ARDRONE_RESEND_S)
            seen = commands.version
            self._send(commands.value)
