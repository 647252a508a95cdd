"""Geofence: virtual walls around the flight volume (soft walls, a hard cut, breach detection).

The fence is an axis-aligned box in the world frame (ENU, metres), with six walls named after
the parameter that places them: ``x_min_m``, ``x_max_m``, ``y_min_m``, ``y_max_m``, ``z_min_m``
(the floor) and ``z_max_m`` (the ceiling). ``n_k`` is wall ``k``'s outward unit normal (one of
``+-x, +-y, +-z``). For a position ``p``, the depth inside wall ``k`` is::

    d_k = (w_k - p) . n_k          x_max_m: d = x_max - x;   x_min_m: d = x - x_min;  ...

positive inside, zero on the wall, negative past it. Then::

    outside_m(p) = max_k (-d_k)    how far past the wall it is furthest past (the L-inf box
                                   distance outside; inside: minus the distance to the
                                   nearest wall)
    contains(p, inset) = min_k d_k >= inset        (the walls themselves are inside)
    breached(p)        = outside_m(p) > breach_m

Soft walls. Wall ``k``'s band is ``d_k < margin_m`` (and always ``d_k <= 0``, on or past the
wall). In the band the wall pushes inward with a weight rising linearly from 0 at the band's
inner edge to 1 at the wall, and staying 1 beyond it::

    s_k   = clip(1 - d_k / margin_m, 0, 1)              (1 when d_k <= 0)
    rep_w = repulsion_max_mps * sum_k s_k * (-n_k)

Hard cut. With ``v_w = R(yaw) v_b + rep_w`` (R rotates x/y about z; z passes), every wall
whose band holds the drone removes the outward part of the sum, never the inward part::

    v_w <- v_w - max(0, v_w . n_k) n_k               for each k with p in band k
    v_b  = R(-yaw) v_w                               yaw rate passes through

Opposite walls' bands never overlap (``margin_m`` is below half the box's smallest side), so
the cuts are independent per axis. 2-D points (x, y) are checked against the four horizontal
walls only. Pure: no state beyond the parameters, no clock.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from mocapnav.core.checked import (
    LENGTH_MAX_M,
    ROOM_XY_M,
    ROOM_Z_M,
    SPEED_MAX_MPS,
    Checked,
    RangeError,
    num,
)
from mocapnav.core.frames import body_to_world_xy, world_to_body_xy
from mocapnav.core.types import VelocityCommand

AXES = ("x", "y", "z")
WALLS = ("x_min_m", "x_max_m", "y_min_m", "y_max_m", "z_min_m", "z_max_m")
"""Wall names, in the order of :meth:`Geofence.depths_m`: (min, max) per axis."""


@dataclass(frozen=True, slots=True)
class GeofenceParams(Checked):
    """The fence box (world frame, metres), its soft-wall band and breach distance (metres)
    and the soft walls' push at the wall (m/s)."""

    enabled: bool = True
    x_min_m: float = num(-3.0, ge=-ROOM_XY_M, le=ROOM_XY_M)
    x_max_m: float = num(3.0, ge=-ROOM_XY_M, le=ROOM_XY_M)
    y_min_m: float = num(-3.0, ge=-ROOM_XY_M, le=ROOM_XY_M)
    y_max_m: float = num(3.0, ge=-ROOM_XY_M, le=ROOM_XY_M)
    z_min_m: float = num(0.0, ge=0, le=ROOM_Z_M)
    z_max_m: float = num(2.5, ge=0, le=ROOM_Z_M)
    margin_m: float = num(0.3, ge=0, le=LENGTH_MAX_M)
    breach_m: float = num(0.1, ge=0, le=LENGTH_MAX_M)
    repulsion_max_mps: float = num(0.5, ge=0, le=SPEED_MAX_MPS)

    def __post_init__(self) -> None:
        # zero-argument super() fails in a slots dataclass (the class is re-created)
        Checked.__post_init__(self)
        for axis in AXES:
            lo, hi = getattr(self, f"{axis}_min_m"), getattr(self, f"{axis}_max_m")
            if not lo < hi:
                raise RangeError(f"{axis}_max_m",
                                 f"expected a number > {axis}_min_m ({lo}), got {hi}")
        half, axis = min((0.5 * (self.bounds(a)[1] - self.bounds(a)[0]), a) for a in AXES)
        for name in ("margin_m", "breach_m"):
            v = getattr(self, name)
            if not v < half:
                raise RangeError(name, f"expected a number < {half:g} (half the fence's "
                                       f"smallest side, {axis}), got {v}")

    def bounds(self, axis: str) -> tuple[float, float]:
        """(min, max) of the box along ``axis`` ("x", "y" or "z"), metres."""
        return getattr(self, f"{axis}_min_m"), getattr(self, f"{axis}_max_m")


def _fmt(v: float) -> str:
    """A length for a message: millimetres at most, never ``-0.0``."""
    return repr(round(v, 3) + 0.0)


class Geofence:
    """The walls of :class:`GeofenceParams`; pure (no state beyond the parameters).

    Positions are world-frame metres, 3-D ``(x, y, z)`` or 2-D ``(x, y)`` (horizontal walls
    only). A disabled fence contains everything and leaves commands unchanged."""

    __slots__ = ("_x", "_y", "_z", "p")

    def __init__(self, params: GeofenceParams) -> None:
        self.p = params
        # (min, max) per axis, read once: depths_m runs a few times a control step
        self._x, self._y, self._z = (params.bounds(a) for a in AXES)

    @property
    def enabled(self) -> bool:
        return self.p.enabled

    def depths_m(self, p_w_m: Sequence[float]) -> tuple[float, ...]:
        """``d_k`` for each wall of the point's axes, in :data:`WALLS` order (4 for a 2-D
        point, 6 for 3-D): positive inside, negative past the wall, metres."""
        n = len(p_w_m)
        (x_lo, x_hi), (y_lo, y_hi) = self._x, self._y
        if n == 3:
            x, y, z = p_w_m
            z_lo, z_hi = self._z
            return (x - x_lo, x_hi - x, y - y_lo, y_hi - y, z - z_lo, z_hi - z)
        if n == 2:
            x, y = p_w_m
            return (x - x_lo, x_hi - x, y - y_lo, y_hi - y)
        raise ValueError(f"expected a 2-D or 3-D position, got {n} components")

    def outside_m(self, p_w_m: Sequence[float]) -> float:
        """How far past the wall it is furthest past (metres): ``max_k -d_k``. Negative inside:
        minus the distance to the nearest wall; 0 on a wall. Ignores ``enabled``."""
        return -min(self.depths_m(p_w_m))

    def contains(self, p_w_m: Sequence[float], inset_m: float = 0.0) -> bool:
        """True when ``p_w_m`` is at least ``inset_m`` inside every wall (on a wall counts as
        inside when ``inset_m`` is 0). A disabled fence contains everything."""
        return not self.p.enabled or min(self.depths_m(p_w_m)) >= inset_m

    def breached(self, p_w_m: Sequence[float]) -> bool:
        """True when ``p_w_m`` is more than ``breach_m`` past a wall (never when disabled)."""
        return self.p.enabled and -min(self.depths_m(p_w_m)) > self.p.breach_m   # outside_m

    def in_band(self, p_w_m: Sequence[float]) -> tuple[bool, ...]:
        """Per wall (:data:`WALLS` order): is ``p_w_m`` in its band, ``d_k < margin_m`` or on
        or past the wall."""
        m = self.p.margin_m
        return tuple(d < m or d <= 0.0 for d in self.depths_m(p_w_m))

    def _in_a_band(self, p_w_m: Sequence[float]) -> bool:
        """``any(in_band(p_w_m))``, stopping at the first wall whose band holds it."""
        m = self.p.margin_m
        for d in self.depths_m(p_w_m):
            if d < m or d <= 0.0:
                return True
        return False

    def weights(self, p_w_m: Sequence[float]) -> tuple[float, ...]:
        """Soft-wall weight ``s_k`` in 0..1 per wall (:data:`WALLS` order): 0 outside the
        wall's band, rising linearly to 1 at the wall, 1 past it."""
        m = self.p.margin_m
        return tuple(1.0 if d <= 0.0 else (1.0 - d / m if d < m else 0.0)
                     for d in self.depths_m(p_w_m))

    def repulsion_w(self, p_w_m: Sequence[float]) -> tuple[float, float, float]:
        """The soft walls' world-frame push (m/s): ``repulsion_max_mps sum_k s_k (-n_k)``;
        zero when disabled and for a 2-D point's z."""
        if not self.p.enabled:
            return (0.0, 0.0, 0.0)
        rep = [0.0, 0.0, 0.0]
        w = self.weights(p_w_m)
        r = self.p.repulsion_max_mps
        for i in range(len(w) // 2):
            rep[i] = r * (w[2 * i] - w[2 * i + 1])   # the min wall pushes +, the max wall -
        return (rep[0], rep[1], rep[2])

    def limit_w(self, p_w_m: Sequence[float],
                v_w_mps: Sequence[float]) -> tuple[float, float, float]:
        """A world-frame velocity (m/s) plus the soft walls' push, its outward part through
        any wall whose band holds ``p_w_m`` removed. Identity when disabled."""
        v = [float(v_w_mps[0]), float(v_w_mps[1]), float(v_w_mps[2])]
        if not self.p.enabled:
            return (v[0], v[1], v[2])
        rep = self.repulsion_w(p_w_m)
        band = self.in_band(p_w_m)
        for i in range(len(band) // 2):
            v[i] += rep[i]
            if band[2 * i]:          # the min wall's band: nothing further toward -axis
                v[i] = max(v[i], 0.0)
            if band[2 * i + 1]:      # the max wall's band: nothing further toward +axis
                v[i] = min(v[i], 0.0)
        return (v[0], v[1], v[2])

    def limit(self, p_w_m: Sequence[float], yaw_w_rad: float,
              cmd: VelocityCommand) -> VelocityCommand:
        """The soft walls and the hard cut applied to a body-frame command (x forward, y left,
        z up) at world position ``p_w_m`` and yaw ``yaw_w_rad``; the yaw rate passes through.
        A disabled fence, or a position in no wall's band, returns ``cmd`` itself."""
        if not self.p.enabled or not self._in_a_band(p_w_m):
            return cmd
        vx_w, vy_w = body_to_world_xy(cmd.v_b_mps[0], cmd.v_b_mps[1], yaw_w_rad)
        lx, ly, lz = self.limit_w(p_w_m, (vx_w, vy_w, cmd.v_b_mps[2]))
        vx_b, vy_b = world_to_body_xy(lx, ly, yaw_w_rad)
        return VelocityCommand((vx_b, vy_b, lz), cmd.yaw_rate_radps)

    def crossing(self, p_w_m: Sequence[float]) -> str | None:
        """None when ``p_w_m`` is inside the box (walls included), else which walls it is
        past and by how much: ``"(4.0, 0.0, 1.0) is 1.0 m past x_max_m 3.0"``. Ignores
        ``enabled`` (the caller decides whether the fence applies)."""
        past = []
        for wall, d in zip(WALLS, self.depths_m(p_w_m)):
            if d < 0.0:
                past.append(f"{_fmt(-d)} m past {wall} {_fmt(getattr(self.p, wall))}")
        if not past:
            return None
        point = ", ".join(_fmt(float(v)) for v in p_w_m)
        return f"({point}) is {' and '.join(past)}"

    def problems(self, points: Iterable[tuple[str, tuple[float, ...]]]) -> list[str]:
        """``"LABEL (x, y, z) is D m past WALL W"`` for each labelled point outside the box
        (2-D points: x and y only), in order; empty when all are inside. Ignores
        ``enabled``."""
        out = []
        for label, p in points:
            c = self.crossing(p)
            if c is not None:
                out.append(f"{label} {c}")
        return out
