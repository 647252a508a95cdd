"""The fuzz corpus: every format's seeds with the fields a walker found in them, and the
mutators and repairs only one format needs.

Seeds are the real captured fixtures in tests/fixtures (NatNet datagrams Motive 2.1 sent, a
VRPN 07.38 server's TCP stream and UDP datagrams, a real AR.Drone navdata packet, the Motive
CSV takes), excerpts of the recorded flight log tests/data/replay_hover.mcap, the repository's
missions and configs, and valid encodings made with the codecs' own encoders (AT commands,
MAVLink frames packed by pymavlink, NatNet 3.x/4.x frames). The walkers read each seed's
layout independently of the decoders: they only have to find the fields, not judge them.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import math
import re
import struct
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from mutate import (
    AT_FLOAT,
    TEXT_INT,
    Field,
    Mutator,
    Seed,
    text_numbers,
)
from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavcommon
from pymavlink.generator.mavcrc import x25crc

from mocapnav.codecs import mavlink as mv
from mocapnav.codecs import natnet as N
from mocapnav.codecs import vrpn as V
from mocapnav.codecs.ardrone import (
    AtEncoder,
    ControlState,
    NavdataAltitude,
    NavdataDemo,
    NavdataEulerAngles,
    NavdataPacket,
    NavdataPhysMeasures,
    NavdataTime,
    NavdataVision,
    encode_navdata,
)
from mocapnav.core.tilt import TiltCommand

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "tests" / "fixtures"
FLIGHT_LOG = REPO / "tests" / "data" / "replay_hover.mcap"
NATNET = FIXTURES / "natnet-motive-2.1"
VRPN = FIXTURES / "vrpn-server-07.38"
NAVDATA = FIXTURES / "node-ar-drone-0.3.3" / "navdata.bin"
MOTIVE_CSV = FIXTURES / "motive-csv"


def _pick(rng: np.random.Generator, items: Sequence):
    return items[int(rng.integers(len(items)))]


# -- NatNet -------------------------------------------------------------------------------------

def _natnet_frame_fields(data: bytes, version: tuple[int, int]) -> tuple[list, list]:
    """Lengths/counts and floats of a 3.x/4.x FRAMEOFDATA (the layout of docs/protocols.md)."""
    lay = N._layout(*version)
    lengths, floats = [Field.of(2, "<H")], []

    def count(o: int) -> tuple[int, int]:
        lengths.append(Field.of(o, "<i"))
        n = struct.unpack_from("<i", data, o)[0]
        if not 0 <= n <= len(data):
            raise ValueError(f"count {n} at offset {o}: not this layout")
        o += 4
        if lay.sizes:
            lengths.append(Field.of(o, "<i"))
            o += 4
        return n, o

    def f32(o: int, n: int) -> None:
        floats.extend(Field.of(o + 4 * k, "<f") for k in range(n))

    n, o = count(8)
    for _ in range(n):                                   # marker sets
        o = data.index(b"\0", o) + 1
        m, o = count(o)
        f32(o, 3 * m)
        o += 12 * m
    n, o = count(o)                                      # unlabeled markers
    f32(o, 3 * n)
    o += 12 * n
    n, o = count(o)                                      # rigid bodies: id, 3f, 4f, f, H
    for _ in range(n):
        f32(o + 4, 8)
        o += 38
    n, o = count(o)                                      # skeletons
    for _ in range(n):
        bones, o = count(o + 4)
        for _ in range(bones):
            f32(o + 4, 8)
            o += 38
    if lay.assets:
        n, o = count(o)
        o += struct.unpack_from("<i", data, o - 4)[0]
    n, o = count(o)                                      # labeled: id, 3f, size f, H, f
    for _ in range(n):
        f32(o + 4, 4)
        f32(o + 22, 1)
        o += lay.labeled_bytes
    for _ in range(2):                                   # force plates, devices
        n, o = count(o)
        for _ in range(n):
            channels, o = count(o + 4)
            for _ in range(channels):
                values, o = count(o)
                f32(o, values)
                o += 4 * values
    floats.append(Field.of(o + 8, "<d"))                 # timestamp
    return lengths, floats


def _natnet_seed(name: str, data: bytes, version: tuple[int, int] | None,
                 layout: tuple[int, int] | None = None, valid: bool = True) -> Seed:
    """``version`` is what the target decodes it as, ``layout`` what it really is."""
    kind = "none" if version is None else f"{version[0]}.{version[1]}"
    layout = layout or version
    lengths: list[Field] = [Field.of(2, "<H")]
    floats: list[Field] = []
    if data[:2] == b"\x07\x00" and layout is not None and layout >= (3, 0):
        lengths, floats = _natnet_frame_fields(data, layout)
    elif data[:2] == b"\x05\x00" and len(data) >= 8:
        lengths.append(Field.of(4, "<i"))                 # dataset count
        if version is not None and version >= (4, 1) and len(data) >= 16:
            lengths.append(Field.of(12, "<i"))            # the first dataset's size
    return Seed(name, data, kind, tuple(lengths), tuple(floats), valid=valid)


def natnet_version(kind: str) -> tuple[int, int] | None:
    if kind == "none":
        return None
    major, minor = kind.split(".")
    return int(major), int(minor)


def _natnet_frames() -> Iterator[N.Frame]:
    body = N.RigidBody(1, (0.5, 1.25, -0.75), (0.0, 0.38268343, 0.0, 0.9238795), 0.0005, 1)
    lost = N.RigidBody(7, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, 0)
    yield N.Frame(162734, (body, lost), 1356.1166666666666, 1_356_116_667, 1_356_119_667,
                  1_356_121_667, 0x01020304, 5, None, 0x01)
    yield N.Frame(0)


def natnet_seeds() -> list[Seed]:
    """The Motive 2.1 (NatNet 3.0) datagrams, also read as other versions, and frames and a
    MODELDEF our encoder wrote for 3.0, 3.1, 4.0 and 4.1."""
    seeds = []
    for p in sorted(NATNET.glob("*.bin")):
        seeds.append(_natnet_seed(p.name, p.read_bytes(), (3, 0)))
    frame = (NATNET / "mocapframe_packet_v3.bin").read_bytes()
    # 3.1 and 4.0 frames are laid out as 3.0 (4.0 tells its precision stamp by the length)
    for version, valid in (((2, 12), False), ((3, 1), True), ((4, 0), True), ((4, 1), False),
                           (None, False)):
        seeds.append(_natnet_seed(f"mocapframe_packet_v3.bin as {version}", frame, version,
                                  (3, 0), valid))
    model = N.ModelDef((
        N.MarkerSetDescription("drone", ("m1", "m2", "m3")),
        N.RigidBodyDescription("drone", 1, -1, (0.0, 0.05, 0.0),
                               ((0.1, 0.0, 0.0), (-0.1, 0.0, 0.05), (0.0, 0.0, -0.1)),
                               (1, 2, 3), ()),
        N.RigidBodyDescription("box", 2),
    ))
    for version in ((3, 0), (3, 1), (4, 0), (4, 1)):
        for i, f in enumerate(_natnet_frames()):
            if version >= (4, 1):
                f = dataclasses.replace(f, precision_timestamp=(1765700000, 0x40000000))
            seeds.append(_natnet_seed(f"encode(frame {i}, {version})", N.encode(f, version),
                                      version))
        seeds.append(_natnet_seed(f"encode(modeldef, {version})", N.encode(model, version),
                                  version))
    return seeds


def natnet_fixup(data: bytes) -> bytes:
    """The header's payload length made to agree with the datagram (reach past the check)."""
    if len(data) < 4 or len(data) - 4 > 0xFFFF:
        return data
    return data[:2] + struct.pack("<H", len(data) - 4) + data[4:]


# -- VRPN ---------------------------------------------------------------------------------------

def _vrpn_fields(data: bytes, start: int) -> tuple[list, list, list[int]]:
    """Length fields, float64 fields and message offsets of whole messages from ``start``."""
    lengths, floats, offsets = [], [], []
    off = start
    while off + 24 <= len(data):
        length, _, _, _, type_id = struct.unpack_from(">IIIii", data, off)
        if not 24 <= length <= len(data) - off:
            break
        offsets.append(off)
        lengths.append(Field.of(off, ">I"))
        payload, size = off + 24, length - 24
        if type_id in (-1, -2) and size >= 4:            # a name: uint32 length first
            lengths.append(Field.of(payload, ">I"))
        elif type_id == -4 and size >= 8:                 # log description: two name lengths
            lengths += [Field.of(payload, ">i"), Field.of(payload + 4, ">i")]
        elif size in (64, 72):                            # Pos_Quat; Velocity/Acceleration
            lengths.append(Field.of(payload, ">i"))       # the sensor number
            floats += [Field.of(payload + 8 + 8 * k, ">d") for k in range((size - 8) // 8)]
        off += (length + 7) // 8 * 8
    return lengths, floats, offsets


def vrpn_stream_seeds(max_bytes: int = 6000) -> list[Seed]:
    """The captured TCP streams of both connections and both directions, each cut after the
    last whole message within ``max_bytes`` (the server's 91 kB stream is 400 poses more of
    the same), and a stream with a log description."""
    seeds = []
    for p in sorted(VRPN.glob("conn*.bin")):
        data = p.read_bytes()
        _, _, offsets = _vrpn_fields(data, 24)
        ends = [o for o in offsets if o <= max_bytes]
        data = data[:ends[-1]] if len(data) > max_bytes else data
        lengths, floats, _ = _vrpn_fields(data, 24)
        seeds.append(Seed(p.name, data, "client" if "3883to" in p.name else "peer",
                          tuple(lengths), tuple(floats)))
    log = V.encode_cookie() + V.VrpnEncoder([]).log_description(1, "in.vrpn", "o", 1.0, 0)
    lengths, floats, _ = _vrpn_fields(log, 24)
    seeds.append(Seed("log description", log, "peer", tuple(lengths), tuple(floats)))
    return seeds


def vrpn_datagram_seeds() -> list[Seed]:
    """The server's UDP tracker datagrams and the client's connect (LOB) request."""
    seeds = []
    for p in sorted((VRPN / "udp").glob("*.bin")):
        data = p.read_bytes()
        if data[:1].isdigit():
            ints, _ = text_numbers(data)
            seeds.append(Seed(p.name, data, "lob", ints))
            continue
        lengths, floats, _ = _vrpn_fields(data, 0)
        seeds.append(Seed(p.name, data, "udp", tuple(lengths), tuple(floats)))
    return seeds


def vrpn_server_descriptions() -> bytes:
    """The default-mode server's TCP stream: the ids its UDP datagrams use."""
    return (VRPN / "conn0_55191to47277.bin").read_bytes()


# -- AR.Drone -----------------------------------------------------------------------------------

def _navdata_fields(data: bytes) -> tuple[list, list]:
    lengths, floats = [], []
    off = 16
    while off + 4 <= len(data):
        tag, size = struct.unpack_from("<HH", data, off)
        lengths.append(Field.of(off + 2, "<H"))
        if tag == 0 and size == 148:                      # demo: theta phi psi, (alt), vx vy vz
            floats += [Field.of(off + o, "<f") for o in (12, 16, 20, 28, 32, 36)]
        # the full-navdata floats decoded: phys accs and gyros, Euler angles, altitude vz,
        # vision capture angles and body velocity (offsets from the option's start)
        floats += [Field.of(off + o, "<f") for o in _FULL_FLOATS.get((tag, size), ())]
        if size < 4 or tag == 0xFFFF:
            break
        off += size
    return lengths, floats


_FULL_FLOATS = {(3, 46): (10, 14, 18, 22, 26, 30), (5, 12): (4, 8), (10, 56): (8,),
                (13, 92): (32, 36, 40, 52, 56, 60)}


def navdata_seeds() -> list[Seed]:
    """The real navdata packet (full navdata, options 0..27), a demo packet and a bootstrap
    packet our encoder wrote."""
    demo = NavdataDemo(ControlState.HOVERING, 1, 74, 0.02, -0.01, 1.5, 0.812,
                       (0.25, -0.125, 0.0), 3081)
    packets = [("navdata.bin (node-ar-drone)", NAVDATA.read_bytes()),
               ("encode(demo)", encode_navdata(NavdataPacket(0x0F800D5, 47, 1, demo))),
               ("encode(demo + option 16)", encode_navdata(
                   NavdataPacket(0x0F800D5, 48, 1, demo), [(16, bytes(range(40)))])),
               ("encode(bootstrap)", encode_navdata(NavdataPacket(1 << 11, 1, 0))),
               ("encode(full: demo 1 3 5 10 13)", encode_navdata(NavdataPacket(
                   0x0F800D1, 49, 1, demo, time=NavdataTime(12.5),
                   phys=NavdataPhysMeasures((0.3, -0.2, -9.7), (0.01, -0.02, 0.3)),
                   euler=NavdataEulerAngles(0.03, -0.02),
                   altitude=NavdataAltitude(0.81, 0.05, 0.8, 0.812),
                   vision=NavdataVision(2, 0.02, -0.01, 1.5, 0.812, (0.25, 0.125, 0.0)))))]
    out = []
    for name, data in packets:
        lengths, floats = _navdata_fields(data)
        out.append(Seed(name, data, "", tuple(lengths), tuple(floats)))
    return out


def navdata_fixup(data: bytes) -> bytes:
    """The checksum recomputed, so mutations reach the option walk and the demo decoder."""
    if len(data) < 24:
        return data
    return data[:-4] + struct.pack("<I", sum(data[:-8]) & 0xFFFFFFFF)


_AT_COMMAND = re.compile(rb"AT\*([A-Z_]+)=([^\r]*)\r")


def _at_fields(data: bytes) -> tuple[list, list]:
    lengths, floats = [], []
    for m in _AT_COMMAND.finditer(data):
        name, args_at = m.group(1), m.start(2)
        args = m.group(2).split(b",")
        pos = args_at
        for i, arg in enumerate(args):
            if arg.lstrip(b"-").isdigit():
                is_float = name in (b"PCMD", b"PCMD_MAG") and i >= 2
                field = Field(pos, AT_FLOAT if is_float else TEXT_INT, len(arg))
                (floats if is_float else lengths).append(field)
            pos += len(arg) + 1
    return lengths, floats


def at_seeds() -> list[Seed]:
    """AT datagrams as our encoder writes them, one of every command."""
    enc = AtEncoder()
    cmd = TiltCommand(0.1, -0.2, 0.3, -0.4)
    datagrams = [
        ("takeoff+pcmd", enc.takeoff() + enc.pcmd(cmd)),
        ("pcmd_mag+comwdg", enc.pcmd_mag(cmd, 0.5, 0.1) + enc.comwdg()),
        ("config+ctrl", enc.config("general:navdata_demo", "TRUE") + enc.ctrl(5)),
        ("config_ids+ftrim+calib", enc.config_ids("ad1efdac", "992f7f4f", "510acf97")
         + enc.ftrim() + enc.calib()),
        ("land+emergency+hover", enc.land() + enc.emergency_toggle()
         + enc.pcmd(TiltCommand(0.0, 0.0, 0.0, 0.0, hover=True))),
    ]
    out = []
    for name, data in datagrams:
        lengths, floats = _at_fields(data)
        out.append(Seed(name, data, "", tuple(lengths), tuple(floats)))
    return out


AT_ALPHABET = (b"AT*", b"REF", b"PCMD", b"PCMD_MAG", b"CONFIG", b"=", b",", b"-", b'"', b"\r",
               b"\n", b"0", b"1", b"9", b" ", b"\xff", b"\x00", b"2147483648")


# -- MAVLink ------------------------------------------------------------------------------------

_FORMAT_TOKEN = re.compile(r"(\d*)([a-zA-Z?])")


def _mavlink_frame_fields(data: bytes, at: int) -> tuple[list, list, int]:
    """Length and float fields of the frame at ``at``, and where the next frame starts."""
    v2 = data[at] == 0xFD
    head = 10 if v2 else 6
    n = data[at + 1]
    msg_id = (data[at + 7] | data[at + 8] << 8 | data[at + 9] << 16) if v2 else data[at + 5]
    signed = v2 and data[at + 2] & 0x01
    lengths, floats = [Field.of(at + 1, "<B")], []
    cls = mavcommon.mavlink_map.get(msg_id)
    if cls is not None:
        o = at + head
        for count, code in _FORMAT_TOKEN.findall(cls.unpacker.format.lstrip("<")):
            k = int(count or 1)
            if code == "s":
                o += k
                continue
            size = struct.calcsize("<" + code)
            for _ in range(k):
                if code in "fd" and o + size <= at + head + n:
                    floats.append(Field.of(o, "<" + code))
                o += size
    return lengths, floats, at + head + n + 2 + (13 if signed else 0)


def _mavlink_seed(name: str, data: bytes, kind: str = "") -> Seed:
    lengths, floats, at = [], [], 0
    while at < len(data) and data[at] in (0xFD, 0xFE):
        ls, fs, at = _mavlink_frame_fields(data, at)
        lengths += ls
        floats += fs
    return Seed(name, data, kind, tuple(lengths), tuple(floats))


def mavlink_frames() -> list[tuple[str, bytes]]:
    """Frames both of our endpoints pack with pymavlink, and pymavlink's ardupilotmega
    dialect's AHRS (a message the common dialect does not know)."""
    gcs = mv.CompanionEndpoint(system_id=250, component_id=191, target_system=7)
    veh = mv.VehicleEndpoint()
    q = (0.1, -0.2, 0.3, 0.9)
    apm = ardupilotmega.MAVLink(None, 1, 1)
    return [
        ("heartbeat (companion)", gcs.encode_heartbeat()),
        ("att_pos_mocap", gcs.encode_att_pos_mocap(1.0, (1.0, 2.0, 3.0), q)),
        ("vision_position_estimate", gcs.encode_vision_position_estimate(1.0, (1, 2, 3), q)),
        ("set_position_target (body)", gcs.encode_velocity_body((1.0, 0.0, 0.0), 0.1)),
        ("set_position_target (world)", gcs.encode_velocity_world((0.0, 1.0, 0.0))),
        ("command_long arm", gcs.encode_arm(True)),
        ("command_long takeoff", gcs.encode_takeoff(1.5)),
        ("command_long set_mode", gcs.encode_set_mode_px4(6)),
        ("heartbeat (vehicle)", veh.encode_heartbeat(mv.PX4_CUSTOM_MODE_OFFBOARD, True)),
        ("command_ack", veh.encode_command_ack(400, 0)),
        ("local_position_ned", veh.encode_local_position_ned(1, (1, 2, 3), (0.5, 0.0, -0.1))),
        ("attitude", veh.encode_attitude(1, 0.1, 0.2, 0.3)),
        ("sys_status", veh.encode_sys_status(50, 12.0)),
        ("extended_sys_state", veh.encode_extended_sys_state(mv.LandedState.IN_AIR)),
        ("global_position_int", veh.encode_global_position_int(1, 47, 8, 500, 1, (0, 0, 0),
                                                                0.5)),
        ("autopilot_version", veh.encode_autopilot_version()),
        ("ahrs (ardupilotmega)", apm.ahrs_encode(0.1, 0.2, 0.3, 0.0, 0.0, 0.01, 0.02).pack(apm)),
    ]


def mavlink_seeds() -> list[Seed]:
    frames = mavlink_frames()
    seeds = [_mavlink_seed(name, data) for name, data in frames]
    # a datagram or stream read of several frames back to back, as a vehicle sends them
    seeds.append(_mavlink_seed("vehicle burst", b"".join(d for _, d in frames[8:14])))
    seeds.append(_mavlink_seed("companion burst", b"".join(d for _, d in frames[:5])))
    return seeds


def mavlink_fixup(data: bytes) -> bytes:
    """The first frame's CRC recomputed (with its message's CRC extra) over whatever its
    header and payload now are, so mutated values reach the decoders."""
    if len(data) < 8 or data[0] not in (0xFD, 0xFE):
        return data
    v2 = data[0] == 0xFD
    head, n = (10 if v2 else 6), data[1]
    if len(data) < head + n + 2:
        return data
    msg_id = (data[7] | data[8] << 8 | data[9] << 16) if v2 else data[5]
    cls = mavcommon.mavlink_map.get(msg_id)
    extra = cls.crc_extra if cls is not None else 0
    crc = x25crc(data[1:head + n] + bytes([extra])).crc
    return data[:head + n] + struct.pack("<H", crc) + data[head + n + 2:]


# -- Motive CSV ---------------------------------------------------------------------------------

CSV_ALPHABET = (b",", b"\n", b"\r", b'"', b"\t", b" ", b"0", b"9", b".", b"-", b"e", b"nan",
                b"Rigid Body", b"Rotation", b"Position", b"Frame", b"Time (Seconds)", b",,,,",
                b"\n\n", b"\xef\xbb\xbf", b"\x00", b"\xc3\xa9", b"X", b"W", b"Type", b"Name")


def motive_csv_seeds(max_rows: int = 24) -> list[Seed]:
    """Every take in tests/fixtures/motive-csv; the 120-frame gap.csv cut to ``max_rows``
    frame rows around its occlusion, so one parse stays well inside the time budget."""
    seeds = []
    for p in sorted(MOTIVE_CSV.glob("*.csv")):
        data = p.read_bytes()
        if p.name == "gap.csv":
            lines = data.split(b"\r\n")
            axis = next(i for i, line in enumerate(lines) if line.startswith(b"Frame,"))
            keep = lines[:axis + 1] + lines[axis + 55:axis + 55 + max_rows]
            data = b"\r\n".join(keep) + b"\r\n"
        start = data.index(b"\n") + 1   # the metadata line: its numbers are not fields
        ints, floats = text_numbers(data, start)
        seeds.append(Seed(p.name, data, "", ints, floats))
    return seeds


# -- YAML ---------------------------------------------------------------------------------------

YAML_ALPHABET = (b":", b": ", b"-", b"- ", b"[", b"]", b"{", b"}", b",", b"\n", b"  ", b"#",
                 b"&a ", b"*a", b"!!", b"|", b">", b"'", b'"', b"%", b"@", b"\t", b"?", b"~",
                 b"null", b"true", b"yes", b"0x1F", b"0o17", b"1_000", b".nan", b"-.inf",
                 b"2001-12-14", b"1e3", b"x_m", b"waypoints", b"\xff", b"\x00")


def _yaml_seed(name: str, data: bytes) -> Seed:
    ints, floats = text_numbers(data)
    return Seed(name, data, "", ints, floats)


MAX_YAML_SEED_BYTES = 600
"""PyYAML's pure-Python loader takes about 4 ms for a 560-byte mission (and the validation on
top): larger seeds would leave a mutated input no room in the 10 ms budget."""


def mission_seeds() -> list[Seed]:
    """The missions in missions/ (those up to :data:`MAX_YAML_SEED_BYTES`: all but two) and
    the replay test's."""
    paths = sorted((REPO / "missions").rglob("*.yaml")) + [REPO / "tests/data/replay_hover.yaml"]
    return [_yaml_seed(str(p.relative_to(REPO)), p.read_bytes()) for p in paths
            if p.stat().st_size <= MAX_YAML_SEED_BYTES]


def config_seeds() -> list[Seed]:
    """configs/default.yaml one top-level section at a time (``sim`` one subsection at a
    time), as a user writes an override file, and a one-line override. The whole file takes
    PyYAML's pure-Python loader about 10 ms: over the time budget by itself."""
    text = (REPO / "configs" / "default.yaml").read_text(encoding="utf-8")
    sections = re.split(r"\n(?=[a-z_]+:)", text.split("\n\n", 1)[1])
    seeds = []
    for section in sections:
        name = section.split(":", 1)[0]
        if name == "sim":
            for sub in re.split(r"\n(?=  [a-z_]+:)", section)[1:]:
                seeds.append(_yaml_seed(f"default.yaml sim.{sub.split(':')[0].strip()}",
                                        f"sim:\n{sub}\n".encode()))
            continue
        seeds.append(_yaml_seed(f"default.yaml {name}", (section + "\n").encode()))
    seeds.append(_yaml_seed("gain override", b"controller: {x: {kp_per_s: 1.4}}\n"))
    return seeds


_YAML_WILD = (b"~", b"[]", b"{}", b"!!binary aGk=", b"2001-12-14", b"yes", b"0x1F", b"0o17",
              b"1_000", b"190:20:30", b".NaN", b"-.inf", b"'x'", b"a" * 100, b"&a [*a, *a]",
              b"[1, 2, 3, 4]", b"{x_m: 1}", b"!!str 1", b"!!float 1e3", b'"\\ud800"', b"-",
              b"!!float", b"!!int", b"!!bool x", b"!!timestamp x", b"!!set {a}", b"!!null x")


def yaml_value(rng: np.random.Generator, data: bytes, seed: Seed,
               corpus: Sequence[Seed]) -> bytes:
    """A scalar replaced by another YAML type, tag or oddity (a list for a number, ...)."""
    spans = seed.floats or (Field(len(data), TEXT_INT, 0),)
    f = _pick(rng, spans)
    return data[:f.offset] + _pick(rng, _YAML_WILD) + data[f.offset + f.size:]


def yaml_nest(rng: np.random.Generator, data: bytes, seed: Seed,
              corpus: Sequence[Seed]) -> bytes:
    """A scalar replaced by a flow collection nested up to 64 deep. (Deeper ones are the
    known loader defect pinned by ``KNOWN``: PyYAML scans nesting in quadratic time and
    recurses past Python's limit near 1000.)"""
    spans = seed.floats or (Field(len(data), TEXT_INT, 0),)
    f = _pick(rng, spans)
    depth = int(rng.integers(1, 65))
    value = (b"[" * depth + b"1" + b"]" * depth if rng.random() < 0.5
             else b"{a: " * depth + b"1" + b"}" * depth)
    return data[:f.offset] + value + data[f.offset + f.size:]


# -- MCAP flight log ----------------------------------------------------------------------------

_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")
OP_HEADER, OP_METADATA, OP_MESSAGE, OP_CHANNEL, OP_SCHEMA, OP_DATA_END = 1, 12, 5, 4, 3, 15
OP_CHUNK = 6


def mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, total size) of each whole top-level record after the magic."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = _RECORD.unpack_from(data, pos)
        if length > len(data) - pos - 9:
            break
        out.append((pos, op, 9 + length))
        pos += 9 + length
    return out


def _mcap_seed(name: str, data: bytes) -> Seed:
    lengths, parts = [], []
    for pos, op, size in mcap_records(data):
        lengths.append(Field.of(pos + 1, "<Q"))
        body = pos + 9
        if op in (OP_METADATA, OP_SCHEMA, OP_CHANNEL):   # the first string's uint32 length
            lengths.append(Field.of(body + {OP_METADATA: 0, OP_SCHEMA: 2, OP_CHANNEL: 4}[op],
                                    "<I"))
        if op == OP_METADATA:                            # ... and the map's byte length
            name_len = struct.unpack_from("<I", data, body)[0]
            lengths.append(Field.of(body + 4 + name_len, "<I"))
        if op in (OP_MESSAGE, OP_METADATA):
            parts.append(Field(pos, "message" if op == OP_MESSAGE else "metadata", size))
    return Seed(name, data, "", tuple(lengths), (), tuple(parts))


def unchunked(data: bytes) -> bytes:
    """The same log with every record at the top level (the writer's ``chunked=False``
    layout), so that mutations reach single messages; the summary section is left out."""
    from io import BytesIO

    from mcap import records as R
    from mcap.data_stream import RecordBuilder
    from mcap.stream_reader import StreamReader

    out = RecordBuilder()
    keep = (R.Header, R.Schema, R.Channel, R.Message, R.Metadata, R.Attachment)
    for rec in StreamReader(BytesIO(data), emit_chunks=False).records:
        if isinstance(rec, keep):
            rec.write(out)
    R.DataEnd(0).write(out)
    R.Footer(0, 0, 0).write(out)
    return data[:8] + out.end() + data[:8]


def flight_log_seeds(head_records: int = 40, window: int = 15) -> list[Seed]:
    """Excerpts of the recorded hover flight, each a log the writer could have left: its
    first records (header, then channels and messages as they came: a log cut by a crash),
    the same with a window of mid-flight messages and the closed log's tail (data end,
    summary section, footer), and the start with the tail only. The whole 1.9 MB log takes
    about 70 ms to read: the per-input budget is for inputs of a few kB."""
    raw = FLIGHT_LOG.read_bytes()
    data = unchunked(raw)
    recs = mcap_records(data)
    head_end = recs[head_records][0]
    mid = next(i for i, r in enumerate(recs) if r[0] > len(data) // 2 and r[1] == OP_MESSAGE)
    mid_span = data[recs[mid][0]:recs[mid + window][0]]
    data_end = next(r[0] for r in recs if r[1] == OP_DATA_END)
    tail = data[data_end:]
    head = data[:head_end]
    chunks = [r for r in mcap_records(raw) if r[1] == OP_CHUNK]
    first_chunk_end = chunks[0][0] + chunks[0][2] if chunks else len(raw)
    return [_mcap_seed("replay_hover.mcap: first records (cut)", head),
            _mcap_seed("replay_hover.mcap: start, mid-flight, closed", head + mid_span + tail),
            _mcap_seed("replay_hover.mcap: start, closed", head + tail),
            _mcap_seed("replay_hover.mcap: zstd chunked, first chunk", raw[:first_chunk_end])]


def _record(op: int, body: bytes) -> bytes:
    return _RECORD.pack(op, len(body)) + body


def _mcap_str(s: str | bytes) -> bytes:
    raw = s.encode("utf-8", "surrogatepass") if isinstance(s, str) else s
    return struct.pack("<I", len(raw)) + raw


_HUGE_INT = "9" * 5000
_DEEP = ("[" * 10_000 + "]" * 10_000, "[" * 990 + "]" * 990, "[" * 40 + "]" * 40,
         '{"a":' * 33 + "1" + "}" * 33)
_JSON_WILD: tuple = (None, True, False, -1, 0, 2**64, -(2**63) - 1, 1e308, "", "x", "!!!",
                     "host:notaport", "::1:99999", "127.0.0.1:-1", "127.0.0.1:", ":1",
                     "127.0.0.1: 40000", "127.0.0.1:4\u0660", "AAAA=", "A", "\ud800", [],
                     {}, [1, 2], {"a": 1}, "rx", "tx", "up")
_JSON_RAW = ("NaN", "Infinity", "-Infinity", "1e999", _HUGE_INT, "1" + "0" * 400, *_DEEP)
_PLACEHOLDER = "\x00fuzz-raw\x00"


def _wild(rng: np.random.Generator) -> tuple[object, str | None]:
    """(a JSON value, or a raw JSON text that replaces it when it must be written raw)."""
    if rng.random() < 0.3:
        return _PLACEHOLDER, _pick(rng, _JSON_RAW)
    return _pick(rng, _JSON_WILD), None


def _dumps(value: object, raw: str | None) -> bytes:
    text = json.dumps(value, ensure_ascii=False)
    if raw is not None:
        text = text.replace(json.dumps(_PLACEHOLDER, ensure_ascii=False), raw)
    return text.encode("utf-8", "surrogatepass")


def _edit(rng: np.random.Generator, obj: object) -> tuple[object, str | None]:
    """``obj`` with one of its values (at any depth), or itself, replaced or deleted."""
    value, raw = _wild(rng)
    paths: list[tuple] = [()]
    stack: list[tuple[tuple, object]] = [((), obj)]
    while stack:
        path, v = stack.pop()
        items = (v.items() if isinstance(v, dict) else enumerate(v) if isinstance(v, list)
                 else ())
        for k, x in items:
            paths.append((*path, k))
            stack.append(((*path, k), x))
    path = _pick(rng, paths)
    if not path:
        return value, raw
    parent = obj
    for k in path[:-1]:
        parent = parent[k]  # type: ignore[index]
    if rng.random() < 0.15 and isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent[path[-1]] = value  # type: ignore[index]
    return obj, raw


def mcap_json(rng: np.random.Generator, data: bytes, seed: Seed,
              corpus: Sequence[Seed]) -> bytes:
    """One message's JSON payload, or one header field (config, mission, meta and its
    mission text), with a value changed to another type, an odd string (a peer without a
    port, text that is not base64), NaN, a 5000-digit number or nesting 33 to 10 000
    deep; the record re-framed, so it is whole and well-formed MCAP."""
    return _mcap_json_part(rng, data, _pick(rng, seed.parts)) if seed.parts else data


def mcap_header(rng: np.random.Generator, data: bytes, seed: Seed,
                corpus: Sequence[Seed]) -> bytes:
    """As :func:`mcap_json`, on the header record (config, mission, meta) only."""
    heads = [p for p in seed.parts if p.fmt == "metadata"]
    return _mcap_json_part(rng, data, heads[0]) if heads else data


def _mcap_json_part(rng: np.random.Generator, data: bytes, part: Field) -> bytes:
    body = data[part.offset + 9:part.offset + part.size]
    if part.fmt == "message":
        head, payload = body[:_MESSAGE.size], body[_MESSAGE.size:]
        obj, raw = _edit(rng, json.loads(payload))
        new = _record(OP_MESSAGE, head + _dumps(obj, raw))
    else:
        n = struct.unpack_from("<I", body, 0)[0]
        name, o = body[4:4 + n], 8 + n
        entries = {}
        while o < len(body):
            k = struct.unpack_from("<I", body, o)[0]
            key = body[o + 4:o + 4 + k].decode()
            o += 4 + k
            v = struct.unpack_from("<I", body, o)[0]
            entries[key] = body[o + 4:o + 4 + v].decode()
            o += 4 + v
        key = _pick(rng, sorted(entries))
        if key == "format":
            entries[key] = str(_wild(rng)[0])
        else:
            field = json.loads(entries[key])
            if key == "meta" and isinstance(field, dict) and rng.random() < 0.4:
                field["mission_text"] = _mission_text_variant(rng, field.get("mission_text"))
                obj, raw = field, None
            else:
                obj, raw = _edit(rng, field)
            entries[key] = _dumps(obj, raw).decode("utf-8", "surrogatepass")
        mapping = b"".join(_mcap_str(k) + _mcap_str(v) for k, v in entries.items())
        new = _record(OP_METADATA, _mcap_str(name) + struct.pack("<I", len(mapping)) + mapping)
    return data[:part.offset] + new + data[part.offset + part.size:]


def _mission_text_variant(rng: np.random.Generator, text: object) -> object:
    if not isinstance(text, str) or rng.random() < 0.2:
        return _wild(rng)[0]
    data = text.encode()
    seed = _yaml_seed("mission_text", data)
    mutator = _pick(rng, (yaml_value, yaml_nest))
    return mutator(rng, data, seed, [seed]).decode("utf-8", "surrogatepass")


def mcap_packet(rng: np.random.Generator, data: bytes, seed: Seed,
                corpus: Sequence[Seed]) -> bytes:
    """A raw-packet message (what replay feeds the pipeline) with its datagram's bytes
    flipped, cut or swapped: base64 kept valid, so the damage is in the packet, not the log."""
    packets = [p for p in seed.parts if p.fmt == "message"
               and b'"data":' in data[p.offset:p.offset + p.size]]
    if not packets:
        return data
    part = _pick(rng, packets)
    body = data[part.offset + 9:part.offset + part.size]
    head, payload = body[:_MESSAGE.size], json.loads(body[_MESSAGE.size:])
    raw = bytearray(base64.b64decode(payload["data"]))
    if raw and rng.random() < 0.5:
        for _ in range(int(rng.integers(1, 9))):
            raw[int(rng.integers(len(raw)))] ^= 1 << int(rng.integers(8))
    else:
        raw = raw[:int(rng.integers(len(raw) + 1))]
    payload["data"] = base64.b64encode(bytes(raw)).decode()
    new = _record(OP_MESSAGE, head + json.dumps(payload).encode())
    return data[:part.offset] + new + data[part.offset + part.size:]


def flight_log_mutators() -> dict[str, Mutator]:
    return {"json": mcap_json, "header": mcap_header, "packet": mcap_packet}


def finite_floats(value: object, path: str = "") -> Iterator[tuple[str, float]]:
    """Every float in nested dicts, lists, tuples and dataclasses that is not finite."""
    stack = [(path, value)]
    while stack:
        p, v = stack.pop()
        if isinstance(v, float):
            if not math.isfinite(v):
                yield p, v
        elif isinstance(v, dict):
            stack.extend((f"{p}.{k}", x) for k, x in v.items())
        elif isinstance(v, (list, tuple)):
            stack.extend((f"{p}[{i}]", x) for i, x in enumerate(v))
        elif hasattr(v, "__dataclass_fields__"):
            stack.extend((f"{p}.{k}", getattr(v, k)) for k in v.__dataclass_fields__)
