"""The per-mocap-frame path made cheaper without changing any output: each rewritten function
against the code it replaced (kept here, small, as the oracle) on edge values and seeded
inputs, compared bit for bit (floats by ``float.hex``, NaN by being NaN).

- ``core/frames.py`` ``wrap_to_pi``: +-pi and their neighbours, whole turns, huge angles,
  signed zeros, subnormals, NaN, +-inf, and seeded angles over many turns;
- ``core/plausibility.py`` ``pose_problem``: seeded poses, non-finite parts one at a time,
  finite parts whose sum overflows, rooms and attitudes at their bounds;
- ``adapters/natnet.py`` ``NatNetSource._body``: seeded rigid bodies (unit, scaled, zero,
  non-finite quaternions; tracked or not), both up axes, and the bad-pose count;
- ``adapters/vrpn.py`` ``VrpnSource._deliver``: the same poses as VRPN reports;
- ``core/agreement.py`` ``MotionAgreement.judge``: seeded fix and vehicle streams, honest and
  forged (displacement and position conflicts), every judgement and the state after it;
- ``core/estimator.py`` ``ConstantVelocityKF.fuse``: seeded pose streams with late poses,
  outliers and yaw across +-pi, gated and not;
- ``core/stream_clock.py`` ``SourceClock.frame``: seeded stamps with jitter, reordering,
  backlogs, restarts, a slow clock, forgeries and NaN stamps;
- ``core/stream_rate.py`` ``FrameRateWatch.sample``: seeded arrivals with stalls, a restarted
  count, forged frames, declared rates changing or none.
"""

from __future__ import annotations

import asyncio
import math
import random
import struct
from collections.abc import Iterator

import pytest

from mocapnav.adapters.natnet import NatNetSource
from mocapnav.adapters.vrpn import VrpnSource
from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import MemoryNetwork
from mocapnav.codecs.natnet import RigidBody
from mocapnav.codecs.vrpn.events import TrackerPose
from mocapnav.core import agreement as A
from mocapnav.core.agreement import MotionAgreement
from mocapnav.core.estimator import ConstantVelocityKF, EstimatorParams, Gate
from mocapnav.core.frames import TWO_PI, mocap_to_world, wrap_to_pi, yaw_from_quat_xyzw
from mocapnav.core.stream_rate import STALL_GAP_S, FrameRateWatch
from mocapnav.core.stream_clock import ACCEPTED, ClockVerdict, SourceClock
from mocapnav.core.plausibility import QUAT_NORM_TOLERANCE, PlausibilityParams, pose_problem
from mocapnav.core.types import BodyPose, MocapFrame


def _same(a: object, b: object) -> bool:
    """Equal, floats by their bits (any NaN equal to any NaN), recursively."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a.hex() == b.hex()
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, BodyPose) and isinstance(b, BodyPose):
        return _same((a.name, a.p_w_m, a.q_wb_xyzw, a.yaw_w_rad, a.tracking_valid, a.id),
                     (b.name, b.p_w_m, b.q_wb_xyzw, b.yaw_w_rad, b.tracking_valid, b.id))
    if isinstance(a, MocapFrame) and isinstance(b, MocapFrame):
        return _same((a.t_s, a.frame_number, a.bodies, a.t_source_s),
                     (b.t_s, b.frame_number, b.bodies, b.t_source_s))
    return type(a) is type(b) and a == b


# -- wrap_to_pi ---------------------------------------------------------------------------------
def _old_wrap_to_pi(angle_rad: float) -> float:
    if not math.isfinite(angle_rad):
        return math.nan
    a = math.fmod(angle_rad + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def _edge_angles() -> list[float]:
    pi = math.pi
    out = [0.0, -0.0, 5e-324, -5e-324, 1e-300, -1e-300, 1e-20, -1e-20, 1e-16, -1e-16,
           math.ulp(pi), 1.7976931348623157e308, -1.7976931348623157e308, 1e10, -1e10, 1e300,
           -1e300, 2.0 ** 53, -(2.0 ** 53), math.nan, -math.nan, math.inf, -math.inf]
    for k in range(-6, 7):
        for base in (pi, -pi, k * pi, k * TWO_PI, k * TWO_PI + pi, k * TWO_PI - pi):
            x = base
            for _ in range(3):
                out += [x, math.nextafter(x, math.inf), math.nextafter(x, -math.inf)]
                x = math.nextafter(x, math.inf)
    return out


def test_wrap_to_pi_is_the_old_wrap_bit_for_bit() -> None:
    rng = random.Random(20261224)
    angles = _edge_angles()
    angles += [rng.uniform(-50.0, 50.0) for _ in range(20000)]
    angles += [rng.uniform(-1e6, 1e6) for _ in range(2000)]
    angles += [math.ldexp(rng.random(), rng.randint(-1074, 1023)) * rng.choice((-1, 1))
               for _ in range(5000)]
    for a in angles:
        new, old = wrap_to_pi(a), _old_wrap_to_pi(a)
        assert _same(new, old), (a, new, old)
        if math.isnan(old):        # the one NaN, whatever NaN came in
            assert struct.pack("<d", new) == struct.pack("<d", math.nan)
    assert wrap_to_pi(-math.pi) == math.pi == wrap_to_pi(math.pi)


def test_yaw_from_quat_goes_through_the_same_wrap() -> None:
    rng = random.Random(7)
    for _ in range(5000):
        q = [rng.uniform(-1.0, 1.0) for _ in range(4)]
        qx, qy, qz, qw = q
        old = _old_wrap_to_pi(math.atan2(2.0 * (qw * qz + qx * qy),
                                         1.0 - 2.0 * (qy * qy + qz * qz)))
        assert _same(yaw_from_quat_xyzw(*q), old)


# -- pose_problem -------------------------------------------------------------------------------
def _old_pose_problem(body: BodyPose, p: PlausibilityParams) -> str | None:
    x, y, z = body.p_w_m
    q = body.q_wb_xyzw
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)
            and math.isfinite(body.yaw_w_rad) and all(math.isfinite(c) for c in q)):
        return "non_finite"
    if abs(x) > p.room_xy_m or abs(y) > p.room_xy_m or not p.room_z_min_m <= z <= p.room_z_max_m:
        return "outside_room"
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        return "bad_attitude"
    return None


def _poses(rng: random.Random, n: int) -> list[BodyPose]:
    specials = (math.nan, math.inf, -math.inf, 1.7976931348623157e308, -1.7976931348623157e308,
                1e308, 50.0, -50.0, math.nextafter(50.0, 99.0), 20.0, -5.0,
                math.nextafter(-5.0, -9.0), 0.0, -0.0)
    out = []
    for i in range(n):
        p = [rng.uniform(-60.0, 60.0), rng.uniform(-60.0, 60.0), rng.uniform(-7.0, 22.0)]
        q = [rng.gauss(0.0, 1.0) for _ in range(4)]
        norm = math.sqrt(sum(c * c for c in q))
        scale = rng.choice((1.0, 1.0, 1.0, 1.009, 1.011, 0.99, 0.5))
        q = [c / norm * scale for c in q]
        yaw = rng.uniform(-4.0, 4.0)
        values = p + q + [yaw]
        for _ in range(rng.choice((0, 0, 0, 1, 2))):    # special values in some parts
            values[rng.randrange(8)] = rng.choice(specials)
        if i % 97 == 0:                                 # finite parts, an overflowing sum
            values[0] = values[3] = 1.7976931348623157e308
        out.append(BodyPose("b", tuple(values[:3]), tuple(values[3:7]), values[7]))
    return out


def test_pose_problem_is_the_old_gate() -> None:
    rng = random.Random(11)
    rooms = [PlausibilityParams(), PlausibilityParams(room_xy_m=3.0, room_z_min_m=0.0,
                                                      room_z_max_m=2.5)]
    found = set()
    for p in rooms:
        for body in _poses(rng, 6000):
            new, old = pose_problem(body, p), _old_pose_problem(body, p)
            assert new == old, body
            found.add(old)
    assert found == {None, "non_finite", "outside_room", "bad_attitude"}


# -- NatNetSource._body and VrpnSource._deliver -------------------------------------------------
@pytest.fixture
def clock() -> Iterator[Clock]:
    loop = asyncio.new_event_loop()
    yield Clock(loop)
    loop.close()


def _old_natnet_body(source: NatNetSource, name: str, rb: RigidBody) -> BodyPose:
    p, q = rb.p_mc_m, rb.q_mc_xyzw
    valid = rb.tracking_valid
    qx, qy, qz, qw = q
    fin = math.isfinite
    finite = (fin(p[0]) and fin(p[1]) and fin(p[2]) and fin(qx) and fin(qy) and fin(qz)
              and fin(qw))
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw) if finite else math.nan
    if 0.5 < norm < 1.5:
        q = (qx / norm, qy / norm, qz / norm, qw / norm)
    elif valid:
        source.stats.bad_poses += 1
        valid = False
    p, q = mocap_to_world(p, q, source.up_axis)
    yaw = yaw_from_quat_xyzw(*q) if finite else math.nan
    return BodyPose(name, p, q, yaw, valid, rb.id)


def _raw_poses(rng: random.Random, n: int) -> list[tuple[tuple, tuple]]:
    out = []
    for _ in range(n):
        p = tuple(rng.uniform(-5.0, 5.0) for _ in range(3))
        q = [rng.gauss(0.0, 1.0) for _ in range(4)]
        norm = math.sqrt(sum(c * c for c in q))
        q = [c / norm * rng.choice((1.0, 1.0, 1.0000001, 0.9999999, 0.6, 1.4, 0.4, 1.6, 0.0))
             for c in q]
        if rng.random() < 0.05:
            q[rng.randrange(4)] = rng.choice((math.nan, math.inf, -math.inf))
        if rng.random() < 0.05:
            p = p[:1] + (rng.choice((math.nan, math.inf, -math.inf)),) + p[2:]
        out.append((p, tuple(q)))
    return out


@pytest.mark.parametrize("up_axis", ["y", "z"])
def test_natnet_body_is_the_old_conversion(up_axis: str, clock: Clock) -> None:
    rng = random.Random(3 if up_axis == "y" else 4)
    new_src = NatNetSource(MemoryNetwork(), clock, up_axis=up_axis)
    old_src = NatNetSource(MemoryNetwork(), clock, up_axis=up_axis)
    for i, (p, q) in enumerate(_raw_poses(rng, 8000)):
        rb = RigidBody(i % 7, p, q, 0.001, rng.choice((0x01, 0x00, 0x03)))
        assert _same(new_src._body("b", rb), _old_natnet_body(old_src, "b", rb)), rb
    assert new_src.stats.bad_poses == old_src.stats.bad_poses > 0


def _old_vrpn_deliver(source: VrpnSource, ev: TrackerPose, t_rx_s: float,
                      out: Mailbox[MocapFrame]) -> bool:
    if ev.sensor != 0:
        source.stats.ignored += 1
        return False
    p, q = ev.p_mc_m, ev.q_mc_xyzw
    norm = math.sqrt(sum(c * c for c in q)) if all(map(math.isfinite, q)) else math.nan
    if not (all(map(math.isfinite, p)) and 0.5 < norm < 1.5):
        source.stats.malformed += 1
        return False
    q = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
    p, q = mocap_to_world(p, q, source.up_axis)
    t_s = source._capture_time_s(ev.sender, ev.t_s, t_rx_s)
    source._frame += 1
    body = BodyPose(ev.sender, p, q, yaw_from_quat_xyzw(*q), tracking_valid=True)
    out.put(MocapFrame(t_s, source._frame, (body,), ev.t_s))
    source.stats.frames += 1
    return True


@pytest.mark.parametrize("up_axis", ["y", "z"])
def test_vrpn_deliver_is_the_old_report(up_axis: str, clock: Clock) -> None:
    rng = random.Random(5 if up_axis == "y" else 6)
    sources = [VrpnSource(MemoryNetwork(), clock, devices=("drone", "box"), up_axis=up_axis)
               for _ in range(2)]
    boxes: list[Mailbox[MocapFrame]] = [Mailbox("new"), Mailbox("old")]
    t = 1000.25
    for i, (p, q) in enumerate(_raw_poses(rng, 6000)):
        t += rng.uniform(0.0, 0.02)
        ev = TrackerPose(rng.choice(("drone", "box")), rng.choice((0, 0, 0, 1)), p, q, t, i)
        t_rx = t - 990.0 + rng.uniform(0.0, 0.003)
        got = (sources[0]._deliver(ev, t_rx, boxes[0]),
               _old_vrpn_deliver(sources[1], ev, t_rx, boxes[1]))
        assert got[0] == got[1]
        assert boxes[0].version == boxes[1].version
        assert _same(boxes[0].value, boxes[1].value)
    a, b = (s.stats for s in sources)
    assert (a.frames, a.malformed, a.ignored) == (b.frames, b.malformed, b.ignored)
    assert a.frames > 0 and a.malformed > 0 and a.ignored > 0


# -- MotionAgreement.judge ----------------------------------------------------------------------
class _OldAgreement(MotionAgreement):
    """The judgement as cb57819 made it: both sentences formatted at every judged call."""

    def judge(self, t_s: float) -> str | None:
        found = [f for f in (self._old_displacement(t_s), self._old_position(t_s))
                 if f is not None]
        if not found:
            return None
        self.worst_m = max(self.worst_m, *(excess for excess, _ in found))
        parted = [why for excess, why in found if excess > 0.0]
        if not parted:
            self._since_s = None
            if not self._fired:
                self.in_doubt, self._anchor = False, None
            return None
        if self._since_s is None:
            self._since_s = t_s
            if self._anchor is None and self._hist:
                self._anchor = self._hist[0]
        self.in_doubt = True
        if self._fired or t_s - self._since_s < self.hold_s:
            return None
        self._fired = True
        return parted[0]

    def _old_displacement(self, t_s: float) -> tuple[float, str] | None:
        hist, since = self._hist, self._reports_since_s
        if (len(hist) < 2 or hist[-1].t_s - hist[0].t_s < 0.8 * self.horizon_s
                or since is None or self._t_report_s is None or hist[0].t_s < since
                or t_s - self._t_report_s > A.MAX_GAP_S):
            return None
        a, b = hist[0], hist[-1]
        dp = (b.p_xy[0] - a.p_xy[0], b.p_xy[1] - a.p_xy[1])
        dq = (b.q_xy[0] - a.q_xy[0], b.q_xy[1] - a.q_xy[1])
        off = math.hypot(dp[0] - dq[0], dp[1] - dq[1])
        tol = self.tol_m + self.tol_rel * max(math.hypot(*dp), math.hypot(*dq))
        return off - tol, (
            f"mocap conflict: the mocap moved the drone {math.hypot(*dp):.2f} m in "
            f"{b.t_s - a.t_s:.1f} s, its own velocity says {math.hypot(*dq):.2f} m "
            f"({off:.2f} m apart): the mocap stream is not the drone's")

    def _old_position(self, t_s: float) -> tuple[float, str] | None:
        fix, own = self._fix, self._own_p
        if (fix is None or own is None or t_s - own[0] > A.MAX_GAP_S
                or t_s - fix[0] > A.MAX_GAP_S):
            return None
        dt = max(-A.MAX_GAP_S, min(A.MAX_GAP_S, fix[0] - own[0]))
        q = (own[1][0] + self._v_w[0] * dt, own[1][1] + self._v_w[1] * dt)
        offset = (fix[1][0] - q[0], fix[1][1] - q[1])
        if self._offset0 is None:
            self._offset0 = offset
        off = math.hypot(offset[0] - self._offset0[0], offset[1] - self._offset0[1])
        return off - self.pos_tol_m, (
            f"mocap conflict: the mocap puts the drone {off:.2f} m from where its own "
            f"position estimate says it is: the mocap stream is not the drone's")


def _state(a: MotionAgreement) -> tuple:
    return (a.worst_m, a.in_doubt, a._since_s, a._anchor, a._fired, a._offset0, a._q_xy,
            a._t_v_s, tuple(a._hist))


@pytest.mark.parametrize("seed", range(12))
def test_agreement_judges_as_before(seed: int) -> None:
    """Two agreements fed the same stream: a drone flying about, its vehicle's velocity
    (noisy, with gaps), its own position on some seeds; forged from a random moment on most."""
    rng = random.Random(seed)
    new, old = MotionAgreement(), _OldAgreement()
    with_position = seed % 3 == 0
    forge_at = rng.uniform(5.0, 20.0) if seed % 4 else math.inf
    drift = (rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8))
    jump = (rng.uniform(-3.0, 3.0), 0.0) if seed % 2 else (0.0, 0.0)
    x = y = vx = vy = yaw = 0.0
    t, fired = 0.0, []
    while t < 30.0:
        t += 1.0 / 120.0
        ax, ay = rng.gauss(0.0, 0.8), rng.gauss(0.0, 0.8)
        vx, vy = 0.98 * vx + ax / 120.0, 0.98 * vy + ay / 120.0
        x, y, yaw = x + vx / 120.0, y + vy / 120.0, yaw + rng.gauss(0.0, 0.002)
        mx, my = x, y
        if t > forge_at:        # a forger: a jump, then a drift the vehicle does not feel
            mx += jump[0] + drift[0] * (t - forge_at)
            my += jump[1] + drift[1] * (t - forge_at)
        for a in (new, old):
            a.fix(t, (mx, my, 1.0), yaw)
        if rng.random() < 0.125 and not 12.0 < t < 12.8:       # navdata, with one gap
            c, s = math.cos(yaw), math.sin(yaw)
            v_b = (c * vx + s * vy + rng.gauss(0.0, 0.03), -s * vx + c * vy
                   + rng.gauss(0.0, 0.03), 0.0)
            own = (x + rng.gauss(0.0, 0.01), y, 1.0) if with_position else None
            for a in (new, old):
                a.vehicle(t, v_b, own)
        got = new.judge(t), old.judge(t)
        assert got[0] == got[1], t
        if got[0] is not None:
            fired.append(got[0])
        assert _same(_state(new), _state(old)), t
        assert new.dead_reckoned(t) == old.dead_reckoned(t)
    if forge_at < 18.0 and (jump[0] or math.hypot(*drift) > 0.5):
        assert fired, "a forgery this plain is found"


# -- ConstantVelocityKF.fuse --------------------------------------------------------------------
def _old_fuse(kf: ConstantVelocityKF, t_s: float, z: tuple, gate: Gate | None) -> bool:
    """cb57819's fuse: one loop over the four axes, yaw wrapped in the loop."""
    dt = t_s - kf.t_s
    if dt < 0.0:
        dt = 0.0
    p, v, pp, pv, vv, a2, r = kf._p, kf._v, kf._pp, kf._pv, kf._vv, kf._a2, kf._r
    dt2 = dt * dt
    q_pp_f = 0.25 * dt2 * dt2
    q_pv_f = 0.5 * dt2 * dt
    n_p, n_v, n_pp, n_pv, n_vv = ([0.0] * 4 for _ in range(5))
    d2 = e2 = y = 0.0
    for i in range(4):
        a, vi, pvi, vvi = a2[i], v[i], pv[i], vv[i]
        pi_ = p[i] + vi * dt
        ppi = pp[i] + dt * (2.0 * pvi + dt * vvi) + a * q_pp_f
        pvi += dt * vvi + a * q_pv_f
        vvi += a * dt2
        y = z[i] - pi_
        s = ppi + r[i]
        k0 = ppi / s
        k1 = pvi / s
        if i == 3:
            y = _old_wrap_to_pi(y)
            n_p[i] = _old_wrap_to_pi(pi_ + k0 * y)
        else:
            y2 = y * y
            d2 += y2 / s
            e2 += y2
            n_p[i] = pi_ + k0 * y
        n_v[i] = vi + k1 * y
        n_pp[i] = ppi - k0 * ppi
        n_pv[i] = pvi - k0 * pvi
        n_vv[i] = vvi - k1 * pvi
    if gate is not None and gate.refuses(d2, e2, y):
        return False
    kf._p, kf._v, kf._pp, kf._pv, kf._vv = n_p, n_v, n_pp, n_pv, n_vv
    if dt > 0.0:
        kf.t_s = t_s
    return True


def _kf_state(kf: ConstantVelocityKF) -> tuple:
    return (kf._p, kf._v, kf._pp, kf._pv, kf._vv, kf.t_s)


@pytest.mark.parametrize("seed", range(6))
def test_fuse_is_the_old_filter_step(seed: int) -> None:
    """Seeded poses at a jittery 120 Hz (some late, some outliers, yaw across +-pi), through
    the gate and without it: every verdict and every state the same, bit for bit."""
    rng = random.Random(seed)
    params = EstimatorParams()
    gate = Gate(params.gate_chi2, params.gate_min_m, params.flip_max_rad) if seed % 2 else None
    new, old = ConstantVelocityKF(params), ConstantVelocityKF(params)
    for kf in (new, old):
        kf.reset(0.0, (0.0, 0.0, 1.0, 3.1), [1.0] * 4)
    t, x, yaw, refused = 0.0, [0.0, 0.0, 1.0], 3.1, 0
    for _ in range(4000):
        t += rng.uniform(0.004, 0.012)
        x = [c + rng.gauss(0.0, 0.004) for c in x]
        yaw += rng.gauss(0.0, 0.02)
        z = (*[c + rng.gauss(0.0, 0.001) for c in x], math.fmod(yaw + 20.0, TWO_PI) - 3.0)
        if rng.random() < 0.02:
            z = (z[0] + rng.uniform(-2.0, 2.0), z[1], z[2], z[3] + rng.uniform(-3.0, 3.0))
        t_z = t - rng.uniform(0.0, 0.02) if rng.random() < 0.05 else t
        got = new.fuse(t_z, z, gate), _old_fuse(old, t_z, z, gate)
        assert got[0] == got[1]
        refused += not got[0]
        assert _same(_kf_state(new), _kf_state(old))
    assert (refused > 0) == (gate is not None)


# -- SourceClock.frame --------------------------------------------------------------------------
class _OldSourceClock(SourceClock):
    def frame(self, t_rx_s: float, t_source_s: float,
              t_capture_s: float | None = None) -> ClockVerdict:
        offset = t_rx_s - t_source_s
        if self.last_s is None or self.base_s is None:
            self.last_s, self.base_s = t_source_s, offset
            self._learn_capture(t_source_s, t_rx_s if t_capture_s is None else t_capture_s)
            return ACCEPTED
        self.delay_s = offset - self.base_s
        why = self._violation(t_source_s, offset)
        if why is None:
            self._run.clear()
            self._late_since_s = None
            self.last_s = max(self.last_s, t_source_s)
            self.base_s = min(self.base_s, offset)
            self._learn_capture(t_source_s, t_rx_s if t_capture_s is None else t_capture_s)
            return ACCEPTED
        if why.startswith("arrived"):
            return self._late(t_rx_s, t_source_s, offset, why)
        self._late_since_s = None
        self.violations += 1
        recent = self._recent
        recent.append(t_rx_s)
        while recent and recent[0] < t_rx_s - self.window_s:
            recent.popleft()
        conflict = None
        if len(recent) > self.max_violations and not self._fired:
            self._fired = True
            conflict = (f"mocap conflict: {len(recent)} frames in {self.window_s:g} s whose "
                        f"own time stamps went back or jumped (the last {why}): two clocks "
                        f"interleave, one stream forged")
        return ClockVerdict(True, why, conflict, self._restart(t_source_s, offset))


def _clock_state(c: SourceClock) -> tuple:
    return (c.violations, c.stale, c.delay_s, c.reanchors, c.last_s, c.base_s,
            c.capture_base_s, c._capture_t_s, tuple(c._run), tuple(c._recent), c._fired,
            c._late_since_s)


@pytest.mark.parametrize("seed", range(8))
def test_source_clock_judges_as_before(seed: int) -> None:
    """Seeded stamps at 120 Hz with jitter, reordering, stalls (backlogs read late), a
    restart, a slow clock, forged frames (back and ahead), NaN stamps: every verdict and
    every state the same."""
    rng = random.Random(seed)
    new, old = SourceClock(), _OldSourceClock()
    t_src, t_rx, kinds = 100.0, 0.5, set()
    for i in range(6000):
        t_src += 1.0 / 120.0
        t_rx += 1.0 / 120.0 + rng.uniform(-0.002, 0.002)
        stamp, rx = t_src, t_rx + rng.uniform(0.0, 0.003)
        u = rng.random()
        if u < 0.01:
            stamp -= rng.uniform(0.0, 3.0)            # goes back (or overtaken)
        elif u < 0.02:
            stamp += rng.uniform(0.0, 1.0)            # jumps ahead
        elif u < 0.025:
            stamp = math.nan
        elif u < 0.03:
            rx += rng.uniform(1.5, 3.0)               # read late (a stall's backlog)
        if i == 3000 + seed * 100:
            t_src += rng.choice((-50.0, 50.0))        # the server's clock restarted
        if seed % 4 == 3 and 4000 < i < 4800:
            rx += (i - 4000) * 0.004                  # a slow clock
        cap = rx - rng.uniform(0.0, 0.004) if rng.random() < 0.5 else None
        got = new.frame(rx, stamp, cap), old.frame(rx, stamp, cap)
        assert got[0] == got[1], i
        kinds.add(got[0].why.split()[0] if got[0].why else None)
        assert _same(_clock_state(new), _clock_state(old)), i
        assert _same(new.capture_s(t_src), old.capture_s(t_src))
    assert {None, "went", "jumped", "arrived"} <= kinds


# -- FrameRateWatch.sample ----------------------------------------------------------------------
class _OldRateWatch(FrameRateWatch):
    def sample(self, t_s: float, frames: int) -> str | None:
        if self._first is None and frames > 0:
            self._first = (t_s, frames)
        samples = self._samples
        if samples and (t_s < samples[-1][0] or frames < samples[-1][1]):
            samples.clear()
            self._fast_since_s, self._stall = None, None
        if samples and t_s - samples[-1][0] > STALL_GAP_S:
            last_s, last_n = samples[-1]
            stall = self._stall
            self._stall = (last_s, last_n, t_s) if stall is None else (stall[0], stall[1], t_s)
        samples.append((t_s, frames))
        while len(samples) > 2 and samples[1][0] <= t_s - self.window_s:
            samples.popleft()
        t0, n0 = samples[0]
        if t_s - t0 < self.window_s:
            return None
        self.observed_hz = (frames - n0) / (t_s - t0)
        if (stall := self._stall) is not None:
            if self._caught_up(t_s, stall[2]):
                self._stall = None
            elif stall[0] < t0:
                self.observed_hz = (frames - stall[1]) / (t_s - stall[0])
        if self.expected_hz is None:
            self._learn(t_s)
            return None
        ratio = self.observed_hz / self.expected_hz
        self.max_ratio = max(self.max_ratio, ratio)
        if ratio < self.release:
            self._fast_since_s, self._fired = None, False
            return None
        if ratio <= self.factor:
            return None
        if self._fast_since_s is None:
            self._fast_since_s = t_s
        if self._fired or t_s - self._fast_since_s < self.hold_s:
            return None
        self._fired = True
        return (f"mocap conflict: frames arrive at {self.observed_hz:.0f} Hz for "
                f"{t_s - self._fast_since_s:.1f} s, {ratio:.1f} times the "
                f"{self.expected_hz:.0f} Hz {'measured at first' if self.learnt else 'declared'}"
                f": a second stream (forged frames) is mixed into the mocap's")


def _rate_state(w: FrameRateWatch) -> tuple:
    return (w.expected_hz, w.learnt, w.observed_hz, w.max_ratio, w._first, tuple(w._samples),
            w._fast_since_s, w._fired, w._learning_hz, w._stall)


@pytest.mark.parametrize("seed", range(8))
def test_rate_watch_samples_as_before(seed: int) -> None:
    """Seeded arrivals at 120 Hz with stalls and their backlogs, a restarted count, forged
    frames mixed in for a while, declared rates changing (or none: learnt): every answer and
    state the same."""
    rng = random.Random(seed)
    new, old = FrameRateWatch(), _OldRateWatch()
    if seed % 2:
        for w in (new, old):
            w.declare(120.0)
    t, frames, found = 0.0, 0, []
    for i in range(12000):
        t += rng.expovariate(120.0) if rng.random() < 0.2 else 1.0 / 120.0
        if rng.random() < 0.002:
            t += rng.uniform(0.1, 0.6)                          # a stall
        frames += 2 if 4000 < i < 6000 + seed * 200 else 1   # forged frames: twice the rate
        if i == 9000:
            frames = 1                                          # a restarted source
        if i in (3000, 7000) and seed % 3 == 0:
            rate = rng.choice((100.0, 240.0, None, math.nan))
            for w in (new, old):
                w.declare(rate)
        got = new.sample(t, frames), old.sample(t, frames)
        assert got[0] == got[1], i
        if got[0]:
            found.append(got[0])
        if i % 50 == 0:            # the whole state now and then (the window is 120 long)
            assert _same(_rate_state(new), _rate_state(old)), i
        else:
            assert _same(_rate_state(new)[2:4] + _rate_state(new)[6:],
                         _rate_state(old)[2:4] + _rate_state(old)[6:]), i
    if seed % 2:                 # declared 120 Hz: the forged twice that are found
        assert found
