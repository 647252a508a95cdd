"""The seam between the flight and its state estimator: what the flight calls, and when.

The flight (``runtime/flight.py``) drives an estimator at three moments, all with time passed
in (seconds on the daemon's clock), never read from a clock:

- per pose: :meth:`StateEstimator.measurement` with the mocap pose of the drone (world frame
  Z-up, metres, radians) and its capture time; the estimate it returns (None: the pose was
  refused as an outlier) is published at once;
- per vehicle sample: :meth:`StateEstimator.vehicle_sample` with what the vehicle's own sensors
  reported (:class:`~mocapnav.core.types.VehicleSample`, body FLU), each time a new one arrives;
- per control tick: :meth:`StateEstimator.poll`, which returns a prediction while the pose is
  lost (at most once per coasting period) and None otherwise.

``estimator.kind`` in the config picks the implementation (:data:`ESTIMATOR_KINDS`): ``cv`` is
:class:`~mocapnav.core.estimator.CoastingEstimator`, the thesis's constant-velocity filter;
``ekf`` is :class:`~mocapnav.core.ekf.EkfEstimator`, the attitude-driven extended Kalman
filter (numpy; imported only when asked for).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from mocapnav.core.ekf_params import EkfParams
from mocapnav.core.estimator import CoastingEstimator, EstimatorParams
from mocapnav.core.estimator_params import ESTIMATOR_KINDS, EstimatorKind  # noqa: F401 - here too
from mocapnav.core.types import Estimate, VehicleSample


MEASURED_VELOCITY_SIGMA_MPS = 0.1
"""A coasting estimate whose horizontal velocity sigma is within this (m/s) has its velocity
from a measurement (the vehicle's own, fused while the pose is lost): :func:`velocity_measured`."""


def velocity_measured(est: Estimate) -> bool:
    """Whether ``est``'s horizontal velocity is measured, not only predicted: tracked, or
    coasting with the vehicle's velocity fused recently enough that its sigma is within
    :data:`MEASURED_VELOCITY_SIGMA_MPS` (a prediction alone passes it within about 0.1 s of
    the last pose). The velocity loop damps with it (``core/tilt.py``); a predicted velocity it
    must not (a frozen estimate holds a constant tilt error)."""
    if not est.coasting:
        return True
    lim = MEASURED_VELOCITY_SIGMA_MPS * MEASURED_VELOCITY_SIGMA_MPS
    return est.var_v_m2ps2[0] <= lim and est.var_v_m2ps2[1] <= lim


@runtime_checkable
class StateEstimator(Protocol):
    """What the flight asks of a state estimator for the drone (see the module)."""

    @property
    def initialized(self) -> bool:
        """Whether a pose has been fused (before it, :meth:`poll` returns None)."""
        ...

    @property
    def coasted_outputs(self) -> int:
        """Predictions published by :meth:`poll` so far (the flight's statistics)."""
        ...

    @property
    def resets(self) -> int:
        """Re-initialisations after a run of refused poses so far (the flight lands on one in
        the air: the mocap and the filter disagree about where the drone is)."""
        ...

    def measurement(self, t_s: float, z: Sequence[float]) -> Estimate | None:
        """Fuse the pose ``z = (x, y, z, yaw)`` (world, m and rad) captured at ``t_s``; the
        estimate at ``t_s``, or None when the pose was refused."""
        ...

    def vehicle_sample(self, sample: VehicleSample) -> bool:
        """Use what the vehicle reported at ``sample.t_s``; whether anything was fused."""
        ...

    def poll(self, now_s: float) -> Estimate | None:
        """Per control tick: a prediction to ``now_s`` while the pose is lost (None when none
        is due)."""
        ...

    def seconds_since_measurement(self, now_s: float) -> float:
        """Seconds since the newest fused pose (inf before any)."""
        ...


def make_estimator(kind: str, params: EstimatorParams,
                   ekf: EkfParams | None = None) -> StateEstimator:
    """The estimator ``kind`` names (one of :data:`ESTIMATOR_KINDS`; ``ekf`` takes its model's
    parameters from ``ekf``, default :class:`EkfParams`); ValueError otherwise."""
    if kind == "cv":
        return CoastingEstimator(params)
    if kind == "ekf":
        from mocapnav.core.ekf import EkfEstimator

        return EkfEstimator(params, ekf)
    raise ValueError(f"estimator.kind: expected one of {', '.join(ESTIMATOR_KINDS)}, "
                     f"got {kind!r}")
