"""Waypoint navigator: publishes the current setpoint and advances through the mission.

A waypoint is reached when, on each of x, y and z, ``|error| < position_tol_m`` and the wrapped
yaw error ``|wrap(yaw_sp - yaw)| < yaw_tol_rad``, continuously for the waypoint's ``hold_s``
(leaving the tolerance box restarts the hold). After the last waypoint the navigator is finished
and the runtime applies the mission's finish action. The path between waypoints is not shaped.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from mocapnav.core.frames import wrap_to_pi
from mocapnav.core.types import Estimate, Setpoint


@dataclass(frozen=True, slots=True)
class Waypoint:
    """World-frame target. ``yaw_w_rad`` None keeps the previous setpoint's yaw."""

    p_w_m: tuple[float, float, float]
    yaw_w_rad: float | None = None
    hold_s: float = 0.0


class NavState(enum.Enum):
    NAVIGATING = "navigating"
    FINISHED = "finished"


@dataclass(frozen=True, slots=True)
class Tolerance:
    position_m: float = 0.20
    yaw_rad: float = 0.15


class Navigator:
    """Stateful; call :meth:`update` with each estimate. Events are returned as indices."""

    def __init__(self, waypoints: Sequence[Waypoint], tolerance: Tolerance,
                 initial: Setpoint = Setpoint((0.0, 0.0, 1.0), 0.0)) -> None:
        if not waypoints:
            raise ValueError("a mission needs at least one waypoint")
        self.waypoints = tuple(waypoints)
        self.tol = tolerance
        self.index = 0
        self.reached = 0
        self.state = NavState.NAVIGATING
        self._hold_start_s: float | None = None
        yaw = initial.yaw_w_rad
        self._setpoints: list[Setpoint] = []
        for wp in self.waypoints:
            if wp.yaw_w_rad is not None:
                yaw = wrap_to_pi(wp.yaw_w_rad)
            self._setpoints.append(Setpoint(wp.p_w_m, yaw))

    @property
    def setpoint(self) -> Setpoint:
        i, sps = self.index, self._setpoints   # the last one past the end: min(i, len - 1)
        return sps[i] if i < len(sps) else sps[-1]

    def within_tolerance(self, est: Estimate) -> bool:
        sp = self.setpoint
        tol = self.tol.position_m
        a, b = sp.p_w_m, est.p_w_m
        return (abs(a[0] - b[0]) < tol and abs(a[1] - b[1]) < tol and abs(a[2] - b[2]) < tol
                and abs(wrap_to_pi(sp.yaw_w_rad - est.yaw_w_rad)) < self.tol.yaw_rad)

    def update(self, est: Estimate) -> int | None:
        """Advance on ``est``; returns the index of a waypoint reached on this call, else None."""
        if self.state is NavState.FINISHED:
            return None
        if not self.within_tolerance(est):
            self._hold_start_s = None
            return None
        if self._hold_start_s is None:
            self._hold_start_s = est.t_s
        if est.t_s - self._hold_start_s < self.waypoints[self.index].hold_s:
            return None
        done = self.index
        self.reached += 1
        self._hold_start_s = None
        if self.index + 1 >= len(self.waypoints):
            self.state = NavState.FINISHED
        else:
            self.index += 1
        return done


def parse_navigation_list(text: str, source: str = "<text>",
                          check: Callable[[Waypoint], object] | None = None) -> list[Waypoint]:
    """The thesis's navigation list: one waypoint ``x y z yaw_rad`` per line.

    Blank lines and ``#`` comments are skipped; commas are accepted as separators; every
    number must be finite. ``check`` (the mission loader passes the bounds of a YAML waypoint)
    is called with each waypoint and may raise ValueError. Raises ValueError naming ``source``
    and the line on anything else."""
    out: list[Waypoint] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        fields = line.split()
        if len(fields) != 4:
            raise ValueError(f"{source}: line {lineno}: expected 4 numbers 'x y z yaw_rad', "
                             f"got {len(fields)} fields: {raw.strip()!r}")
        try:
            x, y, z, yaw = (float(f) for f in fields)
        except ValueError:
            raise ValueError(f"{source}: line {lineno}: expected numbers, got {raw.strip()!r}")
        if not all(math.isfinite(v) for v in (x, y, z, yaw)):
            raise ValueError(f"{source}: line {lineno}: expected finite numbers, "
                             f"got {raw.strip()!r}")
        wp = Waypoint((x, y, z), yaw)
        if check is not None:
            try:
                check(wp)
            except ValueError as e:
                raise ValueError(f"{source}: line {lineno}: {e}") from None
        out.append(wp)
    if not out:
        raise ValueError(f"{source}: no waypoints")
    return out
