"""Velocity demand -> AR.Drone normalized command (the inner velocity loop).

The AR.Drone takes tilt fractions, not velocities (see docs/simulator.md): pitch/roll are
fractions of ``tilt_max_rad``, gaz of ``vz_max_mps`` and yaw of ``yaw_rate_max_radps``. At a
steady horizontal speed v the drag balance is ``g tan(tilt) = drag v``, so the loop feeds that
tilt forward and corrects the velocity error with gain ``kv`` (1/s)::

    tilt_fwd = atan((drag v_des_x + kv (v_des_x - v_est_x)) / g)     (body x, forward)
    tilt_left = atan((drag v_des_y + kv (v_des_y - v_est_y)) / g)    (body y, left)
    u_pitch = -tilt_fwd / tilt_max     u_roll = -tilt_left / tilt_max   (AR.Drone signs)
    u_gaz = (v_des_z + kvz (v_des_z - v_est_z)) / vz_max
    u_yaw = -yaw_rate_des / yaw_rate_max                                (AR.Drone: + clockwise)

all clamped to [-1, 1].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mocapnav.core.checked import GAIN_MAX, RATE_MAX_RADPS, SPEED_MAX_MPS, Checked, num
from mocapnav.core.records import fast_new
from mocapnav.core.types import LinkAction, LinkCommand, VelocityCommand

G_MPS2 = 9.81


@dataclass(frozen=True, slots=True)
class TiltCommand:
    """One AR.Drone progressive command (PCMD), each value a fraction in [-1, 1] of the drone's
    limit, AR.Drone sign conventions (docs/protocols.md section 3): roll + right, of
    ``euler_angle_max``; pitch + nose up (backwards), of ``euler_angle_max``; gaz + up, of
    ``control_vz_max``; yaw + clockwise seen from above, of ``control_yaw``. ``hover`` True
    asks for the drone's own optical-flow hover (PCMD flag 0; the values are ignored and sent
    as zeros); False with zeros means zero tilt, and the drone drifts. The AT encoder refuses
    non-finite or out-of-range values."""

    roll_cmd_norm: float = 0.0
    pitch_cmd_norm: float = 0.0
    gaz_cmd_norm: float = 0.0
    yaw_cmd_norm: float = 0.0
    hover: bool = False


HOVER = TiltCommand(hover=True)
new_tilt_command = fast_new(TiltCommand)   # (roll, pitch, gaz, yaw, hover): per command


@dataclass(frozen=True, slots=True)
class TiltParams(Checked):
    """The AR.Drone's configured limits (euler_angle_max, control_vz_max, control_yaw) and the
    velocity-loop gains."""

    tilt_max_rad: float = num(0.209, gt=0, le=0.53)
    vz_max_mps: float = num(0.7, gt=0, le=SPEED_MAX_MPS)
    yaw_rate_max_radps: float = num(1.75, gt=0, le=RATE_MAX_RADPS)
    drag_per_s: float = num(0.58, ge=0, le=GAIN_MAX)
    kv_per_s: float = num(2.5, ge=0, le=GAIN_MAX)
    kvz: float = num(0.5, ge=0, le=GAIN_MAX)


def velocity_to_tilt(cmd: VelocityCommand, v_b_est_mps: Sequence[float] | None,
                     p: TiltParams) -> TiltCommand:
    """Map a body-frame velocity demand to a normalized AR.Drone command (see module doc).

    ``v_b_est_mps`` None (no measured velocity, e.g. while the estimate coasts across an
    occlusion) drops the feedback terms: a frozen velocity estimate would hold a constant tilt
    error and make the drone run away, while the feed-forward alone settles on the demand.

    One control step maps the same final command up to three times (the watchdog envelope's
    reach and path, the heading check's setpoint, the link's PCMD): the last call's result
    is kept and returned again while the very same objects come (:data:`_LAST`; a command,
    its velocities and the parameters are immutable, so the same objects give the same
    command)."""
    last = _LAST
    if cmd is last[0] and v_b_est_mps is last[1] and p is last[2]:
        return last[3]   # type: ignore[return-value]
    vx, vy, vz = cmd.v_b_mps
    v = cmd.v_b_mps if v_b_est_mps is None else v_b_est_mps
    ax = p.drag_per_s * vx + p.kv_per_s * (vx - v[0])
    ay = p.drag_per_s * vy + p.kv_per_s * (vy - v[1])
    tilt_fwd = math.atan(ax / G_MPS2)
    tilt_left = math.atan(ay / G_MPS2)
    # each clamped to [-1, 1] in this order: NaN to 0 (never to the drone), above 1 to 1,
    # below -1 to -1 (4e3ff28's _clamp1: isnan, then 1.0 if u > 1.0 else max(u, -1.0))
    roll = -tilt_left / p.tilt_max_rad
    pitch = -tilt_fwd / p.tilt_max_rad
    gaz = (vz + p.kvz * (vz - v[2])) / p.vz_max_mps
    yaw = -cmd.yaw_rate_radps / p.yaw_rate_max_radps
    out = new_tilt_command(
        0.0 if roll != roll else (1.0 if roll > 1.0 else (-1.0 if -1.0 > roll else roll)),
        0.0 if pitch != pitch else (1.0 if pitch > 1.0 else (-1.0 if -1.0 > pitch else pitch)),
        0.0 if gaz != gaz else (1.0 if gaz > 1.0 else (-1.0 if -1.0 > gaz else gaz)),
        0.0 if yaw != yaw else (1.0 if yaw > 1.0 else (-1.0 if -1.0 > yaw else yaw)),
        False,
    )
    if type(cmd.v_b_mps) is tuple and (v_b_est_mps is None or type(v_b_est_mps) is tuple):
        last[0], last[1], last[2], last[3] = cmd, v_b_est_mps, p, out   # immutable: kept
    return out


_LAST: list[object] = [None, None, None, None]
"""velocity_to_tilt's last (command, measured velocity, parameters, result); kept only for
tuples (a list passed could change under it)."""


_FLY_LEVEL = frozenset({LinkAction.TAKEOFF, LinkAction.FLY, LinkAction.HOVER})


@dataclass(frozen=True, slots=True)
class ArdroneInputs:
    """What an AR.Drone is told for one link command: the REF level (``fly``: take off or stay
    up; ``emergency``: cut the motors) and the PCMD."""

    fly: bool
    emergency: bool
    tilt: TiltCommand


_new_ardrone_inputs = fast_new(ArdroneInputs)


def ardrone_level(cmd: LinkCommand | None) -> tuple[bool, bool]:
    """The REF level ``cmd`` asks for, (fly, emergency): :func:`ardrone_inputs` without the
    tilt."""
    action = cmd.action if cmd is not None else LinkAction.IDLE
    return action in _FLY_LEVEL, action is LinkAction.EMERGENCY


def ardrone_inputs(cmd: LinkCommand | None, p: TiltParams) -> ArdroneInputs:
    """REF and PCMD for ``cmd`` (None: nothing asked yet, as IDLE): REF asks to fly while
    taking off, flying or hovering; PCMD is the velocity loop's output while FLY, else the
    drone's own hover."""
    action = cmd.action if cmd is not None else LinkAction.IDLE
    tilt = (velocity_to_tilt(cmd.twist_b, cmd.v_b_est_mps, p)
            if cmd is not None and action is LinkAction.FLY else HOVER)
    return _new_ardrone_inputs(action in _FLY_LEVEL, action is LinkAction.EMERGENCY, tilt)
