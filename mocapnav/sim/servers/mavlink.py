"""The simulated vehicle's MAVLink side on one UDP port, as PX4 SITL (or ArduCopter SITL) is
seen by ground stations and offboard APIs.

A socket and a timer around the sans-I/O :class:`~mocapnav.sim.autopilot.SimAutopilot`, which
holds every rule (who hears what, streams, commands, parameters, setpoints, fusion): each
datagram received is fed to it with its sender and the clock's time, and what it returns is
sent; a timer task calls its ``handle_timer`` at its ``next_deadline_s``. By default it
streams unprompted to PX4 SITL's 127.0.0.1:14540 offboard API and 127.0.0.1:14550 ground
station.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterable

from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, Network
from mocapnav.codecs.mavlink import PX4_SITL_OFFBOARD_PORT
from mocapnav.sim.autopilot import (
    ARDUPILOT_CAPABILITIES,
    ARDUPILOT_PARAMS,
    CLIENT_TIMEOUT_S,
    DEFAULT_RATES_HZ,
    MAX_CLIENTS,
    MSG_LOCAL_POSITION_NED,
    PX4_CAPABILITIES,
    PX4_PARAMS,
    PX4_SITL_ORIGIN,
    EndpointStats,
    ParamSpec,
    SimAutopilot,
)
from mocapnav.sim.autopilot.autopilot import Datagram
from mocapnav.sim.model.multicopter import MulticopterDynamics
from mocapnav.sim.peer import SimPeer

__all__ = ["ARDUPILOT_CAPABILITIES", "ARDUPILOT_PARAMS", "CLIENT_TIMEOUT_S",
           "DEFAULT_DESTINATIONS", "DEFAULT_RATES_HZ", "GCS_PORT", "MAX_CLIENTS",
           "MSG_LOCAL_POSITION_NED", "PX4_CAPABILITIES", "PX4_PARAMS", "PX4_SITL_API_PORT",
           "EndpointStats", "MavlinkVehicleEndpoint", "ParamSpec"]

PX4_SITL_API_PORT = 14540
"""PX4 SITL streams unprompted to the offboard API (MAVSDK, MAVROS) on this port..."""
GCS_PORT = 14550
"""... and to the ground station (QGroundControl) on this one."""
DEFAULT_DESTINATIONS: tuple[Addr, ...] = ((LOOPBACK, PX4_SITL_API_PORT), (LOOPBACK, GCS_PORT))


class MavlinkVehicleEndpoint:
    """Serves one simulated vehicle (the one ``peer.sim`` flies) on UDP ``host:port``.

    ``port`` may be 0 (ephemeral): :meth:`bind` first, then read :attr:`addr`. :meth:`run`
    binds if needed and serves until cancelled. The keywords are the
    :class:`~mocapnav.sim.autopilot.SimAutopilot`'s: ``flavour`` "px4" or "ardupilot" (the
    vehicle must then be an :class:`~mocapnav.sim.model.ardupilot.ArduCopterVehicle`);
    ``destinations`` the addresses streamed to unprompted (``()``: none, only clients);
    ``fuse_att_pos_mocap`` lets PX4 fuse ATT_POS_MOCAP / ODOMETRY-MOCAP (the pre-issue-10
    behaviour); ``position_loss_failsafe`` the in-air failsafe on a stale position; ``origin``
    the PX4 flavour's global origin (lat deg, lon deg, m AMSL; None: none until
    SET_GPS_GLOBAL_ORIGIN; ArduCopter always starts without one); ``settle_s`` the settling
    time after boot (ArduCopter) or after vision starts (PX4's heading), None: the default;
    ``signing_key`` MAVLink 2 signing (every frame signed, unsigned ones refused).
    """

    def __init__(self, peer: SimPeer, vehicle: MulticopterDynamics, net: Network,
                 host: str = LOOPBACK, port: int = PX4_SITL_OFFBOARD_PORT, *,
                 system_id: int = 1, component_id: int = 1, flavour: str = "px4",
                 destinations: Iterable[Addr] = DEFAULT_DESTINATIONS,
                 fuse_att_pos_mocap: bool = False, position_loss_failsafe: bool = True,
                 origin: tuple[float, float, float] | None = PX4_SITL_ORIGIN,
                 settle_s: float | None = None, signing_key: bytes | None = None,
                 signing_unix_s: float = 0.0) -> None:
        if peer.sim.vehicle is not vehicle:
            raise ValueError("the endpoint must serve the vehicle the simulator flies "
                             "(peer.sim.vehicle)")
        self.autopilot = SimAutopilot(
            peer.sim, t0_s=peer.to_clock_s(0.0), flavour=flavour, system_id=system_id,
            component_id=component_id, destinations=destinations,
            fuse_att_pos_mocap=fuse_att_pos_mocap,
            position_loss_failsafe=position_loss_failsafe, origin=origin, settle_s=settle_s,
            signing_key=signing_key, signing_unix_s=signing_unix_s)
        self.flavour = flavour
        self.peer = peer
        self.vehicle = vehicle
        self.net = net
        self.host = host
        self.port = port
        self._chan: DatagramChannel | None = None

    # -- what tests and the daemon read ---------------------------------------------------
    @property
    def addr(self) -> Addr:
        assert self._chan is not None, "bind() first"
        return self._chan.local_addr

    @property
    def stats(self) -> EndpointStats:
        return self.autopilot.stats

    @property
    def destinations(self) -> tuple[Addr, ...]:
        return self.autopilot.destinations

    @property
    def remote(self) -> Addr | None:
        """The sender of the last datagram (None before the first)."""
        return self.autopilot.remote

    @property
    def clients(self) -> list[Addr]:
        """The clients currently served (besides :attr:`destinations`)."""
        return self.autopilot.clients

    @property
    def origin(self) -> tuple[float, float, float] | None:
        return self.autopilot.origin

    def rate_hz(self, msg_id: int) -> float:
        """The current stream rate of ``msg_id`` (0: not streamed)."""
        return self.autopilot.rate_hz(msg_id)

    # -- serving --------------------------------------------------------------------------
    async def bind(self) -> Addr:
        if self._chan is None:
            self._chan = await self.net.datagram((self.host, self.port))
        return self._chan.local_addr

    async def run(self) -> None:
        await self.bind()
        assert self._chan is not None
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._rx_loop(self._chan), name=f"{self.flavour}-mavlink-rx")
                tg.create_task(self._timer_loop(self._chan), name=f"{self.flavour}-mavlink-tx")
        finally:
            self._chan.close()

    async def _rx_loop(self, chan: DatagramChannel) -> None:
        clock = self.peer.clock
        while True:
            data, sender = await chan.recv()
            _send(chan, self.autopilot.feed(data, sender, clock.now_s()))

    async def _timer_loop(self, chan: DatagramChannel) -> None:
        clock = self.peer.clock
        while True:
            _send(chan, self.autopilot.handle_timer(clock.now_s()))
            await clock.sleep_until(self.autopilot.next_deadline_s())


def _send(chan: DatagramChannel, datagrams: list[Datagram]) -> None:
    for data, addr in datagrams:
        chan.send(data, addr)
