"""Measures of a flight against the simulator's ground truth."""

from __future__ import annotations

import math

import numpy as np

from mocapnav.sim.model.simulator import Simulator


def truth_arrays(sim: Simulator) -> dict[str, np.ndarray]:
    """Ground truth per mocap frame: t_s, p_w_m (n, 3), yaw_w_rad, occluded."""
    tr = sim.truth
    return {
        "t_s": np.array([s.t_s for s in tr]),
        "p_w_m": np.array([s.p_w_m for s in tr]).reshape(-1, 3),
        "yaw_w_rad": np.array([s.yaw_w_rad for s in tr]),
        "occluded": np.array([s.occluded for s in tr], dtype=bool),
    }


def rms(values: np.ndarray) -> float:
    """Root mean square of ``values`` (NaN when empty)."""
    return float(math.sqrt(np.mean(np.square(values)))) if values.size else math.nan
