"""Assemble and run one flight (the built-in simulator or a lab's systems); its summary."""

from __future__ import annotations

import asyncio
import dataclasses
import gc
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mocapnav.adapters.urls import LinkChoice, MocapChoice
from mocapnav.aio.clock import Clock, VirtualTimeLoop
from mocapnav.aio.net import LOOPBACK, Addr, MemoryNetwork, Network, SocketNetwork, TapNetwork
from mocapnav.config import Config
from mocapnav.core.supervisor import ExitReason, Timeouts
from mocapnav.core.types import DroneMode
from mocapnav.errors import ConfigError
from mocapnav.interfaces import DroneLink, MocapSource
from mocapnav.mission import Mission
from mocapnav.runtime.flight import Flight, Snapshot, mission_timeout_s
from mocapnav.runtime.flightlog import FlightLog
from mocapnav.sim.direct import SimArdroneLink, SimMocapSource
from mocapnav.sim.peer import SimPeer
from mocapnav.sim.px4_vehicle import Px4Vehicle
from mocapnav.sim.simulator import Simulator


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
        start = sup.t_takeoff_s
        end = sup.t_end_s
        duration = 0.0 if start is None else (end if end is not None else
                                              self.flight.clock.now_s()) - start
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
            "events": [{"t_s": round(e.t_s, 3), "kind": e.kind, "detail": e.detail}
                       for e in sup.events],
        }

    def final_mode(self) -> DroneMode:
        if self.sim is not None:
            return self.sim.vehicle.mode
        return self.flight.link.status.mode

    @property
    def exit_code(self) -> int:
        s = self.summary()
        if self.flight.supervisor.reason is ExitReason.INTERRUPTED:
            return 130
        return 0 if s["completed"] and not s["collisions"] else 1


def truth_arrays(sim: Simulator) -> dict[str, np.ndarray]:
    """Ground truth per mocap frame: t_s, p_w_m (n, 3), yaw_w_rad, occluded."""
    tr = sim.truth
    return {
        "t_s": np.array([s.t_s for s in tr]),
        "p_w_m": np.array([s.p_w_m for s in tr]).reshape(-1, 3),
        "yaw_w_rad": np.array([s.yaw_w_rad for s in tr]),
        "occluded": np.array([s.occluded for s in tr], dtype=bool),
    }


@dataclass(frozen=True)
class FlightOptions:
    """How a flight is wired. A bare protocol (no host) is served by the built-in simulator;
    ``fast`` runs it on the simulated clock with the same codecs over an in-memory network;
    ``direct`` bypasses the wire protocols (object-level simulator adapters)."""

    mocap: MocapChoice = MocapChoice("natnet")
    link: LinkChoice = LinkChoice("ardrone")
    fast: bool = False
    seed: int | None = None
    log_path: Path | None = None
    direct: bool = False
    natnet_version: tuple[int, int] = (3, 0)

    @property
    def builtin(self) -> bool:
        return self.mocap.host is None and self.mocap.path is None and self.link.host is None


@dataclass
class SimSetup:
    """The built-in simulator and the endpoints that serve it."""

    sim: Simulator
    peer: SimPeer
    tasks: dict[str, Callable[[], object]]
    mocap_addr: Addr | None = None
    at_addr: Addr | None = None
    navdata_addr: Addr | None = None
    mavlink_addr: Addr | None = None

    def link_addrs(self) -> dict[str, Addr | None]:
        return {"at_addr": self.at_addr, "navdata_addr": self.navdata_addr,
                "mavlink_addr": self.mavlink_addr}


STANDARD_PORTS = {"natnet": 1510, "vrpn": 3883, "at": 5556, "navdata": 5554, "mavlink": 14580}


async def start_simulator(cfg: Config, mission: Mission, seed: int, clock: Clock, net: Network,
                          mocap_kind: str, link_kind: str, host: str = LOOPBACK,
                          ports: dict[str, int] | None = None,
                          natnet_version: tuple[int, int] = (3, 0)) -> SimSetup:
    """Build the simulator for ``mission`` and bind its protocol endpoints on ``net``
    (``ports`` per endpoint, 0 = ephemeral; default: all ephemeral)."""
    from mocapnav.sim.ardrone_endpoint import ArdroneEndpoint
    from mocapnav.sim.mavlink_endpoint import MavlinkVehicleEndpoint
    from mocapnav.sim.natnet_endpoint import NatNetServerEndpoint
    from mocapnav.sim.vrpn_endpoint import VrpnServerEndpoint

    ports = ports or {}
    scenario = mission.scenario(cfg)
    vehicle = (Px4Vehicle(None, scenario.start_p_w_m, scenario.start_yaw_w_rad)
               if link_kind == "mavlink" else None)
    setup = _sim_setup(cfg, mission, seed, clock, vehicle)
    sim, peer = setup.sim, setup.peer
    up = cfg.mocap.up_axis
    if mocap_kind == "natnet":
        nn = NatNetServerEndpoint(peer, net, host, ports.get("natnet", 0),
                                  version=natnet_version, up_axis=up)
        setup.mocap_addr = await nn.start()
        setup.tasks["sim-natnet"] = nn.run
    elif mocap_kind == "vrpn":
        vr = VrpnServerEndpoint(peer, net, host, ports.get("vrpn", 0), up_axis=up)
        setup.mocap_addr = await vr.start()
        setup.tasks["sim-vrpn"] = vr.run
    if link_kind == "ardrone":
        ad = ArdroneEndpoint(peer, net, host, ports.get("at", 0), ports.get("navdata", 0))
        await ad.bind()
        setup.at_addr, setup.navdata_addr = ad.at_addr, ad.navdata_addr
        setup.tasks["sim-ardrone"] = ad.run
    elif link_kind == "mavlink":
        mv = MavlinkVehicleEndpoint(peer, sim.vehicle, net, host, ports.get("mavlink", 0))
        setup.mavlink_addr = await mv.bind()
        setup.tasks["sim-px4"] = mv.run
    return setup


def build_source(choice: MocapChoice, net: Network, clock: Clock, cfg: Config,
                 bodies: list[str] | None, addr: Addr | None = None) -> MocapSource:
    """The mocap adapter for ``choice`` (``bodies`` None: every body the system names)."""
    up = cfg.mocap.up_axis
    if choice.kind == "natnet":
        from mocapnav.adapters.natnet import NatNetSource

        host, port = addr if addr else (choice.host, choice.port)
        m = cfg.mocap
        return NatNetSource(net, clock, host, bodies, command_port=port, up_axis=up,
                            multicast_group=None if addr else m.natnet_multicast_group,
                            data_port=m.natnet_data_port)
    if choice.kind == "vrpn":
        from mocapnav.adapters.vrpn import VrpnSource

        return VrpnSource(net, clock, addr or (choice.host, choice.port), bodies, up_axis=up)
    if choice.kind == "motive-csv":
        from mocapnav.adapters.motive_csv import MotiveCsvSource

        return MotiveCsvSource(choice.path, clock, bodies or None, up_axis=up)
    raise ConfigError(f"--mocap: unknown kind {choice.kind!r}")


def build_link(choice: LinkChoice, net: Network, clock: Clock, cfg: Config, *,
               at_addr: Addr | None = None, navdata_addr: Addr | None = None,
               mavlink_addr: Addr | None = None) -> DroneLink:
    """The drone link for ``choice``; explicit addresses (the built-in simulator's endpoints,
    replay's stand-ins) override the host and standard ports of ``choice``."""
    if choice.kind == "ardrone":
        from mocapnav.adapters.ardrone import ArdroneLink

        if at_addr is not None and navdata_addr is not None:
            return ArdroneLink(net, clock, at_addr[0], cfg.velocity_loop,
                               at_port=at_addr[1], navdata_port=navdata_addr[1])
        return ArdroneLink(net, clock, choice.host, cfg.velocity_loop)
    if choice.kind == "mavlink":
        from mocapnav.adapters.mavlink import MavlinkLink

        return MavlinkLink(net, clock, mavlink_addr or (choice.host, choice.port))
    raise ConfigError(f"--link: unknown kind {choice.kind!r}")


def _tap(log: FlightLog | None, clock: Clock, channel_rx: str, channel_tx: str,
         protocol: str):
    if log is None:
        return None

    def tap(direction: str, data: bytes, peer: Addr) -> None:
        ch = channel_rx if direction == "rx" else channel_tx
        log.write_bytes(ch, clock.now_s(), data, {"protocol": protocol, "peer": peer,
                                                   "direction": direction})
    return tap


async def _fly(cfg: Config, mission: Mission, opts: FlightOptions, seed: int,
               on_snapshot: Callable[[Snapshot], None] | None,
               on_start: Callable[[Flight], None] | None) -> FlightResult:
    clock = Clock()
    if opts.mocap.device:
        cfg = dataclasses.replace(cfg, drone=dataclasses.replace(cfg.drone,
                                                                 rigid_body=opts.mocap.device))
    bodies = [cfg.drone.rigid_body, *(o.name for o in mission.obstacles)]
    log = None
    if opts.log_path is not None:
        log = FlightLog.open(opts.log_path, config=cfg, mission=mission, overwrite=True,
                             meta={"mocap": opts.mocap.kind, "link": opts.link.kind,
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
                setup = await start_simulator(cfg, mission, seed, clock, net, opts.mocap.kind,
                                              opts.link.kind,
                                              natnet_version=opts.natnet_version)
            mnet = TapNetwork(net, t) if (t := _tap(log, clock, "/mocap/raw", "/mocap/raw",
                                                    opts.mocap.kind)) else net
            lnet = TapNetwork(net, t) if (t := _tap(log, clock, "/link/rx", "/link/tx",
                                                    opts.link.kind)) else net
            source = build_source(opts.mocap, mnet, clock, cfg, bodies,
                                  setup.mocap_addr if setup else None)
            link = build_link(opts.link, lnet, clock, cfg, **setup.link_addrs()) if setup \
                else build_link(opts.link, lnet, clock, cfg)
        if log is not None and setup is not None:
            sim = setup.sim
            setup.peer.subscribe(lambda frame, t: log.truth(sim.truth[-1]))
        timeouts = flight_timeouts(cfg, mission, 0.0 if setup is not None else None)
        flight = Flight(cfg, mission, source, link, clock, timeouts,
                        setup.tasks if setup else None, on_snapshot, log)
        if on_start is not None:
            on_start(flight)
        # everything built so far lives for the whole flight: keep the cyclic collector from
        # rescanning it (a gen-2 pass over it was a 15-23 ms stall in bench/loop_latency.py)
        gc.freeze()
        await flight.run()
        result = FlightResult(flight, setup.sim if setup else None, mission)
    except BaseException:
        if log is not None:
            log.close()
        raise
    if log is not None:
        log.close(result.summary(), clock.now_s())
    return result


def _mission_text(mission: Mission) -> str | None:
    """The mission file as written (replay re-reads it: the log carries its own mission)."""
    try:
        return Path(mission.source).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def flight_timeouts(cfg: Config, mission: Mission, hold_s: float | None) -> Timeouts:
    nav = cfg.navigator
    return Timeouts(first_pose_s=nav.first_pose_timeout_s, takeoff_s=nav.takeoff_timeout_s,
                    mission_s=mission_timeout_s(cfg, mission), landing_s=nav.landing_timeout_s,
                    max_coast_s=cfg.estimator.max_coast_s, hold_s=hold_s)


def _sim_setup(cfg: Config, mission: Mission, seed: int, clock: Clock,
               vehicle: Px4Vehicle | None = None) -> SimSetup:
    """The simulator for ``mission`` running on ``clock`` (AR.Drone model unless ``vehicle``)."""
    sim = Simulator(mission.scenario(cfg), np.random.default_rng(seed),
                    vehicle if vehicle is not None else cfg.sim.vehicle, cfg.sim.mocap,
                    cfg.drone.hull_radius_m)
    peer = SimPeer(sim, clock)
    return SimSetup(sim, peer, {"sim": peer.run})


def fly(cfg: Config, mission: Mission, opts: FlightOptions,
        on_snapshot: Callable[[Snapshot], None] | None = None,
        on_start: Callable[[Flight], None] | None = None) -> FlightResult:
    """Fly ``mission`` as ``opts`` wires it. ``on_snapshot`` sees every control step;
    ``on_start`` gets the flight before it runs."""
    if opts.fast and not opts.builtin:
        raise ConfigError("--fast: the simulated clock needs the built-in simulator "
                          "(give --mocap and --link without a host)")
    if opts.mocap.kind == "motive-csv" and opts.link.host is None:
        raise ConfigError("--mocap motive-csv:PATH replays a recording: fly it only with a real "
                          "--link, or use 'mocapnav listen' to check a take")
    seed = opts.seed
    if seed is None:
        seed = mission.seed if mission.seed is not None else cfg.sim.seed
    factory = VirtualTimeLoop if opts.fast else None
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(_fly(cfg, mission, opts, seed, on_snapshot, on_start))


def fly_simulated(cfg: Config, mission: Mission, *, fast: bool, seed: int | None = None,
                  on_snapshot: Callable[[Snapshot], None] | None = None,
                  on_start: Callable[[Flight], None] | None = None,
                  log_path: Path | None = None, direct: bool = False) -> FlightResult:
    """Fly ``mission`` against the built-in simulator over its default protocols (NatNet in,
    AR.Drone AT/navdata out); ``fast`` runs on the simulated clock."""
    return fly(cfg, mission, FlightOptions(fast=fast, seed=seed, log_path=log_path,
                                           direct=direct), on_snapshot, on_start)


def rms(values: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(values)))) if values.size else math.nan
