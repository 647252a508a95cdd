"""``--mocap`` and ``--link`` arguments: which protocol, and whose.

A bare protocol name (``natnet``, ``vrpn``, ``ardrone``, ``mavlink``) means the built-in
simulator serves it over loopback; a URL with a host means a real system in the lab:

    --mocap natnet://HOST[:COMMAND_PORT]       Motive (NatNet, unicast; default port 1510)
    --mocap vrpn://[NAME@]tcp://HOST[:PORT]    a VRPN server, TCP-only (default port 3883);
                                               NAME overrides the drone's rigid-body name
    --mocap motive-csv:PATH                    a take exported by Motive as CSV
    --link ardrone://HOST                      an AR.Drone 2.0 (AT 5556, navdata 5554)
    --link mavlink://[udpout:]HOST:PORT        a MAVLink vehicle we send to (pymavlink style)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mocapnav.errors import ConfigError

NATNET_COMMAND_PORT = 1510
VRPN_PORT = 3883
MAVLINK_PORT = 14580   # PX4 SITL's offboard API port


@dataclass(frozen=True, slots=True)
class MocapChoice:
    kind: str                      # natnet | vrpn | motive-csv
    host: str | None = None        # None: the built-in simulator
    port: int | None = None
    device: str | None = None      # VRPN: the drone's device name
    path: Path | None = None       # motive-csv


@dataclass(frozen=True, slots=True)
class LinkChoice:
    kind: str                      # ardrone | mavlink
    host: str | None = None
    port: int | None = None


def _host_port(text: str, arg: str, default: int | None) -> tuple[str, int | None]:
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, ""
    if not host:
        raise ConfigError(f"{arg}: expected a host in {text!r}")
    if not port:
        return host, default
    try:
        p = int(port)
    except ValueError:
        raise ConfigError(f"{arg}: expected a port number, got {port!r}") from None
    if not 0 < p < 65536:
        raise ConfigError(f"{arg}: expected a port in 1..65535, got {p}")
    return host, p


def parse_mocap(text: str) -> MocapChoice:
    arg = "--mocap"
    if text in ("natnet", "vrpn"):
        return MocapChoice(text)
    if text.startswith("natnet://"):
        host, port = _host_port(text[len("natnet://"):], arg, NATNET_COMMAND_PORT)
        return MocapChoice("natnet", host, port)
    if text.startswith("vrpn://"):
        rest = text[len("vrpn://"):]
        device = None
        if "@" in rest:
            device, rest = rest.split("@", 1)
            if not device:
                raise ConfigError(f"{arg}: expected a device name before '@' in {text!r}")
        rest = rest.removeprefix("tcp://")
        host, port = _host_port(rest, arg, VRPN_PORT)
        return MocapChoice("vrpn", host, port, device)
    if text.startswith("motive-csv:"):
        path = text[len("motive-csv:"):]
        if not path:
            raise ConfigError(f"{arg}: expected a file after 'motive-csv:'")
        return MocapChoice("motive-csv", path=Path(path))
    raise ConfigError(f"{arg}: expected natnet, vrpn, natnet://HOST, vrpn://NAME@tcp://HOST:PORT "
                      f"or motive-csv:PATH, got {text!r}")


def parse_link(text: str) -> LinkChoice:
    arg = "--link"
    if text in ("ardrone", "mavlink"):
        return LinkChoice(text)
    if text.startswith("ardrone://"):
        host, _ = _host_port(text[len("ardrone://"):], arg, None)
        return LinkChoice("ardrone", host)
    rest = text.removeprefix("mavlink://")
    if rest.startswith(("udpin:", "udp:", "tcp:", "serial:", "/dev/")):
        raise ConfigError(f"{arg}: only udpout:HOST:PORT (we send to the vehicle) is supported, "
                          f"got {text!r}")
    if rest.startswith("udpout:"):
        rest = rest[len("udpout:"):]
    elif not text.startswith("mavlink://"):
        raise ConfigError(f"{arg}: expected ardrone, mavlink, ardrone://HOST or "
                          f"mavlink://udpout:HOST:PORT, got {text!r}")
    host, port = _host_port(rest, arg, MAVLINK_PORT)
    return LinkChoice("mavlink", host, port)
