"""AR.Drone 2.0 flight model (docs/simulator.md, "The model"; identified by Engel et al. 2012).

Pure and deterministic: no clock, no I/O; randomness only from the ``numpy.random.Generator``
passed in. State is world frame (x forward/east, y left/north, z up), metres, radians, seconds.

Between two events (a command taking effect, the link timing out) the inputs are constant and
the first-order parts are integrated exactly (``e = exp(-h / tau)``), in steps ``h`` of at most
``substep_s``::

    tilt(h) = tilt_ref + (tilt - tilt_ref) e_tilt              roll and pitch, tilt_ref = u tilt_max
    r(h) = r_ref + (r - r_ref) e_yaw       yaw(h) = yaw + r_ref h + (r - r_ref) tau_yaw (1 - e_yaw)
    vz(h) = vz_ref + (vz - vz_ref) e_vz    z(h) = z + vz_ref h + (vz - vz_ref) tau_vz (1 - e_vz)
    v_xy' = a_f - drag (v_xy - wind_xy),   a_f = R(yaw) g (tan(pitch_fwd), tan(roll_left))

with the tilt forcing ``a_f`` taken at the step's midpoint (tilt and yaw exact there) and the
drag solved exactly around it. The drone's own closed loops (the onboard hover, the take-off
climb, the altitude limit) read the state at the start of each step, so ``substep_s`` (10 ms
by default, against tilt and yaw time constants of 100 ms) bounds their delay; the fixed 1 kHz
semi-implicit Euler grid this replaces cost ten times as much for the same flights.

The drone's configurable limits (``tilt_max_rad``, ``vz_max_mps``, ``yaw_rate_max_radps``,
``altitude_max_m``: control:euler_angle_max, control_vz_max, control_yaw, altitude_max) start
at the factory values of ``params`` and change with :meth:`configure`, as an AT*CONFIG changes
them on the drone. Commands act ``command_delay_s`` after they are received. All-zero with the
hover flag (PCMD flag 0) is the onboard optical-flow hover:
``tilt_ref = -atan(v_est_b / (g t_brake))`` with a biased, noisy velocity estimate. After
``link_timeout_s`` without a command the drone hovers.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from mocapnav.core.simparams import VehicleParams
from mocapnav.core.frames import TWO_PI
from mocapnav.core.tilt import G_MPS2, HOVER, TiltCommand
from mocapnav.core.types import DroneMode
from mocapnav.sim.model.vehicle import VehicleModel

TAKEOFF_DONE_M = 0.05  # take-off reports done this close to its altitude
# DroneMode's members by module names: in Python 3.11 reading an attribute of an enum class
# is a full look-up through its metaclass (about 0.1 us), several times a step
_LANDED, _TAKING_OFF, _FLYING, _HOVERING, _LANDING, _EMERGENCY = (
    DroneMode.LANDED, DroneMode.TAKING_OFF, DroneMode.FLYING, DroneMode.HOVERING,
    DroneMode.LANDING, DroneMode.EMERGENCY)
_2_TO_MINUS_53 = 1.0 / 9007199254740992.0   # numpy's next_double: (word >> 11) * 2**-53
_DECAY_CACHE = 64   # step lengths whose decay factors are kept


def raw_doubles(rng: np.random.Generator):
    """The bit generator's ``random_raw`` when ``rng.random()`` is exactly
    ``(random_raw() >> 11) * 2**-53`` of the same word (numpy's PCG64, the generator
    ``default_rng`` and ``spawn`` make; a third of the call's cost), else None."""
    bg = rng.bit_generator
    return bg.random_raw if type(bg) is np.random.PCG64 else None


class ArdroneVehicle(VehicleModel):
    """One simulated AR.Drone. Feed it with :meth:`receive_*`, advance it with :meth:`step_to`."""

    def __init__(self, params: VehicleParams, rng: np.random.Generator,
                 p_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0), yaw_w_rad: float = 0.0
                 ) -> None:
        self.p = params
        self.rng = rng
        super().__init__(p_w_m, yaw_w_rad)
        self.mode = _LANDED
        self._cmd = HOVER
        self._pending: deque[tuple[float, object]] = deque()  # (apply time, command or mode)
        self._last_rx_s = -math.inf
        self._hover_bias = (0.0, 0.0)
        self._next_bias_s = 0.0
        self._hover_noise = (0.0, 0.0)
        self.commands_received = 0
        self.tilt_max_rad = params.tilt_max_rad
        self.vz_max_mps = params.vz_max_mps
        self.yaw_rate_max_radps = params.yaw_rate_max_radps
        self.altitude_max_m = params.altitude_max_m
        self._raw = raw_doubles(rng)
        self._decay: dict[float, tuple[float, ...]] = {}   # _step's factors, by step length

    def configure(self, *, tilt_max_rad: float | None = None, vz_max_mps: float | None = None,
                  yaw_rate_max_radps: float | None = None,
                  altitude_max_m: float | None = None) -> None:
        """Set the limits a configuration changed (None: unchanged); PCMD fractions scale with
        them from the next step on."""
        if tilt_max_rad is not None:
            self.tilt_max_rad = tilt_max_rad
        if vz_max_mps is not None:
            self.vz_max_mps = vz_max_mps
        if yaw_rate_max_radps is not None:
            self.yaw_rate_max_radps = yaw_rate_max_radps
        if altitude_max_m is not None:
            self.altitude_max_m = altitude_max_m

    # -- inputs (AR.Drone semantics) -------------------------------------------------------
    def receive_pcmd(self, t_s: float, cmd: TiltCommand) -> None:
        self._pending.append((t_s + self.p.command_delay_s, cmd))
        self._last_rx_s = t_s
        self.commands_received += 1

    def receive_ref(self, t_s: float, fly: bool, emergency: bool) -> None:
        """REF is a level: ``fly`` True asks for flight (take off if landed), False to land;
        ``emergency`` True cuts the motors."""
        self._last_rx_s = t_s
        self._pending.append((t_s + self.p.command_delay_s, ("ref", fly, emergency)))

    # -- outputs ----------------------------------------------------------------------------
    def measured_velocity_b(self) -> tuple[float, float, float]:
        """What the drone's own optical flow reports (navdata vx, vy; body FLU, m/s): the true
        body velocity plus the slow bias and the noise of the onboard estimate."""
        vbx, vby = self.v_body()
        return (vbx + self._hover_bias[0] + self._hover_noise[0],
                vby + self._hover_bias[1] + self._hover_noise[1], self.vz_w_mps)

    # -- dynamics ---------------------------------------------------------------------------
    @property
    def draining(self) -> bool:
        return self.mode is not _LANDED and self.mode is not _EMERGENCY

    def step_to(self, t_s: float) -> None:
        """:meth:`VehicleModel.step_to` with :attr:`draining` inline (a step a frame)."""
        span = t_s - self.t_s
        if span <= 0.0:
            return
        self._integrate_span(t_s, span)
        mode = self.mode
        if mode is not _LANDED and mode is not _EMERGENCY:
            self.battery_pct = max(0.0, self.battery_pct - self.p.battery_drain_pct_per_s * span)

    def _integrate_span(self, t_s: float, span_s: float) -> None:
        """Exact steps to ``t_s``: split where a command takes effect or the link times out,
        and at most ``substep_s`` long."""
        self._draw_hover_noise(t_s)
        pending = self._pending
        max_h = self.p.substep_s
        while True:
            while pending and pending[0][0] <= self.t_s:
                self._apply(pending.popleft()[1])
            t_end = t_s
            if pending and pending[0][0] < t_end:
                t_end = pending[0][0]
            t_lost = self._last_rx_s + self.p.link_timeout_s
            if self.t_s < t_lost < t_end:
                t_end = t_lost
            if t_end - self.t_s > max_h:
                t_end = self.t_s + max_h
            self._step(t_end - self.t_s, t_end)
            self.t_s = t_end
            if t_end >= t_s:
                return

    def _apply(self, item: object) -> None:
        if isinstance(item, TiltCommand):
            self._cmd = item
            return
        _, fly, emergency = item  # type: ignore[misc]
        if emergency:
            if self.mode is not _LANDED:
                self.mode = _EMERGENCY
            return
        if fly and self.mode in (_LANDED,):
            self.mode = _TAKING_OFF
            self._cmd = HOVER
        elif not fly and self.mode in (_FLYING, _HOVERING, _TAKING_OFF):
            self.mode = _LANDING
        elif not fly and self.mode is _EMERGENCY and self.z_w_m <= 0.0:
            self.mode = _LANDED  # REF without the emergency bit resets after a crash

    def _draw_hover_noise(self, t_s: float) -> None:
        """Uniform draws on (-a, a) as ``-a + (a - -a) u`` of ``random`` draws u: what numpy's
        ``uniform(-a, a, 2)`` computes from the same draws, bit for bit, at a third of the
        cost; u from the bit generator's raw words where that is exact (:func:`raw_doubles`)."""
        p = self.p
        raw = self._raw
        if t_s >= self._next_bias_s:
            lo = -p.hover_bias_mps
            w = p.hover_bias_mps - lo
            if raw is None:
                u0, u1 = self.rng.random(2).tolist()
            else:
                u0, u1 = (raw() >> 11) * _2_TO_MINUS_53, (raw() >> 11) * _2_TO_MINUS_53
            self._hover_bias = (lo + w * u0, lo + w * u1)
            self._next_bias_s = t_s + p.hover_bias_period_s
        lo = -p.hover_noise_mps
        w = p.hover_noise_mps - lo
        if raw is None:
            u0, u1 = self.rng.random(2).tolist()
        else:
            u0, u1 = (raw() >> 11) * _2_TO_MINUS_53, (raw() >> 11) * _2_TO_MINUS_53
        self._hover_noise = (lo + w * u0, lo + w * u1)

    def _decay_of(self, h: float) -> tuple[float, ...]:
        """:meth:`_step`'s factors of a step of ``h`` seconds, computed once per distinct
        ``h`` (the frames' steps take a handful of values): the same expressions, so the same
        floats. (e_half, e_tilt, e_r_half, 1 - e_r_half, e_r, 1 - e_r, e_d, g1, e_z,
        1 - e_z); e_d and g1 NaN without drag."""
        p = self.p
        exp = math.exp
        e_half = exp(-0.5 * h / p.tau_tilt_s)
        e_r_half = exp(-0.5 * h / p.tau_yaw_s)
        e_r = e_r_half * e_r_half
        d = p.drag_per_s
        if d > 0.0:
            e_d = exp(-d * h)
            g1 = (1.0 - e_d) / d                       # integral of e^(-d t) over the step
        else:
            e_d = g1 = math.nan
        e_z = exp(-h / p.tau_vz_s)
        got = (e_half, e_half * e_half, e_r_half, 1.0 - e_r_half, e_r, 1.0 - e_r, e_d, g1,
               e_z, 1.0 - e_z)
        cache = self._decay
        if len(cache) >= _DECAY_CACHE:
            cache.clear()   # the steps split at commands: lengths seen once
        cache[h] = got
        return got

    def _step(self, h: float, t_end_s: float) -> None:
        """One exact step of ``h`` seconds with the inputs held (see the module docstring)."""
        p = self.p
        mode = self.mode
        if mode is _LANDED:
            self.vx_w_mps = self.vy_w_mps = self.vz_w_mps = self.yaw_rate_radps = 0.0
            self.roll_left_rad = self.pitch_fwd_rad = 0.0
            self.z_w_m = 0.0
            return
        if mode is _EMERGENCY:
            self._emergency_step(h)
            return
        link_lost = t_end_s - self._last_rx_s > p.link_timeout_s
        cmd = self._cmd
        z = self.z_w_m
        if mode is _TAKING_OFF:
            # climb, easing in on the take-off altitude (the real drone settles at 0.7-1.0 m)
            onboard, r_ref = True, 0.0
            vz_ref = min(self.vz_max_mps, max(0.1, 0.7 * (p.takeoff_altitude_m - z)))
            if z >= p.takeoff_altitude_m - TAKEOFF_DONE_M:
                self.mode = _HOVERING
        elif mode is _LANDING:
            onboard, vz_ref, r_ref = True, -p.land_speed_mps, 0.0
        elif cmd.hover or link_lost:
            onboard, vz_ref, r_ref = True, 0.0, 0.0
            self.mode = _HOVERING
        else:
            onboard = False
            vz_ref = cmd.gaz_cmd_norm * self.vz_max_mps
            r_ref = -cmd.yaw_cmd_norm * self.yaw_rate_max_radps   # AR.Drone yaw is + clockwise
            self.mode = _FLYING
        yaw0 = self.yaw_w_rad
        vx, vy = self.vx_w_mps, self.vy_w_mps
        if onboard:
            # the body velocity (world_to_body_xy's arithmetic) as the onboard flow sees it
            c, s = math.cos(yaw0), math.sin(yaw0)
            ex = (c * vx + s * vy) + self._hover_bias[0] + self._hover_noise[0]
            ey = (-s * vx + c * vy) + self._hover_bias[1] + self._hover_noise[1]
            k = G_MPS2 * p.hover_brake_s
            lim = self.tilt_max_rad
            fwd_ref = -math.atan(ex / k)
            fwd_ref = lim if fwd_ref > lim else max(fwd_ref, -lim)
            left_ref = -math.atan(ey / k)
            left_ref = lim if left_ref > lim else max(left_ref, -lim)
        else:
            fwd_ref = -cmd.pitch_cmd_norm * self.tilt_max_rad
            left_ref = -cmd.roll_cmd_norm * self.tilt_max_rad
        if z >= self.altitude_max_m and vz_ref > 0.0:
            vz_ref = 0.0
        decay = self._decay.get(h)
        if decay is None:
            decay = self._decay_of(h)
        e_half, e_tilt, e_r_half, one_e_r_half, e_r, one_e_r, e_d, g1, e_z, one_e_z = decay
        # tilt: first order, exact; its midpoint value drives the horizontal acceleration
        dfwd, dleft = self.pitch_fwd_rad - fwd_ref, self.roll_left_rad - left_ref
        fwd_mid, left_mid = fwd_ref + dfwd * e_half, left_ref + dleft * e_half
        self.pitch_fwd_rad = fwd_ref + dfwd * e_tilt
        self.roll_left_rad = left_ref + dleft * e_tilt
        # yaw rate: first order, exact; yaw its integral
        tau_r = p.tau_yaw_s
        dr = self.yaw_rate_radps - r_ref
        yaw_mid = yaw0 + 0.5 * r_ref * h + dr * tau_r * one_e_r_half
        self.yaw_rate_radps = r_ref + dr * e_r
        # wrap_to_pi (core/frames.py), inline: the same operations
        yaw = yaw0 + r_ref * h + dr * tau_r * one_e_r
        if yaw - yaw == 0.0:   # finite
            a = math.fmod(yaw + math.pi, TWO_PI)
            if a <= 0.0:
                a += TWO_PI
            self.yaw_w_rad = a - math.pi
        else:
            self.yaw_w_rad = math.nan
        # horizontal: v' = a_f - drag (v - wind), a_f held at its midpoint value
        c, s = math.cos(yaw_mid), math.sin(yaw_mid)
        afx = G_MPS2 * math.tan(fwd_mid)
        afy = G_MPS2 * math.tan(left_mid)
        ax = c * afx - s * afy
        ay = s * afx + c * afy
        d = p.drag_per_s
        if d > 0.0:
            wind = self.wind_xy_w
            vx_eq = wind[0] + ax / d
            vy_eq = wind[1] + ay / d
            self.x_w_m += vx_eq * h + (vx - vx_eq) * g1
            self.y_w_m += vy_eq * h + (vy - vy_eq) * g1
            self.vx_w_mps = vx_eq + (vx - vx_eq) * e_d
            self.vy_w_mps = vy_eq + (vy - vy_eq) * e_d
        else:
            self.x_w_m += (vx + 0.5 * ax * h) * h
            self.y_w_m += (vy + 0.5 * ay * h) * h
            self.vx_w_mps = vx + ax * h
            self.vy_w_mps = vy + ay * h
        # vertical: first order, exact
        tau_z = p.tau_vz_s
        dvz = self.vz_w_mps - vz_ref
        z = z + (vz_ref * h + dvz * tau_z * one_e_z)
        self.vz_w_mps = vz_ref + dvz * e_z
        if z <= 0.0:
            self.z_w_m = 0.0
            if self.mode is _LANDING:
                self.mode = _LANDED
            self.vz_w_mps = max(0.0, self.vz_w_mps)
        else:
            self.z_w_m = z

    def _emergency_step(self, h: float) -> None:
        """Motors off: a fall under gravity with drag on the horizontal speed, exact."""
        if self.z_w_m <= 0.0:
            self.z_w_m = 0.0
            self.vx_w_mps = self.vy_w_mps = self.vz_w_mps = self.yaw_rate_radps = 0.0
            return
        d = self.p.drag_per_s
        e_d = math.exp(-d * h)
        g1 = (1.0 - e_d) / d if d > 0.0 else h
        self.x_w_m += self.vx_w_mps * g1
        self.y_w_m += self.vy_w_mps * g1
        self.vx_w_mps *= e_d
        self.vy_w_mps *= e_d
        self.z_w_m = max(0.0, self.z_w_m + (self.vz_w_mps - 0.5 * G_MPS2 * h) * h)
        self.vz_w_mps -= G_MPS2 * h

