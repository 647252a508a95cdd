"""The daemon's configuration: YAML -> frozen, validated dataclasses.

The defaults below are the documented ``configs/default.yaml`` (a test keeps the two equal);
a user config may override any subset of keys. Units are in the key names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from mocapnav.core.avoidance import AvoidanceParams
from mocapnav.core.checked import Checked, num
from mocapnav.core.estimator import EstimatorParams
from mocapnav.core.pid import PidGains
from mocapnav.core.tilt import TiltParams
from mocapnav.errors import ConfigError
from mocapnav.schema import Builder


@dataclass(frozen=True, slots=True)
class DroneConfig(Checked):
    rigid_body: str = "drone"
    hull_radius_m: float = num(0.3, ge=0)


@dataclass(frozen=True, slots=True)
class MocapConfig(Checked):
    """How the mocap system streams: Motive's default is Y-up (converted to Z-up on receipt)."""

    up_axis: Literal["y", "z"] = "y"
    natnet_multicast_group: str | None = None   # e.g. 239.255.42.99 (Motive's); None: unicast
    natnet_data_port: int = num(1511, gt=0, lt=65536)


@dataclass(frozen=True, slots=True)
class EstimatorConfig(Checked):
    accel_noise_xyz_mps2: tuple[float, float, float] = num((1.0, 1.0, 1.0), gt=0)
    accel_noise_yaw_radps2: float = num(0.5, gt=0)
    meas_sigma_xyz_m: tuple[float, float, float] = num((0.01, 0.01, 0.01), gt=0)
    meas_sigma_yaw_rad: float = num(0.01, gt=0)
    coast_period_s: float = num(0.03, gt=0)
    max_coast_s: float = num(3.0, gt=0)
    fuse_vehicle_velocity: bool = True
    vehicle_velocity_sigma_mps: float = num(0.05, gt=0)

    def params(self) -> EstimatorParams:
        return EstimatorParams(
            accel_noise=(*self.accel_noise_xyz_mps2, self.accel_noise_yaw_radps2),
            meas_sigma=(*self.meas_sigma_xyz_m, self.meas_sigma_yaw_rad),
            coast_period_s=self.coast_period_s,
        )


@dataclass(frozen=True, slots=True)
class LinearAxisGains(Checked):
    """Position axis: error in m -> velocity in m/s."""

    kp_per_s: float = num(1.5, ge=0)
    ki_per_s2: float = num(0.5, ge=0)
    kd: float = num(0.0, ge=0)
    i_max_mps: float = num(0.2, ge=0)
    out_max_mps: float = num(0.5, gt=0)

    def gains(self) -> PidGains:
        return PidGains(self.kp_per_s, self.ki_per_s2, self.kd, self.i_max_mps,
                        self.out_max_mps)


@dataclass(frozen=True, slots=True)
class YawAxisGains(Checked):
    """Yaw axis: error in rad -> yaw rate in rad/s."""

    kp_per_s: float = num(1.5, ge=0)
    ki_per_s2: float = num(0.0, ge=0)
    kd: float = num(0.0, ge=0)
    i_max_radps: float = num(0.1, ge=0)
    out_max_radps: float = num(1.0, gt=0)

    def gains(self) -> PidGains:
        return PidGains(self.kp_per_s, self.ki_per_s2, self.kd, self.i_max_radps,
                        self.out_max_radps)


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    x: LinearAxisGains = field(default_factory=LinearAxisGains)
    y: LinearAxisGains = field(default_factory=LinearAxisGains)
    z: LinearAxisGains = field(default_factory=lambda: LinearAxisGains(
        kp_per_s=1.0, ki_per_s2=0.2, i_max_mps=0.1))
    yaw: YawAxisGains = field(default_factory=YawAxisGains)


@dataclass(frozen=True, slots=True)
class NavigatorConfig(Checked):
    position_tolerance_m: float = num(0.20, gt=0)
    yaw_tolerance_deg: float = num(8.6, gt=0, le=180)
    nominal_speed_mps: float = num(0.2, gt=0)
    timeout_margin_s: float = num(30.0, ge=0)
    takeoff_timeout_s: float = num(15.0, gt=0)
    landing_timeout_s: float = num(15.0, gt=0)
    first_pose_timeout_s: float = num(5.0, gt=0)


@dataclass(frozen=True, slots=True)
class VehicleParams(Checked):
    """AR.Drone model constants (simulator-model.md); SI units in the names."""

    tilt_max_rad: float = num(0.209, gt=0)
    vz_max_mps: float = num(0.7, gt=0)
    yaw_rate_max_radps: float = num(1.75, gt=0)
    tau_tilt_s: float = num(0.10, gt=0)
    tau_vz_s: float = num(0.71, gt=0)
    tau_yaw_s: float = num(0.10, gt=0)
    drag_per_s: float = num(0.58, ge=0)
    command_delay_s: float = num(0.10, ge=0)
    hover_brake_s: float = num(0.5, gt=0)
    hover_bias_mps: float = num(0.03, ge=0)
    hover_bias_period_s: float = num(5.0, gt=0)
    hover_noise_mps: float = num(0.05, ge=0)
    takeoff_altitude_m: float = num(0.8, gt=0)
    land_speed_mps: float = num(0.5, gt=0)
    altitude_max_m: float = num(3.0, gt=0)
    link_timeout_s: float = num(2.0, gt=0)
    battery_drain_pct_per_s: float = num(0.083333, ge=0)   # about 20 minutes of flight
    substep_s: float = num(0.001, gt=0)


@dataclass(frozen=True, slots=True)
class MocapParams(Checked):
    rate_hz: float = num(120.0, ge=100, le=360)
    latency_s: float = num(0.005, ge=0)
    latency_jitter_s: float = num(0.001, ge=0)
    pos_noise_m: float = num(0.00015, ge=0)
    pos_bias_sigma_m: float = num(0.0001, ge=0)
    pos_bias_tau_s: float = num(1.0, gt=0)
    yaw_noise_rad: float = num(0.001, ge=0)
    burst_p_lose: float = num(0.0, ge=0, le=1)      # random occlusion chain, per frame (0: off)
    burst_p_recover: float = num(0.2, gt=0, le=1)
    outlier_p: float = num(0.0, ge=0, le=1)         # rare jumps per frame (0: off)
    outlier_m: float = num(0.5, ge=0)


@dataclass(frozen=True, slots=True)
class WindParams(Checked):
    """Ornstein-Uhlenbeck wind per horizontal axis (world frame)."""

    sigma_mps: float = num(0.1, ge=0)
    tau_s: float = num(2.0, gt=0)
    mean_w_mps: tuple[float, float] = num((0.0, 0.0))


@dataclass(frozen=True, slots=True)
class SimConfig(Checked):
    seed: int = num(0, ge=0)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    mocap: MocapParams = field(default_factory=MocapParams)
    wind: WindParams = field(default_factory=WindParams)


@dataclass(frozen=True, slots=True)
class Config:
    drone: DroneConfig = field(default_factory=DroneConfig)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    velocity_loop: TiltParams = field(default_factory=TiltParams)
    avoidance: AvoidanceParams = field(default_factory=AvoidanceParams)
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    sim: SimConfig = field(default_factory=SimConfig)

    @property
    def yaw_tolerance_rad(self) -> float:
        return math.radians(self.navigator.yaw_tolerance_deg)


def read_yaml(path: Path) -> Any:
    """``yaml.safe_load`` a file; errors name the file (and line, when YAML gives one)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: cannot read: {e}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ConfigError(f"{path}: not valid YAML{where}: {getattr(e, 'problem', e)}") from None


def load_config(path: str | Path | None = None) -> Config:
    """The defaults, overridden by the keys of ``path`` when given."""
    if path is None:
        return Config()
    p = Path(path)
    data = read_yaml(p)
    if data is None:
        return Config()
    return Builder(str(p)).build(Config, data, base=Config())
