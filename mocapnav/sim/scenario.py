"""A mission and a config as the simulator's scenario: the one place the simulator's inputs
are read from the config and mission types (the model in ``sim/model/`` takes plain
parameters and knows neither)."""

from __future__ import annotations

from mocapnav.config import Config
from mocapnav.core.simparams import WindParams
from mocapnav.mission import Mission
from mocapnav.sim.model.simulator import SimScenario


def scenario_of(mission: Mission, cfg: Config) -> SimScenario:
    """The room ``mission`` describes, with ``cfg.sim.wind`` for what it leaves out."""
    w = mission.wind
    base = cfg.sim.wind
    wind = WindParams(sigma_mps=base.sigma_mps if w.sigma_mps is None else w.sigma_mps,
                      tau_s=base.tau_s if w.tau_s is None else w.tau_s,
                      mean_w_mps=w.mean_mps)
    return SimScenario(mission.start_p_w_m, mission.start_yaw_w_rad, mission.obstacles,
                       mission.occlusions, wind, cfg.drone.rigid_body)
