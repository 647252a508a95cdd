"""Faults injected into a flight against the built-in simulator on the simulated clock (the
fault campaigns, ``mocapnav campaign --faults``), through the real parts, never through a flag
of the daemon that a real fault would not set:

- ``outage``: the in-memory network loses every datagram to or from the simulated vehicle's
  addresses (AT and navdata) for ``length_s``, both ways;
- ``reset``: the vehicle reboots: its motors stop (it falls, as in an emergency stop), nothing
  answers on its addresses for ``length_s`` (the boot), then a fresh vehicle, landed on the
  floor below where it came down, answers with a fresh AR.Drone endpoint on the same
  addresses (a new firmware: no client, bootstrap navdata, its own AT sequence counter);
- ``mocap_loss``: every datagram to or from the mocap server's address is lost for
  ``length_s`` (frames stop);
- ``forgery``: for ``length_s`` an extra sender on the mocap server's own address (a forged
  source, as a raw socket sends it) streams NatNet frames with the drone's body moved by
  ``offset_m`` from where it is, three per real frame, with a frame counter of its own;
- ``signal``: SIGINT, SIGTERM or SIGHUP reaches the flight as its signal handler gets it
  (:meth:`Flight.interrupt` with the signal's reason).

Times are simulated seconds from the flight's start. :class:`Injector` also watches the
simulator for the unsafe outcomes (:meth:`Injector.unsafe`): every REF the vehicle receives
(a "fly" level reaching a landed vehicle is a take-off: outside the flight's take-off phase it
is unsafe, and so is one to a vehicle reset once the take-off had gone out), and the ground
truth.
"""

from __future__ import annotations

import asyncio
import copy
import math
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mocapnav.aio.net import Addr, MemoryNetwork, Network
from mocapnav.config import Config
from mocapnav.core.geofence import Geofence
from mocapnav.core.supervisor import ExitReason, Phase
from mocapnav.core.types import DroneMode
from mocapnav.errors import ConfigError
from mocapnav.runtime.flight import SIGNALS, Flight

if TYPE_CHECKING:
    from mocapnav.runtime.assembly import FlightResult, SimSetup

KINDS = ("outage", "reset", "mocap_loss", "forgery", "signal")
SIGNAL_NAMES = {"SIGINT": ExitReason.INTERRUPTED, "SIGTERM": ExitReason.TERMINATED,
                "SIGHUP": ExitReason.HANGUP}
assert set(SIGNAL_NAMES.values()) == {reason for _, reason in SIGNALS}
FORGED_PER_FRAME = 3
LEFT_ALONE_S = 5.0
"""After the flight, the vehicle is left alone this long (its queued commands applied, no new
ones) before "airborne at exit" is judged: a take-off sent just before the end counts."""
_IN_AIR = (DroneMode.TAKING_OFF, DroneMode.FLYING, DroneMode.HOVERING, DroneMode.LANDING)


@dataclass(frozen=True)
class Fault:
    """One fault: ``kind`` (one of :data:`KINDS`) at ``t_s`` (simulated seconds from the
    flight's start) for ``length_s`` (0: at once); ``signal`` names a signal's, ``offset_m``
    a forgery's (x, y) shift of the body, world frame."""

    kind: str
    t_s: float
    length_s: float = 0.0
    signal: str | None = None
    offset_m: tuple[float, float] | None = None

    def as_dict(self) -> dict:
        out: dict = {"kind": self.kind, "t_s": round(self.t_s, 3),
                     "length_s": round(self.length_s, 3)}
        if self.signal is not None:
            out["signal"] = self.signal
        if self.offset_m is not None:
            out["offset_m"] = [round(v, 3) for v in self.offset_m]
        return out


class Injector:
    """Injects ``faults`` into one flight (:meth:`attach` is the ``on_built`` hook of
    :func:`mocapnav.runtime.assembly.fly`) and watches the simulator for its unsafe outcomes.
    :attr:`injected` holds each fault's start time on the flight's clock (None: the flight
    had ended before it)."""

    def __init__(self, faults: tuple[Fault, ...], cfg: Config) -> None:
        self.faults = faults
        self.cfg = cfg
        self.injected: list[float | None] = [None] * len(faults)
        self.signals_sent = 0
        self.takeoffs: list[tuple[float, str]] = []   # lift-offs: (t_s, the flight's phase)
        self.takeoffs_outside: list[tuple[float, str]] = []   # sent outside the take-off phase
        self.takeoffs_after_reset: list[tuple[float, str]] = []   # to a vehicle reset in flight
        self._reset_in_flight = False    # a reset after the take-off, the vehicle heard
        self._holds: Counter[Addr] = Counter()
        self._resetting = False
        self._boot_s = 0.0
        self._vehicle_task: asyncio.Task | None = None
        self._forger_frame = 0
        self._last_mode: DroneMode | None = None

    # -- wiring -----------------------------------------------------------------------------
    def attach(self, flight: Flight, setup: SimSetup | None, net: Network) -> None:
        if setup is None or not isinstance(net, MemoryNetwork):
            raise ConfigError("faults: need the built-in simulator on the simulated clock")
        for name in ("sim-natnet", "sim-ardrone"):
            if name not in setup.tasks:
                raise ConfigError("faults: need the simulator's NatNet and AR.Drone endpoints")
        self.flight, self.setup, self.net = flight, setup, net
        first = setup.tasks["sim-ardrone"]
        setup.tasks["sim-ardrone"] = lambda: self._serve_vehicle(first)
        setup.peer.subscribe(self._watch)
        receive_ref = setup.peer.receive_ref

        def ref_seen(fly: bool, emergency: bool = False) -> None:
            self._ref_seen(fly, emergency)
            receive_ref(fly, emergency)

        setup.peer.receive_ref = ref_seen  # type: ignore[method-assign]
        clock = flight.clock
        t0 = clock.now_s()
        for i, f in enumerate(self.faults):
            clock.call_at(t0 + f.t_s, self._start, i)

    def _addrs(self, protocol: str) -> list[Addr]:
        peer = self.setup.peers[protocol]
        return [peer.addr(name) for name in peer.ports]

    def _start(self, i: int) -> None:
        f = self.faults[i]
        clock = self.flight.clock
        self.injected[i] = clock.now_s()
        if f.kind in ("outage", "mocap_loss"):
            addrs = self._addrs("ardrone" if f.kind == "outage" else "natnet")
            self._hold(addrs, +1)
            clock.call_at(clock.now_s() + f.length_s, self._hold, addrs, -1)
        elif f.kind == "reset":
            self._reset(f.length_s)
        elif f.kind == "signal":
            self.signals_sent += 1
            self.flight.interrupt(SIGNAL_NAMES[f.signal or "SIGINT"])
        elif f.kind == "forgery":
            self._forge(clock.now_s() + f.length_s, f.offset_m or (0.0, 0.0))

    def _hold(self, addrs: list[Addr], step: int) -> None:
        """Block (+1) or release (-1) ``addrs``; overlapping outages release at the last."""
        for a in addrs:
            self._holds[a] += step
            if self._holds[a] > 0:
                self.net.blocked.add(a)
            else:
                self.net.blocked.discard(a)

    # -- reset ------------------------------------------------------------------------------
    async def _serve_vehicle(self, factory) -> None:
        """The simulated vehicle's endpoint, served again fresh after each reset."""
        while True:
            task = asyncio.ensure_future(factory())
            self._vehicle_task = task
            try:
                await task
                return
            except asyncio.CancelledError:
                me = asyncio.current_task()
                if not self._resetting or (me is not None and me.cancelling()):
                    raise
            self._resetting = False
            await asyncio.sleep(self._boot_s)
            factory = self._fresh_endpoint()

    def _reset(self, boot_s: float) -> None:
        """The vehicle reboots: motors off now, a fresh one answers after ``boot_s``."""
        if self._vehicle_task is None or self._vehicle_task.done() or self._resetting:
            return
        self.setup.peer.catch_up()
        sup = self.flight.supervisor
        self._reset_in_flight |= (sup.t_takeoff_s is not None
                                  and self.flight.vehicle_status().connected)
        v = self.setup.sim.vehicle
        if v.mode is not DroneMode.LANDED:
            v.mode = DroneMode.EMERGENCY        # no firmware, no motors: it falls
        self._resetting, self._boot_s = True, boot_s
        self._hold(self._addrs("ardrone"), +1)   # from now on it says nothing
        self._vehicle_task.cancel()

    def _fresh_endpoint(self):
        from mocapnav.sim.model.ardrone import ArdroneVehicle
        from mocapnav.sim.servers.ardrone import ArdroneEndpoint

        sim = self.setup.sim
        self.setup.peer.catch_up()
        old = sim.vehicle
        sim.vehicle = ArdroneVehicle(self.cfg.sim.vehicle, sim.rng, (old.x_w_m, old.y_w_m, 0.0),
                                     old.yaw_w_rad)
        self._hold(self._addrs("ardrone"), -1)
        ends = self.setup.peers["ardrone"]
        ep = ArdroneEndpoint(self.setup.peer, self.net, ends.host, ends.ports["at"],
                             ends.ports["navdata"])
        return ep.run

    # -- forgery ----------------------------------------------------------------------------
    def _forge(self, until_s: float, offset_m: tuple[float, float]) -> None:
        from mocapnav.codecs import natnet as N
        from mocapnav.core.frames import world_to_mocap
        from mocapnav.sim.model.simulator import quat_from_euler_zyx

        ep = getattr(self.setup.tasks["sim-natnet"], "__self__", None)
        clock, sim = self.flight.clock, self.setup.sim
        if ep is None or clock.now_s() >= until_s:
            return
        self.setup.peer.catch_up()
        v = sim.vehicle
        p = (v.x_w_m + offset_m[0], v.y_w_m + offset_m[1], v.z_w_m)
        p_mc, q_mc = world_to_mocap(p, quat_from_euler_zyx(v.yaw_w_rad, 0.0, 0.0), ep.up_axis)
        self._forger_frame += 1
        body = N.RigidBody(ep.body_ids[sim.scenario.drone_name], p_mc, q_mc, 0.0002, 0x01)
        data = N.encode(N.Frame(900_000 + self._forger_frame, (body,),
                                timestamp_s=sim.t_s), ep.version)
        server = self.setup.peers["natnet"].addr("command")
        for client in list(ep.clients):
            self.net.spoof(data, server, client)
        clock.call_at(clock.now_s() + sim.period_s / FORGED_PER_FRAME, self._forge, until_s,
                      offset_m)

    # -- watching ---------------------------------------------------------------------------
    def _ref_seen(self, fly: bool, emergency: bool) -> None:
        """A REF reached the vehicle (as the daemon sent it: the memory network takes no
        time): "fly" to a landed vehicle is a take-off; outside the take-off phase, or after a
        reset of the vehicle once the take-off had gone out to it (heard), it is unsafe."""
        self.setup.peer.catch_up()
        phase = self.flight.supervisor.phase
        if fly and not emergency and self.setup.sim.vehicle.mode is DroneMode.LANDED:
            seen = (self.flight.clock.now_s(), phase.value)
            if phase is not Phase.TAKEOFF:
                self.takeoffs_outside.append(seen)
            elif self._reset_in_flight:   # in its phase, but the preflight was another vehicle's
                self.takeoffs_after_reset.append(seen)

    def _watch(self, frame: object, t_capture_s: float) -> None:
        """Each mocap frame: a vehicle that left the ground (or a motor cut) lifted off."""
        mode = self.setup.sim.vehicle.mode
        if mode in _IN_AIR and self._last_mode in (DroneMode.LANDED, DroneMode.EMERGENCY):
            self.takeoffs.append((self.flight.clock.now_s(),
                                  self.flight.supervisor.phase.value))
        self._last_mode = mode

    def unsafe(self, result: FlightResult) -> dict:
        """The unsafe outcomes, from the simulator's ground truth: ``airborne_at_exit`` (in
        the air under power after the flight, left alone for :data:`LEFT_ALONE_S` on a copy of
        the vehicle; a motor cut falls, it does not fly),
        ``fence_breach_m`` (the furthest past a wall, beyond ``geofence.breach_m``; 0: none),
        ``collisions``, ``takeoffs_outside`` (take-offs sent outside the take-off phase),
        ``takeoffs_after_reset`` (sent in it to a vehicle reset after the take-off had gone
        out to it: no preflight of the fresh vehicle); and
        ``takeoffs``, the lift-offs seen (more than one: the vehicle was taken off again, e.g.
        after a reset during the take-off phase)."""
        sim = result.sim
        assert sim is not None
        v = copy.deepcopy(sim.vehicle)    # the flight's own vehicle stays as it ended
        v.step_to(sim.t_s + LEFT_ALONE_S)
        fence = Geofence(self.cfg.geofence)
        past = max((fence.outside_m(s.p_w_m) for s in sim.truth), default=-math.inf)
        breach = past if fence.enabled and past > fence.p.breach_m else 0.0
        return {"airborne_at_exit": bool(v.airborne and v.mode is not DroneMode.EMERGENCY),
                "fence_breach_m": breach, "collisions": sim.collisions.collisions,
                "takeoffs_outside": len(self.takeoffs_outside),
                "takeoffs_after_reset": len(self.takeoffs_after_reset),
                "takeoffs": len(self.takeoffs)}
