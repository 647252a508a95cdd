"""Motive CSV takes: the sans-I/O parser and the replaying mocap source.

The fixtures in tests/fixtures/motive-csv are synthetic (see the README there) and follow
Motive 2.x/3.x's CSV export layout. Expected values are computed here independently of the
code under test: the fixture rows are read with fixed column indices, and the Y-up -> Z-up
conversion is done with a rotation matrix, not with mocapnav.core.frames.
"""

from __future__ import annotations

import asyncio
import csv
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mocapnav.adapters.motive_csv import MotiveCsvSource
from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.codecs.motive_csv import MotiveCsvError, Take, parse_take, parse_take_bytes
from mocapnav.core.estimator import CoastingEstimator, EstimatorParams
from mocapnav.core.types import Estimate, MocapFrame
from mocapnav.errors import CodecError, LinkError

from helpers import Recorder, run_virtual

FIXTURES = Path(__file__).parents[1] / "fixtures" / "motive-csv"
UNITS = {"m": "units_m.csv", "cm": "units_cm.csv", "mm": "units_mm.csv"}
RATE_HZ = 120.0
GAP = range(60, 90)                # frames of gap.csv in which the drone is not tracked
COAST_S = EstimatorParams().coast_period_s

# Motive Y-up -> world Z-up: +90 degrees about x (Motive's +y, up, becomes world +z)
_C, _S = math.cos(math.pi / 2), math.sin(math.pi / 2)
R_MC_TO_W = np.array([[1.0, 0.0, 0.0], [0.0, _C, -_S], [0.0, _S, _C]])


# -- independent reference --------------------------------------------------------------------
def fixture_rows(name: str) -> list[list[str]]:
    """The data rows of a fixture, read without the parser: everything after 'Frame,...'."""
    text = (FIXTURES / name).read_bytes().decode("utf-8-sig")
    rows = list(csv.reader(text.splitlines()))
    start = next(i for i, r in enumerate(rows) if r and r[0] == "Frame") + 1
    return [r for r in rows[start:] if r]


def cells_pose(row: list[str], first: int, per_m: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(position in metres, quaternion xyzw) from the 7 cells at ``first`` (X Y Z W X Y Z)."""
    cells = row[first:first + 7]
    if all(c == "" for c in cells):
        return None
    v = [float(c) for c in cells]
    return np.array(v[4:7]) / per_m, np.array(v[0:4])


def quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def expected_world(p_mc: np.ndarray, q_mc: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """World position, world attitude matrix and yaw (heading of the body x axis)."""
    m_w = R_MC_TO_W @ quat_matrix(q_mc) @ R_MC_TO_W.T
    return R_MC_TO_W @ p_mc, m_w, math.atan2(m_w[1, 0], m_w[0, 0])


def angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


# -- the runtime around a source ----------------------------------------------------------------
def replay(name: str, bodies: list[str] | None = None, *, up_axis: str = "y",
           stop_after_s: float | None = None, loop: bool = False,
           ) -> tuple[MotiveCsvSource, list[tuple[float, MocapFrame]], float]:
    """Play a fixture to its end (or for ``stop_after_s``) on virtual time: the source, every
    frame delivered with its delivery time, and the start time of ``run``."""

    async def main() -> tuple[MotiveCsvSource, list[tuple[float, MocapFrame]], float]:
        clock = Clock()
        await asyncio.sleep(1.25)      # the source must stamp from its own start, not zero
        src = MotiveCsvSource(FIXTURES / name, clock, bodies, up_axis=up_axis, loop=loop)
        box = Recorder(clock)
        start = clock.now_s()
        if stop_after_s is None:
            await src.run(box)
        else:
            with pytest.raises(TimeoutError):
                async with asyncio.timeout(stop_after_s):
                    await src.run(box)
        return src, box.log, start

    return run_virtual(main)  # type: ignore[return-value]


# -- parser: units, layouts, metadata -------------------------------------------------------------
def parse_fixture(name: str) -> Take:
    return parse_take_bytes((FIXTURES / name).read_bytes(), name)


def test_error_class_is_the_codecs_one() -> None:
    assert issubclass(MotiveCsvError, CodecError)


def test_one_take_in_metres_centimetres_millimetres_decodes_to_the_same_metres() -> None:
    takes = {u: parse_fixture(f) for u, f in UNITS.items()}
    ref = fixture_rows(UNITS["m"])
    for unit, take in takes.items():
        assert take.length_units == {"m": "Meters", "cm": "Centimeters", "mm": "Millimeters"}[unit]
        assert [(b.name, b.id) for b in take.rigid_bodies] == [("drone", 1), ("box", 2)]
        assert [f.frame for f in take.frames] == [int(r[0]) for r in ref]
        for f, row in zip(take.frames, ref, strict=True):
            assert f.t_take_s == float(row[1])
            for body, first, err_col in ((0, 2, 9), (1, 22, 29)):
                want = cells_pose(row, first, 1.0)
                got = f.poses[body]
                if want is None:
                    assert got is None
                    continue
                assert got is not None
                np.testing.assert_allclose(got.p_mc_m, want[0], rtol=0, atol=1e-12)
                assert got.q_mc_xyzw == tuple(want[1])
                assert got.mean_error_m == pytest.approx(float(row[err_col]), abs=1e-15)
    # the raw numbers really differ by the unit: 51.2345 cm, 512.345 mm for 0.512345 m
    assert fixture_rows(UNITS["cm"])[0][6] == "51.234500"
    assert fixture_rows(UNITS["mm"])[0][6] == "512.345000"
    assert takes["m"].frames[3].poses[0] is None        # occluded in every unit
    assert takes["mm"].frames[3].poses[1] is not None


def test_metadata_and_skipped_marker_columns() -> None:
    take = parse_fixture(UNITS["cm"])
    assert take.format_version == "1.23"
    assert take.take_name == "units_hover"
    assert take.frame_rate_hz == RATE_HZ
    assert take.units_per_m == 100.0
    assert take.metadata["Capture Start Time"] == "2024-03-14 02.15.09.412 PM"
    # "Rigid Body Marker" and "Marker" columns (drone:Marker1..3) are not rigid bodies
    assert [b.name for b in take.rigid_bodies] == ["drone", "box"]
    assert take.body_index("box") == 1
    with pytest.raises(ValueError, match="no rigid body named 'drone:Marker1'"):
        take.body_index("drone:Marker1")
    assert take.duration_s == 0.041667        # the written times, 6 decimals


def test_motive3_layout_with_bom_crlf_parent_row_and_quoted_ids() -> None:
    raw = (FIXTURES / "gap.csv").read_bytes()
    assert raw.startswith(b"\xef\xbb\xbf") and b"\r\n" in raw and b',Parent,' in raw
    take = parse_take_bytes(raw, "gap.csv")
    assert take.format_version == "1.25"
    assert [(b.name, b.id) for b in take.rigid_bodies] == [("drone", 1), ("box", 2)]
    assert len(take.frames) == 120
    tracked = [f.frame for f in take.frames if f.poses[0] is not None]
    assert tracked == [k for k in range(120) if k not in GAP]
    assert all(f.poses[1] is not None for f in take.frames)
    plain = raw[3:].replace(b"\r\n", b"\n").decode()
    assert parse_take(plain, "gap.csv") == take
    # the same take with Motive-style trailing commas everywhere, and old-Mac CR line ends
    trailing = "\n".join(line + ",," for line in plain.split("\n"))
    assert parse_take(trailing, "gap.csv").frames == take.frames
    assert parse_take(plain.replace("\n", "\r"), "gap.csv") == take


def test_range_export_with_timecode_column() -> None:
    take = parse_fixture("range_100hz.csv")
    assert take.frame_rate_hz == 100.0
    assert [f.frame for f in take.frames] == list(range(200, 210))
    assert take.frames[0].t_take_s == 2.0
    last = take.frames[-1].poses[0]
    assert last is not None
    np.testing.assert_allclose(last.p_mc_m, (0.118, 1.5, -0.309), atol=1e-12)
    assert last.mean_error_m == pytest.approx(0.00021)


# -- the source: world frame, rate, occlusion -----------------------------------------------------
def test_replayed_poses_match_the_csv_in_the_z_up_world() -> None:
    src, log, start = replay("gap.csv")
    ref = fixture_rows("gap.csv")
    assert len(log) == len(ref) == src.stats.frames
    checked = 0
    for (t_put, frame), row in zip(log, ref, strict=True):
        t_k = float(row[1])
        assert frame.frame_number == int(row[0])
        assert frame.t_s == pytest.approx(start + t_k, abs=1e-9)
        assert t_put == pytest.approx(frame.t_s, abs=1e-9)  # delivered at its capture time
        for name, first, body_id in (("drone", 2, 1), ("box", 10, 2)):
            want = cells_pose(row, first, 1.0)
            got = frame.body(name)
            if want is None:
                assert got is None      # occluded: absent, so the estimator coasts
                continue
            assert got is not None and got.tracking_valid and got.id == body_id
            p_w, m_w, yaw = expected_world(*want)
            np.testing.assert_allclose(got.p_w_m, p_w, rtol=0, atol=1e-12)
            np.testing.assert_allclose(quat_matrix(np.array(got.q_wb_xyzw)), m_w, atol=1e-9)
            assert angle_diff(got.yaw_w_rad, yaw) < 1e-9
            checked += 1
    assert checked == 2 * 120 - len(GAP)
    # Motive's heading is about its +y: the fixture turns from -0.4 rad at 0.5 rad/s
    first_drone = log[0][1].body("drone")
    assert first_drone is not None and first_drone.yaw_w_rad == pytest.approx(-0.4, abs=2e-3)
    assert src.finished.is_set() and src.passes == 1 and src.skipped == 0


def test_up_axis_z_keeps_the_exported_axes() -> None:
    _, log, _ = replay("units_m.csv", ["box"], up_axis="z")
    box = log[0][1].body("box")
    assert box is not None and log[0][1].body("drone") is None   # only the bodies asked for
    np.testing.assert_allclose(box.p_w_m, (-1.25, 0.0, 2.4), atol=1e-12)
    assert box.q_wb_xyzw == pytest.approx((0.0, 0.382683, 0.0, 0.92388))


def test_streaming_follows_the_take_times_from_the_first_exported_frame() -> None:
    src, log, start = replay("range_100hz.csv")
    assert [f.frame_number for _, f in log] == list(range(200, 210))
    # frame 200 was recorded at 2.00 s of the take: it is delivered at once, the rest at 100 Hz
    np.testing.assert_allclose([t - start for t, _ in log], np.arange(10) * 0.01, atol=1e-9)
    np.testing.assert_allclose(np.diff([f.t_s for _, f in log]), 0.01, atol=1e-9)
    assert src.finished.is_set()


def test_streaming_follows_irregular_times_not_the_nominal_rate(tmp_path: Path) -> None:
    times = [0.0, 0.01, 0.05, 0.3, 0.31]
    rows = [f"{k},{t:.6f},0,0,0,1,{k},1,0," for k, t in enumerate(times)]
    (tmp_path / "irregular.csv").write_text(MINI_HEAD + "\n".join(rows) + "\n")

    async def main() -> tuple[list[float], float]:
        clock = Clock()
        box = Recorder(clock)
        src = MotiveCsvSource(tmp_path / "irregular.csv", clock, None)
        start = clock.now_s()
        await src.run(box)
        return [t - start for t, _ in box.log], clock.now_s() - start

    delivered, total = run_virtual(main)  # type: ignore[misc]
    np.testing.assert_allclose(delivered, times, atol=1e-9)
    assert total == pytest.approx(0.31)     # stops at the last frame


def test_loop_replays_with_increasing_times_and_frame_numbers() -> None:
    src, log, start = replay("range_100hz.csv", loop=True, stop_after_s=0.255)
    frames = [f.frame_number for _, f in log]
    assert frames == list(range(200, 226))          # 2.5 plays: 200..209, 210..219, 220..225
    np.testing.assert_allclose([f.t_s - start for _, f in log], np.arange(26) * 0.01, atol=1e-9)
    assert src.passes == 2 and not src.finished.is_set()


def test_a_late_replay_skips_overtaken_frames_instead_of_bursting() -> None:
    async def main() -> tuple[MotiveCsvSource, list[tuple[float, MocapFrame]]]:
        clock = Clock()
        src = MotiveCsvSource(FIXTURES / "range_100hz.csv", clock, None)
        box = Recorder(clock)
        task = asyncio.create_task(src.run(box))
        await asyncio.sleep(0.005)
        asyncio.get_running_loop().advance(0.03)   # the process stalls for 30 ms
        await task
        return src, box.log

    src, log = run_virtual(main)  # type: ignore[misc]
    # at 35 ms frames 201 (10 ms) and 202 (20 ms) are overtaken by 203 (30 ms): only 203 goes,
    # stamped with its capture time
    assert [f.frame_number for _, f in log] == [200, 203, *range(204, 210)]
    assert log[1][0] == pytest.approx(0.035) and log[1][1].t_s == pytest.approx(0.03)
    assert src.skipped == 2 and src.stats.frames == 8


def test_occluded_rows_make_the_estimator_coast() -> None:
    """The flight's estimate loop (runtime/flight.py) over the replay of gap.csv."""
    params = EstimatorParams()

    async def main() -> tuple[list[tuple[float, Estimate]], float]:
        clock = Clock()
        frames: Mailbox[MocapFrame] = Mailbox("frames")
        est = CoastingEstimator(params)
        out: list[tuple[float, Estimate]] = []

        async def estimate() -> None:
            seen = 0
            while True:
                if await frames.wait_newer(seen, params.coast_period_s):
                    seen = frames.version
                    frame = frames.value
                    assert frame is not None
                    body = frame.body("drone")
                    if body is not None:
                        z = (*body.p_w_m, body.yaw_w_rad)
                        out.append((clock.now_s(), est.measurement(frame.t_s, z)))
                        continue
                e = est.poll(clock.now_s())
                if e is not None:
                    out.append((clock.now_s(), e))

        src = MotiveCsvSource(FIXTURES / "gap.csv", clock, ["drone", "box"])
        start = clock.now_s()
        async with asyncio.TaskGroup() as tg:
            tg.create_task(src.run(frames))
            est_task = tg.create_task(estimate())
            await src.finished.wait()
            await asyncio.sleep(0)          # let the estimator take the last frame
            est_task.cancel()
        return out, start

    out, start = run_virtual(main)  # type: ignore[misc]
    ref = fixture_rows("gap.csv")
    t_of = {int(r[0]): start + float(r[1]) for r in ref}
    measured = [e for _, e in out if not e.coasting]
    coasted = [(t, e) for t, e in out if e.coasting]

    # every tracked row was fused at its capture time, and nothing else was
    assert [e.t_s for e in measured] == pytest.approx(
        [t_of[k] for k in range(120) if k not in GAP], abs=1e-9)
    # coasting happens only across the gap, published every coasting period
    t_lost, t_back = t_of[GAP.start - 1], t_of[GAP.stop]
    frame_dt = 1.0 / RATE_HZ
    times = [e.t_s for _, e in coasted]
    assert all(t_lost < t < t_back for t in times)
    assert all(t_pub == pytest.approx(e.t_s) for t_pub, e in coasted)
    assert COAST_S < times[0] - t_lost <= COAST_S + frame_dt + 1e-9
    gaps = np.diff(times)
    assert np.all(gaps >= COAST_S - 1e-9) and np.all(gaps <= COAST_S + frame_dt + 1e-9)
    assert t_back - times[-1] <= COAST_S + frame_dt + 1e-9
    assert len(coasted) == 7
    # the predictions follow the hidden straight line (the fixture's motion is linear)
    before = cells_pose(ref[GAP.start - 1], 2, 1.0)
    after = cells_pose(ref[GAP.stop], 2, 1.0)
    assert before is not None and after is not None
    p0, p1 = R_MC_TO_W @ before[0], R_MC_TO_W @ after[0]
    worst = 0.0
    for _, e in coasted:
        s = (e.t_s - t_lost) / (t_back - t_lost)
        worst = max(worst, float(np.max(np.abs(np.array(e.p_w_m) - (p0 + s * (p1 - p0))))))
    assert worst < 0.01, worst
    # and grow less certain as the gap goes on
    last_seen = next(e for e in reversed(measured) if e.t_s <= t_lost + 1e-9)
    variances = [last_seen.var_p_m2[0]] + [e.var_p_m2[0] for _, e in coasted]
    assert np.all(np.diff(variances) > 0)
    # tracking resumes with a measurement at the first row after the gap
    back = next(e for e in measured if e.t_s > t_lost + 1e-6)
    assert back.t_s == pytest.approx(t_back)
    np.testing.assert_allclose(back.p_w_m, p1, atol=0.005)


def test_source_argument_errors(tmp_path: Path) -> None:
    async def main() -> None:
        clock = Clock()
        path = FIXTURES / "units_m.csv"
        with pytest.raises(MotiveCsvError, match=r"no rigid body named 'drone2'.*'drone', 'box'"):
            MotiveCsvSource(path, clock, ["drone2"])
        with pytest.raises(ValueError, match="up_axis"):
            MotiveCsvSource(path, clock, None, up_axis="x")
        with pytest.raises(TypeError, match="string"):
            MotiveCsvSource(path, clock, "drone")
        with pytest.raises(ValueError, match="empty"):
            MotiveCsvSource(path, clock, [])
        with pytest.raises(LinkError, match="cannot read"):
            MotiveCsvSource(tmp_path / "missing.csv", clock, None)
        (tmp_path / "bad.csv").write_bytes(b"Format Version,1.23\n\xff\n")
        with pytest.raises(MotiveCsvError, match=r"bad.csv:2: .*UTF-8"):
            MotiveCsvSource(tmp_path / "bad.csv", clock, None)

    run_virtual(main)


# -- parser errors --------------------------------------------------------------------------------
MINI_HEAD = (
    "Format Version,1.23,Take Name,mini,Capture Frame Rate,120.000000,Export Frame Rate,"
    "120.000000,Rotation Type,Quaternion,Length Units,Meters,Coordinate Space,Global\n"
    "\n"
    ",Type" + ",Rigid Body" * 8 + "\n"
    ",Name" + ",drone" * 8 + "\n"
    ",ID" + ",1" * 8 + "\n"
    ",," + "Rotation," * 4 + "Position," * 3 + "Mean Marker Error\n"
    "Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,\n"
)
MINI_ROWS = [
    "0,0.000000,0.000000,0.000000,0.000000,1.000000,0.100000,1.000000,0.200000,0.000100",
    "1,0.008333,0.000000,0.000000,0.000000,1.000000,0.101000,1.000000,0.200000,0.000100",
    "2,0.016667,0.000000,0.000000,0.000000,1.000000,0.102000,1.000000,0.200000,0.000100",
]
MINI = MINI_HEAD + "\n".join(MINI_ROWS) + "\n"
FIRST_ROW_LINE = 8


def edit_line(n: int, new: str | Callable[[str], str]) -> str:
    lines = MINI.split("\n")
    lines[n - 1] = new(lines[n - 1]) if callable(new) else new
    return "\n".join(lines)


def test_the_mini_take_parses() -> None:
    take = parse_take(MINI, "take.csv")
    assert len(take.frames) == 3 and take.frames[2].poses[0] is not None
    assert take.frames[2].poses[0].p_mc_m == pytest.approx((0.102, 1.0, 0.2))


def _cell_edit(col: int, value: str) -> Callable[[str], str]:
    def edit(line: str) -> str:
        cells = line.split(",")
        cells[col] = value
        return ",".join(cells)
    return edit


ERRORS = [
    # (id, text, line, expected words)
    ("not-motive", "x,y\n1,2\n", 1, "expected the Motive header 'Format Version"),
    ("header-disabled", "\n".join(MINI_ROWS), 1, "'Header information' enabled"),
    ("empty", "", 1, "the file is empty"),
    ("no-type-row", edit_line(3, ",Kind" + ",Rigid Body" * 8), 7, "',Type,...' header row"),
    ("no-field-row", MINI.replace(",,Rotation,", ",Field,Rotation,"), 7, "',,Rotation,"),
    ("no-axis-row", MINI.replace("Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,\n", ""), FIRST_ROW_LINE - 1,
     "or the axis row 'Frame,Time (Seconds)"),
    ("axis-row-time", edit_line(7, "Frame,Seconds,X,Y,Z,W,X,Y,Z,"), 7, "'Time (Seconds)'"),
    ("missing-w", edit_line(7, "Frame,Time (Seconds),X,Y,Z,Q,X,Y,Z,"), 7,
     "rigid body 'drone': expected columns Rotation W"),
    ("euler", MINI.replace("Rotation Type,Quaternion", "Rotation Type,XYZ"), 1,
     "re-export with Rotation Type Quaternion"),
    ("euler-no-key", MINI.replace("Rotation Type,Quaternion,", "").replace(
        "Z,W,X", "Z,,X"), 7, "re-export with Rotation Type Quaternion"),
    ("units", MINI.replace("Length Units,Meters", "Length Units,Inches"), 1,
     "Length Units: expected Meters, Centimeters or Millimeters, got 'Inches'"),
    ("local", MINI.replace("Coordinate Space,Global", "Coordinate Space,Local"), 1,
     "re-export with Coordinate Space Global"),
    ("rate", MINI.replace("Export Frame Rate,120.000000", "Export Frame Rate,fast"), 1,
     "Export Frame Rate: expected a positive number"),
    ("no-rate", MINI.replace("Capture Frame Rate,120.000000,Export Frame Rate,120.000000,", ""),
     1, "expected 'Export Frame Rate' or 'Capture Frame Rate'"),
    ("no-bodies", MINI.replace("Rigid Body", "Marker"), None, "no Rigid Body columns"),
    ("dup-column", edit_line(7, "Frame,Time (Seconds),X,Y,Z,W,X,X,Z,"), None,
     "second Position X column"),
    ("short-row", edit_line(9, MINI_ROWS[1].rsplit(",", 1)[0]), 9,
     "expected 10 columns as in the header, got 9"),
    ("long-row", edit_line(10, MINI_ROWS[2] + ",0.5"), 10,
     "expected 10 columns as in the header, got 11"),
    ("not-a-number", edit_line(9, _cell_edit(6, "abc")), 9,
     "column 7 (drone Position X): expected a number, got 'abc'"),
    ("nan", edit_line(8, _cell_edit(3, "nan")), 8,
     "column 4 (drone Rotation Y): expected a finite number"),
    ("bad-time", edit_line(10, _cell_edit(1, "0.01s")), 10, "column 2 (Time (Seconds))"),
    ("bad-frame", edit_line(9, _cell_edit(0, "-1")), 9, "column 1 (Frame): expected a frame"),
    ("bad-error", edit_line(9, _cell_edit(9, "x")), 9, "(drone mean error)"),
    ("partial", edit_line(9, _cell_edit(2, "")).replace(",0.101000,", ",,"), 9,
     "2 of 7 pose cells are empty"),
    ("time-back", edit_line(10, _cell_edit(1, "0.001")), 10, "goes back"),
    ("not-unit", edit_line(8, _cell_edit(5, "0.5")), 8, "expected a unit quaternion"),
    ("no-frames", MINI_HEAD, 7, "expected frame rows after the axis row"),
    ("csv-quote", edit_line(9, 'x"' + MINI_ROWS[1]), 9, "column 1 (Frame)"),
]


@pytest.mark.parametrize(("text", "line", "words"), [e[1:] for e in ERRORS],
                         ids=[e[0] for e in ERRORS])
def test_errors_name_the_file_the_line_and_the_expectation(
        text: str, line: int | None, words: str) -> None:
    with pytest.raises(MotiveCsvError) as info:
        parse_take(text, "take.csv")
    msg = str(info.value)
    assert msg.startswith(f"take.csv:{line}: " if line is not None else "take.csv: "), msg
    assert words in msg, msg


def test_bytes_errors() -> None:
    with pytest.raises(MotiveCsvError, match=r"^t.csv:9: byte offset \d+: expected UTF-8"):
        parse_take_bytes(MINI.encode().replace(b"0.101000", b"0.1\xe9"), "t.csv")
    with pytest.raises(MotiveCsvError, match="expected bytes"):
        parse_take_bytes("text", "t.csv")  # type: ignore[arg-type]
    with pytest.raises(MotiveCsvError, match="expected text"):
        parse_take(MINI.encode(), "t.csv")  # type: ignore[arg-type]


def test_tolerated_variations() -> None:
    take = parse_take(MINI, "take.csv")
    # blank lines between rows, whitespace around cells, an unknown labelled header row,
    # unknown metadata keys and a trailing empty column of commas
    varied = (MINI.replace("Frame,Time", ",Quality,a,b\nFrame,Time")
              .replace("Take Name,mini", "Take Name,mini,Future Key,42")
              .replace(MINI_ROWS[1], "\n" + MINI_ROWS[1].replace(",", " , ") + ",,\n"))
    assert parse_take(varied, "take.csv").frames == take.frames
    # the ID row is optional, a non-numeric ID gives -1
    no_id = parse_take(MINI.replace(",ID" + ",1" * 8 + "\n", ""), "take.csv")
    assert no_id.rigid_bodies[0].id == -1 and no_id.frames == take.frames
    # a take without Length Units (older exports) is in metres; no Rotation Type but W: fine
    bare = parse_take(MINI.replace("Length Units,Meters,", "").replace(
        "Rotation Type,Quaternion,", ""), "take.csv")
    assert bare.units_per_m == 1.0 and bare.frames == take.frames
    # the mean-error column is optional, and an empty mean error is None
    quiet = parse_take(edit_line(8, _cell_edit(9, "")), "take.csv")
    assert quiet.frames[0].poses[0] is not None and quiet.frames[0].poses[0].mean_error_m is None


# -- fuzz -----------------------------------------------------------------------------------------
ALPHABET = [*',\n\r"\t 0123456789.-eEnaXYZWFrmType\ufeff\x00\u00e9',
            "Rigid Body", "Rotation", "Position", "Frame", "Time (Seconds)", ",,,,", "\n\n"]


def _mutate(rng: np.random.Generator, text: str) -> str:
    kind = int(rng.integers(6))
    if kind == 0:                                   # truncated
        return text[: int(rng.integers(0, len(text) + 1))]
    buf = list(text)
    for _ in range(int(rng.integers(1, 6))):
        pos = int(rng.integers(0, len(buf) + 1))
        piece = ALPHABET[int(rng.integers(len(ALPHABET)))]
        if kind in (1, 2) and buf:                  # replaced character
            buf[min(pos, len(buf) - 1)] = piece
        elif kind == 3 and buf:                     # deleted span
            del buf[pos:pos + int(rng.integers(1, 8))]
        else:                                       # inserted piece
            buf.insert(pos, piece)
    out = "".join(buf)
    if kind == 5:                                   # a line duplicated or dropped
        lines = out.split("\n")
        i = int(rng.integers(len(lines)))
        if rng.random() < 0.5:
            lines.insert(i, lines[i])
        else:
            del lines[i]
        out = "\n".join(lines)
    return out


def test_fuzz_raises_only_motive_csv_error() -> None:
    rng = np.random.default_rng(20240514)
    bases = [MINI, (FIXTURES / "range_100hz.csv").read_text(),
             edit_line(9, "1,0.008333,,,,,,,,")]       # with an occluded row
    outcomes = {"ok": 0, "error": 0}
    for i in range(100_000):
        text = _mutate(rng, bases[i % len(bases)])
        try:
            if i % 10 == 9:                         # as bytes, with a bit flipped
                data = bytearray(text.encode("utf-8"))
                if data:
                    data[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
                take = parse_take_bytes(bytes(data), "f.csv")
            else:
                take = parse_take(text, "f.csv")
        except MotiveCsvError as e:
            assert str(e).startswith("f.csv")
            outcomes["error"] += 1
            continue
        outcomes["ok"] += 1
        assert take.frames and take.rigid_bodies
        for f in take.frames:
            assert len(f.poses) == len(take.rigid_bodies)
            for p in f.poses:
                assert p is None or all(math.isfinite(v) for v in (*p.p_mc_m, *p.q_mc_xyzw))
    assert outcomes["ok"] > 5_000 and outcomes["error"] > 20_000, outcomes


# -- hardening: found by tests/fuzz and by review -----------------------------------------------
def test_a_frame_number_too_long_for_int_is_a_motive_csv_error() -> None:
    """4301 digits: int() raised ValueError (Python's digit limit) out of _read_frames."""
    for digits in (19, 4301, 100_000):
        text = edit_line(FIRST_ROW_LINE, _cell_edit(0, "9" * digits))
        with pytest.raises(MotiveCsvError, match=r"^take\.csv:8: column 1 \(Frame\): expected "
                                                 r"a frame number of at most 18 digits"):
            parse_take(text, "take.csv")
    assert parse_take(edit_line(FIRST_ROW_LINE, _cell_edit(0, "9" * 18)),
                      "take.csv").frames[0].frame == 10**18 - 1


def wide_take(n_bodies: int, duplicate: str | None = None) -> str:
    """A take of ``n_bodies`` rigid bodies, one frame; ``duplicate`` names the last body
    like the first (as two bodies, with their own ids)."""
    names = [f"b{i}" for i in range(n_bodies)]
    if duplicate is not None:
        names[-1] = duplicate
    head = MINI_HEAD.split("\n", 2)[0] + "\n\n"
    rows = [",Type" + ",Rigid Body" * (8 * n_bodies),
            ",Name" + "".join(f",{name}" * 8 for name in names),
            ",ID" + "".join(f",{i}" * 8 for i in range(n_bodies)),
            ",," + ("Rotation," * 4 + "Position," * 3 + "Mean Marker Error,") * n_bodies,
            "Frame,Time (Seconds)" + ",X,Y,Z,W,X,Y,Z," * n_bodies,
            "0,0.000000" + ",0,0,0,1,0.1,1.0,0.2,0.0001" * n_bodies]
    return head + "\n".join(rows) + "\n"


def test_a_take_with_thousands_of_rigid_bodies_parses() -> None:
    take = parse_take(wide_take(2000), "wide.csv")
    assert [b.name for b in take.rigid_bodies] == [f"b{i}" for i in range(2000)]
    assert take.rigid_bodies[1999].id == 1999
    assert take.frames[0].poses[1999] == take.frames[0].poses[0]
    with pytest.raises(MotiveCsvError, match="rigid body name 'b0' is used by two"):
        parse_take(wide_take(2000, duplicate="b0"), "wide.csv")


class CountingName(str):
    """A name that counts how often it is hashed or compared."""

    calls = 0

    def __hash__(self) -> int:
        CountingName.calls += 1
        return str.__hash__(self)

    def __eq__(self, other: object) -> bool:
        CountingName.calls += 1
        return str.__eq__(self, other)


@pytest.mark.parametrize("n", [500, 5000])
def test_the_duplicate_name_check_does_linear_work(n: int) -> None:
    """The header parse was quadratic (10 000 bodies took 4 s): each name was counted in the
    list of all names. Now each is hashed once; compare the work, not the time."""
    from mocapnav.codecs.motive_csv import _duplicates

    names = [CountingName(f"body{i}") for i in range(n)] + [CountingName("body7")]
    CountingName.calls = 0
    assert _duplicates(names) == ["body7"]
    assert CountingName.calls <= 3 * len(names)
