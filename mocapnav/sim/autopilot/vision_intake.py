"""Which external poses the simulated autopilot's estimator takes, and when it believes each
was taken: the firmware's side of VISION_POSITION_ESTIMATE, ODOMETRY and ATT_POS_MOCAP for
:class:`~mocapnav.sim.autopilot.autopilot.SimAutopilot` (its module docstring says which
firmware fuses what).

A sample's time is the firmware's (:mod:`~mocapnav.sim.autopilot.timesync`: PX4's sync_stamp,
ArduPilot's jitter correction), less EKF2_EV_DELAY / VISO_DELAY_MS, fused by
:mod:`~mocapnav.sim.autopilot.vision_fusion`. Vision is on while EKF2_EV_CTRL fuses a position
(PX4) or VISO_TYPE is not 0 (ArduPilot).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import MocapPose, Odometry
from mocapnav.sim.autopilot.params import ParamTable
from mocapnav.sim.autopilot.timesync import JitterCorrection, Px4Timesync
from mocapnav.sim.autopilot.vision_fusion import (
    APM_POS_I_GATE,
    APM_POS_M_NSE_M,
    PX4_EVP_GATE_SD,
    PX4_EVP_NOISE_M,
    InnovationGate,
    VisionFusion,
    ardupilot_gate,
    px4_gate,
)

_PX4_FUSED_ESTIMATORS = frozenset({mavcommon.MAV_ESTIMATOR_TYPE_UNKNOWN,
                                   mavcommon.MAV_ESTIMATOR_TYPE_VISION,
                                   mavcommon.MAV_ESTIMATOR_TYPE_VIO})


class PoseCounts(Protocol):
    """Where the poses are counted (the autopilot's ``EndpointStats``)."""

    mocap_poses: int
    att_pos_mocap: int
    vision_poses: int
    odometry: int


class VisionIntake:
    """The external poses as the firmware reads them, with its ``params``; ``ardupilot``:
    ArduPilot's rules (else PX4's); ``fuse_att_pos_mocap``: PX4 fuses ATT_POS_MOCAP and
    ODOMETRY of estimator type MOCAP too."""

    def __init__(self, params: ParamTable, *, ardupilot: bool,
                 fuse_att_pos_mocap: bool, in_air: Callable[[], bool] = lambda: True) -> None:
        self.params = params
        self.in_air = in_air
        self.apm = ardupilot
        self.fuse_att_pos_mocap = fuse_att_pos_mocap
        self.timesync = Px4Timesync()          # PX4: the companion's clock (sim.autopilot.timesync)
        self.jitter = JitterCorrection()       # ArduPilot: vision stamps to its clock
        self.fusion = VisionFusion(clamp_old=ardupilot)

    def takes(self, event: MocapPose | Odometry, stats: PoseCounts,
              sim_now: Callable[[], float]) -> bool:
        """``event`` counted in ``stats``: does the estimator take it? ``sim_now`` advances the
        simulation and gives its time; it is called only when a sample is timed."""
        stats.mocap_poses += 1
        if isinstance(event, MocapPose):
            if event.source == "ATT_POS_MOCAP":
                stats.att_pos_mocap += 1
                return self.apm or self.fuse_att_pos_mocap
            stats.vision_poses += 1
            return self.enabled() and self._timed(sim_now(), event.t_s, event.p_w_m,
                                                  _variance_m2(event.covariance))
        stats.odometry += 1
        usable = event.p_w_m is not None and all(math.isfinite(c) for c in event.p_w_m)
        kind_ok = (self.apm or event.estimator_type in _PX4_FUSED_ESTIMATORS
                   or (event.estimator_type == mavcommon.MAV_ESTIMATOR_TYPE_MOCAP
                       and self.fuse_att_pos_mocap))
        return (usable and kind_ok and self.enabled()
                and self._timed(sim_now(), event.t_s, event.p_w_m))  # type: ignore[arg-type]

    def enabled(self) -> bool:
        """The firmware fuses external vision at all (its parameters say)."""
        if self.apm:
            return self.params.stored("VISO_TYPE", 1) != 0
        return int(self.params.stored("EKF2_EV_CTRL", 15)) & 0x3 != 0   # hpos/vpos fused

    def gate(self) -> InnovationGate:
        """The estimator's innovation gate, from its parameters (sim.autopilot.vision_fusion:
        EKF2_EVP_NOISE / EKF2_EVP_GATE; VISO_POS_M_NSE / EK3_POS_I_GATE)."""
        p = self.params
        if self.apm:
            return ardupilot_gate(p.stored("VISO_POS_M_NSE", APM_POS_M_NSE_M),
                                  p.stored("EK3_POS_I_GATE", APM_POS_I_GATE))
        return px4_gate(p.stored("EKF2_EVP_NOISE", PX4_EVP_NOISE_M),
                        p.stored("EKF2_EVP_GATE", PX4_EVP_GATE_SD))

    def _timed(self, now: float, usec_s: float, p_w_m: tuple[float, float, float],
               var_m2: float = 0.0) -> bool:
        """A vision sample stamped ``usec_s`` (the sender's clock) at the time the firmware
        gives it (sim.autopilot.timesync), fused into the estimate at simulator time ``now``
        through its innovation gate (a sample the gate refuses keeps the position: the
        estimator dead-reckons until its reset): False if dropped."""
        if self.apm:
            t = self.jitter.correct(usec_s, now) - self.params.stored("VISO_DELAY_MS", 10) / 1e3
        else:
            t = (self.timesync.sync_stamp(usec_s, now)
                 - self.params.stored("EKF2_EV_DELAY", 0.0) / 1e3)
        self.fusion.gate = self.gate()
        fused = self.fusion.fuse(now, t, p_w_m, var_m2, self.in_air())
        # ArduPilot's VisOdom is healthy on arrival (AP_VisualOdom_MAV.cpp _last_update_ms),
        # whatever EKF3 makes of the time; PX4's position comes only from what EKF2 fused
        return fused or self.apm


def _variance_m2(covariance: tuple[float, ...] | None) -> float:
    """The larger horizontal position variance of a VISION_POSITION_ESTIMATE's upper-triangle
    covariance (m^2; NED x and y are its elements 0 and 6), 0 when none was sent."""
    if covariance is None or len(covariance) < 7:
        return 0.0
    v = max(covariance[0], covariance[6])
    return v if math.isfinite(v) and v > 0 else 0.0
