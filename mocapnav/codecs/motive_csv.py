"""OptiTrack Motive CSV takes (File > Export Tracking Data > CSV): text in, frozen frames out.

Sans-I/O: :func:`parse_take` turns the text of one exported take into a :class:`Take`;
:func:`parse_take_bytes` decodes the file's bytes first. No files, no clock. Values stay in
Motive's native frame (``mc``, Y-up unless the export changed the axis convention); positions
are scaled to metres, nothing else is converted.

The layout (Motive 2.x writes Format Version 1.2x; 3.x adds a ``Parent`` row)::

    Format Version,1.23,Take Name,...,Export Frame Rate,120.000000,...,Rotation Type,
        Quaternion,Length Units,Meters,Coordinate Space,Global      key,value pairs
    <blank>
    ,Type,Rigid Body,Rigid Body,...,Rigid Body Marker,...,Marker,...    labelled header rows
    ,Name,drone,drone,...                                              (Type, Name, ID and,
    ,ID,1,1,...                                                         from 3.x, Parent)
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,...                             the axis row
    0,0.000000,0.001,...                                               one row per frame

Columns are found by the header, never by position, so extra columns (rigid-body markers,
markers, a TimeCode column) are skipped. A rigid body's cells are all empty in a frame where it
was not tracked: that frame holds ``None`` for it. Only quaternion takes in the global
coordinate space are read; an Euler export (``Rotation Type`` XYZ, ZYX, ...) is refused with a
request to re-export, since the Euler convention would have to be guessed.

Tolerated: a UTF-8 byte-order mark, CRLF or CR line ends, trailing commas, blank lines, quoted
cells, unknown metadata keys and unknown labelled header rows. Anything else malformed raises
:class:`MotiveCsvError` (and nothing else), naming the source, the 1-based line and what was
expected.
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType

from mocapnav.errors import CodecError

__all__ = [
    "UNITS_PER_M",
    "MotiveCsvError",
    "RigidBody",
    "RigidBodyPose",
    "Take",
    "TakeFrame",
    "parse_take",
    "parse_take_bytes",
]

UNITS_PER_M: Mapping[str, float] = MappingProxyType(
    {"meters": 1.0, "centimeters": 100.0, "millimeters": 1000.0})
"""Motive's ``Length Units`` values (case-insensitive) -> units per metre (lengths are divided
by it: 51.2345 cm / 100 gives the nearest double to 0.512345 m, a multiplication by 0.01 may
not)."""

RIGID_BODY_TYPE = "Rigid Body"
QUATERNION = "quaternion"
GLOBAL_SPACE = "global"
AXIS_ROW_FIRST = "frame"
HEADER_LABELS = ("type", "name", "id", "parent")
MAX_HEADER_ROWS = 16         # Motive writes 5 or 6 rows; more means this is not its header
MAX_FRAME_DIGITS = 18        # Motive's frame numbers are int32; this many digits is an int64
QUAT_NORM_TOLERANCE = 0.01   # Motive writes 6 decimals: a real quaternion is unit to ~1e-5
POSE_FIELDS = (("Rotation", "X"), ("Rotation", "Y"), ("Rotation", "Z"), ("Rotation", "W"),
               ("Position", "X"), ("Position", "Y"), ("Position", "Z"))
POSE_CELLS = len(POSE_FIELDS)


class MotiveCsvError(CodecError):
    """A Motive CSV take could not be parsed: the message names source, line and expectation."""


@dataclass(frozen=True, slots=True)
class RigidBody:
    """A rigid body of the take: its name and Motive's numeric id (-1 if not a number)."""

    name: str
    id: int


@dataclass(frozen=True, slots=True)
class RigidBodyPose:
    """One rigid body in one frame, in Motive's native frame: position in metres, attitude
    quaternion (x, y, z, w) as written, and the mean marker error in metres when exported."""

    p_mc_m: tuple[float, float, float]
    q_mc_xyzw: tuple[float, float, float, float]
    mean_error_m: float | None


@dataclass(frozen=True, slots=True)
class TakeFrame:
    """One row: Motive's frame number, the take time in seconds, and per rigid body (in the
    order of :attr:`Take.rigid_bodies`) its pose, or None while it was not tracked."""

    frame: int
    t_take_s: float
    poses: tuple[RigidBodyPose | None, ...]


@dataclass(frozen=True, slots=True)
class Take:
    """A parsed take. ``frame_rate_hz`` is the export rate (the capture rate if the file has no
    export rate); the file's lengths were divided by ``units_per_m``."""

    source: str
    format_version: str
    take_name: str
    frame_rate_hz: float
    length_units: str
    units_per_m: float
    rigid_bodies: tuple[RigidBody, ...]
    frames: tuple[TakeFrame, ...]
    metadata: Mapping[str, str]

    def body_index(self, name: str) -> int:
        """Position of the rigid body ``name`` in :attr:`rigid_bodies` (ValueError if absent)."""
        for i, body in enumerate(self.rigid_bodies):
            if body.name == name:
                return i
        raise ValueError(f"{self.source}: no rigid body named {name!r}")

    @property
    def duration_s(self) -> float:
        """Time from the first to the last frame, seconds."""
        return self.frames[-1].t_take_s - self.frames[0].t_take_s


@dataclass(frozen=True, slots=True)
class _BodyColumns:
    """Where one rigid body's cells are: seven pose columns (rotation xyzw, position xyz) and
    the optional mean-error column."""

    body: RigidBody
    pose: tuple[int, ...]
    error: int | None


# -- entry points ---------------------------------------------------------------------------------
def parse_take_bytes(data: bytes, source: str = "<take>") -> Take:
    """Decode a take file's bytes as UTF-8 (with or without a byte-order mark), then parse."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise MotiveCsvError(f"{source}:{line}: byte offset {e.start}: expected UTF-8 text, "
                             f"got byte 0x{data[e.start]:02x}") from None
    except (AttributeError, TypeError):
        raise MotiveCsvError(f"{source}: expected bytes, got {type(data).__name__}") from None
    return parse_take(text, source)


def parse_take(text: str, source: str = "<take>") -> Take:
    """Parse the text of a Motive CSV export (see the module docstring for the layout)."""
    if not isinstance(text, str):
        raise MotiveCsvError(f"{source}: expected text, got {type(text).__name__}")
    text = text.removeprefix("\ufeff")
    rows = _Rows(text, source)
    meta = _parse_metadata(rows, source)
    units_per_m, units = _length_units(meta, source)
    rate_hz = _frame_rate(meta, source)
    _check_rotation_and_space(meta, source)
    labelled, fields, axes, axis_line = _read_header(rows, source)
    columns = _rigid_body_columns(labelled, fields, axes, axis_line, meta, source)
    width = max(len(_strip_trailing(r)) for r in (*labelled.values(), fields, axes))
    frames = _read_frames(rows, columns, width, units_per_m, source)
    if not frames:
        raise MotiveCsvError(f"{source}:{axis_line}: expected frame rows after the axis row, "
                             f"found none")
    return Take(
        source=source,
        format_version=meta.get("Format Version", ""),
        take_name=meta.get("Take Name", ""),
        frame_rate_hz=rate_hz,
        length_units=units,
        units_per_m=units_per_m,
        rigid_bodies=tuple(c.body for c in columns),
        frames=tuple(frames),
        metadata=MappingProxyType(meta),
    )


# -- rows -----------------------------------------------------------------------------------------
class _Rows:
    """The CSV rows with their 1-based line numbers (a quoted cell may span lines)."""

    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self._lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
        self._reader = csv.reader(self._lines)

    def __iter__(self) -> Iterator[tuple[int, list[str]]]:
        return self

    def __next__(self) -> tuple[int, list[str]]:
        start = self._reader.line_num + 1
        try:
            row = next(self._reader)
        except csv.Error as e:
            raise MotiveCsvError(f"{self.source}:{start}: not valid CSV ({e})") from None
        return start, row


def _blank(row: list[str]) -> bool:
    return all(not cell.strip() for cell in row)


def _strip_trailing(row: list[str]) -> list[str]:
    end = len(row)
    while end and not row[end - 1].strip():
        end -= 1
    return row[:end]


def _cell(row: list[str], i: int) -> str:
    return row[i].strip() if i < len(row) else ""


# -- metadata -------------------------------------------------------------------------------------
def _parse_metadata(rows: _Rows, source: str) -> dict[str, str]:
    for line, row in rows:
        if _blank(row):
            continue
        if _cell(row, 0) != "Format Version":
            raise MotiveCsvError(
                f"{source}:{line}: expected the Motive header 'Format Version,...', got "
                f"{','.join(row)[:40]!r} (export with 'Header information' enabled)")
        meta: dict[str, str] = {}
        for i in range(0, len(row), 2):
            key = row[i].strip()
            if key:
                meta[key] = _cell(row, i + 1)
        return meta
    raise MotiveCsvError(f"{source}:1: expected the Motive header 'Format Version,...', "
                         f"the file is empty")


def _length_units(meta: Mapping[str, str], source: str) -> tuple[float, str]:
    # exports that predate the key were in metres
    units = meta.get("Length Units", "Meters")
    scale = UNITS_PER_M.get(units.lower())
    if scale is None:
        raise MotiveCsvError(f"{source}:1: Length Units: expected Meters, Centimeters or "
                             f"Millimeters, got {units!r}")
    return scale, units


def _frame_rate(meta: Mapping[str, str], source: str) -> float:
    for key in ("Export Frame Rate", "Capture Frame Rate"):
        if key in meta:
            try:
                rate = float(meta[key])
            except ValueError:
                rate = math.nan
            if not (math.isfinite(rate) and rate > 0.0):
                raise MotiveCsvError(f"{source}:1: {key}: expected a positive number, got "
                                     f"{meta[key]!r}")
            return rate
    raise MotiveCsvError(f"{source}:1: expected 'Export Frame Rate' or 'Capture Frame Rate' "
                         f"in the header")


def _check_rotation_and_space(meta: Mapping[str, str], source: str) -> None:
    rotation = meta.get("Rotation Type")
    if rotation is not None and rotation.lower() != QUATERNION:
        raise MotiveCsvError(
            f"{source}:1: Rotation Type is {rotation!r}: mocapnav reads quaternions only; "
            f"re-export with Rotation Type Quaternion")
    space = meta.get("Coordinate Space")
    if space is not None and space.lower() != GLOBAL_SPACE:
        raise MotiveCsvError(f"{source}:1: Coordinate Space is {space!r}: re-export with "
                             f"Coordinate Space Global")


# -- column header --------------------------------------------------------------------------------
def _read_header(
    rows: _Rows, source: str
) -> tuple[dict[str, list[str]], list[str], list[str], int]:
    """The labelled rows (by lower-case label), the field row, the axis row and its line."""
    labelled: dict[str, list[str]] = {}
    unlabelled: list[str] | None = None
    seen = 0
    for line, row in rows:
        if _blank(row):
            continue
        seen += 1
        first, label = _cell(row, 0), _cell(row, 1).lower()
        if first.lower() == AXIS_ROW_FIRST:
            if not _cell(row, 1).lower().startswith("time"):
                raise MotiveCsvError(f"{source}:{line}: axis row: expected 'Time (Seconds)' "
                                     f"in column 2, got {_cell(row, 1)!r}")
            for need in ("type", "name"):
                if need not in labelled:
                    raise MotiveCsvError(f"{source}:{line}: expected a ',{need.title()},...' "
                                         f"header row before the axis row")
            if unlabelled is None:
                raise MotiveCsvError(f"{source}:{line}: expected the ',,Rotation,...,"
                                     f"Position,...' row before the axis row")
            return labelled, unlabelled, row, line
        if first:
            raise MotiveCsvError(
                f"{source}:{line}: expected a header row (',Type,...', ',Name,...', ',ID,...', "
                f"',,Rotation,...') or the axis row 'Frame,Time (Seconds),...', got "
                f"{first[:20]!r} in column 1")
        if label in HEADER_LABELS:
            labelled[label] = row
        elif not label:
            unlabelled = row
        # another labelled row: a newer Motive's addition, not needed for rigid bodies
        if seen >= MAX_HEADER_ROWS:
            break
    raise MotiveCsvError(f"{source}: expected the axis row 'Frame,Time (Seconds),X,Y,...' "
                         f"within {MAX_HEADER_ROWS} header rows")


def _body_id(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        return -1


def _rigid_body_columns(
    labelled: Mapping[str, list[str]], fields: list[str], axes: list[str], axis_line: int,
    meta: Mapping[str, str], source: str,
) -> list[_BodyColumns]:
    types, names = labelled["type"], labelled["name"]
    ids = labelled.get("id", [])
    found: dict[tuple[str, str], dict[tuple[str, str], int]] = {}
    errors: dict[tuple[str, str], int] = {}
    for c in range(2, len(types)):
        if _cell(types, c) != RIGID_BODY_TYPE:
            continue
        key = (_cell(names, c), _cell(ids, c))
        if not key[0]:
            raise MotiveCsvError(f"{source}: column {c + 1}: a Rigid Body column without a "
                                 f"name in the ',Name,...' row")
        field, axis = _cell(fields, c), _cell(axes, c).upper()
        cols = found.setdefault(key, {})
        if "error" in field.lower():
            if key in errors:
                raise MotiveCsvError(f"{source}: column {c + 1}: rigid body {key[0]!r} has a "
                                     f"second {field!r} column")
            errors[key] = c
            continue
        if (field, axis) not in POSE_FIELDS:
            continue  # a column of a kind mocapnav does not use
        if (field, axis) in cols:
            raise MotiveCsvError(f"{source}: column {c + 1}: rigid body {key[0]!r} has a "
                                 f"second {field} {axis} column")
        cols[(field, axis)] = c
    if not found:
        raise MotiveCsvError(f"{source}: no Rigid Body columns in the header (export with "
                             f"'Rigid Bodies' enabled)")
    out: list[_BodyColumns] = []
    for (name, id_text), cols in found.items():
        missing = [f"{f} {a}" for f, a in POSE_FIELDS if (f, a) not in cols]
        if missing:
            hint = ""
            if ("Rotation", "W") not in cols and "Rotation Type" not in meta:
                hint = "; an Euler export? re-export with Rotation Type Quaternion"
            raise MotiveCsvError(f"{source}:{axis_line}: rigid body {name!r}: expected "
                                 f"columns {', '.join(missing)}{hint}")
        out.append(_BodyColumns(RigidBody(name, _body_id(id_text)),
                                tuple(cols[f] for f in POSE_FIELDS),
                                errors.get((name, id_text))))
    dupes = _duplicates(b.body.name for b in out)
    if dupes:
        raise MotiveCsvError(f"{source}: rigid body name {dupes[0]!r} is used by two rigid "
                             f"bodies")
    return out


def _duplicates(names: Iterable[str]) -> list[str]:
    """The names that occur more than once, sorted; one hash per name (a take may have
    thousands of rigid bodies: counting each name in the list was quadratic)."""
    return sorted(name for name, n in Counter(names).items() if n > 1)


# -- frames ---------------------------------------------------------------------------------------
def _number(cell: str, source: str, line: int, col: int, what: str) -> float:
    try:
        if "_" in cell:
            raise ValueError
        value = float(cell)
    except ValueError:
        raise MotiveCsvError(f"{source}:{line}: column {col + 1} ({what}): expected a "
                             f"number, got {cell[:20]!r}") from None
    if not math.isfinite(value):
        raise MotiveCsvError(f"{source}:{line}: column {col + 1} ({what}): expected a finite "
                             f"number, got {cell[:20]!r}")
    return value


def _read_frames(
    rows: _Rows, columns: list[_BodyColumns], width: int, units_per_m: float, source: str
) -> list[TakeFrame]:
    frames: list[TakeFrame] = []
    last_t = -math.inf
    for line, row in rows:
        if _blank(row):
            continue
        if len(row) < width or (len(row) > width and not _blank(row[width:])):
            got = len(row) if len(row) < width else len(_strip_trailing(row))
            raise MotiveCsvError(f"{source}:{line}: expected {width} columns as in the "
                                 f"header, got {got}")
        frame_cell = row[0].strip()
        # the length bound keeps int() off Python's 4300-digit limit (a ValueError)
        if (not frame_cell.isdigit() or not frame_cell.isascii()
                or len(frame_cell) > MAX_FRAME_DIGITS):
            raise MotiveCsvError(f"{source}:{line}: column 1 (Frame): expected a frame "
                                 f"number of at most {MAX_FRAME_DIGITS} digits, got "
                                 f"{frame_cell[:20]!r}")
        t_s = _number(row[1].strip(), source, line, 1, "Time (Seconds)")
        if t_s < last_t:
            raise MotiveCsvError(f"{source}:{line}: Time (Seconds) {t_s} goes back from "
                                 f"{last_t}: expected non-decreasing times")
        last_t = t_s
        poses = tuple(_pose(row, cols, units_per_m, source, line) for cols in columns)
        frames.append(TakeFrame(int(frame_cell), t_s, poses))
    return frames


def _pose(row: list[str], cols: _BodyColumns, units_per_m: float, source: str,
          line: int) -> RigidBodyPose | None:
    cells = [row[c].strip() for c in cols.pose]
    empty = sum(1 for cell in cells if not cell)
    name = cols.body.name
    if empty == POSE_CELLS:
        return None  # not tracked in this frame
    if empty:
        raise MotiveCsvError(f"{source}:{line}: rigid body {name!r}: {empty} of {POSE_CELLS} "
                             f"pose cells are empty: expected all of them or none")
    v = [_number(cell, source, line, c, f"{name} {f} {a}")
         for cell, c, (f, a) in zip(cells, cols.pose, POSE_FIELDS, strict=True)]
    norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3])
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise MotiveCsvError(f"{source}:{line}: rigid body {name!r}: rotation norm {norm:.4g}: "
                             f"expected a unit quaternion X,Y,Z,W")
    error_m: float | None = None
    if cols.error is not None:
        cell = row[cols.error].strip()
        if cell:
            error_m = _number(cell, source, line, cols.error, f"{name} mean error") / units_per_m
    return RigidBodyPose(
        p_mc_m=(v[4] / units_per_m, v[5] / units_per_m, v[6] / units_per_m),
        q_mc_xyzw=(v[0], v[1], v[2], v[3]),
        mean_error_m=error_m,
    )
