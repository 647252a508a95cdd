"""The preflight gate and the two checks in the air that no anchor automates (pure).

Before take-off (:class:`Preflight`): the drone's rigid body tracked at the expected rate for the
last ``window_s``, its pose steady (the drone at rest), its height that of a drone on the floor,
inside the geofence, the link up, the vehicle ready to arm (a MAVLink autopilot past its boot,
an AR.Drone once its navdata comes), the battery above the take-off threshold. A Y-up stream read
as Z-up puts a Motive horizontal coordinate into the height: that shows here, and the message
points at ``mocap.up_axis``.

In the air (:class:`ClimbCheck`, :class:`HeadingCheck`): during the take-off the mocap must see
the climb on +z (a wrong up axis shows it on another axis); on the first stretch of flight in
which the commands sent to the vehicle (after the obstacle field, the fence and the watchdog
envelope) clearly move it, the vehicle's response the mocap sees must be within
``heading_tolerance_rad`` of what those commands make it do (core/response.py; a rigid body
defined with its x axis off the drone's nose shows here); judged again after every mode change.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

from mocapnav.core.frames import body_to_world_xy
from mocapnav.core.preflight_params import PreflightParams
from mocapnav.core.response import Response, ResponseWindow


class Preflight:
    """Feed the drone's measured poses with :meth:`add`; :meth:`verdict` says whether it may
    take off: ``(ready, problems)``. Not ready and no problem: keep waiting (the window is not
    full yet, or the link is still coming up)."""

    def __init__(self, p: PreflightParams) -> None:
        self.p = p
        self._poses: deque[tuple[float, tuple[float, float, float]]] = deque()
        self._first_s: float | None = None

    def add(self, t_s: float, p_w_m: tuple[float, float, float]) -> None:
        if self._first_s is None:
            self._first_s = t_s
        poses = self._poses
        if poses and t_s <= poses[-1][0]:
            return
        poses.append((t_s, p_w_m))
        while poses and poses[0][0] < t_s - self.p.window_s:
            poses.popleft()

    def verdict(self, now_s: float, link_up: bool, battery_pct: float | None,
                fence_problem: str | None, vehicle_ready: bool = True) -> tuple[bool, list[str]]:
        """``vehicle_ready``: the link says the vehicle may be asked to arm (not ready is a
        wait, not a problem: a vehicle settling after boot becomes ready by itself)."""
        p = self.p
        if self._first_s is None or now_s - self._first_s < p.window_s:
            return False, []
        poses = [q for t, q in self._poses if t >= now_s - p.window_s]
        problems = []
        rate = len(poses) / p.window_s
        if rate < p.rate_min_hz:
            problems.append(f"the drone's rigid body was tracked at {rate:.0f} Hz over the last "
                            f"{p.window_s:g} s (expected >= {p.rate_min_hz:g} Hz): check "
                            f"that Motive tracks and streams it")
        if poses:
            mean = [sum(q[i] for q in poses) / len(poses) for i in range(3)]
            spread = max(math.dist(q, mean) for q in poses)
            if spread > p.steady_m:
                problems.append(f"the drone is not at rest: its pose moved {spread:.3f} m over "
                                f"the last {p.window_s:g} s (expected <= {p.steady_m:g} m)")
            z = mean[2]
            if abs(z) > p.floor_z_max_m:
                problems.append(
                    f"the drone's height is {z:+.2f} m, not that of a drone on the floor "
                    f"(|z| <= {p.floor_z_max_m:g} m): if the mocap streams Y-up (Motive's "
                    f"default), set mocap.up_axis: y; if Z-up, mocap.up_axis: z")
        if fence_problem is not None:
            problems.append(f"the drone is outside the geofence: {fence_problem}")
        if battery_pct is not None and battery_pct < p.battery_takeoff_pct:
            problems.append(f"battery at {battery_pct:.0f} % (take-off needs >= "
                            f"{p.battery_takeoff_pct:g} %)")
        if problems:
            return False, problems
        return link_up and vehicle_ready, []

    @staticmethod
    def waited_for(link_up: bool, vehicle_ready: bool, refusal: str | None) -> str:
        """What the gate still waited for when its time ran out, in the vehicle's words."""
        if not link_up:
            return "the link to the vehicle is not up"
        said = f": it says {refusal!r}" if refusal else ""
        return f"the vehicle is not ready to arm{said}" if not vehicle_ready else "nothing"


class ClimbCheck:
    """During the take-off the estimate must rise: once the drone has moved ``climb_check_m``
    from where it took off, most of that must be up (+z)."""

    def __init__(self, p: PreflightParams) -> None:
        self.p = p
        self._start: tuple[float, float, float] | None = None
        self.done = False

    def problem(self, p_w_m: tuple[float, float, float]) -> str | None:
        if self.done:
            return None
        if self._start is None:
            self._start = p_w_m
            return None
        d = [p_w_m[i] - self._start[i] for i in range(3)]
        moved = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        if moved < self.p.climb_check_m:
            return None
        self.done = True
        if d[2] >= 0.7 * moved:
            return None
        axis = max(range(3), key=lambda i: abs(d[i]))
        return (f"the mocap saw the take-off climb on {'+-'[d[axis] < 0]}{'xyz'[axis]} "
                f"(moved {d[0]:+.2f}, {d[1]:+.2f}, {d[2]:+.2f} m), not on +z: mocap.up_axis "
                f"does not match the stream (Motive streams Y-up by default: mocap.up_axis: y)")


class HeadingCheck:
    """The drone must move the way it was told, judged on the command that goes to the vehicle
    (after the obstacle field, the fence and the watchdog envelope), turned to the world by the
    estimated yaw. Two ways, judged once each time it is armed; re-armed by :meth:`rearm` after
    a mode change (manual to autonomous, coast to tracked):

    - :meth:`response_problem`, with the vehicle's response (core/response.py, what a flight
      uses): over the last ``RESPONSE_WINDOW_S`` (0.5 s), the displacement the commands
      sent explain against the one the mocap saw plus the velocity change over ``k``; judged
      once both reach twice ``heading_check_m``. Momentum and a bounded or steered command
      are in the model, so no window waits for them.
    - :meth:`problem`, without one (a vehicle whose response is not modelled): the command's
      velocity against the displacement over the next ``heading_check_m``. A window opens only
      on a clear demand (at least ``heading_min_mps``) while the vehicle is not still moving
      across the command (its measured velocity across it under half of that: no momentum from
      the previous leg or a dodge); it closes unjudged when the command stops being steady (it
      turns more than 1.5 times the tolerance from where the window began, or drops) or the
      field steers."""

    def __init__(self, p: PreflightParams) -> None:
        self.p = p
        self._start: tuple[float, float] | None = None
        self._dir0_w = (0.0, 0.0)     # the window's first commanded direction (world, unit)
        self._cmd_w = (0.0, 0.0)
        self._window: ResponseWindow | None = None    # with the vehicle's response
        self.done = False

    def restart(self) -> None:
        """Something else steers (the obstacle field): measure again from the next command."""
        self._start, self._cmd_w = None, (0.0, 0.0)

    def rearm(self) -> None:
        """A mode change (the pilot hands back, tracking returns): judge the next move again."""
        self.restart()
        if self._window is not None:
            self._window.clear()
        self.done = False

    def response_problem(self, t_s: float, p_w_m: Sequence[float], v_w_mps: Sequence[float],
                         yaw_w_rad: float, u_b: tuple[float, float] | None,
                         response: Response, *, rearm: bool = False) -> str | None:
        """One step judged by the vehicle's response (core/response.py): ``u_b`` the setpoint
        of the command sent (body frame, m/s; None: no FLY, the window starts again),
        ``v_w_mps`` the estimated world velocity, ``rearm`` the estimate is a prediction or
        tracking just came back (judge afresh from measured steps). Judged once, on the first
        stretch of the last ``RESPONSE_WINDOW_S`` (0.5 s) in which both what the commands
        explain and what the mocap saw reach twice ``heading_check_m``: a short stretch of a
        clear move, so that an unmodelled push (the room's air, 0.1 m/s) turns neither side
        much."""
        window = self._window
        if window is None or window.r is not response:
            window = self._window = ResponseWindow(response)
        if rearm or u_b is None:
            window.clear()
            if rearm:
                self.done = False
            return None
        if self.done:
            return None
        window.add(t_s, (p_w_m[0], p_w_m[1]), (v_w_mps[0], v_w_mps[1]),
                   body_to_world_xy(u_b[0], u_b[1], yaw_w_rad))
        got = window.sides_reaching(2.0 * self.p.heading_check_m)
        if got is None:
            return None
        self.done = True
        return self._verdict(_angle(*got))

    def problem(self, p_w_m: Sequence[float], yaw_w_rad: float, v_b_cmd: Sequence[float],
                v_w_mps: Sequence[float] | None = None, *, steered: bool = False,
                rearm: bool = False) -> str | None:
        """One step: ``v_b_cmd`` the body-frame command sent (m/s), ``v_w_mps`` the estimated
        world velocity (m/s; None: at rest), ``steered`` the field bends the command,
        ``rearm`` the pose is extrapolated or tracking just came back (judge afresh)."""
        if rearm:
            self.rearm()
            return None
        if self.done:
            return None
        p = self.p
        vx, vy = body_to_world_xy(v_b_cmd[0], v_b_cmd[1], yaw_w_rad)
        speed = math.hypot(vx, vy)
        if steered or speed < p.heading_min_mps:
            self.restart()          # only a clear, sustained demand says where it should go
            return None
        ux, uy = vx / speed, vy / speed
        if self._start is not None and abs(_angle(self._dir0_w, (ux, uy))) > 1.5 * \
                p.heading_tolerance_rad:
            self.restart()          # the command turned: not steady, begin again
        if self._start is None:
            v = (0.0, 0.0) if v_w_mps is None else (v_w_mps[0], v_w_mps[1])
            if abs(ux * v[1] - uy * v[0]) >= 0.5 * p.heading_min_mps:
                return None         # still carried across it by the previous leg or a dodge
            self._start, self._dir0_w = (p_w_m[0], p_w_m[1]), (ux, uy)
        # the commanded direction, averaged (the loop turns it as the drone moves)
        self._cmd_w = (self._cmd_w[0] + vx, self._cmd_w[1] + vy)
        dx, dy = p_w_m[0] - self._start[0], p_w_m[1] - self._start[1]
        if math.hypot(dx, dy) < p.heading_check_m:
            return None
        self.done = True
        return self._verdict(_angle(self._cmd_w, (dx, dy)))

    def _verdict(self, off: float) -> str | None:
        """The move ``off`` radians from the commanded direction judged."""
        if abs(off) <= self.p.heading_tolerance_rad:
            return None
        return (f"the drone moved {math.degrees(off):+.0f} deg off the commanded direction: "
                f"the rigid body's x axis is not along the drone's nose (redefine the rigid "
                f"body in Motive with x forward)")


def _angle(a: Sequence[float], b: Sequence[float]) -> float:
    """The signed angle from direction ``a`` to direction ``b`` (radians, counter-clockwise)."""
    return math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])
