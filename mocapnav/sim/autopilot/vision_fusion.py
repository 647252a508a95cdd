"""The simulated autopilot's position estimate from external vision, fused at the time the
firmware believes each sample was taken (:mod:`.timesync` says what that time is).

EKF2 and EKF3 fuse an external position against their state at the sample's time (a delayed
horizon with the IMU propagating the output to now): a sample timed right corrects the estimate
by its noise only; one timed ``d`` late is compared with where the vehicle was ``d`` later, so
while it moves the estimate is pulled ``v d`` behind it. The model: the IMU is perfect, so the
estimate's errors (position ``error_p_w_m``, velocity ``error_v_w_mps``, world ENU) change only
at a fusion, by an alpha-beta correction of the innovation against the vehicle's true position
at the believed time (interpolated from :meth:`VisionFusion.record`, the truth the simulator
advanced to). A sample believed older than ``HORIZON_S`` or from the future is not fused (PX4:
EKF2's observation buffer never reaches it; ArduPilot's EKF3 clamps an old one to its oldest
IMU sample, ``MAX(timeStamp_ms, imuDataDelayed.time_ms)``: ``clamp_old``): the vehicle then
has no position from it (its position-loss failsafe counts from the last fused one). The
errors are measured and reported (LOCAL_POSITION_NED is the truth plus them,
:mod:`.telemetry`), not flown: the multicopter model's loops still fly the truth.

**The innovation gate.** Both firmwares test each external position against their state before
fusing it, and refuse one that is improbable; the IMU never saw the jump, so a forged
teleport in the mocap leaves the vehicle's own position (and velocity) where the vehicle is:

- PX4 (``src/modules/ekf2/EKF/aid_sources/external_vision/ev_pos_control.cpp``,
  ``Ekf::controlEvPosFusion``; the vertical part in ``ev_height_control.cpp``): the observation
  variance is ``max(the message's variance, EKF2_EVP_NOISE^2, 0.01^2)`` (EKF2_EVP_NOISE
  0.1 m), the innovation variance the state's position variance plus it, the gate
  ``max(EKF2_EVP_GATE, 1)`` standard deviations (EKF2_EVP_GATE 5) on each axis. Fusion
  failing for ``no_aid_timeout_max`` (1 s, "EV position fusion failing, resetting") resets
  the position to the measurement, at most 5 times in the air (``_nb_ev_pos_reset_available``).
  While it refuses, the estimator dead-reckons: the local position stays valid.
- ArduPilot (``libraries/AP_NavEKF3/AP_NavEKF3_PosVelFusion.cpp``,
  ``NavEKF3_core::FuseVelPosNED``): one test on the horizontal pair, ``(innovN^2 + innovE^2)
  / (max(0.01 EK3_POS_I_GATE, 1)^2 (varN + varE))`` below 1 (EK3_POS_I_GATE 500), the
  observation noise the external navigation's position error, at least VISO_POS_M_NSE (0.2 m,
  ``libraries/AP_VisualOdom``); the height likewise with EK3_HGT_I_GATE (500). With
  EK3_GLITCH_RAD above 0 (default 25) a refused position is not fused; after
  ``posRetryTimeNoVel_ms`` (7 s, ``AP_NavEKF3.h``) without a pass the position is reset to
  the measurement (``posTimeout``: ``ResetPosition``).

With a gate the correction's gains are a Kalman filter's in steady state for that observation
noise ``R`` and the IMU's noise (EKF2_ACC_NOISE, EK3_ACC_P_NSE: 0.35 m/s^2) over the interval
``dt`` since the last fusion (Kalata's tracking index ``q dt^2 / sqrt(R)``: at 30 Hz PX4's
alpha is 0.085, beta 0.004): the estimate follows a slow drift of the vision (a sample's
innovation stays small) but not a jump the IMU did not feel. The state's position variance is
then ``R alpha / (1 - alpha)`` (the gain ``P / (P + R)`` is alpha), the innovation's
``R / (1 - alpha)``: PX4's gate is 0.52 m on each axis, ArduPilot's 1.5 m on the horizontal
pair (its larger noise and the pair's summed variance).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

HORIZON_S = 0.5
"""How far back a sample may be fused (the estimators' buffers of IMU and observations)."""

ALPHA = 0.3
BETA = 0.05
"""The correction gains (position, velocity per fusion interval) without a gate: a stiff vision
fusion, as with the mocap's 1 cm sigma (a gate brings its own, see the module)."""

_Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class InnovationGate:
    """A firmware's test of an external position's innovation (see the module): ``noise_m``
    the floor of the observation's standard deviation (m), ``gate_sd`` the gate in standard
    deviations, ``pair``: the horizontal axes tested together (ArduPilot) or each on its own
    (PX4); ``reset_after_s``: refused this long, the position is reset to the measurement
    (``resets_max`` times in the air, None: no limit)."""

    noise_m: float
    gate_sd: float
    pair: bool
    reset_after_s: float
    resets_max: int | None = None
    accel_noise_mps2: float = 0.35

    def gains(self, dt_s: float, measurement_var_m2: float = 0.0) -> tuple[float, float]:
        """The steady-state Kalman gains (alpha, beta) of a fusion ``dt_s`` after the last
        (Kalata: tracking index ``lam = q dt^2 / sigma_R``)."""
        r = self.observation_var_m2(measurement_var_m2)
        lam = self.accel_noise_mps2 * max(dt_s, 1e-3) ** 2 / math.sqrt(r)
        root = (4.0 + lam - math.sqrt(8.0 * lam + lam * lam)) / 4.0
        alpha = 1.0 - root * root
        return alpha, 2.0 * (2.0 - alpha) - 4.0 * math.sqrt(1.0 - alpha)

    def observation_var_m2(self, measurement_var_m2: float = 0.0) -> float:
        """The observation's variance (m^2): the message's, at least the noise floor."""
        return max(measurement_var_m2, self.noise_m * self.noise_m, 1e-4)

    def passes(self, innovation_m: _Vec3, alpha: float, measurement_var_m2: float = 0.0
               ) -> tuple[bool, bool]:
        """(horizontal, vertical) pass the gate, the state's position variance that of the
        gain ``alpha``."""
        s = self.observation_var_m2(measurement_var_m2) / (1.0 - alpha)
        g2 = max(self.gate_sd, 1.0) ** 2
        ix, iy, iz = innovation_m
        if self.pair:
            xy = (ix * ix + iy * iy) / (g2 * 2.0 * s) < 1.0
        else:
            xy = ix * ix / (g2 * s) < 1.0 and iy * iy / (g2 * s) < 1.0
        return xy, iz * iz / (g2 * s) < 1.0


PX4_EVP_NOISE_M = 0.1        # EKF2_EVP_NOISE
PX4_EVP_GATE_SD = 5.0        # EKF2_EVP_GATE
PX4_NO_AID_TIMEOUT_S = 1.0   # Ekf's no_aid_timeout_max
PX4_EV_POS_RESETS = 5        # _nb_ev_pos_reset_available
APM_POS_M_NSE_M = 0.2        # VISO_POS_M_NSE
APM_POS_I_GATE = 500.0       # EK3_POS_I_GATE (and EK3_HGT_I_GATE), percent of a sd
APM_POS_RETRY_S = 7.0        # posRetryTimeNoVel_ms


def px4_gate(evp_noise_m: float = PX4_EVP_NOISE_M, evp_gate_sd: float = PX4_EVP_GATE_SD
             ) -> InnovationGate:
    return InnovationGate(evp_noise_m, evp_gate_sd, pair=False,
                          reset_after_s=PX4_NO_AID_TIMEOUT_S, resets_max=PX4_EV_POS_RESETS)


def ardupilot_gate(pos_noise_m: float = APM_POS_M_NSE_M, pos_i_gate: float = APM_POS_I_GATE
                   ) -> InnovationGate:
    return InnovationGate(pos_noise_m, 0.01 * pos_i_gate, pair=True,
                          reset_after_s=APM_POS_RETRY_S)


class VisionFusion:
    """The estimate's errors against the truth, corrected by each fused sample."""

    def __init__(self, clamp_old: bool = False, gate: InnovationGate | None = None) -> None:
        self.clamp_old = clamp_old
        self.gate = gate
        self.rejected = 0         # refused by the innovation gate
        self.resets = 0           # the position reset to the measurement (refused too long)
        self._passed_s: float | None = None   # the last sample that passed the gate
        self._t: deque[float] = deque(maxlen=400)
        self._p: deque[_Vec3] = deque(maxlen=400)
        self.error_p_w_m: _Vec3 = (0.0, 0.0, 0.0)
        self.error_v_w_mps: _Vec3 = (0.0, 0.0, 0.0)
        self._last_fused_s: float | None = None
        self.fused = 0
        self.dropped = 0          # believed older than the horizon or from the future
        self.lag_s = 0.0          # the latest fused sample's age as believed (now - its time)

    def record(self, t_s: float, p_w_m: _Vec3) -> None:
        """The vehicle's true position at ``t_s`` (the simulator's time, non-decreasing)."""
        if self._t and t_s <= self._t[-1]:
            return
        self._t.append(t_s)
        self._p.append(p_w_m)

    def _truth_at(self, t_s: float) -> _Vec3 | None:
        ts = self._t
        if not ts or t_s < ts[0]:
            return None
        i = bisect.bisect_right(ts, t_s)
        if i >= len(ts):
            return self._p[-1]
        t0, t1 = ts[i - 1], ts[i]
        w = (t_s - t0) / (t1 - t0)
        p0, p1 = self._p[i - 1], self._p[i]
        return (p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1]),
                p0[2] + w * (p1[2] - p0[2]))

    def fuse(self, now_s: float, sample_t_s: float, p_w_m: _Vec3, var_m2: float = 0.0,
             in_air: bool = True) -> bool:
        """A sample measured at ``p_w_m`` (world ENU, variance ``var_m2`` as its message
        says, 0: none), believed taken at ``sample_t_s`` (the autopilot's clock): True if
        it keeps the estimate's position (fused, or refused by the gate while the estimator
        dead-reckons), False if dropped (timing)."""
        if not all(math.isfinite(c) for c in (*p_w_m, sample_t_s)) or sample_t_s > now_s + 1e-6:
            self.dropped += 1
            return False
        if sample_t_s < now_s - HORIZON_S:
            if not self.clamp_old:
                self.dropped += 1
                return False
            sample_t_s = now_s - HORIZON_S
        truth = self._truth_at(sample_t_s)
        if truth is None:
            self.dropped += 1
            return False
        dt = 0.0 if self._last_fused_s is None else max(0.0, now_s - self._last_fused_s)
        ep, ev = self.error_p_w_m, self.error_v_w_mps
        ep = tuple(e + v * dt for e, v in zip(ep, ev))     # the IMU carried the velocity error
        innovation = [m - (t + e) for m, t, e in zip(p_w_m, truth, ep)]
        self._last_fused_s = now_s
        self.lag_s = now_s - sample_t_s
        gate = self.gate
        alpha, beta = ALPHA, BETA
        xy = z = True
        if gate is not None:
            alpha, beta = gate.gains(dt if dt > 0.0 else 1.0 / 30.0, var_m2)
            xy, z = gate.passes(innovation, alpha, var_m2)  # type: ignore[arg-type]
        if xy:
            self._passed_s = now_s
        elif gate is not None and self._reset(now_s, gate, in_air, innovation, ep):
            return True
        if not (xy and z):
            # refused: the state carries on from the IMU; the part that passed is fused
            self.rejected += 1
            innovation = [i if ok else 0.0 for i, ok in zip(innovation, (xy, xy, z))]
        k_v = beta / dt if dt > 1e-3 else 0.0
        self.error_p_w_m = tuple(e + alpha * i for e, i in zip(ep, innovation))  # type: ignore
        self.error_v_w_mps = tuple(e + k_v * i for e, i in zip(ev, innovation))  # type: ignore
        self.fused += 1
        return True

    def _reset(self, now_s: float, gate: InnovationGate, in_air: bool,
               innovation: list[float], ep: _Vec3) -> bool:
        """The horizontal position refused for ``gate.reset_after_s``: reset to the
        measurement (True), the velocity error kept (neither firmware resets the velocity
        with it)."""
        since = self._passed_s
        if since is None:
            self._passed_s = since = now_s
        if now_s - since < gate.reset_after_s:
            return False
        if gate.resets_max is not None and in_air and self.resets >= gate.resets_max:
            return False
        self.error_p_w_m = tuple(e + i for e, i in zip(ep, innovation))  # type: ignore
        self._passed_s = now_s
        if in_air:
            self.resets += 1
        self.fused += 1
        return True
