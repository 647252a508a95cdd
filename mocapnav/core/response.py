"""How the vehicle's horizontal velocity answers the commands sent, for the in-air heading check
(pure: the time is passed in).

Both vehicles answer a FLY command as a first-order system in the world frame (ENU)::

    v' = k (u - v)        so, over any stretch of time,   dp + dv / k = integral of u dt

with ``u`` (m/s) the command's *setpoint*, turned into the world by the yaw the daemon
estimates, and ``dp``, ``dv`` the displacement and velocity change the mocap sees:

- **AR.Drone**: the link's velocity loop (core/tilt.py) turns the command into a held tilt, a
  forcing ``a_f = g tan(tilt)`` against the drag (docs/simulator.md): ``k = drag_per_s`` and
  ``u = a_f / drag``, acting ``command_delay_s + tau_tilt_s`` after it is sent (the delay and
  the tilt's first-order lag, its centre).
- **MAVLink**: the autopilot's velocity servo, ``k = 1 / tau_v_s`` and ``u`` the setpoint
  itself.

The identity holds whatever the drone was doing before (its momentum is in ``dv``) and
whatever shaped the command (the obstacle field, the fence, the watchdog envelope): it is the
command *sent* that is judged, as the vehicle got it. A rigid body defined off the nose by an
angle turns the vehicle's true answer by that angle against the estimated frame, so the
observed side ``dp + dv / k`` comes out turned by it from the commanded side.
:class:`ResponseWindow` keeps both sides over the last ``span_s`` (0.5 s for the AR.Drone, 2 s
for an autopilot). Not modelled: a push the vehicle does not know of (on the AR.Drone a wind
``w`` adds ``w t`` to the observed side; an autopilot's servo rejects most of it).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from mocapnav.core.envelope import TiltHold, VelocityHold
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.tilt import G_MPS2, TiltParams, velocity_to_tilt
from mocapnav.core.types import LinkAction, LinkCommand

RESPONSE_WINDOW_S = 0.5     # the stretch of flight the heading check judges (s): AR.Drone
SERVO_WINDOW_S = 2.0        # the same for an autopilot's velocity servo (u about v)


@dataclass(frozen=True, slots=True)
class Response:
    """``v' = k_per_s (u - v)``, ``u`` acting ``lag_s`` after it is sent; ``tilt`` the
    AR.Drone link's velocity loop (None: ``u`` is the command's own velocity, MAVLink);
    ``span_s`` the stretch the heading check judges. An unmodelled push ``f`` (m/s^2) adds
    ``f / k`` per second to the observed side: the AR.Drone's drag is weak (the room's air
    moves it at the air's speed), so its stretch is short and its ``u``, a tilt over the drag,
    large; an autopilot's servo is stiff, its ``u`` about its speed, its stretch longer."""

    k_per_s: float
    lag_s: float
    tilt: TiltParams | None = None
    span_s: float = RESPONSE_WINDOW_S

    @classmethod
    def of(cls, model: TiltHold | VelocityHold) -> Response | None:
        """The response of the vehicle the envelope's ``model`` describes (None: an AR.Drone
        model without drag, whose tilt is no setpoint)."""
        if isinstance(model, VelocityHold):
            return cls(1.0 / model.tau_v_s, 0.0, None, SERVO_WINDOW_S)
        if model.tilt.drag_per_s <= 0.0:
            return None
        return cls(model.tilt.drag_per_s, model.command_delay_s + model.tau_tilt_s, model.tilt)

    def setpoint_b(self, lc: LinkCommand) -> tuple[float, float] | None:
        """``u`` of ``lc`` in the body frame (m/s, x forward, y left); None when ``lc`` is not
        FLY (the onboard hover, a landing: the vehicle's own loops, not modelled)."""
        if lc.action is not LinkAction.FLY:
            return None
        t = self.tilt
        if t is None:
            return lc.twist_b.v_b_mps[0], lc.twist_b.v_b_mps[1]
        tc = velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, t)
        g_k = G_MPS2 / self.k_per_s
        return (g_k * math.tan(-tc.pitch_cmd_norm * t.tilt_max_rad),
                g_k * math.tan(-tc.roll_cmd_norm * t.tilt_max_rad))


def for_link(link_name: str, flavour: str | None, tilt: TiltParams, vehicle: VehicleParams
             ) -> Response | None:
    """The response of the vehicle behind the link called ``link_name`` (the watchdog
    envelope's models: "ardrone" with the velocity loop ``tilt`` and ``vehicle``'s identified
    constants, "mavlink" the autopilot ``flavour``'s servo); None for any other link."""
    if link_name == "ardrone":
        return Response.of(TiltHold.of(tilt, vehicle))
    if link_name == "mavlink":
        return Response.of(VelocityHold.of(flavour or "px4"))
    return None


class ResponseWindow:
    """The last ``span_s`` of measured flight and the setpoints sent (world frame):
    :meth:`sides` gives what the setpoints explain, ``integral of u dt`` over the stretch
    (lagged), and what the mocap saw, ``dp + dv / k`` (metres, both)."""

    def __init__(self, response: Response, span_s: float | None = None) -> None:
        self.r = response
        self.span_s = response.span_s if span_s is None else span_s
        self._sent: deque[tuple[float, float, float]] = deque()        # (t_s, ux, uy)
        self._seen: deque[tuple[float, float, float, float, float]] = deque()  # t, p, v

    def clear(self) -> None:
        self._sent.clear()
        self._seen.clear()

    def add(self, t_s: float, p_w_m: tuple[float, float], v_w_mps: tuple[float, float],
            u_w_mps: tuple[float, float]) -> None:
        """The measured state at ``t_s`` and the setpoint sent then (world frame)."""
        sent, seen = self._sent, self._seen
        if seen and t_s <= seen[-1][0]:
            return
        sent.append((t_s, u_w_mps[0], u_w_mps[1]))
        seen.append((t_s, p_w_m[0], p_w_m[1], v_w_mps[0], v_w_mps[1]))
        while len(seen) > 2 and seen[1][0] <= t_s - self.span_s:
            seen.popleft()
        while len(sent) > 2 and sent[1][0] <= seen[0][0] - self.r.lag_s:
            sent.popleft()

    def sides(self) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """(commanded, observed), each (x, y) in metres, over the stretch from the oldest
        state whose lagged setpoints are all known to now; None before there is one."""
        first = self._first()
        if first is None:
            return None
        return self._commanded(first), self._observed(first)

    def sides_reaching(self, need_m: float
                       ) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """:meth:`sides` when both reach ``need_m`` (their length, metres), else None. The
        observed side (two states) is judged first: the commanded one, a sum over the
        stretch's setpoints, is computed only when the observed one reaches ``need_m``
        (a hover never does), and then as :meth:`sides` computes it, to the bit."""
        first = self._first()
        if first is None:
            return None
        observed = self._observed(first)
        if math.hypot(observed[0], observed[1]) < need_m:
            return None
        commanded = self._commanded(first)
        if math.hypot(commanded[0], commanded[1]) < need_m:
            return None
        return commanded, observed

    def _first(self) -> tuple[float, float, float, float, float] | None:
        """The oldest state whose lagged setpoints are all known, None when there is none or
        it is the newest (no stretch yet)."""
        sent, seen = self._sent, self._seen
        if not sent:
            return None
        lag, t0 = self.r.lag_s, sent[0][0]
        for s in seen:
            if s[0] - lag >= t0:
                return None if s is seen[-1] else s
        return None

    def _observed(self, first: tuple[float, float, float, float, float]
                  ) -> tuple[float, float]:
        """``dp + dv / k`` from ``first`` to the newest state (world, metres)."""
        last, k = self._seen[-1], self.r.k_per_s
        return (last[1] - first[1] + (last[3] - first[3]) / k,
                last[2] - first[2] + (last[4] - first[4]) / k)

    def _commanded(self, first: tuple[float, float, float, float, float]
                   ) -> tuple[float, float]:
        """``integral of u dt`` over the lagged stretch from ``first`` to the newest state
        (world, metres): each setpoint held until the next (the newest for ever), clipped to
        the stretch, summed oldest first. Setpoints wholly before or after the stretch add
        nothing (their clipped length is not positive), so they are passed over; inside it
        the clipped length is ``t1 - t0`` itself: the same terms in the same order as the
        sum over every setpoint with ``min(t1, b) - max(t0, a)``."""
        lag = self.r.lag_s
        a_s, b_s = first[0] - lag, self._seen[-1][0] - lag
        cx = cy = 0.0
        it = iter(self._sent)
        t0, ux, uy = next(it)
        for t1, nx, ny in it:
            if t0 >= b_s:
                return cx, cy          # this one and all after start past the stretch
            dt = (t1 if t1 < b_s else b_s) - (t0 if t0 > a_s else a_s)
            if dt > 0.0:
                cx, cy = cx + ux * dt, cy + uy * dt
            t0, ux, uy = t1, nx, ny
        if t0 < b_s:                   # the newest, held for ever
            dt = b_s - (t0 if t0 > a_s else a_s)
            if dt > 0.0:
                cx, cy = cx + ux * dt, cy + uy * dt
        return cx, cy
