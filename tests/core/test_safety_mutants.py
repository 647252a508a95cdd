"""Tests that kill the mutants mutmut left alive in the safety modules (bench/mutation.py;
docs/safety.md, "Mutation testing"). Each pins a behaviour the rest of the suite did not: a
bound that is inclusive, a reason that is named, an axis that counts."""

from __future__ import annotations

import math

import pytest

from mocapnav.core.estimator import Gate
from mocapnav.core.events import EventKind
from mocapnav.core.geofence import Geofence, GeofenceParams, _fmt
from mocapnav.core.failsafe import BatteryWatch, LinkWatch, TrackingWatch
from mocapnav.core.plausibility import (PlausibilityParams, battery_problem, pose_problem,
                                        velocity_problem)
from mocapnav.core.types import BodyPose, Estimate

LEVEL = (0.0, 0.0, 0.0, 1.0)


def pose(p_w_m: tuple[float, float, float], q: tuple[float, float, float, float] = LEVEL
         ) -> BodyPose:
    return BodyPose("drone", p_w_m, q, 0.0)


# -- plausibility: the room, the quaternion, the speed and the battery ---------------------
@pytest.mark.parametrize("p_w_m", [(50.0, 0.0, 1.0), (-50.0, 0.0, 1.0), (0.0, 50.0, 1.0),
                                   (0.0, -50.0, 1.0), (0.0, 0.0, -5.0), (0.0, 0.0, 20.0)])
def test_a_pose_on_the_rooms_edge_is_inside_it(p_w_m: tuple[float, float, float]) -> None:
    p = PlausibilityParams()   # |x|, |y| <= 50 m, z in [-5, 20] m: the bounds belong to the room
    assert pose_problem(pose(p_w_m), p) is None


@pytest.mark.parametrize("p_w_m", [(50.01, 0.0, 1.0), (0.0, -50.01, 1.0), (0.0, 0.0, -5.01),
                                   (0.0, 0.0, 20.01)])
def test_a_pose_just_past_the_rooms_edge_is_outside_it(p_w_m: tuple[float, float, float]) -> None:
    assert pose_problem(pose(p_w_m), PlausibilityParams()) == "outside_room"


@pytest.mark.parametrize("q", [(0.6, 0.8, 0.0, 0.0), (0.0, 0.6, 0.8, 0.0), (0.0, 0.0, 0.6, 0.8),
                               (0.8, 0.0, 0.6, 0.0), (0.5, 0.5, 0.5, 0.5)])
def test_every_unit_quaternion_is_a_plausible_attitude(q: tuple[float, ...]) -> None:
    assert pose_problem(pose((0.0, 0.0, 1.0), q), PlausibilityParams()) is None


@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0, 1.02), (0.6, 0.8, 0.2, 0.0), (0.0, 0.0, 0.0, 0.5)])
def test_a_quaternion_off_unit_norm_is_a_bad_attitude(q: tuple[float, ...]) -> None:
    assert pose_problem(pose((0.0, 0.0, 1.0), q), PlausibilityParams()) == "bad_attitude"


@pytest.mark.parametrize("v", [(11.0, 0.0, 0.0), (0.0, 11.0, 0.0), (0.0, 0.0, -11.0),
                               (6.0, 6.0, 6.0)])
def test_a_velocity_over_the_limit_on_any_axis_is_too_fast(v: tuple[float, float, float]) -> None:
    assert velocity_problem(v, PlausibilityParams()) == "too_fast"   # limit 10 m/s


def test_a_velocity_at_the_limit_is_accepted() -> None:
    p = PlausibilityParams()
    assert velocity_problem((10.0, 0.0, 0.0), p) is None
    assert velocity_problem((0.0, 6.0, 8.0), p) is None          # |v| = 10 m/s exactly
    assert velocity_problem((0.0, math.nan, 0.0), p) == "non_finite"


@pytest.mark.parametrize("pct, problem", [(0.0, None), (100.0, None), (50.0, None),
                                          (-0.5, "battery_range"), (100.5, "battery_range"),
                                          (math.inf, "non_finite")])
def test_the_battery_range_includes_its_ends(pct: float, problem: str | None) -> None:
    assert battery_problem(pct, PlausibilityParams()) == problem


# -- failsafe: the link, the battery and the tracking watches ------------------------------
def test_the_link_is_given_up_only_after_more_than_its_end_time() -> None:
    watch = LinkWatch(end_s=5.0, retry_s=20.0)
    assert not watch.silent(10.0)          # lost at 10 s
    assert not watch.silent(15.0)          # silent exactly 5 s: not yet given up
    assert watch.silent(15.01)


def test_link_loss_and_return_are_told_with_what_happens_and_for_how_long() -> None:
    watch = LinkWatch(end_s=5.0, retry_s=20.0)
    watch.silent(10.0)
    watch.silent(11.0)                     # still lost: no second event
    watch.regained(12.5)
    assert [e.kind for e in watch.events] == [EventKind.LINK_LOST, EventKind.LINK_REGAINED]
    lost, back = watch.events
    assert lost.t_s == 10.0 and back.t_s == 12.5
    assert lost.detail == ("no navdata or heartbeat: the vehicle's own failsafe holds it; "
                           "commands resume when it answers")
    assert back.detail == "after 2.5 s"
    assert not watch.lost


def test_the_battery_warns_and_lands_strictly_below_its_thresholds() -> None:
    watch = BatteryWatch(warn_pct=30.0, land_pct=15.0)
    assert not watch.check(0.0, 30.0) and watch.events == []      # at the warning level: quiet
    assert not watch.check(1.0, 15.0)                             # at the landing level: flies
    assert len(watch.events) == 1 and "battery low: 15 %" in watch.events[0].detail
    assert watch.check(2.0, 14.9)


def estimate(t_s: float, t_pose_s: float | None) -> Estimate:
    return Estimate(t_s, (0.0, 0.0, 1.0), 0.0, (0.0, 0.0, 0.0), 0.0, (1e-4,) * 3, 1e-4,
                    (1e-3,) * 3, 1e-3, False, t_pose_s)


def coasting(t_s: float, var_p_m2: tuple[float, float, float]) -> Estimate:
    return Estimate(t_s, (0.0, 0.0, 1.0), 0.0, (0.0, 0.0, 0.0), 0.0, var_p_m2, 1e-4,
                    (1e-3,) * 3, 1e-3, True, t_s - 0.1)


def test_an_estimate_measured_now_is_tracked_whatever_came_before() -> None:
    watch = TrackingWatch(max_coast_s=0.5, coast_sigma_max_m=0.3)
    assert watch.blind_s(10.0, estimate(10.0, None)) is None      # t_pose_s None: measured at t_s
    assert watch.blind_s(10.5, estimate(10.5, 10.0)) is None      # a pose exactly 0.5 s old
    assert watch.blind_s(10.0, estimate(10.0, 9.0)) == pytest.approx(1.0)   # a pose 1 s old
    assert [e.kind for e in watch.events] == [EventKind.TRACKING_LOST]
    lost = watch.events[0]
    assert lost.t_s == 10.0 and lost.detail == "drone left to hover onboard"


def test_blind_time_counts_from_the_last_pose_and_is_told_once() -> None:
    watch = TrackingWatch(max_coast_s=0.5, coast_sigma_max_m=0.3)
    assert watch.blind_s(20.0, estimate(20.0, 19.0)) == pytest.approx(1.0)
    assert watch.blind_s(21.0, estimate(21.0, 19.0)) == pytest.approx(2.0)
    assert watch.blind_s(22.0, None) == pytest.approx(3.0)       # no estimate at all: still blind
    assert len(watch.events) == 1
    assert watch.regained(22.5) and not watch.regained(22.6)
    assert watch.blind is False             # Supervisor.tracking_lost hands it on as a bool
    fresh = TrackingWatch(max_coast_s=0.5, coast_sigma_max_m=0.3)
    assert fresh.blind_s(5.0, None) == 0.0                       # never had a pose: from now
    assert fresh.events[0].kind is EventKind.TRACKING_LOST


@pytest.mark.parametrize("var_p_m2", [(0.1, 1e-4, 1e-4), (1e-4, 0.1, 1e-4)])
def test_a_prediction_too_uncertain_in_x_or_y_is_blind(var_p_m2: tuple[float, ...]) -> None:
    watch = TrackingWatch(max_coast_s=5.0, coast_sigma_max_m=0.3)   # sigma 0.3 m: var 0.09 m^2
    assert watch.blind_s(10.0, coasting(10.0, var_p_m2)) is not None


def test_a_prediction_at_the_sigma_bound_or_uncertain_only_in_z_is_tracked() -> None:
    watch = TrackingWatch(max_coast_s=5.0, coast_sigma_max_m=0.3)
    assert watch.blind_s(10.0, coasting(10.0, (0.3 ** 2, 0.3 ** 2, 1e-4))) is None
    assert watch.blind_s(10.0, coasting(10.0, (1e-4, 1e-4, 1.0))) is None


# -- the estimator's outlier gate --------------------------------------------------------------
def test_the_gate_refuses_a_jump_that_is_improbable_and_large() -> None:
    gate = Gate(chi2=25.0, min_m=0.2, flip_max_rad=0.8)
    assert gate.refuses(30.0, 0.25, 0.0)               # d2 > chi2 and |e| = 0.5 m > 0.2 m
    assert not gate.refuses(30.0, 0.03, 0.0)           # improbable but 0.17 m: noise, kept
    assert not gate.refuses(10.0, 1.0, 0.0)            # 1 m but probable (wide covariance)


def test_the_gates_bounds_are_accepted() -> None:
    gate = Gate(chi2=25.0, min_m=0.5, flip_max_rad=0.8)
    assert not gate.refuses(25.0, 1.0, 0.0)            # d2 at chi2
    assert not gate.refuses(30.0, 0.25, 0.0)           # |e| at min_m (0.5 m, e2 0.25 m^2)
    assert gate.refuses(30.0, 0.2501, 0.0)
    assert not gate.refuses(0.0, 0.0, 0.8) and not gate.refuses(0.0, 0.0, -0.8)
    assert gate.refuses(0.0, 0.0, 0.8001) and gate.refuses(30.0, 1.0, -0.9)


# -- the geofence: where the breach and the band begin, and the messages' lengths -------------
def test_a_breach_begins_past_breach_m_and_the_band_inside_margin_m() -> None:
    fence = Geofence(GeofenceParams(margin_m=0.5, breach_m=0.5))     # x in [-3, 3] m
    assert not fence.breached((3.5, 0.0, 1.0))          # exactly breach_m past: not yet
    assert fence.breached((3.5001, 0.0, 1.0))
    assert fence.in_band((2.5, 0.0, 1.0))[1] is False   # exactly margin_m inside: outside the band
    assert fence.in_band((2.5001, 0.0, 1.0))[1] is True


def test_lengths_in_messages_are_millimetres_and_never_negative_zero() -> None:
    assert _fmt(1.23456) == "1.235"
    assert _fmt(-0.0) == "0.0" and _fmt(-0.0004) == "0.0"


# -- preflight: the climb and heading checks, the gate's message ----------------------------
from mocapnav.core.preflight import ClimbCheck, HeadingCheck, Preflight, PreflightParams  # noqa: E402

FWD = (0.5, 0.0, 0.0)      # a clear demand along body +x (yaw 0: world +x), m/s


@pytest.mark.parametrize(("moved", "axis"), [((-0.5, 0.0, 0.05), "-x"),
                                             ((0.0, -0.5, 0.05), "-y"),
                                             ((0.05, 0.0, -0.5), "-z")])
def test_a_take_off_climb_along_a_negative_axis_is_named(moved: tuple[float, float, float],
                                                         axis: str) -> None:
    """The climb check measures every axis, either way (a move along one alone is a move)."""
    c = ClimbCheck(PreflightParams())
    assert c.problem((0.0, 0.0, 0.0)) is None
    found = c.problem(moved)
    assert found is not None and f"on {axis}" in found and c.done
    assert "(moved {:+.2f}, {:+.2f}, {:+.2f} m)".format(*moved) in found


def test_a_climb_of_exactly_climb_check_m_is_judged_once() -> None:
    c = ClimbCheck(PreflightParams(climb_check_m=0.5))
    assert c.problem((0.0, 0.0, 0.0)) is None
    assert c.problem((0.0, 0.0, 0.5)) is None and c.done is True     # judged: a climb
    assert c.problem((1.0, 0.0, 0.5)) is None                        # and never again


def test_a_climb_of_exactly_seven_tenths_up_passes() -> None:
    """Moved 1.0 m exactly, 0.7 m of it up: on the bound is a climb."""
    c = ClimbCheck(PreflightParams())
    assert c.problem((0.0, 0.0, 0.0)) is None
    assert c.problem((0.0, 0.714142842854285, 0.7)) is None and c.done


def _judge(check: HeadingCheck, steps: list[tuple[tuple[float, float], tuple[float, float]]],
           v_w: tuple[float, float] | None = None, **kw) -> list[str | None]:
    """(position, world command) per step at yaw 0; the verdict of each."""
    return [check.problem((p[0], p[1], 1.0), 0.0, (cmd[0], cmd[1], 0.0),
                          None if v_w is None else (v_w[0], v_w[1], 0.0), **kw)
            for p, cmd in steps]


def test_a_steered_command_is_never_judged() -> None:
    h = HeadingCheck(PreflightParams())
    got = _judge(h, [((0.0, y), FWD[:2]) for y in (0.0, 0.2, 0.4, 0.6)], steered=True)
    assert got == [None] * 4 and not h.done


def test_a_demand_of_exactly_heading_min_mps_is_judged() -> None:
    h = HeadingCheck(PreflightParams())            # heading_min_mps 0.2: the bound demands
    got = _judge(h, [((0.0, 0.0), (0.2, 0.0)), ((0.0, 0.4), (0.2, 0.0))])
    assert got[0] is None and got[1] is not None and "+90 deg" in got[1]


@pytest.mark.parametrize("turn_deg", [60.0, 90.0])
def test_a_command_that_turns_past_one_and_a_half_tolerances_starts_the_window_again(
        turn_deg: float) -> None:
    """Five steps of +x at rest, then the command turns 60 or 90 deg (tolerance 30: more than
    45) and the drone goes that way: judged on the new command alone, no alarm. Without the
    restart the old +x steps would pull the averaged command off the move."""
    h = HeadingCheck(PreflightParams())
    a = math.radians(turn_deg)
    turned = (0.5 * math.cos(a), 0.5 * math.sin(a))
    steps = [((0.0, 0.0), FWD[:2])] * 5 + [((0.0, 0.0), turned),
                                           ((0.4 * math.cos(a), 0.4 * math.sin(a)), turned)]
    assert _judge(h, steps) == [None] * 7 and h.done


def test_a_command_that_turns_exactly_one_and_a_half_tolerances_keeps_the_window() -> None:
    """45 deg exactly (1.5 x 30) is not past the bound: the window goes on, the averaged
    command (mostly +x) is 32.6 deg off the move along 45 deg, so it is judged a mismatch."""
    h = HeadingCheck(PreflightParams())
    diag = (0.5 * math.sqrt(0.5), 0.5 * math.sqrt(0.5))
    steps = [((0.0, 0.0), FWD[:2])] * 5 + [((0.0, 0.0), diag),
                                           ((0.3 * math.sqrt(0.5), 0.3 * math.sqrt(0.5)), diag)]
    got = _judge(h, steps)
    assert got[:6] == [None] * 6 and got[6] is not None and "+33 deg" in got[6]


def test_momentum_along_a_diagonal_command_does_not_block_the_window() -> None:
    """Moving along the command (here 45 deg) is not being carried across it: the window
    opens and a move 90 deg off is judged."""
    h = HeadingCheck(PreflightParams())
    diag = (0.5 * math.sqrt(0.5), 0.5 * math.sqrt(0.5))
    steps = [((0.0, 0.0), diag), ((-0.3, 0.3), diag)]
    got = _judge(h, steps, v_w=(0.2, 0.2))
    assert got[0] is None and got[1] is not None and "+90 deg" in got[1]


@pytest.mark.parametrize("across_mps", [0.1, 0.2])
def test_momentum_across_the_command_of_half_heading_min_mps_blocks_the_window(
        across_mps: float) -> None:
    """Still carried across the command at 0.1 m/s (half of heading_min_mps: the bound
    blocks) or 0.2: no window opens, nothing is judged."""
    h = HeadingCheck(PreflightParams())
    got = _judge(h, [((0.0, 0.0), FWD[:2]), ((0.0, 0.4), FWD[:2])], v_w=(0.0, across_mps))
    assert got == [None, None] and not h.done


def test_a_move_of_exactly_heading_check_m_is_judged() -> None:
    h = HeadingCheck(PreflightParams())            # heading_check_m 0.3
    got = _judge(h, [((0.0, 0.0), FWD[:2]), ((0.0, 0.3), FWD[:2])])
    assert got[1] is not None and h.done


def test_a_move_exactly_heading_tolerance_off_passes() -> None:
    """atan2(0.25, 0.43301270189221935) is radians(30) to the last bit: on the tolerance is
    within it."""
    h = HeadingCheck(PreflightParams())
    got = _judge(h, [((0.0, 0.0), FWD[:2]), ((0.43301270189221935, 0.25), FWD[:2])])
    assert got == [None, None] and h.done


def test_after_a_restart_the_averaged_command_starts_from_nothing() -> None:
    """A dropped demand restarts the window: the +y steps after it are judged on +y alone."""
    h = HeadingCheck(PreflightParams())
    up = (0.0, 0.5)
    got = _judge(h, [((0.0, 0.0), (0.0, 0.0)), ((0.0, 0.0), up), ((0.0, 0.35), up)])
    assert got == [None, None, None] and h.done


def test_the_gate_that_waited_for_nothing_says_so() -> None:
    assert Preflight.waited_for(True, True, None) == "nothing"
    assert (Preflight.waited_for(True, False, "busy")
            == "the vehicle is not ready to arm: it says 'busy'")


# -- pilot: the operator mapping (joystick and keyboard) ---------------------------------------
from mocapnav.core.checked import RangeError  # noqa: E402
from mocapnav.core.pilot import (JoystickMapping, KeyboardMapping, KeyboardTwist,  # noqa: E402
                                 _limit_xy, shape_axis, split_keys)


def test_a_horizontal_speed_of_exactly_one_is_still_limited() -> None:
    assert _limit_xy(0.6, 0.8, 0.5) == pytest.approx((0.3, 0.4))


def test_an_axis_past_full_deflection_is_clamped() -> None:
    assert shape_axis(1.5, 0.1, 0.3) == shape_axis(1.0, 0.1, 0.3) == 1.0
    assert shape_axis(-1.5, 0.1, 0.3) == -1.0


def test_an_axis_on_the_dead_zone_gives_a_positive_zero() -> None:
    out = shape_axis(-0.1, 0.1, 0.3)
    assert out == 0.0 and math.copysign(1.0, out) == 1.0


@pytest.mark.parametrize(("data", "keys"), [
    (b"\x1b[@w", ["w"]),        # '@' (0x40), the lowest final byte, ends the sequence
    (b"\x1b[5~w", ["w"]),       # '~' (0x7E), the highest, too
    (b"\x1b[12~w", ["w"]),      # parameters, then the final byte
    (b"\x1b[\x7fw", []),        # DEL is no final byte: the sequence runs on to 'w'
    (b"\x1bOPw", ["w"]),        # ESC O x: three bytes
    (b"~", ["~"]),              # '~' typed alone is a key
    (b"wa", ["w", "a"]),
    (b"ab\x1b[Aw", ["a", "b", "w"]),
])
def test_escape_sequences_are_dropped_whole_and_keys_kept(data: bytes, keys: list[str]) -> None:
    assert split_keys(data) == keys


def test_a_land_combo_equal_to_the_take_off_combo_is_refused_by_name() -> None:
    with pytest.raises(RangeError, match="land_combo") as e:
        JoystickMapping(takeoff_combo=(6, 9), land_combo=(6, 9))
    assert e.value.field == "land_combo"


def test_a_button_used_twice_names_the_first_use() -> None:
    with pytest.raises(RangeError, match="other than manual_button"):
        JoystickMapping(manual_button=2, autonomous_button=2)


def test_an_axis_used_twice_names_the_first_use() -> None:
    with pytest.raises(RangeError, match="other than roll_axis"):
        JoystickMapping(roll_axis=0, pitch_axis=0)


def test_the_hat_axis_may_match_another_when_the_hat_does_not_climb() -> None:
    JoystickMapping(climb_from_hat=False, hat_climb_axis=0)      # not used: no clash
    with pytest.raises(RangeError, match="hat_climb_axis"):
        JoystickMapping(climb_from_hat=True, hat_climb_axis=0)


def test_the_help_names_each_combos_buttons_in_order_and_the_hat() -> None:
    text = "\n".join(JoystickMapping(takeoff_combo=(6, 9), land_combo=(7, 12),
                                     climb_from_hat=True, hat_climb_axis=5).help_lines())
    assert "take off (6 held, then 9)" in text and "land (7 held, then 12)" in text
    assert "throttle (axis 3) or hat (axis 5)  climb/descend" in text


def test_a_fresh_or_stopped_keyboard_has_no_deadline() -> None:
    k = KeyboardTwist()
    assert k.deadline_s() is None
    k.key("w", 0.0)
    assert k.deadline_s() == pytest.approx(0.3)
    k.stop()
    assert k.deadline_s() is None


def test_the_keyboard_clamps_every_axis_both_ways() -> None:
    k = KeyboardTwist()
    for i in range(6):
        k.key("f", 0.01 * i)             # down: -0.25 each, clamped at -1
    assert k.twist_b(0.06).v_b_mps[2] == pytest.approx(-0.4)


def test_the_keyboards_yaw_scales_with_its_limit() -> None:
    k = KeyboardTwist(KeyboardMapping(yaw_rate_max_radps=2.0))
    k.key("q", 0.0)
    assert k.twist_b(0.0).yaw_rate_radps == pytest.approx(0.5)


def test_the_keyboards_command_has_no_negative_zero() -> None:
    """Zero limits and keys pushing every axis negative: each component is +0.0 (a -0.0
    would print as '-0.0' in the log and the dashboard)."""
    k = KeyboardTwist(KeyboardMapping(v_xy_max_mps=0.0, v_z_max_mps=0.0,
                                      yaw_rate_max_radps=0.0))
    for key in "sdfe":
        k.key(key, 0.0)
    t = k.twist_b(0.0)
    assert all(math.copysign(1.0, v) == 1.0 for v in (*t.v_b_mps, t.yaw_rate_radps))


def _gate_after(times: list[float], **params) -> list[str]:
    gate = Preflight(PreflightParams(**params))
    for t in times:
        gate.add(t, (0.0, 0.0, 0.0))
    return gate.verdict(times[-1], True, None, None)[1]


def test_a_pose_exactly_one_window_old_still_counts_for_the_rate() -> None:
    """21 poses at 20 Hz over [0, 1] s exactly: the one at t - window_s belongs to it."""
    assert _gate_after([k / 20 for k in range(21)], rate_min_hz=21.0) == []


def test_a_repeated_timestamp_is_one_pose_for_the_rate() -> None:
    """Every pose twice at the same time (a duplicated stream) does not double the rate."""
    times = [k / 15 for k in range(16) for _ in range(2)]
    found = _gate_after(times)
    assert len(found) == 1 and "tracked at 16 Hz" in found[0]   # 16 poses in [0, 1] s


def test_a_joystick_at_rest_commands_positive_zeros() -> None:
    """Every kernel axis is negated, so a centred stick shapes to -0.0: the command is +0.0
    on every component."""
    from mocapnav.core.pilot import JoystickState

    t = JoystickState().twist_b()
    assert all(math.copysign(1.0, v) == 1.0 for v in (*t.v_b_mps, t.yaw_rate_radps))


def test_an_inverted_climb_inverts_the_hat_too() -> None:
    from dataclasses import dataclass as _dc

    from mocapnav.core.pilot import JoystickState

    @_dc(frozen=True)
    class Axis:
        number: int
        value: int
        kind: str = "axis"
        init: bool = False

    plain = JoystickState(JoystickMapping(climb_from_hat=True))
    inverted = JoystickState(JoystickMapping(climb_from_hat=True, invert_climb=True))
    for s in (plain, inverted):
        s.update(Axis(5, -32767))                 # hat up (kernel: negative)
    assert plain.twist_b().v_b_mps[2] == pytest.approx(0.4)
    assert inverted.twist_b().v_b_mps[2] == pytest.approx(-0.4)


# -- preflight survivors of the run on c80b01b+ (docs/safety.md, "Mutation testing") ----------

def _gate_with(poses: list[tuple[float, float, float]], battery_pct: float | None = None,
               **params) -> tuple[bool, list[str]]:
    """40 poses at 40 Hz filling one 1 s window (world frame, metres), ``poses`` in turn,
    judged as the window closes: (ready, problems)."""
    gate = Preflight(PreflightParams(**params))
    for k in range(40):
        gate.add(k / 40, poses[k % len(poses)])
    return gate.verdict(1.0, True, battery_pct, None)


def test_a_pose_spread_of_exactly_steady_m_is_at_rest() -> None:
    """Two poses 2 x 0.0625 m apart (exact in binary), 20 of each: the mean between them,
    the spread exactly 0.0625 m, which ``steady_m`` 0.0625 allows (``>`` not ``>=``)."""
    poses = [(0.0625, 0.0, 0.0), (-0.0625, 0.0, 0.0)]
    assert _gate_with(poses, steady_m=0.0625) == (True, [])
    ready, found = _gate_with(poses, steady_m=0.0624)
    assert not ready and "not at rest" in found[0]


def test_a_drone_exactly_floor_z_max_m_high_is_on_the_floor() -> None:
    """|z| exactly ``floor_z_max_m`` (0.25, exact) passes; a hair less allowed is refused."""
    assert _gate_with([(0.0, 0.0, 0.25)], floor_z_max_m=0.25) == (True, [])
    assert _gate_with([(0.0, 0.0, -0.25)], floor_z_max_m=0.25) == (True, [])
    ready, found = _gate_with([(0.0, 0.0, 0.25)], floor_z_max_m=0.2499)
    assert not ready and "height is" in found[0]


def test_a_battery_exactly_at_the_take_off_level_may_take_off() -> None:
    """``battery_takeoff_pct`` is the least it may take off with (``>=``)."""
    assert _gate_with([(0.0, 0.0, 0.0)], battery_pct=30.0, battery_takeoff_pct=30.0) == (
        True, [])
    ready, found = _gate_with([(0.0, 0.0, 0.0)], battery_pct=29.9, battery_takeoff_pct=30.0)
    assert not ready and "battery at" in found[0]


def test_the_ground_gate_times_an_estimate_measured_now_by_its_own_time() -> None:
    """``t_pose_s`` None means measured at ``t_s`` (core/types.py): PreflightChecks.ground
    puts such an estimate in the gate at ``t_s``, and a drone at rest passes."""
    from mocapnav.core.preflight_checks import PreflightChecks

    c = PreflightChecks(PreflightParams(window_s=0.5), 5.0)
    out = (False, None)
    for k in range(25):
        t = k / 40
        e = Estimate(t, (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), 0.0, (1e-3,) * 3, 1e-3,
                     (1e-3,) * 3, 1e-3, False, None)
        out = c.ground(t, t, e, None)
    assert out == (True, None)


# -- failsafe survivors of the run on 95eb089 (docs/safety.md, "Mutation testing") ------------

@pytest.mark.parametrize("emergency, what, action", [
    (True, "emergency stop", "EMERGENCY"), (False, "landing", "LAND")])
def test_a_queued_stop_or_landing_is_named_and_kept_exactly_retry_s(emergency: bool, what: str,
                                                                      action: str) -> None:
    """Lost at 1.0 s, the command queued at 1.5 s: its warning names it; at exactly
    ``retry_s`` (2.0) after it is still waits (``>`` not ``>=``); past it, the problem names it
    and the time since the link was lost (2.75 s at 3.75 s)."""
    from mocapnav.core.types import LinkAction

    w = LinkWatch(end_s=1.0, retry_s=2.0)
    w.silent(1.0)
    assert w.command(1.5, emergency, not emergency) == (LinkAction[action], None)
    queued = [e.detail for e in w.events if e.kind is EventKind.WARNING]
    assert queued == [f"{what} queued: it goes out the moment the vehicle answers"]
    assert w.command(3.5, emergency, not emergency) == (LinkAction[action], None)
    assert w.command(3.75, emergency, not emergency) == (
        LinkAction[action], f"the {what} could not be confirmed: the vehicle has not answered "
                            f"for 2.8 s (it may still be in the air)")
