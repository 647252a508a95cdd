"""The daemon's configuration: YAML -> frozen, validated dataclasses.

The defaults below are the documented ``configs/default.yaml`` (a test keeps the two equal);
a user config may override any subset of keys. Units are in the key names.
"""

from __future__ import annotations

import ipaddress
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from mocapnav.core.avoidance_params import AvoidanceParams
from mocapnav.core.checked import (
    ACCEL_MAX_MPS2,
    DAY_S,
    GAIN_MAX,
    LENGTH_MAX_M,
    PERIOD_MIN_S,
    RATE_MAX_RADPS,
    SEED_MAX,
    SIGMA_MIN,
    SPEED_MAX_MPS,
    SPEED_MIN_MPS,
    Checked,
    name_problem,
    num,
    oversized_integer,
    valid,
)
from mocapnav.core.ekf_params import EkfParams
from mocapnav.core.estimator_params import EstimatorKind, EstimatorParams
from mocapnav.core.geofence import GeofenceParams
from mocapnav.core.latency import LatencyParams
from mocapnav.core.pilot import JoystickMapping, KeyboardMapping
from mocapnav.core.pid import PidGains
from mocapnav.core.plausibility import PlausibilityParams
from mocapnav.core.preflight_params import PreflightParams
from mocapnav.core.simparams import MocapParams, VehicleParams, WindParams
from mocapnav.core.tilt import TiltParams
from mocapnav.errors import ConfigError
from mocapnav.files import read_signing_key, read_text_file  # noqa: F401 - the key re-exported
from mocapnav.yaml_binding import Builder, join_path

MAX_DEPTH = 32
"""The deepest nesting of lists and mappings a YAML file may have (ours need 4): deeper is
refused before Python's recursion limit is anywhere near."""

MAX_INT_CHARS = 100
"""An integer literal longer than this is refused by the reader itself (Python's ``int()``
refuses beyond 4300 digits); shorter ones are vetted with the rest of the numbers."""


@dataclass(frozen=True, slots=True)
class DroneConfig(Checked):
    rigid_body: str = valid("drone", name_problem)
    hull_radius_m: float = num(0.3, ge=0, le=LENGTH_MAX_M)


def _multicast_problem(group: str | None) -> str | None:
    """None for None (unicast) or an IPv4 multicast address (224.0.0.0/4), else why not."""
    if group is None:
        return None
    try:
        ok = ipaddress.IPv4Address(group).is_multicast
    except ValueError:
        ok = False
    return None if ok else (f"expected an IPv4 multicast address (224.0.0.0 to "
                            f"239.255.255.255) or null, got {group!r}")


@dataclass(frozen=True, slots=True)
class MocapConfig(Checked):
    """How the mocap system streams: Motive's default is Y-up (converted to Z-up on receipt)."""

    up_axis: Literal["y", "z"] = "y"
    # e.g. 239.255.42.99 (Motive's); None: unicast
    natnet_multicast_group: str | None = valid(None, _multicast_problem)
    natnet_data_port: int = num(1511, gt=0, lt=65536)
    # the rate the mocap streams at (Hz); 0: the rate a NatNet server declares, else the rate
    # measured on the ground. Frames arriving much faster are a mocap_conflict
    expected_rate_hz: float = num(0.0, ge=0, le=10_000)


@dataclass(frozen=True, slots=True)
class EstimatorConfig(Checked):
    """``kind``: which estimator (:data:`mocapnav.core.estimation.ESTIMATOR_KINDS`): ``cv``, the
    constant-velocity filter, or ``ekf``, the attitude-driven EKF (its model's own parameters
    in ``ekf``); the rest are shared by both (docs/configuration.md)."""

    kind: EstimatorKind = "cv"
    accel_noise_xyz_mps2: tuple[float, float, float] = num((1.0, 1.0, 1.0), ge=SIGMA_MIN,
                                                            le=ACCEL_MAX_MPS2)
    accel_noise_yaw_radps2: float = num(0.5, ge=SIGMA_MIN, le=ACCEL_MAX_MPS2)
    meas_sigma_xyz_m: tuple[float, float, float] = num((0.003, 0.003, 0.003), ge=SIGMA_MIN,
                                                       le=LENGTH_MAX_M)
    meas_sigma_yaw_rad: float = num(0.01, ge=SIGMA_MIN, le=math.pi)
    coast_period_s: float = num(0.03, ge=PERIOD_MIN_S, le=DAY_S)
    fuse_vehicle_velocity: bool = True
    vehicle_velocity_sigma_mps: float = num(0.05, ge=SIGMA_MIN, le=SPEED_MAX_MPS)
    gate_chi2: float = num(25.0, gt=0, le=1e6)
    gate_min_m: float = num(0.2, ge=0, le=LENGTH_MAX_M)
    flip_max_rad: float = num(0.8, gt=0, le=math.pi)
    reset_after_rejections: int = num(12, ge=1, le=100_000)
    ekf: EkfParams = field(default_factory=EkfParams)

    def params(self) -> EstimatorParams:
        return EstimatorParams(
            accel_noise_xyz_mps2=self.accel_noise_xyz_mps2,
            accel_noise_yaw_radps2=self.accel_noise_yaw_radps2,
            meas_sigma_xyz_m=self.meas_sigma_xyz_m, meas_sigma_yaw_rad=self.meas_sigma_yaw_rad,
            coast_period_s=self.coast_period_s, gate_chi2=self.gate_chi2,
            gate_min_m=self.gate_min_m, flip_max_rad=self.flip_max_rad,
            reset_after_rejections=self.reset_after_rejections,
            vehicle_velocity_sigma_mps=self.vehicle_velocity_sigma_mps,
        )


@dataclass(frozen=True, slots=True)
class FailsafeConfig(Checked):
    """The failsafe ladder (docs/safety.md): mocap loss, link loss, battery."""

    coast_s: float = num(0.5, gt=0, le=DAY_S)
    coast_measured_s: float = num(0.5, gt=0, le=DAY_S)   # coast_s while the velocity is measured
    coast_sigma_max_m: float = num(0.15, gt=0, le=LENGTH_MAX_M)
    lost_land_s: float = num(3.0, gt=0, le=DAY_S)
    link_timeout_s: float = num(1.0, ge=0.1, le=DAY_S)
    link_lost_end_s: float = num(10.0, gt=0, le=DAY_S)
    land_retry_s: float = num(20.0, gt=0, le=DAY_S)
    battery_warn_pct: float = num(20.0, ge=0, le=100)
    battery_land_pct: float = num(10.0, ge=0, le=100)
    # bound each command so the vehicle's own failsafe on it, were it the last, stays clear of
    # the boxes and the fence (core/envelope.py, docs/safety.md)
    watchdog_envelope: bool = True


@dataclass(frozen=True, slots=True)
class ArdroneLinkConfig(Checked):
    """The AR.Drone link: AT commands at a fixed rate from the latest control output (the SDK's
    ~30 Hz), the ``control:*`` limits sent at start-up (from ``velocity_loop``), and how long
    without navdata before the user is told. ``navdata``: ``demo`` (15 Hz, attitude, altitude
    and velocity) or ``full`` (200 Hz, the inertial sensors, ultrasound and optical flow too:
    docs/protocols.md section 3)."""

    command_rate_hz: float = num(30.0, ge=10, le=100)
    send_control_limits: bool = True
    no_navdata_warn_s: float = num(2.0, gt=0, le=60)
    navdata: Literal["demo", "full"] = "demo"


@dataclass(frozen=True, slots=True)
class MavlinkLinkConfig(Checked):
    """A MAVLink vehicle: which autopilot (its modes, arming and take-off sequence), how the
    external position reaches its estimator and at which steady rate (PX4 asks 30-50 Hz), and
    the serial baud rate when the URL names none."""

    flavour: Literal["px4", "ardupilot"] = "px4"
    position_message: Literal["vision_position_estimate", "odometry", "att_pos_mocap"] = (
        "vision_position_estimate")
    position_rate_hz: float = num(30.0, ge=1, le=100)
    serial_baud: int = num(921600, ge=1200, le=12_000_000)
    # ArduPilot without GPS needs an EKF origin: WGS84 degrees, metres above mean sea level
    ekf_origin_lat_deg: float = num(47.397742, ge=-90, le=90)
    ekf_origin_lon_deg: float = num(8.545594, ge=-180, le=180)
    ekf_origin_alt_m: float = num(488.0, ge=-1000, le=10000)
    # how long a take-off asks a vehicle that refuses to arm (settling after boot, no vision)
    arm_timeout_s: float = num(60.0, ge=1, le=3600)
    # MAVLink 2 signing: a file holding the vehicle's 32-byte secret (64 hex digits or raw);
    # null: unsigned (docs/safety.md, "Faults during a flight")
    signing_key_file: str | None = None


@dataclass(frozen=True, slots=True)
class LinkConfig(Checked):
    """Per-protocol settings of the link to the drone (the URL chooses which is used)."""

    ardrone: ArdroneLinkConfig = field(default_factory=ArdroneLinkConfig)
    mavlink: MavlinkLinkConfig = field(default_factory=MavlinkLinkConfig)


@dataclass(frozen=True, slots=True)
class OperatorConfig(Checked):
    """The pilot's devices: a joystick (Linux joystick interface, e.g. /dev/input/js0; null:
    none) with its mapping, and the dashboard's keyboard."""

    joystick: str | None = None
    joystick_mapping: JoystickMapping = field(default_factory=JoystickMapping)
    keyboard: KeyboardMapping = field(default_factory=KeyboardMapping)


@dataclass(frozen=True, slots=True)
class LinearAxisGains(Checked):
    """Position axis: error in m -> velocity in m/s."""

    kp_per_s: float = num(1.5, ge=0, le=GAIN_MAX)
    ki_per_s2: float = num(0.5, ge=0, le=GAIN_MAX)
    kd: float = num(0.0, ge=0, le=GAIN_MAX)
    i_max_mps: float = num(0.2, ge=0, le=SPEED_MAX_MPS)
    out_max_mps: float = num(0.5, gt=0, le=SPEED_MAX_MPS)

    def gains(self) -> PidGains:
        return PidGains(self.kp_per_s, self.ki_per_s2, self.kd, self.i_max_mps,
                        self.out_max_mps)


@dataclass(frozen=True, slots=True)
class YawAxisGains(Checked):
    """Yaw axis: error in rad -> yaw rate in rad/s."""

    kp_per_s: float = num(1.5, ge=0, le=GAIN_MAX)
    ki_per_s2: float = num(0.0, ge=0, le=GAIN_MAX)
    kd: float = num(0.0, ge=0, le=GAIN_MAX)
    i_max_radps: float = num(0.1, ge=0, le=RATE_MAX_RADPS)
    out_max_radps: float = num(1.0, gt=0, le=RATE_MAX_RADPS)

    def gains(self) -> PidGains:
        return PidGains(self.kp_per_s, self.ki_per_s2, self.kd, self.i_max_radps,
                        self.out_max_radps)


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    x: LinearAxisGains = field(default_factory=LinearAxisGains)
    y: LinearAxisGains = field(default_factory=LinearAxisGains)
    z: LinearAxisGains = field(default_factory=lambda: LinearAxisGains(
        kp_per_s=1.0, ki_per_s2=0.2, kd=0.0, i_max_mps=0.1))
    yaw: YawAxisGains = field(default_factory=YawAxisGains)


@dataclass(frozen=True, slots=True)
class NavigatorConfig(Checked):
    position_tolerance_m: float = num(0.20, gt=0, le=LENGTH_MAX_M)
    yaw_tolerance_deg: float = num(8.6, gt=0, le=180)
    nominal_speed_mps: float = num(0.2, ge=SPEED_MIN_MPS, le=SPEED_MAX_MPS)
    timeout_margin_s: float = num(30.0, ge=0, le=DAY_S)
    takeoff_timeout_s: float = num(15.0, gt=0, le=DAY_S)
    landing_timeout_s: float = num(15.0, gt=0, le=DAY_S)
    first_pose_timeout_s: float = num(5.0, gt=0, le=DAY_S)


@dataclass(frozen=True, slots=True)
class SimConfig(Checked):
    seed: int = num(0, ge=0, le=SEED_MAX)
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
    latency: LatencyParams = field(default_factory=LatencyParams)
    avoidance: AvoidanceParams = field(default_factory=AvoidanceParams)
    geofence: GeofenceParams = field(default_factory=GeofenceParams)
    preflight: PreflightParams = field(default_factory=PreflightParams)
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    plausibility: PlausibilityParams = field(default_factory=PlausibilityParams)
    operator: OperatorConfig = field(default_factory=OperatorConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    sim: SimConfig = field(default_factory=SimConfig)

    @property
    def yaw_tolerance_rad(self) -> float:
        return math.radians(self.navigator.yaw_tolerance_deg)


_FLOAT_TAG = "tag:yaml.org,2002:float"
_INT_TAG = "tag:yaml.org,2002:int"
_MERGE_TAG = "tag:yaml.org,2002:merge"
_TIMESTAMP_TAG = "tag:yaml.org,2002:timestamp"

# YAML 1.1's floats (PyYAML's) plus YAML 1.2's: an exponent without a dot or without a sign
# (1e3, -2E-4, 1.5e3) and a signed leading dot (-.5). Never a bare integer: ints stay ints.
_FLOAT_RE = re.compile(r"""^(?:
     [-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
    |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.VERBOSE)


class _Checks:
    """What mocapnav adds to PyYAML's safe loading, over either parser (this mixin goes first):
    YAML 1.2 floats, a bounded nesting depth, duplicate keys and oversized integers refused;
    errors are ConfigErrors naming ``source`` and the key path. One instance per document."""

    # YAML 1.2 floats in place of 1.1's; no implicit timestamps (1.2 has none, and no key is
    # a date: ``name: 2024-01-31`` is a string)
    yaml_implicit_resolvers = {
        first: [(tag, _FLOAT_RE if tag == _FLOAT_TAG else rx) for tag, rx in resolvers
                if tag != _TIMESTAMP_TAG]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}

    def __init__(self, text: str, source: str) -> None:
        self._start(text)
        self.source = source
        self._parts: list[str | int] = []    # key path of the node being composed
        self._depth = 0                      # lists and mappings open around it

    offsets_in_bytes = False
    """Whether the reader's error positions count bytes of UTF-8 (libyaml) or characters."""

    def _start(self, text: str) -> None:
        """The parser's, composer's, constructor's and resolver's own set-up."""
        raise NotImplementedError

    def fail(self, parts: list[str | int], message: str) -> ConfigError:
        path = ""
        for part in parts:
            path = join_path(path, part)
        return ConfigError(f"{self.source}: {path or '<top>'}: {message}")

    def compose_node(self, parent: Any, index: Any) -> Any:
        if parent is None:
            return self._compose_counted(parent, index)
        if isinstance(parent, yaml.SequenceNode):
            self._parts.append(index)
        else:   # a mapping: ``index`` is the key node (None while the key itself is composed)
            self._parts.append(index.value if isinstance(index, yaml.ScalarNode) else "?")
        try:
            return self._compose_counted(parent, index)
        finally:
            self._parts.pop()

    def _compose_counted(self, parent: Any, index: Any) -> Any:
        if not self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent):
            return super().compose_node(parent, index)   # type: ignore[misc]
        if self._depth >= MAX_DEPTH:
            mark = self.peek_event().start_mark
            raise self.fail(self._parts, f"expected at most {MAX_DEPTH} levels of nested lists "
                                         f"and mappings, got more (line {mark.line + 1}, "
                                         f"column {mark.column + 1})")
        self._depth += 1
        try:
            return super().compose_node(parent, index)   # type: ignore[misc]
        finally:
            self._depth -= 1

    def vet(self, root: yaml.Node) -> None:
        """Refuse duplicate keys (PyYAML keeps the last silently) and integer literals too long
        to convert, with the key path. Iterative: aliases may nest deeper than the text."""
        seen: set[int] = set()
        todo: list[tuple[yaml.Node, list[str | int]]] = [(root, [])]
        while todo:
            node, parts = todo.pop()
            if id(node) in seen:
                continue
            seen.add(id(node))
            if isinstance(node, yaml.MappingNode):
                lines: dict[tuple[str, str], int] = {}   # (tag, key) -> its line
                for key, value in node.value:
                    if not isinstance(key, yaml.ScalarNode) or key.tag == _MERGE_TAG:
                        todo.append((value, [*parts, "<<" if key.tag == _MERGE_TAG else "?"]))
                        continue    # a merge (<<) may override keys: YAML says so
                    line = key.start_mark.line + 1
                    ident = (key.tag, key.value)
                    if ident in lines:
                        raise self.fail([*parts, key.value],
                                        f"expected each key once, got a duplicate key "
                                        f"{key.value!r} (lines {lines[ident]} and {line})")
                    lines[ident] = line
                    todo.append((value, [*parts, key.value]))
            elif isinstance(node, yaml.SequenceNode):
                todo.extend((item, [*parts, i]) for i, item in enumerate(node.value))
            elif node.tag == _INT_TAG and len(node.value) > MAX_INT_CHARS:
                n_digits = sum(c.isdigit() for c in node.value)
                raise self.fail(parts, oversized_integer(n_digits))


class PurePythonLoader(_Checks, yaml.SafeLoader):
    """PyYAML's own scanner and parser, in Python: the loader where PyYAML was built without
    libyaml (``yaml.__with_libyaml__`` False). About 100-400 KB/s, and quadratic in the depth
    of nested flow collections (``{a: {a: ...}}``)."""

    def _start(self, text: str) -> None:
        yaml.SafeLoader.__init__(self, text)


if yaml.__with_libyaml__:
    class LibyamlLoader(_Checks, yaml.composer.Composer, yaml.cyaml.CParser,
                        yaml.constructor.SafeConstructor, yaml.resolver.Resolver):
        """libyaml's scanner and parser (C, as in ``yaml.CSafeLoader``) under PyYAML's own
        composer, in Python, so that the key path and depth bound above see every node: the
        loader wherever PyYAML carries libyaml (its wheels do). Five times faster than
        :class:`PurePythonLoader` (configs/default.yaml 7.7 ms against 38 ms; a 1.3 KB
        mission 2.0 against 8.6 ms), and linear in nesting. The same values for every YAML
        file of the repository; on malformed or unusual text the two parsers differ in a few
        places (docs/configuration.md, "How YAML is read"), and a scanner's or parser's
        complaint is worded by libyaml."""

        offsets_in_bytes = True

        def _start(self, text: str) -> None:
            yaml.cyaml.CParser.__init__(self, text)
            yaml.composer.Composer.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)

    LOADER: type[_Checks] = LibyamlLoader
else:   # pragma: no cover - PyYAML's wheels carry libyaml
    LOADER = PurePythonLoader


def read_yaml(path: Path, loader_class: type[_Checks] | None = None) -> Any:
    """Parse a YAML file (safe types only) with :data:`LOADER` (or ``loader_class``); errors
    name the file and the key path or line.

    Beyond ``yaml.safe_load``: YAML 1.2 numbers (``1e3``, ``-2E-4``, ``-.5``) are floats,
    duplicate keys are refused, and so is nesting deeper than :data:`MAX_DEPTH`."""
    return parse_yaml(read_text_file(path), str(path), loader_class)


def parse_yaml(text: str, source: str, loader_class: type[_Checks] | None = None) -> Any:
    """:func:`read_yaml` on text already read (a ``--set`` value, say): the same values and
    checks; errors begin with ``source`` (a file's path, or ``--set KEY``)."""
    deep = _flow_depth_line(text)
    if deep is not None:
        raise ConfigError(f"{source}: expected at most {MAX_DEPTH} levels of nested lists and "
                          f"mappings, got more (line {deep})")
    cls = loader_class or LOADER
    loader: Any = None
    try:
        loader = cls(text, source)
        root = loader.get_single_node()
        if root is None:
            return None
        loader.vet(root)
        return loader.construct_document(root)
    except yaml.reader.ReaderError as e:
        # a character YAML does not allow (NUL, most C0 controls, DEL): where, as a line
        where, what = "", str(e).split("\n")[0]
        if isinstance(e.character, int) and isinstance(e.position, int):
            line, column = _line_column(text, e.position, cls.offsets_in_bytes)
            where, what = (f" (line {line}, column {column})",
                           f"unacceptable character #x{e.character:04x}: {e.reason}")
        raise ConfigError(f"{source}: not valid YAML{where}: {what}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ConfigError(f"{source}: not valid YAML{where}: {getattr(e, 'problem', e)}") from None
    except ConfigError:
        raise
    except (ValueError, OverflowError, IndexError, KeyError, AttributeError, TypeError) as e:
        # a constructor's own complaint (PyYAML's raise these on, e.g., "!!int" with no value)
        raise ConfigError(f"{source}: not valid YAML: {type(e).__name__}: {e}") from None
    finally:
        if loader is not None:
            loader.dispose()


def _line_column(text: str, offset: int, in_bytes: bool) -> tuple[int, int]:
    """1-based line and column (in characters) of ``offset`` into ``text``: a character
    index (PyYAML's reader), or with ``in_bytes`` a byte offset into its UTF-8 (libyaml's)."""
    if in_bytes:
        head = text.encode("utf-8")[:offset].decode("utf-8", errors="replace")
    else:
        head = text[:offset]
    return head.count("\n") + 1, len(head) - (head.rfind("\n") + 1) + 1


def _flow_depth_line(text: str) -> int | None:
    """The line where ``[``/``{`` flow nesting first goes deeper than ``4 * MAX_DEPTH``
    (outside quotes and comments), else None: PyYAML scans nested flow collections in
    quadratic time, so a pathological depth is refused before it sees it (moderately deep
    nesting is refused by the loader, naming the key path)."""
    depth, line, quote, comment = 0, 1, "", False
    prev = " "
    for ch in text:
        if ch == "\n":
            line, comment = line + 1, False
        elif comment:
            pass
        elif quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"" and prev in " \t[{,:":
            quote = ch
        elif ch == "#" and prev in " \t":
            comment = True
        elif ch in "[{":
            depth += 1
            if depth > 4 * MAX_DEPTH:
                return line
        elif ch in "]}":
            depth = max(0, depth - 1)
        prev = ch
    return None


def load_config(path: str | Path | None = None) -> Config:
    """The defaults, overridden by the keys of ``path`` when given."""
    if path is None:
        return Config()
    p = Path(path)
    data = read_yaml(p)
    if data is None:
        return Config()
    return Builder(str(p)).build(Config, data, base=Config())
