"""NatNet codec tests against real Motive 2.1 / NatNet 3.0 traffic (python_natnet test data,
BSD-3-Clause, see tests/fixtures/natnet-motive-2.1/LICENSE-python_natnet) and OptiTrack's own
SampleClient printout of the same session, plus hand-built frames for the other versions."""

from __future__ import annotations

import ast
import dataclasses
import re
import struct
import subprocess
import sys
from collections.abc import Iterator
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import numpy as np
import pytest

from mocapnav.codecs import natnet as N
from mocapnav.codecs.natnet import NatNetError
from mocapnav.errors import CodecError

from helpers import pcapng

FIXTURES = Path(__file__).parents[1] / "fixtures" / "natnet-motive-2.1"
CLOCK_HZ = 3312787
ENCODABLE = [(3, 0), (3, 1), (4, 0), (4, 1)]
DECODABLE = [(2, 0), (2, 2), (2, 5), (2, 6), (2, 8), (2, 10), (2, 12), *ENCODABLE, (4, 2)]


def fixture(name: str) -> bytes:
    return (FIXTURES / name).read_bytes()


def i32(value: int) -> bytes:
    return struct.pack("<i", value)


def f32(value: float) -> float:
    """The float32 nearest to value, as the wire carries it."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def message(message_id: int, payload: bytes) -> bytes:
    return struct.pack("<HH", message_id, len(payload)) + payload


@pytest.fixture(scope="module")
def traffic() -> list:
    return list(pcapng().read_udp(FIXTURES / "traffic.pcapng"))


def _hand_decode(label: str) -> object:
    """A value from HAND_DECODE_mocapframe_packet_v3.txt: the text after '= ' on the line
    whose description starts with label."""
    for line in (FIXTURES / "HAND_DECODE_mocapframe_packet_v3.txt").read_text().splitlines():
        match = re.match(r"\s*\d+\.\.\s*\d+\s+[0-9a-f]+\s+\S+\s+(.*?) = (.*)$", line)
        if match and match.group(1).strip().startswith(label):
            return ast.literal_eval(
                match.group(2).split()[0] if "(" not in match.group(2) else match.group(2)
            )
    raise KeyError(label)


# --------------------------------------------------------------------------- real fixtures


def test_serverinfo_fixture() -> None:
    info = N.decode(fixture("serverinfo_packet_v3.bin"))
    assert info == N.ServerInfo(
        app_name="Motive",
        app_version=(2, 1, 0, 0),
        natnet_version=(3, 0, 0, 0),
        clock_hz=3312787,
        data_port=1511,
        is_multicast=True,
        multicast_group="239.255.42.99",
    )
    assert info.version == (3, 0)


def test_serverinfo_reencodes_except_garbage_after_the_name() -> None:
    """Motive leaves old buffer bytes after the name's NUL; we write zeros there instead."""
    raw = fixture("serverinfo_packet_v3.bin")
    nul = raw.index(b"\0", 4)
    assert any(raw[nul:260])  # the garbage really is there
    expected = raw[:nul] + bytes(260 - nul) + raw[260:]
    assert N.encode(N.decode(raw)) == expected


def test_modeldef_fixture_names_rigid_body_2_racequad() -> None:
    raw = fixture("modeldef_packet_v3.bin")
    model = N.decode(raw, (3, 0))
    (body,) = model.rigid_bodies
    assert (body.name, body.id, body.parent_id, body.offset_m) == (
        "RaceQuad",
        2,
        -1,
        (0.0, 0.0, 0.0),
    )
    assert len(body.marker_offsets_m) == 5 and body.marker_labels == (0,) * 5
    assert body.marker_names == ()  # names arrive with 4.0
    sets = [d for d in model.datasets if isinstance(d, N.MarkerSetDescription)]
    assert sets == [
        N.MarkerSetDescription("RaceQuad", tuple(f"Marker{i}" for i in range(1, 6))),
        N.MarkerSetDescription("all", tuple(f"RaceQuad_{i}" for i in range(1, 6))),
    ]
    assert N.encode(model, (3, 0)) == raw


def test_frame_fixture_matches_hand_decode() -> None:
    frame = N.decode(fixture("mocapframe_packet_v3.bin"), (3, 0))
    assert frame.frame_number == _hand_decode("frame number") == 162734
    (body,) = frame.rigid_bodies
    assert body.id == _hand_decode("RB id") == 2
    assert body.p_mc_m == _hand_decode("RB pos x,y,z")
    assert body.q_mc_xyzw == _hand_decode("RB quat qx,qy,qz,qw")
    assert body.mean_error_m == _hand_decode("RB mean marker error")
    assert body.params == _hand_decode("RB params") and body.tracking_valid
    # the values the fixtures README states
    assert body.p_mc_m == pytest.approx((0.17445, 1.44713, -0.73430), abs=5e-6)
    assert body.q_mc_xyzw == pytest.approx((-0.05459, 0.50995, 0.04370, -0.85736), abs=5e-6)
    assert frame.n_unlabeled_markers == 5 and frame.n_labeled_markers == 6
    assert frame.timestamp_s == _hand_decode("timestamp") == pytest.approx(1356.1167, abs=1e-4)
    assert frame.mid_exposure_ticks == _hand_decode("camera mid-exposure")
    assert frame.data_received_ticks == _hand_decode("camera data received")
    assert frame.transmit_ticks == _hand_decode("transmit")
    assert (frame.timecode, frame.timecode_subframe, frame.params) == (0, 0, 0)
    assert frame.precision_timestamp is None
    assert not frame.is_recording and not frame.tracked_models_changed


def _strip_markers_v30(raw: bytes) -> bytes:
    """The same 3.0 frame with its (legacy and labelled) markers cut out, by byte offsets."""
    (o,) = struct.unpack_from("<i", raw, 8)
    assert o == 0  # no marker sets in these captures
    (n_legacy,) = struct.unpack_from("<i", raw, 12)
    legacy_end = 16 + 12 * n_legacy
    (n_bodies,) = struct.unpack_from("<i", raw, legacy_end)
    skeletons = legacy_end + 4 + 38 * n_bodies
    assert struct.unpack_from("<i", raw, skeletons) == (0,)
    (n_labeled,) = struct.unpack_from("<i", raw, skeletons + 4)
    labeled_end = skeletons + 8 + 26 * n_labeled
    payload = raw[4:12] + i32(0) + raw[legacy_end : skeletons + 4] + i32(0) + raw[labeled_end:]
    return message(7, payload)


def test_frame_fixture_reencodes_byte_exact_without_markers() -> None:
    raw = fixture("mocapframe_packet_v3.bin")
    frame = N.decode(raw, (3, 0))
    with pytest.raises(NatNetError, match="markers"):
        N.encode(frame, (3, 0))  # the codec keeps only marker counts
    bare = dataclasses.replace(frame, n_unlabeled_markers=0, n_labeled_markers=0)
    assert N.encode(bare, (3, 0)) == _strip_markers_v30(raw)


def test_occluded_frame_keeps_its_tracking_valid_flag() -> None:
    """Frame 269007: one of body 7's five markers is missing and one is flagged occluded, yet
    Motive still solved the body: params is 0x0001 on the wire, so tracking_valid is True."""
    raw = fixture("mocapframe_packet_occluded_v3.bin")
    frame = N.decode(raw, (3, 0))
    assert frame.frame_number == 269007
    (body,) = frame.rigid_bodies
    assert body.id == 7
    params_offset = raw.index(struct.pack("<i", 7), 150) + 4 + 28 + 4
    assert struct.unpack_from("<H", raw, params_offset) == (body.params,) == (1,)
    assert body.tracking_valid is True
    assert (frame.n_unlabeled_markers, frame.n_labeled_markers) == (0, 4)
    assert frame.timestamp_s == pytest.approx(8966.9)
    lost = dataclasses.replace(body, params=0)
    assert lost.tracking_valid is False
    bare = dataclasses.replace(frame, rigid_bodies=(lost,), n_labeled_markers=0)
    assert N.decode(N.encode(bare, (3, 0)), (3, 0)).rigid_bodies[0].tracking_valid is False


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("connect_packet_v3.bin", N.Connect("NatNetLib", (3, 0, 0, 0), (3, 0, 0, 0))),
        ("discovery_packet_v3.bin", N.Discovery("NatNetLib", (3, 0, 0, 0), (3, 0, 0, 0))),
        ("requestmodeldef_packet_v3.bin", N.RequestModelDef()),
        ("echorequest_packet_v3.bin", N.EchoRequest(278554190)),
        ("echoresponse_packet_v3.bin", N.EchoResponse(278554190, 1416498545924)),
    ],
)
def test_control_fixtures_decode_and_reencode_exactly(name: str, expected: object) -> None:
    raw = fixture(name)
    assert N.decode(raw) == expected
    assert N.encode(expected) == raw


# --------------------------------------------------------------------------- the whole session


def _sample_client_frames() -> dict[int, dict[str, object]]:
    """OptiTrack SampleClient's printout, one dict of printed strings per FrameID."""
    text = (FIXTURES / "SampleClient_output.txt").read_text()
    frames = {}
    for block in re.split(r"^FrameID : ", text, flags=re.MULTILINE)[1:]:
        lines = block.splitlines()
        frame: dict[str, object] = {
            "timestamp": re.search(r"^Timestamp : (\S+)", block, re.MULTILINE)[1]
        }
        frame["software"] = re.search(
            r"^Software latency : (\S+) milliseconds", block, re.MULTILINE
        )[1]
        frame["system"] = re.search(r"^System latency : (\S+) milliseconds", block, re.MULTILINE)[1]
        frame["timecode"] = re.search(r"^Timecode : (\S+)", block, re.MULTILINE)[1]
        frame["other"] = int(re.search(r"^Other Markers \[Count=(\d+)\]", block, re.MULTILINE)[1])
        frame["labeled"] = int(
            re.search(r"^Labeled Markers \[Count=(\d+)\]", block, re.MULTILINE)[1]
        )
        bodies = []
        for i, line in enumerate(lines):
            head = re.match(r"Rigid Body \[ID=(\d+)\s+Error=(\S+)\s+Valid=(\d)\]", line)
            if head:
                values = lines[i + 2].split()
                bodies.append((int(head[1]), head[2], head[3] == "1", values))
        count = int(re.search(r"^Rigid Bodies \[Count=(\d+)\]", block, re.MULTILINE)[1])
        assert len(bodies) == count
        frames[int(lines[0])] = frame | {"bodies": bodies}
    return frames


def _timecode_text(frame: N.Frame) -> str:
    tc = frame.timecode
    hmsf = (tc >> 24 & 255, tc >> 16 & 255, tc >> 8 & 255, tc & 255)
    return ":".join(f"{v:02d}" for v in hmsf) + f".{frame.timecode_subframe}"


def _printf2(value: float) -> str:
    """C's "%.2f" as the capture's Windows runtime (2017) printed it: from 17 significant
    digits, ties away from zero. Frame 162735's timestamp 1356.125 printed as 1356.13 and frame
    162741's 1356.17499999999995 (the double nearest 1356.175) as 1356.18, where a correctly
    rounding printf gives 1356.12 and 1356.17."""
    return str(Decimal(f"{value:.17g}").quantize(Decimal("0.01"), ROUND_HALF_UP))


def test_traffic_frames_match_sample_client_printout(traffic: list) -> None:
    version = None
    frames = []
    for datagram in traffic:
        event = N.decode(datagram.payload, version)
        if isinstance(event, N.ServerInfo):
            version, clock_hz = event.version, event.clock_hz
        elif isinstance(event, N.Frame):
            assert datagram.src_port == datagram.dst_port == 1511
            frames.append(event)
    assert clock_hz == CLOCK_HZ
    numbers = [f.frame_number for f in frames]
    assert len(frames) == 518 and numbers == list(range(162734, 163252))
    printed = _sample_client_frames()
    assert len(printed) == 251 and min(printed) == 162734
    by_number = {f.frame_number: f for f in frames}
    for number, expected in printed.items():
        frame = by_number[number]
        assert _printf2(frame.timestamp_s) == expected["timestamp"], number
        assert _printf2(frame.software_latency_s(clock_hz) * 1e3) == expected["software"], number
        assert _printf2(frame.system_latency_s(clock_hz) * 1e3) == expected["system"], number
        assert _timecode_text(frame) == expected["timecode"], number
        assert frame.n_unlabeled_markers == expected["other"], number
        assert frame.n_labeled_markers == expected["labeled"], number
        got = [
            (
                b.id,
                _printf2(b.mean_error_m),
                b.tracking_valid,
                [_printf2(v) for v in (*b.p_mc_m, *b.q_mc_xyzw)],
            )
            for b in frame.rigid_bodies
        ]
        assert got == expected["bodies"], number


def test_traffic_frames_reencode_byte_exact_without_markers(traffic: list) -> None:
    frames = [d.payload for d in traffic if d.payload[:2] == b"\x07\x00"]
    for raw in frames:
        frame = N.decode(raw, (3, 0))
        bare = dataclasses.replace(frame, n_unlabeled_markers=0, n_labeled_markers=0)
        assert N.encode(bare, (3, 0)) == _strip_markers_v30(raw)


def test_traffic_control_messages(traffic: list) -> None:
    events = [N.decode(d.payload, (3, 0)) for d in traffic if d.payload[:2] != b"\x07\x00"]
    requests = [e.command for e in events if isinstance(e, N.Request)]
    assert requests[1:] == ["FrameRate", "AnalogSamplesPerMocapFrame", "TestRequest"]
    assert requests[0].startswith("service20,-1,")  # NatNetLib's own, with binary bytes
    responses = [e for e in events if isinstance(e, N.Response)]
    assert responses[1].float_value == 120.0 and responses[2].int_value == 0
    assert responses[0].int_value is None  # a 9-byte binary answer to "service20"
    (unrecognized,) = [i for i, e in enumerate(events) if isinstance(e, N.UnrecognizedRequest)]
    assert events[unrecognized - 1] == N.Request("TestRequest")
    echoes = [e for e in events if isinstance(e, N.EchoRequest | N.EchoResponse)]
    assert len(echoes) == 18
    for request, response in zip(echoes[::2], echoes[1::2], strict=True):
        assert isinstance(response, N.EchoResponse)
        assert response.client_stamp == request.client_stamp
    assert sum(isinstance(e, N.ModelDef) for e in events) == 1


def test_traffic_control_messages_reencode_exactly(traffic: list) -> None:
    for datagram in traffic:
        if datagram.payload[:2] in (b"\x07\x00", b"\x01\x00"):
            continue  # frames and SERVERINFO have their own tests
        assert N.encode(N.decode(datagram.payload, (3, 0)), (3, 0)) == datagram.payload


# --------------------------------------------------------------------------- hand-built frames

BODIES = (
    N.RigidBody(5, (0.5, -1.25, 2.0), (0.0, 0.6, 0.0, 0.8), 0.00025, 0x01),
    N.RigidBody(9, (-3.5, 0.125, 7.75), (0.5, 0.5, -0.5, 0.5), 0.0, 0x00),
)
BODIES = tuple(
    dataclasses.replace(b, q_mc_xyzw=tuple(map(f32, b.q_mc_xyzw)), mean_error_m=f32(b.mean_error_m))
    for b in BODIES
)


def _rb_record(body: N.RigidBody, version: tuple[int, int]) -> bytes:
    out = struct.pack("<i7f", body.id, *body.p_mc_m, *body.q_mc_xyzw)
    if version < (3, 0):  # rigid-body markers, then their ids and sizes (2.0+)
        out += i32(2) + struct.pack("<6f", *range(6)) + struct.pack("<2i2f", 1, 2, 0.01, 0.02)
    out += struct.pack("<f", body.mean_error_m)
    if version >= (2, 6):
        out += struct.pack("<H", body.params)
    return out


def rich_frame(version: tuple[int, int], precision: bool | None = None) -> bytes:
    """A frame with something in every section, built by hand from the layout in
    docs/protocols.md (independently of the codec's encoder)."""
    sized = version >= (4, 1)

    def section(count: int, body: bytes) -> bytes:
        return i32(count) + (i32(len(body)) if sized else b"") + body

    markers = struct.pack("<3f", 1.0, 2.0, 3.0)
    out = i32(777)
    out += section(2, b"Quad\0" + i32(2) + markers * 2 + b"all\0" + i32(3) + markers * 3)
    out += section(3, markers * 3)
    out += section(len(BODIES), b"".join(_rb_record(b, version) for b in BODIES))
    if version >= (2, 1):
        bone = dataclasses.replace(BODIES[0], id=100)
        out += section(1, i32(3) + i32(2) + _rb_record(bone, version) * 2)
    if version >= (4, 1):
        asset_rb = struct.pack("<i3f4ffh", 1, 0, 0, 0, 0, 0, 0, 1, 0.0, 1)
        asset_marker = struct.pack("<i3ffhf", 4, 1, 2, 3, 0.01, 0, 0.0)
        out += section(1, i32(11) + i32(1) + asset_rb + i32(2) + asset_marker * 2)
    if version >= (2, 3):
        labeled = struct.pack("<i3ff", 0x00050001, 1, 2, 3, 0.02)
        labeled += struct.pack("<h", 0x0A) if version >= (2, 6) else b""
        labeled += struct.pack("<f", 0.0002) if version >= (3, 0) else b""
        out += section(4, labeled * 4)
    channels = i32(2) + i32(3) + struct.pack("<3f", 1, 2, 3) + i32(1) + struct.pack("<f", 4)
    if version >= (2, 9):
        out += section(1, i32(1) + channels)
    if version >= (2, 11):
        out += section(1, i32(2) + i32(1) + i32(2) + struct.pack("<2f", 5, 6))
    if version < (3, 0):
        out += struct.pack("<f", 3.5)  # 2.x software latency
    out += struct.pack("<II", 0x01020304, 7)
    out += struct.pack("<d", 12.5) if version >= (2, 7) else struct.pack("<f", 12.5)
    if version >= (3, 0):
        out += struct.pack("<3Q", 1000, 2000, 2500)
    if version >= (4, 1) or (version == (4, 0) and precision):
        out += struct.pack("<II", 1_700_000_000, 123456)
    if version >= (2, 6):
        out += struct.pack("<H", 0x03)
    return message(7, out + i32(0))


@pytest.mark.parametrize("version", DECODABLE)
def test_rich_hand_built_frame_decodes_in_every_version(version: tuple[int, int]) -> None:
    frame = N.decode(rich_frame(version), version)
    assert frame.frame_number == 777
    expected = BODIES
    if version < (2, 6):  # no params on the wire: assume tracked
        expected = tuple(dataclasses.replace(b, params=0x01) for b in BODIES)
    assert frame.rigid_bodies == expected
    assert frame.n_unlabeled_markers == 3
    assert frame.n_labeled_markers == (4 if version >= (2, 3) else 0)
    assert (frame.timecode, frame.timecode_subframe, frame.timestamp_s) == (0x01020304, 7, 12.5)
    if version >= (3, 0):
        assert (frame.mid_exposure_ticks, frame.data_received_ticks, frame.transmit_ticks) == (
            1000,
            2000,
            2500,
        )
        assert frame.software_latency_s(1000.0) == 0.5 and frame.system_latency_s(1000.0) == 1.5
    else:
        assert (frame.mid_exposure_ticks, frame.transmit_ticks) == (0, 0)
    has_precision = version >= (4, 1)
    assert frame.precision_timestamp == ((1_700_000_000, 123456) if has_precision else None)
    assert frame.params == (0x03 if version >= (2, 6) else 0)


def test_natnet_40_frames_with_and_without_precision_timestamp() -> None:
    without = N.decode(rich_frame((4, 0), precision=False), (4, 0))
    with_it = N.decode(rich_frame((4, 0), precision=True), (4, 0))
    assert without.precision_timestamp is None
    assert with_it.precision_timestamp == (1_700_000_000, 123456)
    assert dataclasses.replace(with_it, precision_timestamp=None) == without
    for frame in (without, with_it):
        bare = dataclasses.replace(frame, n_unlabeled_markers=0, n_labeled_markers=0)
        assert N.decode(N.encode(bare, (4, 0)), (4, 0)) == bare


def test_natnet_41_frame_with_only_tail_is_not_mistaken_for_precision() -> None:
    frame = N.Frame(1, BODIES, 1.0, 1, 2, 3, precision_timestamp=(0, 0))
    raw = N.encode(frame, (4, 1))
    assert N.decode(raw, (4, 1)) == frame
    with pytest.raises(NatNetError):
        N.decode(message(7, raw[4:-14] + raw[-6:]), (4, 1))  # 4.1 requires the field


@pytest.mark.parametrize(
    ("written", "read"), [((3, 0), (4, 1)), ((4, 1), (3, 0)), ((4, 1), (4, 0)), ((3, 0), (2, 12))]
)
def test_wrong_version_is_an_error_not_garbage(
    written: tuple[int, int], read: tuple[int, int]
) -> None:
    with pytest.raises(NatNetError):
        N.decode(rich_frame(written), read)


def test_fixture_frame_read_as_41_is_an_error() -> None:
    with pytest.raises(NatNetError):
        N.decode(fixture("mocapframe_packet_v3.bin"), (4, 1))


# --------------------------------------------------------------------------- round trips


def _frames() -> Iterator[N.Frame]:
    yield N.Frame(0)
    yield N.Frame(123456, BODIES[:1], 1356.1166666666666, 10, 20, 30, 0x01020304, 5, None, 0x02)
    yield N.Frame(-5, BODIES, 0.0, 2**64 - 1, 0, 2**63, 2**32 - 1, 0, None, 0xFFFF)
    many = tuple(dataclasses.replace(BODIES[i % 2], id=i) for i in range(40))
    yield N.Frame(42, many, 99.5, 1, 2, 3, params=0x01)


@pytest.mark.parametrize("version", ENCODABLE)
def test_frame_round_trip(version: tuple[int, int]) -> None:
    for frame in _frames():
        if version >= (4, 1):
            frame = dataclasses.replace(frame, precision_timestamp=(17, 2**32 - 1))
        raw = N.encode(frame, version)
        assert N.decode(raw, version) == frame
        assert N.encode(N.decode(raw, version), version) == raw


def test_41_frame_without_precision_timestamp_writes_zeros() -> None:
    decoded = N.decode(N.encode(N.Frame(3), (4, 1)), (4, 1))
    assert decoded.precision_timestamp == (0, 0)


def _model(version: tuple[int, int]) -> N.ModelDef:
    offsets = ((0.5, 0.25, -0.125), (1.0, 2.0, 3.0))
    names = ("m1", "m2") if version >= (4, 0) else ()
    return N.ModelDef(
        (
            N.MarkerSetDescription("Quad", ("a", "b", "c")),
            N.RigidBodyDescription("Quad", 2, -1, (0.0, 0.5, 0.0), offsets, (7, 8), names),
            N.RigidBodyDescription("Bare", 3),
            N.OpaqueDescription(N.DatasetType.CAMERA, b"cam\0" + struct.pack("<7f", *range(7))),
            N.MarkerSetDescription("all", ()),
        )
    )


@pytest.mark.parametrize("version", ENCODABLE)
def test_modeldef_round_trip(version: tuple[int, int]) -> None:
    model = _model(version)
    raw = N.encode(model, version)
    assert N.decode(raw, version) == model
    assert N.encode(N.decode(raw, version), version) == raw
    assert [b.name for b in model.rigid_bodies] == ["Quad", "Bare"]


def _rb_description(name: str, rb_id: int, version: tuple[int, int], markers: int = 2) -> bytes:
    out = name.encode() + b"\0" + struct.pack("<ii3f", rb_id, -1, 0, 0, 0)
    if version >= (3, 0):
        out += i32(markers) + struct.pack(f"<{3 * markers}f", *range(3 * markers))
        out += struct.pack(f"<{markers}i", *range(markers))
    if version >= (4, 0):
        out += b"".join(f"mk{i}".encode() + b"\0" for i in range(markers))
    return out


def rich_modeldef(version: tuple[int, int]) -> tuple[bytes, list[tuple[int, bytes]]]:
    """A MODELDEF with every dataset type the version knows, and its opaque bodies."""
    skeleton = (
        b"Bob\0"
        + i32(4)
        + i32(2)
        + _rb_description("hip", 1, version)
        + _rb_description("leg", 2, version)
    )
    opaque = [(2, skeleton)]
    if version >= (3, 0):
        plate = i32(1) + b"FP-1\0" + struct.pack("<2f3f", 0.5, 0.6, 0, 0, 0)
        plate += struct.pack("<144f", *range(144)) + struct.pack("<12f", *range(12))
        plate += i32(1) + i32(0) + i32(2) + b"Fx\0Fy\0"
        device = i32(2) + b"EMG\0" + b"SN9\0" + i32(1) + i32(0) + i32(1) + b"ch0\0"
        camera = b"Cam 1\0" + struct.pack("<7f", *range(7))
        opaque += [(3, plate), (4, device), (5, camera)]
    if version >= (4, 1):
        asset = b"Prop\0" + i32(0) + i32(12) + i32(1) + _rb_description("root", 1, version)
        asset += i32(1) + b"pm1\0" + struct.pack("<i3ffh", 1, 0, 0, 0, 0.01, 0)
        opaque.append((6, asset))
    datasets = [
        (0, b"Bob\0" + i32(2) + b"x\0y\0"),
        (1, _rb_description("Drone", 5, version)),
        *opaque,
    ]
    sized = version >= (4, 1)
    payload = i32(len(datasets)) + b"".join(
        i32(kind) + (i32(len(body)) if sized else b"") + body for kind, body in datasets
    )
    return message(5, payload), opaque


@pytest.mark.parametrize("version", [(2, 10), *ENCODABLE])
def test_rich_hand_built_modeldef(version: tuple[int, int]) -> None:
    raw, opaque = rich_modeldef(version)
    model = N.decode(raw, version)
    assert model.datasets[0] == N.MarkerSetDescription("Bob", ("x", "y"))
    (drone,) = model.rigid_bodies
    assert (drone.name, drone.id) == ("Drone", 5)
    assert len(drone.marker_offsets_m) == (2 if version >= (3, 0) else 0)
    assert drone.marker_names == (("mk0", "mk1") if version >= (4, 0) else ())
    assert [(d.type, d.data) for d in model.datasets[2:]] == opaque
    if version >= (3, 0):
        assert N.encode(model, version) == raw


def test_connect_layouts_round_trip() -> None:
    v3 = N.Connect("mocapnav", (0, 1, 0, 0), (3, 1, 0, 0))
    v4 = N.Connect(
        "mocapnav", (0, 1, 0, 0), (4, 1, 0, 0), subscribed_only=True, bitstream_version=(4, 1, 0, 0)
    )
    for event, size in (
        (v3, 264),
        (v4, 269),
        (N.Connect(), 0),
        (N.Discovery("x", (1, 2, 3, 4), (3, 0, 0, 0)), 264),
    ):
        raw = N.encode(event)
        assert struct.unpack_from("<HH", raw) == (event.message_id, size)
        assert N.decode(raw) == event


def test_connect_from_the_sdk_python_sample_decodes() -> None:
    """The NatNet 4.1 SDK's Python sample sends "Ping", zeros, 4.1.0.0 at 265 and one NUL more
    than the struct: 271 bytes. The fixed layout's extra bytes are ignored."""
    payload = bytearray(271)
    payload[0:4] = b"Ping"
    payload[265:269] = bytes((4, 1, 0, 0))
    event = N.decode(message(0, bytes(payload)))
    assert event == N.Connect("Ping", (0, 0, 0, 0), (0, 0, 0, 0), False, (4, 1, 0, 0))


@pytest.mark.parametrize(
    "event",
    [
        N.ServerInfo(
            "Motive", (3, 1, 0, 0), (4, 1, 0, 0), 10_000_000, 1511, False, "255.255.255.255"
        ),
        N.ServerInfo("Old", (1, 9, 0, 0), (2, 9, 0, 0)),
        N.Request("FrameRate"),
        N.Request("Bitstream,4.0"),
        N.Request("service20,-1,\r\x08\r\udccb"),
        N.Response.from_float(120.0),
        N.Response.from_int(-7),
        N.Response.from_text("Bitstream,4.1"),
        N.Response(b""),
        N.RequestModelDef(3),
        N.RequestModelDef(),
        N.MessageString("hello from Motive"),
        N.EchoRequest(2**64 - 1),
        N.EchoResponse(1, 2),
        N.UnrecognizedRequest(b"junk"),
        N.KeepAlive(),
        N.Disconnect(),
        N.DisconnectByTimeout(),
        N.RequestFrameOfData(),
        N.UnknownMessage(4242, b"\x01\x02"),
    ],
)
def test_control_round_trip(event: object) -> None:
    raw = N.encode(event)
    assert N.decode(raw) == event
    assert N.encode(N.decode(raw)) == raw


@pytest.mark.parametrize(
    ("params", "valid"),
    [(0x0001, True), (0x0000, False), (0x0002, False), (0xFFFE, False), (0xFFFF, True)],
)
def test_tracking_valid_is_params_bit_0(params: int, valid: bool) -> None:
    body = dataclasses.replace(BODIES[0], params=params)
    assert body.tracking_valid is valid
    raw = N.encode(N.Frame(1, (body,)), (3, 0))
    assert N.decode(raw, (3, 0)).rigid_bodies[0] == body


@pytest.mark.parametrize(
    ("params", "recording", "changed"),
    [(0, False, False), (1, True, False), (2, False, True), (3, True, True), (4, False, False)],
)
def test_frame_params_bits(params: int, recording: bool, changed: bool) -> None:
    frame = N.decode(N.encode(N.Frame(1, params=params), (4, 1)), (4, 1))
    assert (frame.params, frame.is_recording, frame.tracked_models_changed) == (
        params,
        recording,
        changed,
    )


def test_response_views() -> None:
    assert N.Response.from_float(120.0).float_value == 120.0
    assert N.Response.from_int(3).int_value == 3
    assert N.Response.from_text("Bitstream,4.1").text == "Bitstream,4.1"
    assert N.Response(b"abc").float_value is None
    assert N.encode(N.Request("FrameRate")) == message(2, b"FrameRate\0")
    assert N.encode(N.RequestModelDef(3)) == message(4, i32(3))
    assert N.encode(N.KeepAlive()) == b"\x0a\x00\x00\x00"


def test_fast_constructors_match_the_dataclasses() -> None:
    assert N._new_rigid_body(*dataclasses.astuple(BODIES[0])) == BODIES[0]
    frame = N.Frame(1, BODIES, 2.0, 3, 4, 5, 6, 7, (8, 9), 10, 11, 12)
    values = [getattr(frame, f.name) for f in dataclasses.fields(N.Frame)]
    fast = N._new_frame(*values)
    assert type(fast) is N.Frame and fast == frame and repr(fast) == repr(frame)
    assert hash(fast) == hash(frame) and len(values) == 12
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.params = 0   # type: ignore[misc]


# --------------------------------------------------------------------------- errors


def _fixture_datagrams() -> list[bytes]:
    return [p.read_bytes() for p in sorted(FIXTURES.glob("*.bin"))]


def test_every_truncated_fixture_raises() -> None:
    for raw in _fixture_datagrams():
        for cut in range(len(raw)):
            with pytest.raises(NatNetError):
                N.decode(raw[:cut], (3, 0))


@pytest.mark.parametrize("version", [(2, 6), (2, 12), *ENCODABLE])
def test_shortened_frames_and_modeldefs_raise_even_with_a_consistent_header(
    version: tuple[int, int],
) -> None:
    raws = [rich_frame(version), rich_modeldef(version)[0]]
    if version == (3, 0):
        raws += [fixture("mocapframe_packet_v3.bin"), fixture("modeldef_packet_v3.bin")]
    for raw in raws:
        for cut in range(4, len(raw)):
            with pytest.raises(NatNetError):
                N.decode(message(raw[0], raw[4:cut]), version)


def test_bytes_after_the_declared_payload_are_ignored() -> None:
    for raw in _fixture_datagrams():
        assert N.decode(raw + b"\xff" * 9, (3, 0)) == N.decode(raw, (3, 0))
        assert N.decode(bytearray(raw), (3, 0)) == N.decode(memoryview(raw), (3, 0))


def test_bytes_inside_the_payload_after_the_frame_raise() -> None:
    raw = fixture("mocapframe_packet_v3.bin")
    with pytest.raises(NatNetError, match="wrong NatNet version"):
        N.decode(message(7, raw[4:] + b"\0\0"), (3, 0))
    with pytest.raises(NatNetError, match="end-of-data"):
        N.decode(raw[:-4] + i32(1), (3, 0))
    with pytest.raises(NatNetError, match="MODELDEF ends"):
        N.decode(message(5, fixture("modeldef_packet_v3.bin")[4:] + b"\0"), (3, 0))


@pytest.mark.parametrize(
    ("data", "version", "match"),
    [
        (b"", (3, 0), "shorter than the 4-byte header"),
        (b"\x07\x00\x10\x00", (3, 0), "declares 16 payload bytes"),
        (message(7, bytes(60)), None, "needs the NatNet version"),
        (message(5, i32(0)), None, "needs the NatNet version"),
        (message(7, bytes(60)), (1, 9), "unsupported NatNet version"),
        (message(7, bytes(60)), (5, 0), "unsupported NatNet version"),
        (message(7, bytes(60)), "3.0", "unsupported NatNet version|bad NatNet version"),
        (message(7, bytes(60)), (3,), "bad NatNet version"),
        (message(1, bytes(100)), None, "SERVERINFO payload of 100 bytes"),
        (message(1, b"x" * 300), None, "no terminating NUL"),
        (message(0, bytes(10)), None, "payload of 10 bytes"),
        (message(2, b"FrameRate"), None, "no terminating NUL"),
        (message(4, b"\0\0"), None, "REQUEST_MODELDEF payload of 2 bytes"),
        (message(12, bytes(4)), None, "ECHOREQUEST payload"),
        (message(13, bytes(8)), None, "ECHORESPONSE payload"),
        (message(5, i32(1) + i32(9)), (3, 0), "cannot skip MODELDEF dataset type 9"),
        (message(5, i32(1) + i32(3) + bytes(8)), (2, 10), "cannot skip MODELDEF dataset type 3"),
        (message(5, i32(-1)), (3, 0), "dataset count -1"),
        (message(7, i32(1) + i32(-2) + bytes(60)), (3, 0), "marker set count -2"),
        (
            message(7, i32(1) + i32(0) + i32(2**31 - 1) + bytes(60)),
            (3, 0),
            "unlabeled marker count",
        ),
    ],
)
def test_malformed_inputs_say_what_and_where(data: bytes, version: object, match: str) -> None:
    with pytest.raises(NatNetError, match=match):
        N.decode(data, version)


def test_error_class_is_a_codec_error() -> None:
    assert issubclass(NatNetError, CodecError) and issubclass(NatNetError, ValueError)


def test_unknown_message_is_returned_not_raised() -> None:
    assert N.decode(message(4242, b"abc")) == N.UnknownMessage(4242, b"abc")


@pytest.mark.parametrize(
    ("event", "version"),
    [
        (N.Frame(1, n_labeled_markers=3), (3, 0)),
        (N.Frame(1), (2, 12)),
        (N.Frame(1), None),
        (N.Frame(1), (7, 0)),
        (N.Frame(1, precision_timestamp=(1, 2)), (3, 1)),
        (N.Frame(2**40), (3, 0)),
        (N.Frame(1, (N.RigidBody(1, (0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),)), (3, 0)),
        (N.Frame(1, (N.RigidBody(None, (0.0,) * 3, (0.0,) * 4),)), (3, 0)),  # type: ignore
        (N.Frame(1, transmit_ticks=-1), (3, 0)),
        (N.Frame(1, precision_timestamp=(2**32, 0)), (4, 1)),
        (N.ServerInfo("x" * 256, (1, 0, 0, 0), (3, 0, 0, 0)), None),
        (N.ServerInfo("M", (1, 0, 0, 0), (3, 0, 0, 0), 1, 1511, True, "1.2.3"), None),
        (N.ServerInfo("M", (1, 0, 0, 0), (3, 0, 0, 0), 1, None, True, "1.2.3.4"), None),
        (N.ServerInfo("M", (1, 0, 0, 0), (3, 0, 0, 0), 1, 1511, True, "1.2.3.256"), None),
        (N.ServerInfo("M", (256, 0, 0, 0), (3, 0, 0, 0)), None),
        (N.Connect("x"), None),
        (N.Connect("x", (1, 0, 0, 0), (3, 0, 0, 0), subscribed_only=True), None),
        (N.Request("Frame\0Rate"), None),
        (N.RequestModelDef(2**40), None),
        (N.EchoRequest(-1), None),
        (N.MessageString("x" * 70000), None),
        (N.UnknownMessage(7, b""), None),
        (N.UnknownMessage(70000, b""), None),
        (
            N.ModelDef(
                (
                    N.RigidBodyDescription(
                        "a", 1, marker_offsets_m=((0, 0, 0),), marker_labels=(1, 2)
                    ),
                )
            ),
            (3, 0),
        ),
        (
            N.ModelDef(
                (
                    N.RigidBodyDescription(
                        "a", 1, marker_offsets_m=((0, 0, 0),), marker_names=("n",)
                    ),
                )
            ),
            (3, 0),
        ),
        (N.ModelDef((N.OpaqueDescription(1, b""),)), (3, 0)),
        (N.ModelDef(("not a description",)), (3, 0)),  # type: ignore[arg-type]
        (N.ModelDef(()), (2, 10)),
        ("not an event", None),
    ],
)
def test_unencodable_events_raise(event: object, version: object) -> None:
    with pytest.raises(NatNetError):
        N.encode(event, version)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- fuzz


def _corpus(traffic: list) -> list[bytes]:
    corpus = _fixture_datagrams() + sorted(
        {d.payload for d in traffic if d.payload[:2] != b"\x07\x00"}
    )
    corpus.append(traffic[-1].payload)
    for version in DECODABLE:
        corpus.append(rich_frame(version))
        corpus.append(rich_modeldef(version)[0])
    corpus.append(rich_frame((4, 0), precision=True))
    for version in ENCODABLE:
        corpus.append(N.encode(next(iter(_frames())), version))
        corpus.append(N.encode(_model(version), version))
    return corpus


def _mutate(rng: np.random.Generator, corpus: list[bytes]) -> bytes:
    base = corpus[int(rng.integers(len(corpus)))]
    kind = int(rng.integers(6))
    if kind == 0:  # random bytes behind a plausible header
        body = rng.integers(0, 256, int(rng.integers(0, 400)), dtype=np.uint8).tobytes()
        return message(int(rng.choice([0, 1, 2, 3, 4, 5, 7, 12, 13, 14, 100])), body)
    if kind == 1:  # truncated
        return base[: int(rng.integers(len(base) + 1))]
    if kind == 2:  # truncated, header made consistent
        cut = int(rng.integers(4, len(base) + 1)) if len(base) > 4 else 4
        return message(base[0] | base[1] << 8, base[4:cut])
    data = bytearray(base)
    if kind == 3:  # bit flips
        for _ in range(int(rng.integers(1, 9))):
            bit = int(rng.integers(len(data) * 8))
            data[bit >> 3] ^= 1 << (bit & 7)
    elif kind == 4:  # an int32 count or size overwritten with an extreme value
        if len(data) >= 8:
            at = int(rng.integers(4, len(data) - 3))
            value = int(rng.choice([-1, -(2**31), 2**31 - 1, 1, 2, 1000, 65535]))
            data[at : at + 4] = struct.pack("<i", value)
    else:  # a slice spliced from another corpus entry
        other = corpus[int(rng.integers(len(corpus)))]
        at, take = int(rng.integers(len(data) + 1)), int(rng.integers(len(other) + 1))
        data[at:] = other[:take] + data[at + take :]
    return bytes(data)


FUZZ_VERSIONS = [*DECODABLE, None, (1, 0), (5, 0), (0, 0)]


def test_fuzz_raises_only_natnet_error_and_fast_path_agrees(traffic: list) -> None:
    rng = np.random.default_rng(20240611)
    corpus = _corpus(traffic)
    decoded = failed = 0
    for _ in range(100_000):
        data = _mutate(rng, corpus)
        version = FUZZ_VERSIONS[int(rng.integers(len(FUZZ_VERSIONS)))]
        try:
            event = N.decode(data, version)
        except NatNetError:
            failed += 1
            continue
        decoded += 1
        if isinstance(event, N.Frame) and version is not None and version[0] >= 3:
            lay = N._layout(*version)
            end = 4 + struct.unpack_from("<H", data, 2)[0]
            assert repr(N._decode_frame(data, end, lay)) == repr(event)  # repr: NaN == NaN
    assert decoded > 20_000 and failed > 20_000  # both outcomes are exercised


def test_fuzz_fast_and_careful_frame_decoders_agree(traffic: list) -> None:
    """The fast 3.0+ decoder must never accept what the careful one rejects, nor miss what it
    accepts (that would silently cost speed)."""
    rng = np.random.default_rng(7)
    corpus = [c for c in _corpus(traffic) if c[:2] == b"\x07\x00"]
    for _ in range(20_000):
        data = _mutate(rng, corpus)
        version = ENCODABLE[int(rng.integers(len(ENCODABLE)))]
        if len(data) < 4 or data[:2] != b"\x07\x00":
            continue
        end = 4 + struct.unpack_from("<H", data, 2)[0]
        if end > len(data):
            continue
        lay = N._layout(*version)
        try:
            careful: object = N._decode_frame(data, end, lay)
        except NatNetError:
            careful = None
        try:
            fast: object = N._decode_frame_fast(data[:end], lay)
        except (struct.error, ValueError):
            fast = None
        assert repr(fast) == repr(careful)  # repr: NaN == NaN


# --------------------------------------------------------------------------- purity

FORBIDDEN = {"asyncio", "socket", "time", "yaml", "rich"}


def test_codec_does_not_import_forbidden_modules() -> None:
    root = Path(N.__file__)
    files = sorted(root.parent.rglob("*.py")) if root.name == "__init__.py" else [root]
    imported = set()
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module.split(".")[0])
    assert "struct" in imported and not imported & FORBIDDEN
    script = (
        "import sys; before = set(sys.modules); import mocapnav.codecs.natnet; "
        "print(' '.join(sorted(set(sys.modules) - before)))"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True
    )
    loaded = {name.split(".")[0] for name in result.stdout.split()}
    assert "mocapnav" in loaded and not loaded & FORBIDDEN


@pytest.mark.parametrize("version", [*ENCODABLE, (2, 12), None])
def test_encode_frame_of_data_is_encode_of_the_frame_byte_for_byte(version) -> None:
    """The server's per-frame path (plain values, no event objects) writes the datagram
    encode(Frame(...)) does, for every version; a version it cannot write is refused alike."""
    rng = np.random.default_rng(7)
    for n in (0, 1, 3):
        bodies = [(int(rng.integers(1, 500)), tuple(map(float, rng.normal(size=3))),
                   tuple(map(float, rng.normal(size=4))), float(rng.uniform(0, 0.01)),
                   int(rng.integers(0, 2))) for _ in range(n)]
        t, mid, rx, tx = float(rng.uniform(0, 99)), 123456789, 123456999, 123457111
        frame = N.Frame(42 + n, tuple(N.RigidBody(*b) for b in bodies), timestamp_s=t,
                        mid_exposure_ticks=mid, data_received_ticks=rx, transmit_ticks=tx)
        try:
            want: bytes | str = N.encode(frame, version)
        except NatNetError as e:
            want = str(e)
        try:
            got: bytes | str = N.encode_frame_of_data(version, 42 + n, bodies, t, mid, rx, tx)
        except NatNetError as e:
            got = str(e)
        assert got == want
        if isinstance(want, bytes):
            back = N.decode(want, version)
            assert back.rigid_bodies == tuple(N.decode(got, version).rigid_bodies)


def test_encode_frame_of_data_refuses_what_does_not_fit() -> None:
    with pytest.raises(NatNetError):
        N.encode_frame_of_data((3, 0), 2**31, [], 0.0, 0, 0, 0)       # int32 frame number
    with pytest.raises(NatNetError):
        N.encode_frame_of_data((3, 0), 1, [(1, (0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, 1)],
                               0.0, 0, 0, 0)                          # a 2-vector position
