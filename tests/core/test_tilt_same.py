"""velocity_to_tilt (core/tilt.py) made cheaper without changing any output: its clamp inline
and its last result kept for the same objects. 4e3ff28's function, kept here verbatim as the
oracle, and this one on seeded demands (NaN, infinities, saturating and tiny ones, no
measured velocity, numpy scalars, lists): the same four values to the bit, a kept result
only for the very same objects, and a list changed in place between two calls not served
from the last."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from mocapnav.core.tilt import G_MPS2, TiltCommand, TiltParams, velocity_to_tilt
from mocapnav.core.types import VelocityCommand


def _old_clamp1(u: float) -> float:
    if math.isnan(u):  # NaN never reaches the drone
        return 0.0
    return 1.0 if u > 1.0 else (max(u, -1.0))


def old_velocity_to_tilt(cmd, v_b_est_mps, p):
    """4e3ff28's velocity_to_tilt."""
    vx, vy, vz = cmd.v_b_mps
    if v_b_est_mps is None:
        v_b_est_mps = cmd.v_b_mps
    ax = p.drag_per_s * vx + p.kv_per_s * (vx - v_b_est_mps[0])
    ay = p.drag_per_s * vy + p.kv_per_s * (vy - v_b_est_mps[1])
    tilt_fwd = math.atan(ax / G_MPS2)
    tilt_left = math.atan(ay / G_MPS2)
    return TiltCommand(
        _old_clamp1(-tilt_left / p.tilt_max_rad),
        _old_clamp1(-tilt_fwd / p.tilt_max_rad),
        _old_clamp1((vz + p.kvz * (vz - v_b_est_mps[2])) / p.vz_max_mps),
        _old_clamp1(-cmd.yaw_rate_radps / p.yaw_rate_max_radps),
        False,
    )


def _bits(tc: TiltCommand) -> tuple:
    return tuple(struct.pack("<d", float(x)) for x in (
        tc.roll_cmd_norm, tc.pitch_cmd_norm, tc.gaz_cmd_norm, tc.yaw_cmd_norm)) + (tc.hover,)


SPECIAL = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-300, -1e300, 40.0, -40.0)


def _value(rng: np.random.Generator) -> float:
    r = rng.uniform()
    if r < 0.1:
        return float(rng.choice(SPECIAL))
    return float(rng.normal(0.0, 0.5 if r < 0.8 else 5.0))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")   # numpy scalars: inf - inf
@pytest.mark.parametrize("seed", range(6))
def test_the_tilt_is_4e3ff28s_to_the_bit(seed: int) -> None:
    rng = np.random.default_rng([1224, seed])
    params = [TiltParams(), TiltParams(drag_per_s=0.0, kv_per_s=0.0),
              TiltParams(tilt_max_rad=0.05, vz_max_mps=0.2, yaw_rate_max_radps=0.3)]
    kept = 0
    prev = None
    for i in range(4000):
        if prev is not None and rng.uniform() < 0.3:
            cmd, v, p = prev              # the very same objects again
        else:
            cmd = VelocityCommand((_value(rng), _value(rng), _value(rng)), _value(rng))
            r = rng.uniform()
            v = (None if r < 0.2 else [_value(rng) for _ in range(3)] if r < 0.3
                 else tuple(np.float64(_value(rng)) for _ in range(3)) if r < 0.4
                 else (_value(rng), _value(rng), _value(rng)))
            p = params[int(rng.integers(len(params)))]
        want = old_velocity_to_tilt(cmd, v, p)
        got = velocity_to_tilt(cmd, v, p)
        assert _bits(got) == _bits(want), (cmd, v, p)
        again = velocity_to_tilt(cmd, v, p)
        kept += again is got
        assert _bits(again) == _bits(want)
        prev = (cmd, v, p)
    assert kept > 1000


def test_a_list_changed_in_place_is_not_served_from_the_last_call() -> None:
    cmd, p = VelocityCommand((0.3, 0.0, 0.0), 0.0), TiltParams()
    v = [0.0, 0.0, 0.0]
    first = velocity_to_tilt(cmd, v, p)
    v[0] = 0.3
    second = velocity_to_tilt(cmd, v, p)
    assert _bits(second) == _bits(old_velocity_to_tilt(cmd, v, p)) != _bits(first)
