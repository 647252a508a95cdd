"""The parameters of the attitude-driven EKF (:mod:`mocapnav.core.ekf`), apart from numpy so
that the config can check them without it."""

from __future__ import annotations

from dataclasses import dataclass

from mocapnav.core.checked import Checked, num

DRAG_PER_S = 0.58
"""The AR.Drone's identified horizontal drag (Engel et al. 2012; ``VehicleParams.drag_per_s``
of the simulator): ``v' = a_tilt - drag v``."""


@dataclass(frozen=True, slots=True)
class EkfParams(Checked):
    """The motion model's and the vehicle sensors' noise (the mocap's noise, the gate and the
    coasting period are :class:`~mocapnav.core.estimator.EstimatorParams`').

    - ``drag_per_s``: horizontal drag of the model ``v' = R(yaw) (g tan(tilt) + b_a) - drag v``.
    - ``accel_psd_xy_m2ps3``, ``accel_psd_z_m2ps3``, ``yaw_accel_psd_rad2ps3``: white
      acceleration (power spectral density) the model misses: wind, the tilt changing between
      attitude samples; z has no model (constant climb rate), so it is larger.
    - ``tilt_bias_sigma_mps2`` / ``tilt_bias_walk_mps2_per_sqrt_s``: the horizontal
      acceleration bias (the attitude's trim error, the accelerometers' bias seen through it):
      its initial sigma and random walk.
    - ``flow_bias_sigma_mps`` / ``flow_bias_walk_mps_per_sqrt_s``: the optical-flow velocity
      bias, likewise.
    - ``altitude_sigma_m``: the vehicle's altitude (ultrasound) noise; it is fused only while
      the pose is lost, gated by ``altitude_gate_m`` (farther from the prediction: an obstacle
      under the drone, refused).
    - ``attitude_timeout_s``: an attitude older than this no longer drives the model (it
      predicts at constant velocity, no drag, until a new one comes).
    - ``max_step_s``: the prediction's longest integration step.
    """

    drag_per_s: float = num(DRAG_PER_S, ge=0.0, le=20.0)
    accel_psd_xy_m2ps3: float = num(5.0, gt=0.0, le=1e4)
    accel_psd_z_m2ps3: float = num(1.0, gt=0.0, le=1e4)
    yaw_accel_psd_rad2ps3: float = num(0.25, gt=0.0, le=1e4)
    tilt_bias_sigma_mps2: float = num(0.3, gt=0.0, le=100.0)
    tilt_bias_walk_mps2_per_sqrt_s: float = num(0.02, gt=0.0, le=100.0)
    flow_bias_sigma_mps: float = num(0.05, gt=0.0, le=100.0)
    flow_bias_walk_mps_per_sqrt_s: float = num(0.1, gt=0.0, le=100.0)
    altitude_sigma_m: float = num(0.03, gt=0.0, le=100.0)
    altitude_gate_m: float = num(0.15, gt=0.0, le=100.0)
    attitude_timeout_s: float = num(0.5, gt=0.0, le=60.0)
    max_step_s: float = num(0.02, gt=0.0, le=1.0)
