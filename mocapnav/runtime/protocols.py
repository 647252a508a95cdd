"""The wire protocols mocapnav speaks, one row each.

A row says everything the daemon needs to know about a protocol: its URL grammar (what a user
types after ``--mocap`` or ``--link``), its standard ports (the lab's default, and what
``mocapnav sim`` binds), how to build the daemon's adapter for a peer, how the built-in simulator
serves it, and how replay stands in for the recorded peer. The rest of the daemon switches on
none of these names.

Adding a protocol or a vehicle is one codec (``mocapnav/codecs/``), one adapter
(``mocapnav/adapters/``), one simulator server (``mocapnav/sim/servers/``) and one row here,
plus the few places that still name protocols by hand; see docs/architecture.md, "How to add
a mocap protocol" and "How to add a vehicle".

URL forms (``HOST`` is a name, an IPv4 address or a bracketed IPv6 address ``[::1]``)::

    --mocap natnet | natnet://HOST[:COMMAND_PORT][?data_port=PORT]
                                                    Motive (NatNet; command port 1510; the
                                                    multicast data port: mocap.natnet_data_port)
    --mocap vrpn | vrpn://[NAME@]tcp://HOST[:PORT]  a VRPN server, TCP-only (port 3883);
                                                    NAME overrides the drone's rigid-body name
    --mocap motive-csv:PATH                         a take exported by Motive as CSV
    --link ardrone | ardrone://HOST[:AT_PORT][?navdata_port=PORT]
                                                    an AR.Drone 2.0 (AT 5556, navdata 5554;
                                                    navdata defaults to AT_PORT - 2)
    --link mavlink | mavlink://[udpout:]HOST[:PORT] a MAVLink vehicle we send to (port 14580)
           mavlink://udpin:HOST[:PORT]              ... that sends to us first (we bind; 14540)
           mavlink://tcp:HOST[:PORT]                ... over TCP (we connect; port 5760)
           mavlink://serial:DEVICE[:BAUD]           ... on a serial port (baud: link.mavlink)
    any MAVLink form may end in ?flavour=px4|ardupilot (else link.mavlink.flavour)

A bare name means the built-in simulator serves that protocol over loopback.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from mocapnav.errors import ConfigError

if TYPE_CHECKING:
    # the table is read by every command, --help included: the network, the codecs, the
    # simulator and the config are imported where a row's function runs, not here
    from mocapnav.aio.clock import Clock
    from mocapnav.aio.net import Addr, Network
    from mocapnav.config import Config
    from mocapnav.interfaces import DroneLink, MocapSource
    from mocapnav.sim.peer import SimPeer

# The standard ports, as the codecs name them (tests/cli/test_startup.py holds them equal):
# written out so that reading the table does not import every codec package.
NATNET_COMMAND_PORT = 1510      # mocapnav.codecs.natnet.COMMAND_PORT
VRPN_PORT = 3883                # mocapnav.codecs.vrpn.DEFAULT_PORT
AT_PORT = 5556                  # mocapnav.codecs.ardrone.AT_PORT
NAVDATA_PORT = 5554             # mocapnav.codecs.ardrone.NAVDATA_PORT
PX4_SITL_OFFBOARD_PORT = 14580  # mocapnav.codecs.mavlink.PX4_SITL_OFFBOARD_PORT

Role = Literal["mocap", "link"]


@dataclass(frozen=True, slots=True)
class Peer:
    """Where a protocol's other end listens: ``host`` and the protocol's named ports (AR.Drone:
    ``{"at": 5556, "navdata": 5554}``). ``ours``: the built-in simulator or a replay stand-in,
    which speak only the plain form (no multicast)."""

    host: str
    ports: Mapping[str, int]
    ours: bool = False

    def addr(self, port: str) -> Addr:
        return (self.host, self.ports[port])


@dataclass(frozen=True, slots=True)
class Choice:
    """A ``--mocap`` or ``--link`` argument. No ``host`` and no ``path``: the built-in simulator
    serves ``protocol``."""

    protocol: str
    host: str | None = None
    ports: tuple[tuple[str, int], ...] = ()   # the ports the URL named (others: standard)
    device: str | None = None                 # VRPN: the drone's device name
    path: Path | None = None                  # motive-csv: the take
    serial: str | None = None                 # a serial device (MAVLink)
    options: tuple[tuple[str, str], ...] = () # transport, baud, flavour (MAVLink)

    def option(self, name: str, default: str | None = None) -> str | None:
        return dict(self.options).get(name, default)

    @property
    def row(self) -> Protocol:
        return PROTOCOLS[self.protocol]

    @property
    def builtin(self) -> bool:
        return self.host is None and self.path is None and self.serial is None

    def resolved(self) -> Choice:
        """This choice with its host resolved to a numeric address (IPv4 preferred); a host
        that does not resolve, or a family the protocol cannot use, is a ConfigError."""
        if self.host is None:
            return self
        from mocapnav.aio.net import NetError, is_ipv6, resolve_host

        arg = f"--{self.row.role}"
        try:
            addr = resolve_host(self.host)
        except NetError as e:
            raise ConfigError(f"{arg}: {e}") from None
        if is_ipv6(addr) and not self.row.ipv6:
            raise ConfigError(f"{arg}: {self.protocol} speaks IPv4 only; {self.host!r} is "
                              f"{addr}")
        return dataclasses.replace(self, host=addr)

    def peer(self) -> Peer:
        """The lab peer this choice names (a URL with a host)."""
        if self.host is None:
            raise ConfigError(f"{self.protocol}: no host given")
        return Peer(self.host, {**self.row.ports, **dict(self.ports)})


@dataclass(frozen=True, slots=True)
class Served:
    """A simulator endpoint bound on the network: its ports by name, and its task."""

    ports: dict[str, int]
    run: Callable[[], Awaitable[None]]


@dataclass(frozen=True, slots=True)
class Recorded:
    """A flight log's traffic of one protocol: the peer addresses that sent to the daemon
    (``rx``) and that the daemon sent to (``tx``), in first-seen order."""

    rx: Sequence[Addr]
    tx: Sequence[Addr]


if TYPE_CHECKING:
    BuildFn = Callable[[Choice, Peer | None, Network, Clock, Config, Sequence[str] | None], Any]
    ServeFn = Callable[[SimPeer, Network, str, Mapping[str, int], Config], Awaitable[Served]]


@dataclass(frozen=True, slots=True)
class Protocol:
    """One wire protocol. ``build`` makes the daemon's adapter for a peer (``None``: the choice
    itself says where, as motive-csv's path does); ``serve`` binds the simulator's endpoint;
    ``stand_in`` is how replay plays the recorded peer ("datagram" or "stream", None: cannot
    be replayed); ``recorded_peer`` finds the peer's ports in recorded traffic; ``vehicle`` the
    simulated vehicle model a link flies ("ardrone" or "px4")."""

    name: str
    role: Role
    ports: Mapping[str, int]
    forms: str
    parse: Callable[[str], Choice]
    build: BuildFn
    serve: ServeFn | None = None
    url: Callable[[Peer], str] | None = None
    stand_in: Literal["datagram", "stream"] | None = None
    recorded_peer: Callable[[Recorded], Peer] | None = None
    vehicle: Literal["ardrone", "px4"] | None = None
    ipv6: bool = True
    streams_to: Mapping[str, int] = dataclasses.field(default_factory=dict)
    """Ports on loopback the simulated peer streams to unprompted when ``mocapnav sim`` serves
    it on its standard ports (MAVLink: PX4 SITL's offboard API 14540 and a ground station
    14550), by name; a port of 0 means nowhere (a flight's own simulator, ``--ports auto``)."""
    base_offsets: Mapping[str, int] = dataclasses.field(default_factory=dict)
    """``mocapnav sim --port-base N``: each port (of ``ports`` and ``streams_to``) at N plus
    its offset; the offsets of all rows are distinct and below PORT_BASE_SPAN."""


# -- URL grammar ---------------------------------------------------------------------------------

def _host_port(text: str, arg: str, url: str) -> tuple[str, int | None]:
    """``HOST``, ``HOST:PORT``, ``[V6]`` or ``[V6]:PORT`` -> (host, port or None)."""
    if text.startswith("["):
        host, close, rest = text[1:].partition("]")
        if not close:
            raise ConfigError(f"{arg}: unclosed '[' in {url!r}")
        if rest and not rest.startswith(":"):
            raise ConfigError(f"{arg}: unexpected {rest!r} after ']' in {url!r}")
        port = rest[1:] if rest else None
    else:
        host, colon, port_text = text.partition(":")
        if ":" in port_text:
            raise ConfigError(f"{arg}: write an IPv6 host in brackets, e.g. [::1], in {url!r}")
        port = port_text if colon else None
    if not host:
        raise ConfigError(f"{arg}: expected a host in {url!r}")
    if "/" in host or "@" in host or any(c.isspace() for c in host):
        raise ConfigError(f"{arg}: {host!r} in {url!r} is not a host name or address")
    if port is None:
        return host, None
    if not (port.isascii() and port.isdigit()) or len(port) > 5:
        raise ConfigError(f"{arg}: expected a port number, got {port!r} in {url!r}")
    p = int(port)
    if not 0 < p < 65536:
        raise ConfigError(f"{arg}: expected a port in 1..65535, got {p} in {url!r}")
    return host, p


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _port_query(query: str, names: tuple[str, ...], arg: str, url: str) -> dict[str, int]:
    """``NAME=PORT&...`` (each of ``names`` at most once) -> {name: port}."""
    found: dict[str, int] = {}
    for part in filter(None, query.split("&")):
        key, eq, value = part.partition("=")
        if key not in names or not eq:
            raise ConfigError(f"{arg}: {url!r}: unknown option {part!r} (expected "
                              + " or ".join(f"?{n}=PORT" for n in names) + ")")
        if key in found:
            raise ConfigError(f"{arg}: {url!r}: {key} is given twice")
        if not (value.isascii() and value.isdigit()) or not 0 < int(value) < 65536:
            raise ConfigError(f"{arg}: {url!r}: {key}: expected a port in 1..65535, got "
                              f"{value!r}")
        found[key] = int(value)
    return found


def _parse_natnet(rest: str) -> Choice:
    url = "natnet://" + rest
    rest, _, query = rest.partition("?")
    host, port = _host_port(rest, "--mocap", url)
    data = _port_query(query, ("data_port",), "--mocap", url).get("data_port")
    return Choice("natnet", host, (*(() if port is None else (("command", port),)),
                                   *(() if data is None else (("data", data),))))


def _parse_vrpn(rest: str) -> Choice:
    url = "vrpn://" + rest
    device = None
    if "@" in rest:
        device, rest = rest.rsplit("@", 1)
        if not device:
            raise ConfigError(f"--mocap: expected a device name before '@' in {url!r}")
    scheme, sep, where = rest.partition("://")
    if sep:
        if scheme.lower() != "tcp":
            raise ConfigError(f"--mocap: VRPN is read over TCP only; write tcp://, not "
                              f"{scheme}:// in {url!r}")
        rest = where
    host, port = _host_port(rest, "--mocap", url)
    return Choice("vrpn", host, () if port is None else (("tcp", port),), device)


def _parse_motive_csv(rest: str) -> Choice:
    if not rest:
        raise ConfigError("--mocap: expected a file after 'motive-csv:'")
    return Choice("motive-csv", path=Path(rest))


ARDRONE_NAVDATA_BELOW_AT = AT_PORT - NAVDATA_PORT   # the drone's own spacing: 5556 - 5554


def _parse_ardrone(rest: str) -> Choice:
    """A real drone listens on 5556/5554; another port (``mocapnav sim --ports auto``, a
    forwarded drone) is AT_PORT, with navdata at AT_PORT - 2 unless ?navdata_port= says."""
    url = "ardrone://" + rest
    rest, _, query = rest.partition("?")
    host, at = _host_port(rest, "--link", url)
    nav = _port_query(query, ("navdata_port",), "--link", url).get("navdata_port")
    if at is not None and nav is None:
        nav = at - ARDRONE_NAVDATA_BELOW_AT
        if nav < 1:
            raise ConfigError(f"--link: {url!r}: no navdata port below AT port {at}; add "
                              f"?navdata_port=PORT")
    ports = (*(() if at is None else (("at", at),)),
             *(() if nav is None else (("navdata", nav),)))
    return Choice("ardrone", host, ports)


MAVLINK_FLAVOURS = ("px4", "ardupilot")
MAVLINK_TCP_PORT = 5760        # ArduPilot SITL's (and most routers') MAVLink TCP server
MAVLINK_UDPIN_PORT = 14540     # where PX4 SITL streams to the offboard API unprompted
MAVLINK_GCS_PORT = 14550       # ... and to a ground station (QGroundControl)


def _mavlink_query(query: str, url: str) -> tuple[tuple[str, str], ...]:
    opts: list[tuple[str, str]] = []
    for part in filter(None, query.split("&")):
        key, eq, value = part.partition("=")
        if key != "flavour" or not eq:
            raise ConfigError(f"--link: {url!r}: unknown option {part!r} (expected "
                              f"?flavour=px4 or ?flavour=ardupilot)")
        if value not in MAVLINK_FLAVOURS:
            raise ConfigError(f"--link: {url!r}: flavour must be px4 or ardupilot, got "
                              f"{value!r}")
        if opts:
            raise ConfigError(f"--link: {url!r}: the flavour is given twice")
        opts.append(("flavour", value))
    return tuple(opts)


def _parse_mavlink(rest: str) -> Choice:
    url = "mavlink://" + rest
    rest, _, query = rest.partition("?")
    opts = _mavlink_query(query, url)
    if rest.startswith("serial:") or rest.startswith("/dev/"):
        spec = rest.removeprefix("serial:")
        device, sep, baud_text = spec.rpartition(":") if ":" in spec else (spec, "", "")
        if not device:
            raise ConfigError(f"--link: expected mavlink://serial:DEVICE[:BAUD], got {url!r}")
        if sep:
            if not baud_text.isdigit() or not 1200 <= int(baud_text) <= 12_000_000:
                raise ConfigError(f"--link: {url!r}: the baud rate must be an integer "
                                  f"1200..12000000, got {baud_text!r}")
            opts += (("baud", baud_text),)
        return Choice("mavlink", serial=device, options=(("transport", "serial"), *opts))
    for transport, port_name, default in (("udpin", "udp", MAVLINK_UDPIN_PORT),
                                          ("tcp", "tcp", MAVLINK_TCP_PORT)):
        if rest.startswith(transport + ":"):
            host, port = _host_port(rest[len(transport) + 1:], "--link", url)
            return Choice("mavlink", host, ((port_name, default if port is None else port),),
                          options=(("transport", transport), *opts))
    if rest.startswith(("udp:", "tcpin:", "udpbcast:")):
        raise ConfigError(f"--link: {url!r}: expected udpout:, udpin:, tcp: or serial: "
                          f"(udp: is ambiguous; tcpin: and broadcast are not supported)")
    rest = rest.removeprefix("udpout:")
    host, port = _host_port(rest, "--link", url)
    return Choice("mavlink", host, () if port is None else (("udp", port),),
                  options=(("transport", "udpout"), *opts))


def mavlink_flavour(choice: Choice, cfg: Config) -> str:
    """The autopilot a MAVLink choice flies: the URL's ?flavour=, else link.mavlink.flavour."""
    return choice.option("flavour") or cfg.link.mavlink.flavour


def configured(choice: Choice, cfg: Config) -> Config:
    """``cfg`` with what the ``--link`` URL chose over it (the MAVLink flavour), so that the
    daemon and the built-in simulator agree."""
    flavour = choice.option("flavour")
    if choice.protocol != "mavlink" or flavour is None:
        return cfg
    mav = dataclasses.replace(cfg.link.mavlink, flavour=flavour)
    return dataclasses.replace(cfg, link=dataclasses.replace(cfg.link, mavlink=mav))


# -- adapters (imported when built: a flight loads only the protocols it speaks) -----------------

def _build_natnet(choice: Choice, peer: Peer | None, net: Network, clock: Clock, cfg: Config,
                  bodies: Sequence[str] | None) -> MocapSource:
    from mocapnav.adapters.natnet import NatNetSource
    from mocapnav.aio.net import bind_address

    assert peer is not None
    m = cfg.mocap
    return NatNetSource(net, clock, peer.host, bodies, command_port=peer.ports["command"],
                        up_axis=m.up_axis,
                        multicast_group=None if peer.ours else m.natnet_multicast_group,
                        data_port=peer.ports.get("data", m.natnet_data_port),
                        local_host=bind_address(peer.host))


def _build_vrpn(choice: Choice, peer: Peer | None, net: Network, clock: Clock, cfg: Config,
                bodies: Sequence[str] | None) -> MocapSource:
    from mocapnav.adapters.vrpn import VrpnSource

    assert peer is not None
    return VrpnSource(net, clock, peer.addr("tcp"), bodies or (), up_axis=cfg.mocap.up_axis)


def _build_motive_csv(choice: Choice, peer: Peer | None, net: Network, clock: Clock,
                      cfg: Config, bodies: Sequence[str] | None) -> MocapSource:
    from mocapnav.adapters.motive_csv import MotiveCsvSource
    from mocapnav.codecs.motive_csv import MotiveCsvError

    assert choice.path is not None
    try:
        return MotiveCsvSource(choice.path, clock, list(bodies) if bodies else None,
                               up_axis=cfg.mocap.up_axis)
    except MotiveCsvError as e:   # the take is read here, before the flight: bad input
        raise ConfigError(f"--mocap: {e}") from None


def _build_ardrone(choice: Choice, peer: Peer | None, net: Network, clock: Clock, cfg: Config,
                   bodies: Sequence[str] | None) -> DroneLink:
    from mocapnav.adapters.ardrone import ArdroneLink
    from mocapnav.codecs.ardrone import DECODED_TAGS, options_mask

    assert peer is not None
    a = cfg.link.ardrone
    return ArdroneLink(net, clock, peer.host, cfg.velocity_loop, at_port=peer.ports["at"],
                       navdata_port=peer.ports["navdata"], command_rate_hz=a.command_rate_hz,
                       send_control_limits=a.send_control_limits,
                       no_navdata_warn_s=a.no_navdata_warn_s,
                       altitude_max_m=cfg.geofence.z_max_m if cfg.geofence.enabled else None,
                       navdata_options=options_mask(DECODED_TAGS) if a.navdata == "full"
                       else None)


def _build_mavlink(choice: Choice, peer: Peer | None, net: Network, clock: Clock, cfg: Config,
                   bodies: Sequence[str] | None) -> DroneLink:
    from mocapnav.adapters.mavlink import MavlinkLink
    from mocapnav.aio.net import bind_address

    m = cfg.link.mavlink
    e = cfg.estimator
    options: dict[str, Any] = dict(
        flavour=mavlink_flavour(choice, cfg), position_message=m.position_message,
        position_rate_hz=m.position_rate_hz,
        pose_var_xyz_m2=tuple(s * s for s in e.meas_sigma_xyz_m),
        pose_var_attitude_rad2=e.meas_sigma_yaw_rad ** 2,
        ekf_origin_deg_m=(m.ekf_origin_lat_deg, m.ekf_origin_lon_deg, m.ekf_origin_alt_m),
        arm_timeout_s=m.arm_timeout_s, **_signing(cfg))
    transport = choice.option("transport", "udpout")
    if peer is not None and peer.ours:
        # the built-in simulator or a replay stand-in: always the plain udpout form
        return MavlinkLink(net, clock, peer.addr("udp"), local=(bind_address(peer.host), 0),
                           **options)
    if transport == "serial":
        assert choice.serial is not None
        baud = int(choice.option("baud") or m.serial_baud)
        return MavlinkLink(net, clock, None, transport="serial", device=choice.serial,
                           baud=baud, **options)
    assert peer is not None
    if transport == "udpin":
        return MavlinkLink(net, clock, None, transport="udpin", local=peer.addr("udp"),
                           **options)
    if transport == "tcp":
        return MavlinkLink(net, clock, peer.addr("tcp"), transport="tcp", **options)
    return MavlinkLink(net, clock, peer.addr("udp"), local=(bind_address(peer.host), 0),
                       **options)


def _signing(cfg: Config) -> dict[str, Any]:
    """MAVLink 2 signing options (none without ``link.mavlink.signing_key_file``): the key,
    and the wall clock the signing timestamps start from."""
    import time

    from mocapnav.config import read_signing_key

    name = cfg.link.mavlink.signing_key_file
    if not name:
        return {}
    return {"signing_key": read_signing_key(Path(name), "link.mavlink.signing_key_file"),
            "signing_unix_s": time.time()}


# -- the simulator's endpoints -------------------------------------------------------------------

def _streamed_up(cfg: Config) -> str:
    """The up axis the simulated mocap streams: the daemon's, unless a test fault says."""
    return cfg.sim.mocap.stream_up_axis or cfg.mocap.up_axis


async def _serve_natnet(peer: SimPeer, net: Network, host: str, ports: Mapping[str, int],
                        cfg: Config) -> Served:
    from mocapnav.sim.servers.natnet import NatNetServerEndpoint

    ep = NatNetServerEndpoint(peer, net, host, ports["command"], up_axis=_streamed_up(cfg))
    return Served({"command": (await ep.start())[1]}, ep.run)


async def _serve_vrpn(peer: SimPeer, net: Network, host: str, ports: Mapping[str, int],
                      cfg: Config) -> Served:
    from mocapnav.sim.servers.vrpn import VrpnServerEndpoint

    ep = VrpnServerEndpoint(peer, net, host, ports["tcp"], up_axis=_streamed_up(cfg))
    return Served({"tcp": (await ep.start())[1]}, ep.run)


async def _serve_ardrone(peer: SimPeer, net: Network, host: str, ports: Mapping[str, int],
                         cfg: Config) -> Served:
    from mocapnav.sim.servers.ardrone import ArdroneEndpoint

    ep = ArdroneEndpoint(peer, net, host, ports["at"], ports["navdata"])
    await ep.bind()
    return Served({"at": ep.at_addr[1], "navdata": ep.navdata_addr[1]}, ep.run)


async def _serve_mavlink(peer: SimPeer, net: Network, host: str, ports: Mapping[str, int],
                         cfg: Config) -> Served:
    from mocapnav.aio.net import LOOPBACK
    from mocapnav.sim.servers.mavlink import MavlinkVehicleEndpoint

    # mocapnav sim streams unprompted to the offboard API and ground-station ports as PX4 SITL
    # does (standard: 14540/14550); a flight's own simulator and --ports auto (0) to nobody
    streams = tuple((LOOPBACK, ports[name]) for name in ("api", "gcs") if ports.get(name))
    ep = MavlinkVehicleEndpoint(peer, peer.sim.vehicle, net, host, ports["udp"],  # type: ignore
                                flavour=cfg.link.mavlink.flavour, destinations=streams,
                                **_signing(cfg))
    return Served({"udp": (await ep.bind())[1]}, ep.run)


# -- replay: where the recorded peer listened -----------------------------------------------------

def _one_peer(port: str) -> Callable[[Recorded], Peer]:
    def find(rec: Recorded) -> Peer:
        addrs = [*rec.rx, *rec.tx]
        if not addrs:
            raise ConfigError("no recorded traffic of the peer")
        host, p = addrs[0]
        return Peer(host, {port: p}, ours=True)
    return find


def _ardrone_peer(rec: Recorded) -> Peer:
    """Navdata comes from the drone's navdata port; AT commands go to its other port."""
    nav = rec.rx[0] if rec.rx else None
    at = next((a for a in rec.tx if a != nav), None)
    if nav is None or at is None:
        raise ConfigError("the log has no AR.Drone navdata or AT traffic to replay")
    return Peer(nav[0], {"at": at[1], "navdata": nav[1]}, ours=True)


# -- the URL that names a peer (what ``mocapnav sim`` prints) -----------------------------------

def _natnet_url(p: Peer) -> str:
    command = p.ports["command"]
    url = f"natnet://{_url_host(p.host)}" + ("" if command == NATNET_COMMAND_PORT
                                            else f":{command}")
    return url + (f"?data_port={p.ports['data']}" if "data" in p.ports else "")


def _ardrone_url(p: Peer) -> str:
    at, nav = p.ports["at"], p.ports["navdata"]
    url = f"ardrone://{_url_host(p.host)}"
    if (at, nav) == (AT_PORT, NAVDATA_PORT):
        return url
    return f"{url}:{at}" + ("" if nav == at - ARDRONE_NAVDATA_BELOW_AT
                            else f"?navdata_port={nav}")


# -- the table -----------------------------------------------------------------------------------

PROTOCOLS: dict[str, Protocol] = {p.name: p for p in (
    Protocol("natnet", "mocap", {"command": NATNET_COMMAND_PORT},
             "natnet://HOST[:PORT][?data_port=PORT]",
             _parse_natnet, _build_natnet, _serve_natnet, url=_natnet_url,
             base_offsets={"command": 0},   # +1 stays free for NatNet's data port (1511)
             stand_in="datagram", recorded_peer=_one_peer("command"),
             ipv6=False),   # adapters/natnet.py: IPv4 sockets and multicast
    Protocol("vrpn", "mocap", {"tcp": VRPN_PORT}, "vrpn://NAME@tcp://HOST[:PORT]",
             _parse_vrpn, _build_vrpn, _serve_vrpn, base_offsets={"tcp": 3},
             url=lambda p: f"vrpn://tcp://{_url_host(p.host)}:{p.ports['tcp']}",
             stand_in="stream", recorded_peer=_one_peer("tcp")),
    Protocol("motive-csv", "mocap", {}, "motive-csv:PATH", _parse_motive_csv,
             _build_motive_csv),
    Protocol("ardrone", "link", {"at": AT_PORT, "navdata": NAVDATA_PORT},
             "ardrone://HOST[:AT_PORT][?navdata_port=PORT]",
             _parse_ardrone, _build_ardrone, _serve_ardrone, url=_ardrone_url,
             base_offsets={"navdata": 2, "at": 4},   # the drone's own spacing, 5554/5556
             stand_in="datagram", recorded_peer=_ardrone_peer, vehicle="ardrone", ipv6=False),
    Protocol("mavlink", "link", {"udp": PX4_SITL_OFFBOARD_PORT},
             "mavlink://udpout:HOST[:PORT], mavlink://udpin:HOST[:PORT], "
             "mavlink://tcp:HOST[:PORT], mavlink://serial:DEVICE[:BAUD] (?flavour=px4|ardupilot)",
             _parse_mavlink, _build_mavlink, _serve_mavlink,
             url=lambda p: f"mavlink://udpout:{_url_host(p.host)}:{p.ports['udp']}",
             stand_in="datagram", recorded_peer=_one_peer("udp"), vehicle="px4",
             streams_to={"api": MAVLINK_UDPIN_PORT, "gcs": MAVLINK_GCS_PORT},
             base_offsets={"udp": 5, "api": 6, "gcs": 7}),
)}
PORT_BASE_SPAN = 8
"""``mocapnav sim --port-base N`` uses N .. N + PORT_BASE_SPAN - 1."""


def protocols(role: Role) -> list[Protocol]:
    return [p for p in PROTOCOLS.values() if p.role == role]


def simulated(role: Role) -> list[str]:
    """The protocols of ``role`` the built-in simulator serves."""
    return [p.name for p in protocols(role) if p.serve is not None]


def parse(text: str, role: Role) -> Choice:
    """A ``--mocap`` (``role`` "mocap") or ``--link`` argument -> :class:`Choice`."""
    arg = f"--{role}"
    for p in protocols(role):
        if text == p.name and p.serve is not None:
            return Choice(p.name)
        if p.name == "mavlink" and text.startswith("mavlink?"):   # the simulator, a flavour
            return Choice(p.name, options=_mavlink_query(text[len("mavlink?"):], text))
        for sep in ("://", ":"):
            if text.startswith(p.name + sep):
                rest = text[len(p.name) + len(sep):]
                if sep == ":" and p.serve is not None:
                    break   # a network protocol's URL needs "://"
                return p.parse(rest)
    forms = ", ".join([*simulated(role), *(p.forms for p in protocols(role))])
    raise ConfigError(f"{arg}: expected one of {forms}; got {text!r}")
