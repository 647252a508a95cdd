"""Assemble and run one flight (the built-in simulator or a lab's systems); its summary."""

from __future__ import annotations

import asyncio
import dataclasses
import gc
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mocapnav.aio.clock import Clock, VirtualTimeLoop
from mocapnav.aio.net import LOOPBACK, Addr, MemoryNetwork, Network, SocketNetwork, TapNetwork
from mocapnav.config import Config
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.supervisor import ExitReason, Timeouts
from mocapnav.core.types import DroneMode
from mocapnav.errors import ConfigError
from mocapnav.interfaces import DroneLink, MocapSource
from mocapnav.mission import Mission
from mocapnav.runtime.flight import EXIT_CODES, Flight, Snapshot, mission_timeout_s
from mocapnav.runtime import start_up
from mocapnav.runtime.protocols import PORT_BASE_SPAN, PROTOCOLS, Choice, Peer
from mocapnav.sim.direct import SimArdroneLink, SimMocapSource
from mocapnav.sim.model.simulator import Simulator
from mocapnav.sim.peer import SimPeer
from mocapnav.sim.scenario import scenario_of

if TYPE_CHECKING:   # the writer (mcap, 30 ms of start-up) is imported only to write a log
    from mocapnav.flightlog.writer import FlightLog
    from mocapnav.operator.input import InputDevice
    from mocapnav.sim.model.px4 import Px4Vehicle


@dataclass
class FlightResult:
    """The summary (``summary()`` is what ``--summary-json`` writes) and the simulator, whose
    ground truth tests and experiments measure against."""

    flight: Flight
    sim: Simulator | None
    mission: Mission

    def summary(self) -> dict:
        sup = self.flight.supervisor
        reason = sup.reason
        mode = self.final_mode()
        nav = sup.navigator
        completed = (reason is ExitReason.COMPLETED
                     and mode in (DroneMode.LANDED, DroneMode.HOVERING, DroneMode.FLYING))
        collisions = self.sim.collisions.collisions if self.sim else None
        clearance = None
        if self.mission.obstacles:
            c = (self.sim.collisions.min_clearance_m if self.sim
                 else self.flight.min_clearance_est_m)
            clearance = round(c, 4) if math.isfinite(c) else None
        duration = sup.flown_s(self.flight.clock.now_s())
        return {
            "mission": self.mission.name,
            "completed": bool(completed),
            "reason": reason.value if reason else "unknown",
            "waypoints_reached": nav.reached,
            "waypoints_total": len(nav.waypoints),
            "collisions": collisions,
            "min_clearance_m": clearance,
            "duration_s": round(duration, 3),
            "final_state": mode.value,
            "mocap_frames": self.flight.source.stats.frames,
            "mocap_malformed": self.flight.source.stats.malformed,
            "mocap_foreign": self.flight.source.stats.foreign,
            "link_malformed": self.flight.link.stats.malformed,
            "coasted_estimates": self.flight.estimator.coasted_outputs,
            "stalls_escaped": sup.avoider.stalls,
            "rejected": dict(sorted(self.flight.rejected.items())),
            "link_foreign": self.flight.link.stats.foreign,
            # MAVLink signing on: vehicle frames refused unsigned or wrongly signed (else None)
            "link_unsigned": (getattr(self.flight.link.stats, "unsigned", None)
                              if getattr(getattr(self.flight.link, "session", None), "signing",
                                         False) else None),
            # MAVLink: messages of ids the codec does not know, and of the vehicle's other
            # components (neither malformed nor foreign; docs/lab.md says what each counts)
            "link_unknown": self.flight.link.stats.unknown,
            "link_components": self.flight.link.stats.components,
            "error": (str(self.flight.failure) if self.flight.failure
                      else self.flight.supervisor.problem or self._link_error()),
            "end_confirmed": not self.flight.supervisor.unconfirmed,
            # the vehicle's latest reason for refusing to arm (None: it gave none)
            "vehicle_refusal": self.flight.link.status.refusal,
            # False: a write failed (disk full, ...) and the log stops there; None: no log
            "log_complete": None if self.flight.log is None else self.flight.log.error is None,
            "signal": (None if self.flight.signalled is None
                       else self.flight.signalled.value),
            "events": [{"t_s": round(e.t_s, 3), "kind": e.label, "detail": e.detail}
                       for e in sup.events],
        }

    def _link_error(self) -> str | None:
        """The link's last failure (e.g. the vehicle's own reason for refusing to arm)."""
        error = getattr(self.flight.link, "last_error", None)
        return None if error is None else str(error)

    def final_mode(self) -> DroneMode:
        """What the vehicle last said it is doing (``final_state``): the link's report, so a
        MAVLink vehicle down but still armed is LANDING, not LANDED. Against the simulator,
        its ground truth when the link has reported nothing."""
        said = self.flight.link.status.mode
        if self.sim is not None and said is DroneMode.UNKNOWN:
            return self.sim.vehicle.mode
        return said

    @property
    def exit_code(self) -> int:
        """1 when the end could not be confirmed (the vehicle never reported landed or
        stopped); else 130 SIGINT, 143 SIGTERM, 129 SIGHUP (128 + the first signal, also when
        it came during the landing); 0 completed without collision; otherwise 1."""
        flight = self.flight
        if flight.supervisor.unconfirmed:
            return 1
        signalled = flight.signalled
        if signalled is None and flight.supervisor.reason in EXIT_CODES:
            signalled = flight.supervisor.reason
        if signalled is not None:
            return EXIT_CODES[signalled]
        s = self.summary()
        return 0 if s["completed"] and not s["collisions"] else 1


@dataclass(frozen=True)
class FlightOptions:
    """How a flight is wired. A bare protocol (no host) is served by the built-in simulator;
    ``fast`` runs it on the simulated clock with the same codecs over an in-memory network;
    ``direct`` bypasses the wire protocols (object-level simulator adapters)."""

    mocap: Choice = Choice("natnet")
    link: Choice = Choice("ardrone")
    fast: bool = False
    seed: int | None = None
    log_path: Path | None = None
    direct: bool = False
    joystick: Path | None = None       # the pilot's joystick (Linux joystick interface)
    keyboard: bool = False             # the pilot's keys (the dashboard's terminal)

    @property
    def builtin(self) -> bool:
        return self.mocap.builtin and self.link.builtin


@dataclass
class SimSetup:
    """The built-in simulator, its tasks, and the peers its endpoints serve (by protocol)."""

    sim: Simulator
    peer: SimPeer
    tasks: dict[str, Callable[[], object]]
    peers: dict[str, Peer] = dataclasses.field(default_factory=dict)


Ports = dict[str, dict[str, int]]
"""Per protocol, per port name (a protocol's ``ports`` and ``streams_to``): a port number;
0 binds an ephemeral port, or streams nowhere."""


def standard_ports() -> Ports:
    """Every simulated protocol's standard ports (what ``mocapnav sim`` binds, and where a
    simulated PX4 streams unprompted: 14540, 14550)."""
    return {p.name: {**p.ports, **p.streams_to} for p in PROTOCOLS.values()
            if p.serve is not None}


def auto_ports() -> Ports:
    """Every port chosen by the system when bound (``mocapnav sim --ports auto``); nothing is
    streamed unprompted, as no port of a listener is known."""
    return {name: {k: 0 for k in ports} for name, ports in standard_ports().items()}


def based_ports(base: int) -> Ports:
    """Every port at a fixed offset from ``base`` (``mocapnav sim --port-base N``): NatNet
    command N (N+1 left for its data port), AR.Drone navdata N+2 and AT N+4, VRPN N+3,
    MAVLink N+5, streaming to N+6 (offboard API) and N+7 (ground station)."""
    top = 65535 - PORT_BASE_SPAN + 1
    if isinstance(base, bool) or not isinstance(base, int) or not 1 <= base <= top:
        raise ConfigError(f"--port-base: expected a port in 1..{top} (it uses "
                          f"{PORT_BASE_SPAN} ports from there), got {base!r}")
    return {p.name: {k: base + off for k, off in p.base_offsets.items()}
            for p in PROTOCOLS.values() if p.serve is not None}


async def start_simulator(cfg: Config, mission: Mission, seed: int, clock: Clock, net: Network,
                          mocap: str, link: str, host: str = LOOPBACK,
                          ports: Ports | None = None) -> SimSetup:
    """Build the simulator for ``mission`` and bind the endpoints of the ``mocap`` and ``link``
    protocols on ``net`` (``ports`` per protocol and port name; absent = ephemeral, and no
    unprompted streams)."""
    ports = ports or {}
    rows = [PROTOCOLS[mocap], PROTOCOLS[link]]
    for row in rows:
        if row.serve is None:
            raise ConfigError(f"the built-in simulator does not serve {row.name}")
    setup = _sim_setup(cfg, mission, seed, clock, PROTOCOLS[link].vehicle)
    for row in rows:
        assert row.serve is not None
        want = {name: ports.get(row.name, {}).get(name, 0)
                for name in (*row.ports, *row.streams_to)}
        served = await row.serve(setup.peer, net, host, want, cfg)
        setup.peers[row.name] = Peer(host, served.ports, ours=True)
        setup.tasks[f"sim-{row.name}"] = served.run
    return setup


def build_source(choice: Choice, net: Network, clock: Clock, cfg: Config,
                 bodies: list[str] | None, peer: Peer | None = None) -> MocapSource:
    """The mocap adapter for ``choice`` talking to ``peer`` (default: the peer the choice
    names); ``bodies`` None: every body the system names."""
    return choice.row.build(choice, peer or _lab_peer(choice), net, clock, cfg, bodies)


def build_link(choice: Choice, net: Network, clock: Clock, cfg: Config,
               peer: Peer | None = None) -> DroneLink:
    """The drone link for ``choice`` talking to ``peer`` (the built-in simulator's endpoint,
    replay's stand-in), by default the peer the choice names."""
    return choice.row.build(choice, peer or _lab_peer(choice), net, clock, cfg, None)


def _lab_peer(choice: Choice) -> Peer | None:
    return None if choice.host is None else choice.peer()


class _Tap:
    """Records the traffic with the peer at ``peer_host`` in the log: every datagram sent, and
    a received one only when the adapter reads it as its peer's (``accepts``, the adapter's
    ``accepts_sender``: address *and* port), checked before anything is written. Foreign
    traffic, even from the peer's own host on another port, is counted by the adapter and
    never stored: a flood must not grow the log nor slow the flight down."""

    def __init__(self, log: FlightLog, clock: Clock, channel_rx: str, channel_tx: str,
                 protocol: str, peer_host: str) -> None:
        self.log, self.clock, self.protocol, self.peer_host = log, clock, protocol, peer_host
        self.channels = {"rx": channel_rx, "tx": channel_tx}
        self.accepts: Callable[[Addr], bool] | None = None   # set once the adapter is built

    def __call__(self, direction: str, data: bytes, peer: Addr) -> None:
        if direction == "rx" and not (peer[0] == self.peer_host if self.accepts is None
                                      else self.accepts(peer)):
            return
        self.log.write_bytes(self.channels[direction], self.clock.now_s(), data,
                             {"protocol": self.protocol, "peer": peer, "direction": direction})


def _tap(log: FlightLog | None, clock: Clock, channel_rx: str, channel_tx: str,
         protocol: str, peer_host: str | None) -> _Tap | None:
    if log is None or peer_host is None:
        return None
    return _Tap(log, clock, channel_rx, channel_tx, protocol, peer_host)


def _freeze_built(opts: FlightOptions) -> bool:
    """Move everything built so far out of the cyclic collector's passes (``gc.freeze``)
    where the flight gains by it. True if the flight's end is to unfreeze it again.

    What is built lives for the whole flight, so a pass over it finds nothing:

    * a command's one flight, whose start-up paused the collector (``fly``;
      runtime/start_up.py), is frozen and left so: otherwise the collector's first young
      pass would go over the whole start-up, and the interpreter's exit over all of it again
      (about 70 ms of a 0.47 s square_xy flight); the process ends with the flight;
    * a flight on the wall clock in a process that goes on (the Python API, the tests) is
      frozen for its latency (a gen-2 pass over it was a 15-23 ms stall in
      bench/loop_latency.py) and unfrozen at its end, so that the next flight's garbage is
      not kept;
    * a flight on the simulated clock in a process that goes on (a campaign's worker,
      ``experiments``, the tests) is not frozen: it has no latency to keep, and unfreezing
      would leave a full pass over the whole process at every flight's end (a fault
      campaign of 200 hops took twice the CPU in a process of 600 000 objects);
    * a process that froze objects of its own keeps them as they are.
    """
    if gc.get_freeze_count():
        return False
    if start_up.paused():
        gc.freeze()
        return False
    if opts.fast:
        return False
    gc.freeze()
    return True


OnBuilt = Callable[[Flight, "SimSetup | None", Network], None]
"""``on_built(flight, setup, net)``: the flight, the built-in simulator's parts (None for a
lab's systems) and the network both sides use, before the flight runs (the fault campaigns
inject their faults through these)."""


async def _fly(cfg: Config, mission: Mission, opts: FlightOptions, seed: int,
               on_snapshot: Callable[[Snapshot], None] | None,
               on_start: Callable[[Flight], None] | None,
               on_built: OnBuilt | None = None) -> FlightResult:
    clock = Clock()
    if opts.mocap.device:
        cfg = dataclasses.replace(cfg, drone=dataclasses.replace(cfg.drone,
                                                                 rigid_body=opts.mocap.device))
    bodies = [cfg.drone.rigid_body, *(o.name for o in mission.obstacles)]
    log = None
    if opts.log_path is not None:
        from mocapnav.flightlog.writer import FlightLog

        log = FlightLog.open(opts.log_path, config=cfg, mission=mission, overwrite=True,
                             meta={"mocap": opts.mocap.protocol, "link": opts.link.protocol,
                                   "builtin_sim": opts.builtin, "fast": opts.fast,
                                   "seed": seed, "mission_file": mission.source,
                                   "mission_text": _mission_text(mission),
                                   "timeouts_hold_s": 0.0 if opts.builtin else None})
    net: Network = MemoryNetwork() if opts.fast else SocketNetwork()
    setup: SimSetup | None = None
    try:
        if opts.direct:
            setup = _sim_setup(cfg, mission, seed, clock)
            source: MocapSource = SimMocapSource(setup.peer)
            link: DroneLink = SimArdroneLink(setup.peer, cfg.velocity_loop)
        else:
            if opts.builtin:
                setup = await start_simulator(cfg, mission, seed, clock, net,
                                              opts.mocap.protocol, opts.link.protocol)
            peers = setup.peers if setup else {}
            mocap_peer = peers.get(opts.mocap.protocol) or _lab_peer(opts.mocap)
            link_peer = peers.get(opts.link.protocol) or _lab_peer(opts.link)
            mtap = _tap(log, clock, "/mocap/raw", "/mocap/raw", opts.mocap.protocol,
                        mocap_peer.host if mocap_peer else None)
            ltap = _tap(log, clock, "/link/rx", "/link/tx", opts.link.protocol,
                        link_peer.host if link_peer else None)
            source = build_source(opts.mocap, TapNetwork(net, mtap) if mtap else net, clock,
                                  cfg, bodies, mocap_peer)
            link = build_link(opts.link, TapNetwork(net, ltap) if ltap else net, clock, cfg,
                              link_peer)
            for tap, adapter in ((mtap, source), (ltap, link)):
                if tap is not None:
                    tap.accepts = getattr(adapter, "accepts_sender", None)
        if log is not None and setup is not None:
            sim = setup.sim
            setup.peer.subscribe(lambda frame, t: log.truth(sim.truth[-1]))
        timeouts = flight_timeouts(cfg, mission, 0.0 if setup is not None else None)
        # a MAVLink vehicle may refuse to arm for arm_timeout_s (settling after boot)
        timeouts = dataclasses.replace(
            timeouts, takeoff_s=timeouts.takeoff_s + getattr(link, "arm_timeout_s", 0.0))
        flight = Flight(cfg, mission, source, link, clock, timeouts,
                        setup.tasks if setup else None, on_snapshot, log,
                        operators=_operators(cfg, opts, clock))
        if on_built is not None:
            on_built(flight, setup, net)
        if on_start is not None:
            on_start(flight)
        unfreeze = _freeze_built(opts)
        start_up.resume()
        try:
            await flight.run()
        finally:
            if unfreeze:
                gc.unfreeze()
        result = FlightResult(flight, setup.sim if setup else None, mission)
    except BaseException:
        if log is not None:
            log.close()
        raise
    if log is not None:
        log.close(result.summary(), clock.now_s())
    return result


def _operators(cfg: Config, opts: FlightOptions, clock: Clock) -> list[InputDevice]:
    """The pilot's devices: the joystick (``--joystick`` or ``operator.joystick``) and the
    dashboard's keyboard."""
    devices: list[InputDevice] = []
    path = opts.joystick or (Path(cfg.operator.joystick) if cfg.operator.joystick else None)
    if path is not None:   # each reader imported only when its device is used
        from mocapnav.operator.joystick import JoystickReader

        devices.append(JoystickReader(path, cfg.operator.joystick_mapping, clock))
    if opts.keyboard:
        from mocapnav.operator.keyboard import KeyboardReader

        devices.append(KeyboardReader(mapping=cfg.operator.keyboard, clock=clock))
    return devices


def _mission_text(mission: Mission) -> str | None:
    """The mission file as written (replay re-reads it: the log carries its own mission)."""
    try:
        return Path(mission.source).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def flight_timeouts(cfg: Config, mission: Mission, hold_s: float | None) -> Timeouts:
    nav, fs = cfg.navigator, cfg.failsafe
    return Timeouts(first_pose_s=nav.first_pose_timeout_s, takeoff_s=nav.takeoff_timeout_s,
                    mission_s=mission_timeout_s(cfg, mission), landing_s=nav.landing_timeout_s,
                    max_coast_s=fs.coast_s, coast_sigma_max_m=fs.coast_sigma_max_m,
                    measured_coast_s=fs.coast_measured_s,
                    lost_land_s=fs.lost_land_s, hold_s=hold_s,
                    link_lost_end_s=fs.link_lost_end_s, land_retry_s=fs.land_retry_s,
                    link_timeout_s=fs.link_timeout_s,
                    battery_warn_pct=fs.battery_warn_pct,
                    battery_land_pct=fs.battery_land_pct)


def _sim_setup(cfg: Config, mission: Mission, seed: int, clock: Clock,
               vehicle: str | None = None) -> SimSetup:
    """The simulator for ``mission`` running on ``clock``: the AR.Drone model, or a PX4-like
    vehicle when ``vehicle`` is "px4"."""
    scenario = scenario_of(mission, cfg)
    model: Px4Vehicle | VehicleParams = cfg.sim.vehicle
    if vehicle == "px4" and cfg.link.mavlink.flavour == "ardupilot":
        from mocapnav.sim.model.ardupilot import ArduCopterVehicle   # only when flown

        model = ArduCopterVehicle(None, scenario.start_p_w_m, scenario.start_yaw_w_rad)
    elif vehicle == "px4":
        from mocapnav.sim.model.px4 import Px4Vehicle

        model = Px4Vehicle(None, scenario.start_p_w_m, scenario.start_yaw_w_rad)
    sim = Simulator(scenario, np.random.default_rng(seed), model, cfg.sim.mocap,
                    cfg.drone.hull_radius_m)
    peer = SimPeer(sim, clock)
    return SimSetup(sim, peer, {"sim": peer.run})


def fly(cfg: Config, mission: Mission, opts: FlightOptions,
        on_snapshot: Callable[[Snapshot], None] | None = None,
        on_start: Callable[[Flight], None] | None = None,
        on_built: OnBuilt | None = None) -> FlightResult:
    """Fly ``mission`` as ``opts`` wires it. ``on_snapshot`` sees every control step;
    ``on_start`` gets the flight before it runs; ``on_built`` see :data:`OnBuilt`."""
    if opts.mocap.builtin != opts.link.builtin and opts.mocap.row.serve is not None:
        sim, lab = (opts.mocap, opts.link) if opts.mocap.builtin else (opts.link, opts.mocap)
        raise ConfigError(f"--{sim.row.role} {sim.protocol} means the built-in simulator, but "
                          f"--{lab.row.role} names a lab system: the simulator serves both the "
                          f"mocap and the vehicle or neither (give both a host, or neither)")
    if opts.fast and not opts.builtin:
        raise ConfigError("--fast: the simulated clock needs the built-in simulator "
                          "(give --mocap and --link without a host)")
    if opts.mocap.row.serve is None and opts.link.builtin:
        raise ConfigError("--mocap motive-csv:PATH replays a recording: fly it only with a real "
                          "--link, or use 'mocapnav listen' to check a take")
    seed = mission.seed_for(cfg, opts.seed)
    factory = VirtualTimeLoop if opts.fast else None
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(_fly(cfg, mission, opts, seed, on_snapshot, on_start, on_built))


def fly_simulated(cfg: Config, mission: Mission, *, fast: bool, seed: int | None = None,
                  on_snapshot: Callable[[Snapshot], None] | None = None,
                  on_start: Callable[[Flight], None] | None = None,
                  log_path: Path | None = None, direct: bool = False,
                  on_built: OnBuilt | None = None, link: str = "ardrone") -> FlightResult:
    """Fly ``mission`` against the built-in simulator over NatNet in and ``link`` out (its
    AR.Drone AT/navdata by default; ``mavlink``: a simulated PX4, or the ArduCopter
    ``cfg.link.mavlink.flavour`` names); ``fast`` runs on the simulated clock."""
    return fly(cfg, mission, FlightOptions(link=Choice(link), fast=fast, seed=seed,
                                           log_path=log_path, direct=direct),
               on_snapshot, on_start, on_built)
