"""Constant-velocity Kalman filter for a tracked body: 8 states, 4 measurements.

State ``x = [x, y, z, yaw, vx, vy, vz, yaw_rate]`` (world frame, metres, radians, seconds);
measurement ``z = [x, y, z, yaw]``. The model (thesis, "State estimator")::

    F = [[I4, dt I4], [0, I4]]      H = [I4 0]      R = diag(sigma^2)
    Q per axis i = a_i^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]   (white constant acceleration)

Because F, Q, H and R never couple two axes and the initial covariance is diagonal, the 8x8
filter is exactly four independent 2x2 filters. :class:`ConstantVelocityKF` runs those in plain
floats (a few microseconds a step); :meth:`ConstantVelocityKF.P` assembles the full 8x8
covariance on demand, and :func:`kf_step_matrix` is the textbook matrix form, kept beside it and
tested to agree.

``dt`` is always the difference of measurement timestamps: the filter never reads a clock.
Coasting across gaps is :class:`CoastingEstimator`'s job.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from typing import TYPE_CHECKING

from mocapnav.core.estimator_params import EstimatorParams
from mocapnav.core.flow_bias import FlowBiasCalibration
from mocapnav.core.frames import wrap_to_pi
from mocapnav.core.types import Estimate, VehicleSample, new_estimate

if TYPE_CHECKING:
    import numpy as np   # the matrix forms only; imported where used (not for the config)

N_AXES = 4
YAW = 3
VELOCITY_BIAS_TAU_S = 0.7  # optical-flow bias: learnt over ~10 demo navdata packets (15 Hz)


@dataclass(frozen=True, slots=True)
class Gate:
    """The outlier gate of :class:`EstimatorParams`, on one step's innovations: refused when
    the position innovation is both improbable (``d2``, squared Mahalanobis distance over 3
    degrees of freedom, above ``chi2``) and large (``e2``, its squared length in m^2, above
    ``min_m``^2), or the yaw innovation exceeds ``flip_max_rad`` (a flipped rigid body)."""

    chi2: float
    min_m: float
    flip_max_rad: float

    def refuses(self, d2: float, e2: float, yaw_innov_rad: float) -> bool:
        return ((d2 > self.chi2 and e2 > self.min_m * self.min_m)
                or abs(yaw_innov_rad) > self.flip_max_rad)


class ConstantVelocityKF:
    """The 8-state filter as four 2x2 blocks. Not thread-safe; one per tracked body."""

    __slots__ = ("_a2", "_p", "_pp", "_pv", "_r", "_v", "_vv", "initialized", "t_s")

    def __init__(self, params: EstimatorParams) -> None:
        self._a2 = [a * a for a in params.accel_noise_per_axis]
        self._r = [s * s for s in params.meas_sigma_per_axis]
        self._p = [0.0] * N_AXES         # positions and yaw
        self._v = [0.0] * N_AXES         # velocities and yaw rate
        self._pp = [0.0] * N_AXES        # P[i, i]
        self._pv = [0.0] * N_AXES        # P[i, i+4] = P[i+4, i]
        self._vv = [v * v for v in params.initial_vel_sigma_per_axis]  # P[i+4, i+4]
        self.t_s = 0.0
        self.initialized = False

    def reset(self, t_s: float, z: Sequence[float], vel_var: Sequence[float]) -> None:
        """Initial state: the first measurement, zero velocities (thesis), P = diag(R, vel_var)."""
        self._p = [float(z[0]), float(z[1]), float(z[2]), wrap_to_pi(float(z[3]))]
        self._v = [0.0] * N_AXES
        self._pp = list(self._r)
        self._pv = [0.0] * N_AXES
        self._vv = [float(v) for v in vel_var]
        self.t_s = t_s
        self.initialized = True

    def step(self, t_s: float, z: Sequence[float] | None, gate: Gate | None = None) -> bool:
        """Predict to the measurement time ``t_s`` and fuse ``z = (x, y, z, yaw)``; with
        ``z`` None, only predict (the one predict step of the filter, also used by
        :meth:`predicted` and :meth:`velocity_step`).

        A measurement older than the state (``t_s`` earlier) is fused without prediction.
        The yaw measurement is unwrapped to within pi of the prediction before fusing, and the
        fused (or predicted) yaw is wrapped back into (-pi, pi].

        With a ``gate``, the innovations of this very step decide: a refused measurement leaves
        the filter exactly as it was and the call returns False. The gate costs no second
        prediction and no copy: a measurement step writes into new lists, kept only when the
        gate accepts (:meth:`fuse`).

        One loop over the four independent 2x2 blocks (positions, P[i, i], P[i, i+4],
        P[i+4, i+4]), with no call inside: the filter's hot path.
        """
        if z is not None:
            return self.fuse(t_s, z, gate)
        dt = t_s - self.t_s
        if dt < 0.0:
            dt = 0.0
        else:
            self.t_s = t_s
        p, v, pp, pv, vv, a2 = self._p, self._v, self._pp, self._pv, self._vv, self._a2
        dt2 = dt * dt
        q_pp_f = 0.25 * dt2 * dt2
        q_pv_f = 0.5 * dt2 * dt
        for i in range(N_AXES):
            a, pvi, vvi = a2[i], pv[i], vv[i]
            # predict: x = F x ; P = F P F' + Q
            p[i] += v[i] * dt
            pp[i] = pp[i] + dt * (2.0 * pvi + dt * vvi) + a * q_pp_f
            pv[i] = pvi + (dt * vvi + a * q_pv_f)
            vv[i] = vvi + a * dt2
        p[YAW] = wrap_to_pi(p[YAW])
        return True

    def fuse(self, t_s: float, z: Sequence[float], gate: Gate | None = None) -> bool:
        """:meth:`step` with a measurement: predict to ``t_s`` and fuse ``z`` into new state
        lists, kept unless ``gate`` refuses (then the filter is untouched and the result
        False)."""
        dt = t_s - self.t_s
        if dt < 0.0:
            dt = 0.0
        p, v, pp, pv, vv, a2, r = self._p, self._v, self._pp, self._pv, self._vv, self._a2, self._r
        dt2 = dt * dt
        q_pp_f = 0.25 * dt2 * dt2
        q_pv_f = 0.5 * dt2 * dt
        n_p = [0.0, 0.0, 0.0, 0.0]
        n_v = [0.0, 0.0, 0.0, 0.0]
        n_pp = [0.0, 0.0, 0.0, 0.0]
        n_pv = [0.0, 0.0, 0.0, 0.0]
        n_vv = [0.0, 0.0, 0.0, 0.0]
        d2 = e2 = 0.0   # position innovation: y' S^-1 y and |y|^2 (m^2)
        for i in (0, 1, 2):     # the positions, then yaw (the same steps, wrapped)
            a, vi, pvi, vvi = a2[i], v[i], pv[i], vv[i]
            # predict: x = F x ; P = F P F' + Q
            pi_ = p[i] + vi * dt
            ppi = pp[i] + dt * (2.0 * pvi + dt * vvi) + a * q_pp_f
            pvi += dt * vvi + a * q_pv_f
            vvi += a * dt2
            # update: y = z - H x ; S = H P H' + R ; K = P H' / S
            y = z[i] - pi_
            s = ppi + r[i]
            k0 = ppi / s
            k1 = pvi / s
            y2 = y * y
            d2 += y2 / s
            e2 += y2
            n_p[i] = pi_ + k0 * y
            n_v[i] = vi + k1 * y
            # P = (I - K H) P
            n_pp[i] = ppi - k0 * ppi
            n_pv[i] = pvi - k0 * pvi
            n_vv[i] = vvi - k1 * pvi
        a, vi, pvi, vvi = a2[YAW], v[YAW], pv[YAW], vv[YAW]
        pi_ = p[YAW] + vi * dt
        ppi = pp[YAW] + dt * (2.0 * pvi + dt * vvi) + a * q_pp_f
        pvi += dt * vvi + a * q_pv_f
        vvi += a * dt2
        y = wrap_to_pi(z[YAW] - pi_)      # the yaw innovation (rad)
        s = ppi + r[YAW]
        k0 = ppi / s
        k1 = pvi / s
        n_p[YAW] = wrap_to_pi(pi_ + k0 * y)
        n_v[YAW] = vi + k1 * y
        n_pp[YAW] = ppi - k0 * ppi
        n_pv[YAW] = pvi - k0 * pvi
        n_vv[YAW] = vvi - k1 * pvi
        if gate is not None and gate.refuses(d2, e2, y):
            return False
        self._p, self._v, self._pp, self._pv, self._vv = n_p, n_v, n_pp, n_pv, n_vv
        if dt > 0.0:
            self.t_s = t_s
        return True

    def velocity_step(self, t_s: float, v: Sequence[float | None], sigma: float) -> None:
        """Predict to ``t_s`` and fuse a measured velocity per axis (None: not measured).

        ``H = [0 1]`` on each measured axis's block; ``sigma`` in the axis's velocity unit."""
        if t_s > self.t_s:
            self.step(t_s, None)
        r = sigma * sigma
        p, vel, pp, pv, vv = self._p, self._v, self._pp, self._pv, self._vv
        for i, zi in enumerate(v):
            if zi is None:
                continue
            s = vv[i] + r                    # S = H P H' + R
            k0 = pv[i] / s                   # K = P H' / S
            k1 = vv[i] / s
            y = zi - vel[i]
            p[i] += k0 * y
            if i == YAW:
                p[i] = wrap_to_pi(p[i])
            vel[i] += k1 * y
            pp[i] -= k0 * pv[i]              # P = (I - K H) P
            pv[i] -= k0 * vv[i]
            vv[i] -= k1 * vv[i]

    def predicted(self, t_s: float) -> tuple[list[float], list[float], list[float], list[float]]:
        """State and diagonal covariance predicted to ``t_s`` without changing the filter.

        Returns (positions+yaw, velocities+yaw rate, var of the first, var of the second)."""
        state = self._p, self._v, self._pp, self._pv, self._vv, self.t_s
        self._p, self._pp, self._pv, self._vv = state[0][:], state[2][:], state[3][:], state[4][:]
        self.step(t_s, None)
        p, pp, vv = self._p, self._pp, self._vv
        self._p, self._v, self._pp, self._pv, self._vv, self.t_s = state
        return p, list(self._v), pp, vv

    @property
    def x(self) -> np.ndarray:
        """State vector (8,)."""
        import numpy as np

        return np.array(self._p + self._v)

    @property
    def P(self) -> np.ndarray:
        """Full 8x8 covariance (symmetric)."""
        import numpy as np

        P = np.zeros((8, 8))
        for i in range(N_AXES):
            P[i, i] = self._pp[i]
            P[i, i + 4] = P[i + 4, i] = self._pv[i]
            P[i + 4, i + 4] = self._vv[i]
        return P

    def estimate(self, t_s: float | None = None, coasting: bool = False,
                 t_pose_s: float | None = None) -> Estimate:
        """The state as an :class:`Estimate`, predicted to ``t_s`` when given (the per-frame
        call passes none: the state is read as it is, no zero-length prediction)."""
        if t_s is None:   # the per-frame call: positional arguments, read in place
            x, y, z, yaw = self._p
            vx, vy, vz, yaw_rate = self._v
            px, py, pz, pyaw = self._pp
            qx, qy, qz, qyaw = self._vv
            return new_estimate(self.t_s, (x, y, z), yaw, (vx, vy, vz), yaw_rate,
                                (px, py, pz), pyaw, (qx, qy, qz), qyaw,
                                coasting, self.t_s if t_pose_s is None else t_pose_s)
        else:
            p, v, vp, vv = self.predicted(t_s)
        return Estimate(
            t_s=self.t_s if t_s is None else t_s,
            p_w_m=(p[0], p[1], p[2]),
            yaw_w_rad=p[3],
            v_w_mps=(v[0], v[1], v[2]),
            yaw_rate_radps=v[3],
            var_p_m2=(vp[0], vp[1], vp[2]),
            var_yaw_rad2=vp[3],
            var_v_m2ps2=(vv[0], vv[1], vv[2]),
            var_yaw_rate_rad2ps2=vv[3],
            coasting=coasting,
            t_pose_s=self.t_s if t_pose_s is None else t_pose_s,
        )


def transition_matrices(
    dt: float, accel_noise: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """F (8x8) and Q (8x8) of the constant-velocity model for one step of ``dt`` seconds."""
    import numpy as np

    F = np.eye(8)
    F[:4, 4:] = dt * np.eye(4)
    Q = np.zeros((8, 8))
    for i, a in enumerate(accel_noise):
        a2 = a * a
        Q[i, i] = a2 * dt**4 / 4.0
        Q[i, i + 4] = Q[i + 4, i] = a2 * dt**3 / 2.0
        Q[i + 4, i + 4] = a2 * dt**2
    return F, Q


def kf_step_matrix(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, dt: float, accel_noise: Sequence[float],
    meas_sigma: Sequence[float],
) -> tuple[np.ndarray, np.ndarray]:
    """One predict + update in matrix form (the reference for :class:`ConstantVelocityKF`)."""
    import numpy as np

    F, Q = transition_matrices(dt, accel_noise)
    H = np.hstack([np.eye(4), np.zeros((4, 4))])
    R = np.diag(np.square(meas_sigma))
    x = F @ x                                 # x = F x
    P = F @ P @ F.T + Q                       # P = F P F' + Q
    y = z - H @ x                             # y = z - H x
    y[YAW] = wrap_to_pi(y[YAW])
    S = H @ P @ H.T + R                       # S = H P H' + R
    K = P @ H.T @ np.linalg.inv(S)            # K = P H' S^-1
    x = x + K @ y
    x[YAW] = wrap_to_pi(x[YAW])
    P = (np.eye(8) - K @ H) @ P               # P = (I - K H) P
    return x, P


class CoastingEstimator:
    """Owns one filter and decides what to publish, measurement or prediction.

    * :meth:`measurement` fuses a pose stamped with its capture time and returns the estimate.
    * :meth:`poll` is called by the runtime at least every coasting period; when no measurement
      has been fused for longer than ``coast_period_s`` it returns a prediction to ``now_s`` (so
      the pose stream never stops, thesis "Occlusion"), at most once per period. The filter
      itself is not advanced by coasting: a late measurement whose capture time precedes the
      last prediction is still fused with a non-negative ``dt``.
    * :meth:`vehicle_velocity` fuses the vehicle's own velocity measurement (AR.Drone navdata
      optical flow, MAVLink local velocity) while the pose is lost: the thesis's future work, so
      that the prediction across an occlusion follows what the drone really does instead of a
      frozen velocity. With the pose present it is ignored (mocap is far better).
    """

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        self.kf = ConstantVelocityKF(params)
        self._gate = Gate(params.gate_chi2, params.gate_min_m, params.flip_max_rad)
        self._last_publish_s = -math.inf
        self._last_pose_s = -math.inf
        self.coasted_outputs = 0
        self.velocity_fusions = 0
        self.flow_bias = FlowBiasCalibration(VELOCITY_BIAS_TAU_S)
        self.rejected = 0             # poses refused by the gate
        self.resets = 0               # re-initialisations after a run of refusals
        self._rejected_in_a_row = 0
        self._reset_after = params.reset_after_rejections
        self._published_yaw_rad: float | None = None   # of the newest estimate returned

    @property
    def initialized(self) -> bool:
        return self.kf.initialized

    def measurement(self, t_s: float, z: Sequence[float]) -> Estimate | None:
        """Fuse the pose ``z = (x, y, z, yaw)`` captured at ``t_s``; None when the outlier gate
        refused it (see :class:`EstimatorParams`)."""
        kf = self.kf
        if kf.initialized and self._rejected_in_a_row < self._reset_after:
            if not kf.fuse(t_s, z, self._gate):
                self.rejected += 1
                self._rejected_in_a_row += 1
                return None
            self._rejected_in_a_row = 0
        else:
            if kf.initialized:
                self.resets += 1
            kf.reset(t_s, z, [s * s for s in self.params.initial_vel_sigma_per_axis])
            self._rejected_in_a_row = 0
        self._last_publish_s = t_s
        if t_s > self._last_pose_s:
            self._last_pose_s = t_s
        self.flow_bias.pose(t_s, z[0], z[1])
        est = kf.estimate()
        self._published_yaw_rad = est.yaw_w_rad
        return est

    def seconds_since_measurement(self, now_s: float) -> float:
        return now_s - self._last_pose_s if self.kf.initialized else math.inf

    @property
    def velocity_bias_b(self) -> tuple[float, float]:
        """The vehicle velocity's bias learnt (body x, y; m/s)."""
        return self.flow_bias.bias_b_mps

    def vehicle_velocity(self, t_s: float, v_b_xy_mps: tuple[float, float], yaw_w_rad: float,
                         sigma_mps: float, vz_mps: float | None = None) -> bool:
        """A horizontal body-frame velocity (x forward, y left; m/s) and optionally the climb
        rate (``vz_mps``, up) measured by the vehicle at ``t_s``. While the pose is tracked it
        calibrates the measurement's slow bias against the mocap's own velocity
        (:class:`~mocapnav.core.flow_bias.FlowBiasCalibration`, low-pass
        ``VELOCITY_BIAS_TAU_S``); while coasting it is fused, bias removed. Returns whether it
        was fused."""
        if not self.kf.initialized:
            return False
        if t_s - self._last_pose_s <= self.params.coast_period_s:
            self.flow_bias.sample(t_s, v_b_xy_mps, yaw_w_rad)
            return False
        self.flow_bias.drop()
        c, s = math.cos(yaw_w_rad), math.sin(yaw_w_rad)
        bias = self.flow_bias.bias_b_mps
        bx = v_b_xy_mps[0] - bias[0]
        by = v_b_xy_mps[1] - bias[1]
        self.kf.velocity_step(t_s, (c * bx - s * by, s * bx + c * by, vz_mps, None), sigma_mps)
        self.velocity_fusions += 1
        return True

    def vehicle_sample(self, sample: VehicleSample) -> bool:
        """The estimator interface's per-sample call (:mod:`mocapnav.core.estimation`): the
        sample's body velocity (x, y, and z as the climb rate) through
        :meth:`vehicle_velocity`, rotated by the yaw of the newest estimate this estimator
        returned (what the flight last published), with ``params.vehicle_velocity_sigma_mps``;
        the other parts are not used by this filter. Nothing before the first estimate."""
        v = sample.v_b_flu_mps
        yaw = self._published_yaw_rad
        if v is None or yaw is None:
            return False
        return self.vehicle_velocity(sample.t_s, (v[0], v[1]), yaw,
                                     self.params.vehicle_velocity_sigma_mps, v[2])

    def poll(self, now_s: float) -> Estimate | None:
        if not self.kf.initialized:
            return None
        period = self.params.coast_period_s
        if now_s - self._last_pose_s <= period or now_s - self._last_publish_s < period:
            return None
        self._last_publish_s = now_s
        self.coasted_outputs += 1
        est = self.kf.estimate(now_s, coasting=True, t_pose_s=self._last_pose_s)
        self._published_yaw_rad = est.yaw_w_rad
        return est
