"""The vehicle's own sensors into the flight: the link's samples, gated, logged, estimated.

Each time the flight's estimate task wakes (a mocap frame, or a coasting period without one)
it calls :meth:`VehicleFeed.step` first: every :class:`~mocapnav.core.types.VehicleSample` the
link delivered since (oldest first; links keep them in ``DroneLink.samples``) goes through the
plausibility gate (:meth:`~mocapnav.runtime.gates.InputGate.sample`), into the flight log's
``/vehicle/sample`` channel and into the estimator's per-sample call. A sample older than one
already taken is dropped (a reordered report). With ``estimator.fuse_vehicle_velocity`` off,
the estimator gets the sample without its velocity. Replay rebuilds the samples from the
recorded link datagrams through the same codecs, so a replayed flight feeds the estimator the
very same samples at the very same moments.

An estimator whose model is driven by the vehicle's attitude (``estimator.kind: ekf``) needs
it before the drone takes off: until the first sample with an attitude arrives,
:meth:`VehicleFeed.readiness` tells the preflight gate the vehicle is not ready (the AR.Drone's
demo navdata carries the attitude, so does full navdata; a MAVLink vehicle's ATTITUDE stream;
the in-memory simulator link). When the preflight's wait runs out the flight ends without
taking off, saying so (``preflight: the vehicle is not ready to arm: it says ...``). An
attitude that stops in the air leaves the EKF predicting at constant velocity
(``core/ekf.py``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from mocapnav.core.estimation import StateEstimator
from mocapnav.core.types import VehicleSample
from mocapnav.runtime.gates import InputGate

if TYPE_CHECKING:
    from mocapnav.flightlog.writer import FlightLog
    from mocapnav.interfaces import DroneLink


NO_ATTITUDE = ("estimator.kind ekf needs the vehicle's attitude, and no sample carried one "
               "yet")


class VehicleFeed:
    """Moves the link's samples into the estimator (and the log); counts them.
    ``needs_attitude``: the estimator's model is driven by the attitude (see the module)."""

    def __init__(self, link: DroneLink, estimator: StateEstimator, gate: InputGate,
                 log: FlightLog | None, fuse_velocity: bool = True,
                 needs_attitude: bool = False) -> None:
        self.link = link
        self.estimator = estimator
        self.gate = gate
        self.log = log
        self.fuse_velocity = fuse_velocity
        self.taken = 0          # samples taken from the link
        self.fused = 0          # of them, those the estimator used
        self.stale = 0          # older than one already taken: dropped
        self.attitudes = 0      # samples that carried an attitude (after the gate)
        self.needs_attitude = needs_attitude
        self._t_last_s = -math.inf
        self.on_sample: Callable[[VehicleSample], None] | None = None   # each, as logged

    def step(self) -> int:
        """Take every sample the link delivered since the last call; how many were fused."""
        pending = getattr(self.link, "samples", None)
        fused = 0
        while pending:
            sample = pending.popleft()
            self.taken += 1
            if sample.t_s < self._t_last_s:
                self.stale += 1
                continue
            self._t_last_s = sample.t_s
            sample = self.gate.sample(sample)
            if sample.roll_pitch_yaw_rad is not None:
                self.attitudes += 1
            if self.log is not None:
                self.log.vehicle_sample(sample)
            if self.on_sample is not None:
                self.on_sample(sample)
            if not self.fuse_velocity and sample.v_b_flu_mps is not None:
                sample = dataclasses.replace(sample, v_b_flu_mps=None)
            if self.estimator.vehicle_sample(sample):
                fused += 1
        self.fused += fused
        return fused

    def readiness(self, vehicle: tuple[bool, str | None]) -> tuple[bool, str | None]:
        """The vehicle's ``(ready to arm, its refusal)`` as the preflight gate is to see it:
        not ready while the estimator needs an attitude and none came (see the module)."""
        if self.needs_attitude and self.attitudes == 0:
            return False, NO_ATTITUDE
        return vehicle
