"""The attitude-driven extended Kalman filter (``estimator.kind: ekf``): 12 states, world ENU.

State ``x`` (world frame ENU, z up; metres, radians, seconds)::

    x = [px, py, pz, yaw,  vx, vy, vz, r,  bax, bay,  bfx, bfy]
         the pose (what the   velocity,   tilt-acceleration bias (heading frame, m/s^2)
         mocap measures)      yaw rate                optical-flow velocity bias (heading, m/s)

Motion model, driven by the vehicle's attitude (the AR.Drone's identified dynamics, docs/
simulator.md): with ``(roll, pitch)`` from the newest vehicle sample (roll + right side down,
pitch + nose down), held until the next, the tilt's horizontal acceleration in the heading frame
is ``u = g (tan pitch, -tan roll)`` and::

    a_xy = Rz(yaw) (u + b_a) - k v_xy          k = drag_per_s (0.58 /s identified)
    p' = v      vz' = 0 + w      yaw' = r      r' = 0 + w      b_a' = w      b_f' = w

integrated in steps ``h <= max_step_s`` (``p += v h + a h^2 / 2``, ``v += a h``). Without an
attitude newer than ``attitude_timeout_s`` the model is constant velocity (``a_xy = 0``, no
drag). ``Q`` per step is continuous white acceleration on each position-velocity pair
(``q [[h^3/3, h^2/2], [h^2/2, h]]``), likewise yaw / yaw rate, and a random walk on each bias.

Measurements (``y = z - h(x)``, ``S = H P H' + R``, ``K = P H' S^-1``, ``x += K y``,
``P -= K S K'``):

- mocap pose ``z = (px, py, pz, yaw)``, ``H`` picks them; refused by the flight's
  :class:`~mocapnav.core.estimator.Gate` on the position's Mahalanobis distance and the yaw;
- the vehicle's velocity ``z = (Rz(yaw)' v_xy + b_f, vz)`` (heading frame, as
  :class:`~mocapnav.core.types.VehicleSample` carries it): with the pose tracked it teaches
  ``b_f`` only (a consider update: the gain's other rows zero, P by the Joseph form; the flow's
  noise is slow, not white, and must not shake the velocity the controller damps with); while
  the pose is lost it holds the velocity;
- the vehicle's altitude ``z = pz`` (the mocap world's z = 0 is the floor), only while the pose
  is lost, refused farther than ``altitude_gate_m`` (and 3 sigma) from the prediction: the
  ultrasound reads the top of an obstacle flown over;
- the attitude is the model's input (not a measurement of the state).

Time is always passed in; the filter never reads a clock. :func:`motion`, :func:`motion_jacobian`,
:func:`flow_model` and :func:`flow_jacobian` are the pure model, tested against finite
differences.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mocapnav.core.ekf_params import EkfParams
from mocapnav.core.estimator import EstimatorParams, Gate
from mocapnav.core.frames import wrap_to_pi
from mocapnav.core.tilt import G_MPS2
from mocapnav.core.types import Estimate, VehicleSample, new_estimate

PX, PY, PZ, YAW, VX, VY, VZ, RATE, BAX, BAY, BFX, BFY = range(12)
N_STATES = 12
POSE = slice(PX, YAW + 1)      # the pose is the first four states: H = [I4 0], P[:4] a view
CHI2_1DOF_3SIGMA = 9.0


def tilt_acceleration(roll_rad: float, pitch_rad: float) -> tuple[float, float]:
    """The tilt's horizontal acceleration in the heading frame (x forward, y left), m/s^2:
    ``g (tan pitch, -tan roll)`` (pitch + nose down speeds forward, roll + right side down
    speeds to the right)."""
    return (G_MPS2 * math.tan(pitch_rad), -G_MPS2 * math.tan(roll_rad))


FLOW_BIAS = slice(BFX, BFY + 1)

_F_ENTRIES = ((PX, VX), (PY, VY), (PZ, VZ), (YAW, RATE),            # always
              (VX, VX), (VY, VY), (PX, YAW), (VX, YAW), (PX, BAX), (VX, BAX),  # with a tilt
              (PX, BAY), (VX, BAY), (PY, YAW), (VY, YAW), (PY, BAX), (VY, BAX),
              (PY, BAY), (VY, BAY))
_F_FLAT = np.array([i * N_STATES + j for i, j in _F_ENTRIES])
_F_FLAT_CV = _F_FLAT[:4]


def _step(x: list[float], u: tuple[float, float] | None, h: float, drag: float
          ) -> tuple[list[float], list[float]]:
    """One step of the model on plain floats: ``f(x, u)`` and the entries of ``F = df/dx``
    that differ from the identity, in the order of ``_F_ENTRIES`` (the first four without a
    tilt input). The filter's hot path; :func:`motion` and :func:`motion_jacobian` wrap it."""
    hh = 0.5 * h * h
    out = list(x)
    if u is None:                                    # constant velocity: a_xy = 0, no drag
        ax = ay = 0.0
        jac = [h, h, h, h]
    else:
        c, s = math.cos(x[YAW]), math.sin(x[YAW])
        ux, uy = u[0] + x[BAX], u[1] + x[BAY]
        ax = c * ux - s * uy - drag * x[VX]          # a_xy = Rz(yaw) (u + b_a) - k v_xy
        ay = s * ux + c * uy - drag * x[VY]
        # d(ax)/d(vx, yaw, bax, bay) = (-k, -s ux - c uy, c, -s)
        # d(ay)/d(vy, yaw, bax, bay) = (-k, c ux - s uy, s, c); p takes h^2/2 of each, v h
        dxy, dyy = -s * ux - c * uy, c * ux - s * uy
        pv = h - drag * hh
        jac = [pv, pv, h, h, 1.0 - drag * h, 1.0 - drag * h,
               dxy * hh, dxy * h, c * hh, c * h, -s * hh, -s * h,
               dyy * hh, dyy * h, s * hh, s * h, c * hh, c * h]
    out[PX] += x[VX] * h + ax * hh                   # p += v h + a h^2 / 2
    out[PY] += x[VY] * h + ay * hh
    out[PZ] += x[VZ] * h
    out[VX] += ax * h                                # v += a h
    out[VY] += ay * h
    out[YAW] = wrap_to_pi(x[YAW] + x[RATE] * h)      # yaw += r h
    return out, jac


def motion(x: np.ndarray, u: tuple[float, float] | None, h: float, drag: float) -> np.ndarray:
    """One step ``x(t + h) = f(x, u)`` of the model (module doc); ``u`` None: no tilt input,
    constant velocity."""
    return np.array(_step([float(v) for v in x], u, h, drag)[0])


def motion_jacobian(x: np.ndarray, u: tuple[float, float] | None, h: float, drag: float
                    ) -> np.ndarray:
    """``F = df/dx`` of :func:`motion` at ``x``."""
    F = np.eye(N_STATES)
    jac = _step([float(v) for v in x], u, h, drag)[1]
    F.flat[_F_FLAT[:len(jac)]] = jac
    return F


def flow_model(x: np.ndarray) -> np.ndarray:
    """What the vehicle's velocity sensor should read: ``(Rz(yaw)' v_xy + b_f, vz)``, m/s."""
    c, s = math.cos(x[YAW]), math.sin(x[YAW])
    return np.array([c * x[VX] + s * x[VY] + x[BFX], -s * x[VX] + c * x[VY] + x[BFY], x[VZ]])


def flow_jacobian(x: np.ndarray) -> np.ndarray:
    """``H = d(flow_model)/dx``."""
    c, s = math.cos(x[YAW]), math.sin(x[YAW])
    H = np.zeros((3, N_STATES))
    H[0, VX], H[0, VY], H[0, YAW], H[0, BFX] = c, s, -s * x[VX] + c * x[VY], 1.0
    H[1, VX], H[1, VY], H[1, YAW], H[1, BFY] = -s, c, -c * x[VX] - s * x[VY], 1.0
    H[2, VZ] = 1.0
    return H


class AttitudeEkf:
    """The filter's state ``x``, covariance ``P`` and time ``t_s``; predictions and updates
    (module doc). Not thread-safe; one per drone."""

    def __init__(self, params: EstimatorParams, ekf: EkfParams) -> None:
        self.params, self.ekf = params, ekf
        self.x = np.zeros(N_STATES)
        self.P = np.eye(N_STATES)
        self.t_s = 0.0
        self.initialized = False
        self._r_diag = tuple(v * v for v in params.meas_sigma_per_axis)   # x, y, z, yaw
        sv = params.vehicle_velocity_sigma_mps
        self._r_flow = np.diag([sv * sv] * 3)
        self._eye = np.eye(N_STATES)
        # F with a tilt and without: identity buffers whose entries off it each step rewrites
        self._f_tilt, self._f_cv = np.eye(N_STATES), np.eye(N_STATES)
        qa = ekf.accel_psd_xy_m2ps3
        self._q_pairs = ((PX, VX, qa), (PY, VY, qa), (PZ, VZ, ekf.accel_psd_z_m2ps3),
                         (YAW, RATE, ekf.yaw_accel_psd_rad2ps3))
        self._q_walk = ((BAX, ekf.tilt_bias_walk_mps2_per_sqrt_s ** 2),
                        (BAY, ekf.tilt_bias_walk_mps2_per_sqrt_s ** 2),
                        (BFX, ekf.flow_bias_walk_mps_per_sqrt_s ** 2),
                        (BFY, ekf.flow_bias_walk_mps_per_sqrt_s ** 2))
        # Q(h) = Q_1 h + Q_2 h^2 / 2 + Q_3 h^3 / 3: its three parts stacked as B[i, k, j] =
        # Q_k[i, j], so that one product (h, h^2 / 2, h^3 / 3) . B gives Q of any step
        basis = np.zeros((N_STATES, 3, N_STATES))
        for i, j, q in self._q_pairs:
            basis[i, 2, i], basis[i, 1, j], basis[j, 1, i], basis[j, 0, j] = q, q, q, q
        for i, q in self._q_walk:
            basis[i, 0, i] = q
        self._q_basis = basis

    def reset(self, t_s: float, z: Sequence[float]) -> None:
        """Start at the pose ``z``: velocities and biases zero, P = diag(R, initial sigmas)."""
        p, e = self.params, self.ekf
        self.x = np.zeros(N_STATES)
        self.x[POSE] = (z[0], z[1], z[2], wrap_to_pi(float(z[3])))
        sig = [*p.meas_sigma_xyz_m, p.meas_sigma_yaw_rad, *p.initial_vel_sigma_xyz_mps,
               p.initial_vel_sigma_yaw_radps, e.tilt_bias_sigma_mps2, e.tilt_bias_sigma_mps2,
               e.flow_bias_sigma_mps, e.flow_bias_sigma_mps]
        self.P = np.diag(np.square(sig))
        self.t_s = t_s
        self.initialized = True

    def process_noise(self, h: float) -> np.ndarray:
        """``Q`` of one step of ``h`` seconds (module doc): per position-velocity pair
        ``q [[h^3/3, h^2/2], [h^2/2, h]]``, per bias ``q h``."""
        return np.dot((h, h * h / 2.0, h * h * h / 3.0), self._q_basis)

    def predicted(self, t_s: float, u: tuple[float, float] | None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """``(x, P)`` predicted to ``t_s`` (no change to the filter; ``t_s`` earlier than the
        state: the state as it is)."""
        xs, P = self._predicted(t_s, u)
        return (self.x, P) if xs is None else (np.array(xs), P)

    def _predicted(self, t_s: float, u: tuple[float, float] | None
                   ) -> tuple[list[float] | None, np.ndarray]:
        """:meth:`predicted` with the state as plain floats (None: not predicted, the state
        as it is)."""
        x, P = self.x, self.P
        dt = t_s - self.t_s
        if dt <= 0.0:
            return None, P
        n = max(1, math.ceil(dt / self.ekf.max_step_s - 1e-9))
        h = dt / n
        Q, drag = self.process_noise(h), self.ekf.drag_per_s
        flat, F = (_F_FLAT, self._f_tilt) if u is not None else (_F_FLAT_CV, self._f_cv)
        xs = x.tolist()
        for _ in range(n):
            xs, jac = _step(xs, u, h, drag)          # x = f(x, u); F at the step's start
            F.flat[flat] = jac
            P = F @ P @ F.T + Q                      # P = F P F' + Q
        return xs, P

    def advance(self, t_s: float, u: tuple[float, float] | None) -> None:
        """Predict the filter itself to ``t_s`` (later only)."""
        if t_s > self.t_s:
            self.x, self.P = self.predicted(t_s, u)
            self.t_s = t_s

    def fuse_pose(self, t_s: float, z: Sequence[float], u: tuple[float, float] | None,
                  gate: Gate | None) -> list[float] | None:
        """Predict to ``t_s`` and fuse the pose ``z = (x, y, z, yaw)``: the new state as plain
        floats; None when ``gate`` refused it (then the filter is untouched).

        ``S^-1`` is computed in plain floats from the block form ``S = [[A, b], [b', d]]``
        (A: the position block, b: position-yaw, d: yaw): ``A^-1 = adj(A) / det A``, the
        gate's ``d2 = y_p' A^-1 y_p`` from it, ``w = A^-1 b``, ``sch = d - b' w`` and
        ``S^-1 = [[A^-1 + w w' / sch, -w / sch], [-w' / sch, 1 / sch]]``."""
        xs, P = self._predicted(t_s, u)
        if xs is None:
            xs = self.x.tolist()
        y = [z[0] - xs[PX], z[1] - xs[PY], z[2] - xs[PZ],            # y = z - H x
             wrap_to_pi(z[3] - xs[YAW])]
        (p00, p01, p02, p03), (_, p11, p12, p13), (_, _, p22, p23), (_, _, _, p33) = \
            P[POSE, POSE].tolist()
        r = self._r_diag
        a, b, c, d, e, f = p00 + r[0], p01, p02, p11 + r[1], p12, p22 + r[2]   # A = P_pp + R
        c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d        # adj(A)
        c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
        det = a * c00 + b * c01 + c * c02
        i00, i01, i02, i11, i12, i22 = (c00 / det, c01 / det, c02 / det, c11 / det,
                                        c12 / det, c22 / det)                 # A^-1
        y0, y1, y2, y3 = y
        if gate is not None:
            d2 = (y0 * (i00 * y0 + i01 * y1 + i02 * y2) + y1 * (i01 * y0 + i11 * y1 + i12 * y2)
                  + y2 * (i02 * y0 + i12 * y1 + i22 * y2))
            if gate.refuses(d2, y0 * y0 + y1 * y1 + y2 * y2, y3):
                return None
        w0 = i00 * p03 + i01 * p13 + i02 * p23                             # w = A^-1 b
        w1 = i01 * p03 + i11 * p13 + i12 * p23
        w2 = i02 * p03 + i12 * p13 + i22 * p23
        g = 1.0 / (p33 + r[3] - (p03 * w0 + p13 * w1 + p23 * w2))            # 1 / sch
        s0 = (i00 + w0 * w0 * g, i01 + w0 * w1 * g, i02 + w0 * w2 * g, -w0 * g)   # S^-1
        s1 = (s0[1], i11 + w1 * w1 * g, i12 + w1 * w2 * g, -w1 * g)
        s2 = (s0[2], s1[2], i22 + w2 * w2 * g, -w2 * g)
        s3 = (-w0 * g, -w1 * g, -w2 * g, g)
        m = [s0[0] * y0 + s0[1] * y1 + s0[2] * y2 + s0[3] * y3,           # m = S^-1 y
             s1[0] * y0 + s1[1] * y1 + s1[2] * y2 + s1[3] * y3,
             s2[0] * y0 + s2[1] * y1 + s2[2] * y2 + s2[3] * y3,
             s3[0] * y0 + s3[1] * y1 + s3[2] * y2 + s3[3] * y3]
        PHt = P[:, POSE]                                                   # a view
        Km = PHt @ np.array((s0 + (m[0],), s1 + (m[1],), s2 + (m[2],), s3 + (m[3],)))
        K = Km[:, :4]                                          # K = P H' S^-1 (and K y beside)
        xs = [a + b for a, b in zip(xs, Km[:, 4].tolist())]                # x += K y
        xs[YAW] = wrap_to_pi(xs[YAW])
        self.x, self.P = np.array(xs), P - K @ PHt.T                       # P = P - K S K'
        if t_s > self.t_s:
            self.t_s = t_s
        return xs

    def fuse(self, y: np.ndarray, H: np.ndarray, R: np.ndarray, gate: Gate | None,
             only: slice | None = None) -> bool:
        """Fuse the innovation ``y = z - h(x)`` with ``H`` and ``R`` at the state's time; refused
        when ``gate`` refuses its Mahalanobis distance and length (then untouched). ``only``:
        the states the measurement may change (the gain's other rows are zero, a Schmidt
        "consider" update, and P follows the Joseph form ``(I - K H) P (I - K H)' + K R K'``,
        right for any gain)."""
        P = self.P
        PHt = P @ H.T
        S = H @ PHt + R                              # S = H P H' + R
        if gate is not None:
            d2 = float(y @ np.linalg.solve(S, y))
            if gate.refuses(d2, float(y @ y), 0.0):
                return False
        K = np.linalg.solve(S, PHt.T).T              # K = P H' S^-1
        if only is None:
            P = P - K @ S @ K.T
        else:
            kept = np.zeros_like(K)
            kept[only] = K[only]
            K = kept
            A = self._eye - K @ H
            P = A @ P @ A.T + K @ R @ K.T
        x = self.x + K @ y
        x[YAW] = wrap_to_pi(x[YAW])
        self.x, self.P = x, 0.5 * (P + P.T)
        return True

    @staticmethod
    def estimate(x: np.ndarray | list[float], P: np.ndarray, t_s: float, coasting: bool,
                 t_pose_s: float) -> Estimate:
        """``(x, P)`` as the flight's :class:`Estimate` (the covariance's diagonal; ``x`` an
        array or its plain floats)."""
        s, d = x if isinstance(x, list) else x.tolist(), P.diagonal().tolist()
        return new_estimate(t_s, (s[PX], s[PY], s[PZ]), s[YAW], (s[VX], s[VY], s[VZ]), s[RATE],
                        (d[PX], d[PY], d[PZ]), d[YAW], (d[VX], d[VY], d[VZ]), d[RATE],
                        coasting, t_pose_s)


class EkfEstimator:
    """:class:`AttitudeEkf` behind the flight's :class:`~mocapnav.core.estimation.
    StateEstimator` calls, with the coasting and the outlier handling of
    :class:`~mocapnav.core.estimator.CoastingEstimator`: a pose refused by the gate is counted
    (``rejected``); after ``reset_after_rejections`` in a row the next one re-initialises the
    filter (``resets``); :meth:`poll` publishes a prediction at most once per coasting period
    while the pose is lost, without advancing the filter."""

    def __init__(self, params: EstimatorParams, ekf: EkfParams | None = None) -> None:
        self.params = params
        self.filter = AttitudeEkf(params, ekf or EkfParams())
        e = self.filter.ekf
        self._gate = Gate(params.gate_chi2, params.gate_min_m, params.flip_max_rad)
        # the vehicle's velocity: refused when improbable and more than 0.5 m/s off
        self._flow_gate = Gate(params.gate_chi2, 0.5, math.pi)
        self._altitude_gate = Gate(CHI2_1DOF_3SIGMA, e.altitude_gate_m, math.pi)
        self._r_alt = np.array([[e.altitude_sigma_m ** 2]])
        self._h_alt = np.zeros((1, N_STATES))
        self._h_alt[0, PZ] = 1.0
        self._u: tuple[float, float] | None = None
        self._u_t_s = -math.inf
        self._last_pose_s = self._last_publish_s = -math.inf
        self._rejected_in_a_row = 0
        self.coasted_outputs = self.rejected = self.resets = 0
        self.attitude_samples = self.flow_fusions = self.altitude_fusions = 0
        self.flow_refused = self.altitude_refused = 0

    @property
    def initialized(self) -> bool:
        return self.filter.initialized

    @property
    def flow_bias_b_mps(self) -> tuple[float, float]:
        """The optical-flow bias learnt (heading frame x, y; m/s)."""
        return float(self.filter.x[BFX]), float(self.filter.x[BFY])

    @property
    def tilt_bias_mps2(self) -> tuple[float, float]:
        """The tilt-acceleration bias learnt (heading frame x, y; m/s^2)."""
        return float(self.filter.x[BAX]), float(self.filter.x[BAY])

    def attitude_input(self, t_s: float) -> tuple[float, float] | None:
        """The tilt acceleration driving the model at ``t_s`` (None: no attitude recent
        enough)."""
        return self._u if t_s - self._u_t_s <= self.filter.ekf.attitude_timeout_s else None

    def measurement(self, t_s: float, z: Sequence[float]) -> Estimate | None:
        f = self.filter
        xs: np.ndarray | list[float] | None
        if f.initialized and self._rejected_in_a_row < self.params.reset_after_rejections:
            xs = f.fuse_pose(t_s, z, self.attitude_input(t_s), self._gate)
            if xs is None:
                self.rejected += 1
                self._rejected_in_a_row += 1
                return None
        else:
            if f.initialized:
                self.resets += 1
            f.reset(t_s, z)
            xs = f.x
        self._rejected_in_a_row = 0
        self._last_publish_s = t_s
        if t_s > self._last_pose_s:
            self._last_pose_s = t_s
        return f.estimate(xs, f.P, f.t_s, False, f.t_s)

    def vehicle_sample(self, sample: VehicleSample) -> bool:
        """The attitude becomes the model's input; the velocity is fused (tracked: at the
        filter's time, teaching the flow bias; lost: predicted to the sample first); the
        altitude only while lost. Whether any part was used."""
        used = False
        if sample.roll_pitch_yaw_rad is not None:
            roll, pitch, _ = sample.roll_pitch_yaw_rad
            self._u, self._u_t_s = tilt_acceleration(roll, pitch), sample.t_s
            self.attitude_samples += 1
            used = True
        f = self.filter
        if not f.initialized:
            return used
        lost = sample.t_s - self._last_pose_s > self.params.coast_period_s
        if lost:
            f.advance(sample.t_s, self.attitude_input(sample.t_s))
        v = sample.v_b_flu_mps
        if v is not None:   # tracked: it teaches the flow bias only (its noise is not white)
            if f.fuse(np.array(v, dtype=float) - flow_model(f.x), flow_jacobian(f.x),
                      f._r_flow, self._flow_gate, None if lost else FLOW_BIAS):
                self.flow_fusions += 1
                used = True
            else:
                self.flow_refused += 1
        if lost and sample.altitude_m is not None:
            y = np.array([sample.altitude_m - f.x[PZ]])
            if f.fuse(y, self._h_alt, self._r_alt, self._altitude_gate):
                self.altitude_fusions += 1
                used = True
            else:
                self.altitude_refused += 1
        return used

    def poll(self, now_s: float) -> Estimate | None:
        f = self.filter
        if not f.initialized:
            return None
        period = self.params.coast_period_s
        if now_s - self._last_pose_s <= period or now_s - self._last_publish_s < period:
            return None
        self._last_publish_s = now_s
        self.coasted_outputs += 1
        x, P = f.predicted(now_s, self.attitude_input(now_s))
        return f.estimate(x, P, max(now_s, f.t_s), True, self._last_pose_s)

    def seconds_since_measurement(self, now_s: float) -> float:
        return now_s - self._last_pose_s if self.filter.initialized else math.inf
