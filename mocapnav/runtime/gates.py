"""The plausibility gate on the flight's inputs: mocap bodies no real system could have tracked
and vehicle reports no real vehicle could have sent are dropped before they reach the filter or
the supervisor, each counted by reason (``pose:outside_room``, ``velocity:...``,
``battery:...``, ``sample:<part>:<why>`` for a vehicle sample's part) in the flight's
``rejected`` counter."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

from mocapnav.core.plausibility import (
    PlausibilityParams,
    battery_problem,
    pose_problem,
    velocity_problem,
)
from mocapnav.core.types import MocapFrame, VehicleSample
from mocapnav.interfaces import VehicleStatus

_SAMPLE_VECTORS = ("roll_pitch_yaw_rad", "rates_b_flu_radps", "specific_force_b_flu_mps2")


class InputGate:
    """Gates frames and vehicle status against ``params``; counts what it drops in
    ``rejected``."""

    def __init__(self, params: PlausibilityParams, rejected: Counter[str]) -> None:
        self.params = params
        self.rejected = rejected
        self._status_seen: VehicleStatus | None = None
        self._status_gated = VehicleStatus()

    def frame(self, frame: MocapFrame) -> MocapFrame:
        """``frame`` without the bodies no real system could have tracked (counted)."""
        params = self.params
        for b in frame.bodies:
            if pose_problem(b, params) is not None:
                break
        else:
            return frame                # the common case: every body plausible
        problems = [pose_problem(b, params) for b in frame.bodies]   # (pure: the same again)
        for why in problems:
            if why is not None:
                self.rejected[f"pose:{why}"] += 1
        return MocapFrame(frame.t_s, frame.frame_number,
                          tuple(b for b, why in zip(frame.bodies, problems) if why is None),
                          frame.t_source_s)

    def status(self, st: VehicleStatus) -> VehicleStatus:
        """``st`` with implausible fields dropped (each new report counted once)."""
        if st is self._status_seen:
            return self._status_gated
        self._status_seen = st
        changes: dict = {}
        if st.v_b_mps is not None and (why := velocity_problem(st.v_b_mps, self.params)):
            self.rejected[f"velocity:{why}"] += 1
            changes.update(v_b_mps=None, t_v_b_s=None, p_w_m=None)
        elif st.p_w_m is not None and not all(math.isfinite(c) for c in st.p_w_m):
            self.rejected["position:non_finite"] += 1
            changes["p_w_m"] = None
        if st.battery_pct is not None and (why := battery_problem(st.battery_pct,
                                                                  self.params)):
            self.rejected[f"battery:{why}"] += 1
            changes["battery_pct"] = None
        self._status_gated = dataclasses.replace(st, **changes) if changes else st
        return self._status_gated

    def sample(self, s: VehicleSample) -> VehicleSample:
        """``s`` with the parts no real vehicle could have reported dropped (counted as
        ``sample:<part>:<why>``): a velocity :func:`velocity_problem` refuses, a vector or an
        altitude that is not finite."""
        changes: dict = {}
        if s.v_b_flu_mps is not None and (why := velocity_problem(s.v_b_flu_mps, self.params)):
            self.rejected[f"sample:v_b_flu_mps:{why}"] += 1
            changes["v_b_flu_mps"] = None
        for name in _SAMPLE_VECTORS:
            v = getattr(s, name)
            if v is not None and not all(math.isfinite(c) for c in v):
                self.rejected[f"sample:{name}:non_finite"] += 1
                changes[name] = None
        if s.altitude_m is not None and not math.isfinite(s.altitude_m):
            self.rejected["sample:altitude_m:non_finite"] += 1
            changes["altitude_m"] = None
        return dataclasses.replace(s, **changes) if changes else s
