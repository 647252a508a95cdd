"""Value types that flow between the core, the runtime and the adapters.

All are frozen; units and frames are in the field names (house style). The ``new_*``
functions at the end build the per-frame ones fast (core/records.py).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from mocapnav.core.records import fast_new


@dataclass(frozen=True, slots=True)
class BodyPose:
    """One tracked rigid body in one mocap frame, already in the Z-up world frame."""

    name: str
    p_w_m: tuple[float, float, float]
    q_wb_xyzw: tuple[float, float, float, float]
    yaw_w_rad: float
    tracking_valid: bool = True
    id: int = -1            # the mocap system's rigid-body id (-1: none, e.g. VRPN)


@dataclass(frozen=True, slots=True)
class MocapFrame:
    """A mocap frame: capture time on the daemon's clock (seconds), the mocap system's frame
    counter, and the bodies seen; ``t_source_s`` the frame's own time stamp on the mocap
    system's clock (seconds; NatNet's timestamp, VRPN's time), None when it carries none."""

    t_s: float
    frame_number: int
    bodies: tuple[BodyPose, ...]
    t_source_s: float | None = None

    def body(self, name: str) -> BodyPose | None:
        for b in self.bodies:
            if b.name == name:
                return b
        return None


@dataclass(frozen=True, slots=True)
class Estimate:
    """Filtered drone state at ``t_s``: world position/yaw, world velocity/yaw rate.

    ``coasting`` is true when no measurement was fused at ``t_s`` (a prediction across a gap);
    ``t_pose_s`` is the capture time of the last fused pose (equal to ``t_s`` when measured).
    ``var_*`` are the diagonal covariance entries (m^2, rad^2, (m/s)^2, (rad/s)^2).
    """

    t_s: float
    p_w_m: tuple[float, float, float]
    yaw_w_rad: float
    v_w_mps: tuple[float, float, float]
    yaw_rate_radps: float
    var_p_m2: tuple[float, float, float]
    var_yaw_rad2: float
    var_v_m2ps2: tuple[float, float, float]
    var_yaw_rate_rad2ps2: float
    coasting: bool
    t_pose_s: float | None = None      # None: measured at t_s


@dataclass(frozen=True, slots=True)
class Setpoint:
    """Desired pose in the world frame."""

    p_w_m: tuple[float, float, float]
    yaw_w_rad: float


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """Desired velocity in the body frame (x forward, y left, z up) and yaw rate (+ CCW)."""

    v_b_mps: tuple[float, float, float]
    yaw_rate_radps: float


ZERO_COMMAND = VelocityCommand((0.0, 0.0, 0.0), 0.0)


@dataclass(frozen=True, slots=True)
class Obstacle:
    """An obstacle box in the world frame: centre, horizontal size (full lengths) and yaw.

    Boxes have unbounded height (the thesis's obstacles reach the ceiling). ``v_w_mps`` is
    the centre's estimated horizontal velocity (world frame, m/s; zero for a static box),
    from its track (:mod:`mocapnav.core.tracks`); ``turns_w_m`` where the track last turned
    round (at most one point each way along its motion: a walker pacing to and fro);
    ``v_spread_mps`` how much that velocity changed lately (m/s, 0 on a steady walk: how far
    the prediction from it may be off, per second ahead)."""

    name: str
    c_w_m: tuple[float, float]
    size_m: tuple[float, float]
    yaw_w_rad: float = 0.0
    v_w_mps: tuple[float, float] = (0.0, 0.0)
    turns_w_m: tuple[tuple[float, float], ...] = ()
    v_spread_mps: float = 0.0


class DroneMode(enum.Enum):
    """What the vehicle reports it is doing (from navdata, MAVLink state or the simulator)."""

    UNKNOWN = "unknown"
    LANDED = "landed"
    TAKING_OFF = "taking_off"
    FLYING = "flying"
    HOVERING = "hovering"
    LANDING = "landing"
    EMERGENCY = "emergency"

    @property
    def airborne(self) -> bool:
        return self in (DroneMode.FLYING, DroneMode.HOVERING, DroneMode.TAKING_OFF,
                        DroneMode.LANDING)


class LinkAction(enum.Enum):
    """What the daemon asks of the vehicle."""

    IDLE = "idle"            # on the ground, motors off, nothing requested
    TAKEOFF = "takeoff"
    FLY = "fly"              # follow the velocity command
    HOVER = "hover"          # the vehicle's own position hold
    LAND = "land"
    EMERGENCY = "emergency"  # cut the motors


@dataclass(frozen=True, slots=True)
class LinkCommand:
    """The latest request to the drone link.

    ``twist_b`` (body-frame velocity and yaw rate) is used with FLY; ``v_b_est_mps``
    (estimated body velocity, m/s; None while the estimate only coasts) lets a link whose
    vehicle takes tilt commands (AR.Drone) close a velocity loop."""

    action: LinkAction
    twist_b: VelocityCommand = ZERO_COMMAND
    v_b_est_mps: tuple[float, float, float] | None = (0.0, 0.0, 0.0)
    yaw_w_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class VehicleSample:
    """What the vehicle's own sensors and estimator reported in one message, each part None
    when that message did not carry it (AR.Drone demo navdata has no rates or accelerations).

    ``t_s``: when it was received, on the daemon's clock (seconds); ``t_vehicle_s``: the
    vehicle's own timestamp when it sends one (seconds on its clock, which wraps on the AR.Drone
    every 2048 s), for measuring latency, never for ordering.

    Frames (REP 103): the body frame is FLU (x forward, y left, z up); the world frame is the
    vehicle's own level frame, z up, its yaw origin the vehicle's own (AR.Drone: the take-off
    heading; MAVLink: its local frame), not necessarily the mocap world's.

    - ``roll_pitch_yaw_rad``: the body's attitude as intrinsic Z-Y-X Euler angles of the FLU
      body in that level frame: roll + right side down, pitch + nose down, yaw + counter-
      clockwise seen from above.
    - ``rates_b_flu_radps``: the body rates about body x, y, z (gyroscopes).
    - ``specific_force_b_flu_mps2``: what the accelerometers read (m/s^2, body FLU): the
      acceleration minus gravity, so about (0, 0, +9.81) at rest.
    - ``v_b_flu_mps``: the vehicle's velocity estimate in the body frame (AR.Drone: optical
      flow).
    - ``altitude_m``: height above whatever is below the vehicle (AR.Drone: ultrasound, which
      reads the top of an obstacle flown over), + up.
    """

    t_s: float
    roll_pitch_yaw_rad: tuple[float, float, float] | None = None
    rates_b_flu_radps: tuple[float, float, float] | None = None
    specific_force_b_flu_mps2: tuple[float, float, float] | None = None
    v_b_flu_mps: tuple[float, float, float] | None = None
    altitude_m: float | None = None
    t_vehicle_s: float | None = None


# The per-frame paths' constructors (core/records.py): every field, positionally; the same
# frozen values as the classes' own __init__ makes.
new_body_pose = fast_new(BodyPose)
new_mocap_frame = fast_new(MocapFrame)
new_estimate = fast_new(Estimate)
new_velocity_command = fast_new(VelocityCommand)
new_link_command = fast_new(LinkCommand)
