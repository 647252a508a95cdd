"""The heading check's window (core/response.py) made cheap without changing any output:
seeded streams of states and setpoints replayed through 4e3ff28's window and decision, kept
here verbatim as the oracle (``OldWindow.sides``, ``old_reaching``), and through this tree's:
every side has the same bits, and ``sides_reaching`` says None exactly when the old decision
did (either side shorter than the need) and gives the old sides otherwise."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from mocapnav.core.preflight import HeadingCheck, PreflightParams
from mocapnav.core.preflight_checks import PreflightChecks
from mocapnav.core.response import Response, ResponseWindow


class OldWindow:
    """4e3ff28's ResponseWindow (add, sides), verbatim but for the name."""

    def __init__(self, response: Response, span_s: float | None = None) -> None:
        self.r = response
        self.span_s = response.span_s if span_s is None else span_s
        self._sent: deque[tuple[float, float, float]] = deque()
        self._seen: deque[tuple[float, float, float, float, float]] = deque()

    def clear(self) -> None:
        self._sent.clear()
        self._seen.clear()

    def add(self, t_s, p_w_m, v_w_mps, u_w_mps) -> None:
        sent, seen = self._sent, self._seen
        if seen and t_s <= seen[-1][0]:
            return
        sent.append((t_s, u_w_mps[0], u_w_mps[1]))
        seen.append((t_s, p_w_m[0], p_w_m[1], v_w_mps[0], v_w_mps[1]))
        while len(seen) > 2 and seen[1][0] <= t_s - self.span_s:
            seen.popleft()
        while len(sent) > 2 and sent[1][0] <= seen[0][0] - self.r.lag_s:
            sent.popleft()

    def sides(self):
        sent, seen, lag = self._sent, self._seen, self.r.lag_s
        first = next((s for s in seen if s[0] - lag >= sent[0][0]), None) if sent else None
        if first is None or first is seen[-1]:
            return None
        last = seen[-1]
        a_s, b_s = first[0] - lag, last[0] - lag
        cx = cy = 0.0
        for i, (t0, ux, uy) in enumerate(sent):
            t1 = sent[i + 1][0] if i + 1 < len(sent) else math.inf
            dt = min(t1, b_s) - max(t0, a_s)
            if dt > 0.0:
                cx, cy = cx + ux * dt, cy + uy * dt
        k = self.r.k_per_s
        return ((cx, cy), (last[1] - first[1] + (last[3] - first[3]) / k,
                           last[2] - first[2] + (last[4] - first[4]) / k))


def old_reaching(got, need: float):
    """4e3ff28's HeadingCheck.response_problem decision on ``got = sides()``."""
    if got is None or math.hypot(*got[0]) < need or math.hypot(*got[1]) < need:
        return None
    return got


RESPONSES = (Response(0.58, 0.17), Response(0.58, 0.0), Response(1.0 / 0.3, 0.0, None, 2.0),
             Response(2.0, 0.05, None, 0.3), Response(0.58, 0.6))   # the lag past the span


def _stream(rng: np.random.Generator, n: int):
    """States at 120 Hz with jitter, drops, repeated and backward times, clears; a drone that
    hovers, then moves in bursts (the sides cross the need both ways)."""
    t, p, v = float(rng.uniform(0, 100)), rng.uniform(-5, 5, 2), np.zeros(2)
    for i in range(n):
        r = rng.uniform()
        if r < 0.01:
            yield "clear", None
            continue
        dt = 1.0 / 120.0 * (2.0 if r < 0.03 else 1.0) + rng.normal(0.0, 2e-4)
        if r > 0.99:
            dt = -0.01 if r > 0.995 else 0.0      # time went back, or the same time again
        t += dt
        burst = (i // 150) % 3 == 1
        a = rng.normal(0.0, 3.0 if burst else 0.2, 2)
        v = 0.95 * v + a * max(dt, 0.0)
        p = p + v * max(dt, 0.0) + rng.normal(0.0, 5e-4, 2)
        u = v * rng.uniform(0.5, 2.0) + rng.normal(0.0, 0.05 if not burst else 0.8, 2)
        yield "add", (t, (float(p[0]), float(p[1])), (float(v[0]), float(v[1])),
                      (float(u[0]), float(u[1])))


@pytest.mark.parametrize("seed", range(12))
def test_the_sides_and_the_decision_are_those_of_4e3ff28(seed: int) -> None:
    rng = np.random.default_rng([20261224, seed])
    resp = RESPONSES[seed % len(RESPONSES)]
    span = None if seed % 2 else float(rng.uniform(0.2, 2.5))
    old, new = OldWindow(resp, span), ResponseWindow(resp, span)
    needs = (0.0, 0.05, 0.2, 0.6, 1.2)
    outcomes = {"none": 0, "short": 0, "reached": 0}
    for what, arg in _stream(rng, 3000):
        if what == "clear":
            old.clear()
            new.clear()
            continue
        old.add(*arg)
        new.add(*arg)
        want = old.sides()
        assert new.sides() == want      # tuples of floats: == is bit equality but for -0.0
        if want is not None:
            assert [math.copysign(1.0, x) for s in new.sides() for x in s] == \
                [math.copysign(1.0, x) for s in want for x in s]
        for need in needs:
            got = new.sides_reaching(need)
            assert got == old_reaching(want, need)
            outcomes["none" if want is None else "reached" if got is not None
                     else "short"] += 1
    assert min(outcomes.values()) > 0, outcomes     # every branch was taken


class OldHeadingCheck(HeadingCheck):
    """HeadingCheck judged through the oracle window and the old decision."""

    def response_problem(self, t_s, p_w_m, v_w_mps, yaw_w_rad, u_b, response, *,
                         rearm=False):
        from mocapnav.core.frames import body_to_world_xy
        from mocapnav.core.preflight import _angle
        window = self._window
        if window is None or window.r is not response:
            window = self._window = OldWindow(response)  # type: ignore[assignment]
        if rearm or u_b is None:
            window.clear()
            if rearm:
                self.done = False
            return None
        if self.done:
            return None
        window.add(t_s, (p_w_m[0], p_w_m[1]), (v_w_mps[0], v_w_mps[1]),
                   body_to_world_xy(u_b[0], u_b[1], yaw_w_rad))
        got = old_reaching(window.sides(), 2.0 * self.p.heading_check_m)
        if got is None:
            return None
        self.done = True
        return self._verdict(_angle(*got))


@pytest.mark.parametrize("seed", range(8))
def test_the_heading_check_says_what_4e3ff28_said_when_it_said_it(seed: int) -> None:
    """A drone whose moves are turned by 0-90 deg from the commands (a rigid body off the
    nose), re-armed now and then: the same verdict, at the same step, from both."""
    rng = np.random.default_rng([7, seed])
    resp = RESPONSES[seed % len(RESPONSES)]
    verdicts, judged = [], 0
    for run in range(10):
        off = math.radians(float(rng.uniform(0.0, 90.0)))
        old, new = OldHeadingCheck(PreflightParams()), HeadingCheck(PreflightParams())
        c, s = math.cos(off), math.sin(off)
        t, p, v = 0.0, [0.0, 0.0], [0.0, 0.0]
        ux = uy = 0.0
        for i in range(1500):
            t += 1.0 / 120.0
            if i % 90 == 0:
                ux, uy = (float(x) for x in rng.normal(0.0, 0.8 / resp.span_s, 2))
            k = resp.k_per_s
            v = [v[0] + k * (c * ux - s * uy - v[0]) / 120.0,
                 v[1] + k * (s * ux + c * uy - v[1]) / 120.0]
            p = [p[0] + v[0] / 120.0, p[1] + v[1] / 120.0]
            u_b = None if i % 400 == 399 else (ux, uy)
            rearm = i % 500 == 250
            args = (t, p, v, 0.3, u_b, resp)
            was = old.done
            want = old.response_problem(*args, rearm=rearm)
            assert new.response_problem(*args, rearm=rearm) == want
            assert new.done == old.done
            if want is not None:
                verdicts.append((run, i))
            judged += old.done and not was
    assert verdicts and judged > len(verdicts)     # turned bodies caught, right ones passed


def _old_heading_problem(checks: PreflightChecks, est, lc, *, steered, rearm, response):
    """4e3ff28's PreflightChecks.heading_problem: the setpoint worked out every step."""
    if checks.heading is None:
        return None
    if response is not None:
        return checks.heading.response_problem(est.t_s, est.p_w_m, est.v_w_mps,
                                               est.yaw_w_rad, response.setpoint_b(lc),
                                               response, rearm=rearm)
    return checks.heading.problem(est.p_w_m, est.yaw_w_rad, lc.twist_b.v_b_mps, est.v_w_mps,
                                  steered=steered, rearm=rearm)


@pytest.mark.parametrize("seed", range(4))
def test_a_judged_check_skips_the_setpoint_and_says_what_4e3ff28_said(seed: int) -> None:
    """Once judged (done), PreflightChecks.heading_problem returns None without the
    command's setpoint until a re-arm; 4e3ff28 worked it out and cleared or filled a window
    nothing read. Both, over flights of turned and right bodies with re-arms (the argument
    and the pilot's hand-back), non-FLY commands and both links' responses: the same answer
    at every step, judged as often."""
    from mocapnav.core.frames import world_to_body_xy
    from mocapnav.core.simparams import VehicleParams
    from mocapnav.core.tilt import TiltParams
    from mocapnav.core.response import for_link
    from mocapnav.core.types import Estimate, LinkAction, LinkCommand, VelocityCommand

    rng = np.random.default_rng([31, seed])
    resp = for_link("ardrone" if seed % 2 == 0 else "mavlink", "px4", TiltParams(),
                    VehicleParams())
    assert resp is not None
    old, new = PreflightChecks(PreflightParams(), 5.0), PreflightChecks(PreflightParams(), 5.0)
    answers = {"none": 0, "caught": 0, "judged": 0}
    off = 0.0
    p, v = [0.0, 0.0], [0.0, 0.0]
    vx = vy = 0.0
    for i in range(6000):
        t = i / 120.0
        if i % 300 == 0:
            off = math.radians(float(rng.choice([0.0, 10.0, 50.0, 90.0])))
            vx, vy = (float(x) for x in rng.normal(0.0, 1.2, 2))
        c, s = math.cos(off), math.sin(off)
        k = 1.0
        v = [v[0] + k * (c * vx - s * vy - v[0]) / 120.0,
             v[1] + k * (s * vx + c * vy - v[1]) / 120.0]
        p = [p[0] + v[0] / 120.0, p[1] + v[1] / 120.0]
        est = Estimate(t, (p[0], p[1], 1.0), 0.0, (v[0], v[1], 0.0), 0.0, (1e-6,) * 3, 1e-6,
                       (1e-4,) * 3, 1e-4, False)
        vb = world_to_body_xy(v[0], v[1], 0.0)
        lc = (LinkCommand(LinkAction.HOVER) if i % 250 == 100 else
              LinkCommand(LinkAction.FLY, VelocityCommand((vx, vy, 0.0), 0.0),
                          (vb[0], vb[1], 0.0), 0.0))
        rearm = i % 300 == 150
        if i % 300 == 0:          # the pilot hands back: re-armed by the mode change
            old.rearm_heading()
            new.rearm_heading()
        was = old.heading.done
        want = _old_heading_problem(old, est, lc, steered=False, rearm=rearm, response=resp)
        got = new.heading_problem(est, lc, steered=False, rearm=rearm, response=resp)
        assert got == want and new.heading.done == old.heading.done, i
        answers["caught" if want else "judged" if old.heading.done and not was
                else "none"] += 1
    assert min(answers.values()) > 0, answers
