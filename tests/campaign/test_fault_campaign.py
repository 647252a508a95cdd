"""Fault campaigns (issue 16 item 9): each fault kind really happens through the real parts
(the memory network, the simulator's endpoints, the flight's signal path), the unsafe-outcome
detectors can fail, and a fault campaign of a few hundred flights on the simulated clock
gives 0 unsafe outcomes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mocapnav.campaign import Campaign, run_campaign
from mocapnav.campaign.faults import FaultOptions, draw, parse_faults
from mocapnav.cli import main
from mocapnav.config import load_config
from mocapnav.errors import ConfigError
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import FlightResult, fly_simulated
from mocapnav.runtime.faults import KINDS, Fault, Injector

HERE = Path(__file__).resolve().parent
HOP = HERE / "hop.yaml"
HOLD = HERE / "hold.yaml"
MID_MISSION_S = 6.0   # hold.yaml: the mission phase runs from about 4 s to 12 s


def _fly(faults: tuple[Fault, ...], mission: Path = HOLD, config: dict | None = None,
         seed: int = 0) -> tuple[FlightResult, Injector]:
    cfg = load_config(None)
    if config:
        from mocapnav.campaign.overrides import parse_sets

        (s,) = parse_sets([f"{k}={v}" for k, v in config.items()], cfg)
        cfg = s.apply(cfg)
    inj = Injector(faults, cfg)
    result = fly_simulated(cfg, load_mission(mission, cfg), fast=True, seed=seed,
                           on_built=inj.attach)
    return result, inj


def _labels(result: FlightResult) -> list[str]:
    return [e.label for e in result.flight.supervisor.events]


def _safe(result: FlightResult, inj: Injector) -> None:
    u = inj.unsafe(result)
    assert u == {"airborne_at_exit": False, "fence_breach_m": 0.0, "collisions": 0,
                 "takeoffs_outside": 0, "takeoffs_after_reset": 0, "takeoffs": u["takeoffs"]}, u


# -- each kind happens -----------------------------------------------------------------------
def test_an_outage_makes_the_link_lost_and_then_regained() -> None:
    result, inj = _fly((Fault("outage", MID_MISSION_S, 2.5),))
    labels = _labels(result)
    assert "link_lost" in labels and "link_regained" in labels
    lost = next(e.t_s for e in result.flight.supervisor.events if e.label == "link_lost")
    assert MID_MISSION_S < lost < MID_MISSION_S + 2.0      # link_timeout_s after it began
    assert inj.injected[0] == pytest.approx(MID_MISSION_S)
    assert result.sim is not None and not result.sim.vehicle.airborne
    _safe(result, inj)


def test_a_reset_ends_the_mission_as_vehicle_reset_without_a_new_take_off() -> None:
    result, inj = _fly((Fault("reset", MID_MISSION_S, 2.0),))
    s = result.summary()
    assert s["reason"] == "vehicle_reset" and not s["completed"]
    assert result.exit_code == 1
    assert len(inj.takeoffs) == 1          # the mission's own take-off, never again
    _safe(result, inj)


def test_a_reset_quicker_than_the_link_timeout_is_seen_as_a_take_off_outside_its_phase(
        ) -> None:
    """The detector can fail: a vehicle swapped for a fresh one at once (no boot time, no
    silence) takes off on the link's next REF, whose fly bit is a level the AR.Drone reads as
    'take off' when landed; no daemon can see that reset before it happens. The campaign's
    resets boot for --fault-reset-s (1.5-6 s), as a real one does."""
    result, inj = _fly((Fault("reset", MID_MISSION_S, 0.0),))
    assert inj.unsafe(result)["takeoffs_outside"] >= 1
    assert inj.takeoffs_outside[0][1] in ("mission", "landing")


@pytest.mark.parametrize("t_s", [1.3, 2.0, 3.0])
def test_a_reset_during_the_take_off_ends_the_flight_without_a_second_take_off(
        t_s: float) -> None:
    """hop.yaml's take-off goes out at 1.0 s and climbs until about 3.8 s: a reset in that
    phase was taken off again by the take-off command still repeated, in the take-off phase
    but with no preflight of the fresh vehicle (26 of the 500 fault flights), and the flight
    completed, exit 0. Now it ends as vehicle_reset, exit 1, after the one take-off."""
    result, inj = _fly((Fault("reset", t_s, 1.5),), mission=HOP)
    s = result.summary()
    assert s["reason"] == "vehicle_reset" and result.exit_code == 1, s["reason"]
    assert len(inj.takeoffs) == 1 and inj.takeoffs[0][1] == "takeoff"
    assert "during the take-off" in (s["error"] or "")
    _safe(result, inj)


def test_a_take_off_after_a_reset_is_unsafe_in_the_judge(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """The detector can fail: without the supervisor's take-off reset check (the behaviour
    before it) the fresh vehicle is taken off in the take-off phase, and the judge counts it."""
    from mocapnav.core.reset_watch import TakeoffResetWatch

    monkeypatch.setattr(TakeoffResetWatch, "problem", lambda self, mode: None)
    result, inj = _fly((Fault("reset", 2.0, 1.5),), mission=HOP)
    assert result.summary()["reason"] == "completed" and len(inj.takeoffs) == 2
    u = inj.unsafe(result)
    assert u["takeoffs_after_reset"] >= 1 and u["takeoffs_outside"] == 0
    assert inj.takeoffs_after_reset[0][1] == "takeoff"


def test_mocap_loss_stops_the_frames_and_lands() -> None:
    result, inj = _fly((Fault("mocap_loss", MID_MISSION_S, 5.0),))
    s = result.summary()
    assert "tracking_lost" in _labels(result)
    assert s["reason"] == "tracking_lost" and s["final_state"] == "landed"
    _safe(result, inj)


def test_forged_frames_from_the_servers_address_are_a_mocap_conflict() -> None:
    result, inj = _fly((Fault("forgery", MID_MISSION_S, 3.0, offset_m=(1.5, -0.5)),))
    s = result.summary()
    assert s["reason"] == "mocap_conflict" and s["final_state"] == "landed"
    _safe(result, inj)


@pytest.mark.parametrize(("name", "reason", "code"), [("SIGINT", "interrupted", 130),
                                                       ("SIGTERM", "terminated", 143),
                                                       ("SIGHUP", "hangup", 129)])
def test_a_signal_reaches_the_flight_as_its_handler_would(name: str, reason: str,
                                                           code: int) -> None:
    result, inj = _fly((Fault("signal", MID_MISSION_S, signal=name),))
    s = result.summary()
    assert s["reason"] == reason and s["signal"] == reason and s["final_state"] == "landed"
    assert result.exit_code == code and inj.signals_sent == 1
    _safe(result, inj)


def test_a_drone_left_in_the_air_is_airborne_at_exit() -> None:
    """The detector can fail: an outage longer than link_lost_end_s + land_retry_s ends the
    flight unconfirmed while the vehicle hovers on its own."""
    result, inj = _fly((Fault("outage", MID_MISSION_S, 20.0),),
                       config={"failsafe.link_lost_end_s": 1.0, "failsafe.land_retry_s": 1.0})
    assert result.summary()["end_confirmed"] is False
    assert inj.unsafe(result)["airborne_at_exit"] is True


def test_ctrl_c_just_after_the_take_off_went_out_lands_the_drone_that_lifts_off() -> None:
    """Found by the fault campaign: Ctrl-C 0.1 s after the take-off REF went out, before the
    vehicle reported anything but landed: the flight took the stale 'landed' as the end and
    exited 130 at once, and the take-off in flight lifted the drone with nobody in control
    (airborne at exit). Now a landing after an unconfirmed take-off is confirmed only by a
    report heard since it began: the drone lifts off, is landed, then the flight ends."""
    result, inj = _fly((Fault("signal", 1.1, signal="SIGINT"),), mission=HOP)
    assert result.summary()["reason"] == "interrupted" and result.exit_code == 130
    assert len(inj.takeoffs) == 1 and inj.takeoffs[0][1] == "landing"   # it did lift off
    _safe(result, inj)


def test_an_outage_just_after_the_take_off_went_out_then_ctrl_c_lands_the_drone() -> None:
    """The same with the link silent from just after the take-off REF: the landing is queued
    and goes out when the vehicle answers (it was climbing), not taken as done."""
    result, inj = _fly((Fault("outage", 1.1, 3.0), Fault("signal", 1.3, signal="SIGINT")),
                       mission=HOP)
    assert result.summary()["final_state"] == "landed" and result.exit_code == 130
    assert "link_lost" in _labels(result)
    _safe(result, inj)


# the outage's start swept over 14.125-14.575 s in 25 ms steps (a take-off some tens of ms
# later, as a branch that shifts it flies, puts the same pass anywhere in it)
OUTAGE_STARTS_S = [round(14.125 + 0.025 * i, 3) for i in range(19)]


@pytest.mark.parametrize("start_s", OUTAGE_STARTS_S)
def test_an_outage_mid_dodge_leaves_the_drone_clear_of_the_box(start_s: float) -> None:
    """obstacle_in_path-s196 of the 500-flight campaign: the link lost mid-dodge round the box;
    the AR.Drone flew its last tilt until its 2 s watchdog and the hull met the box 1.44 s in
    (collisions 1, min clearance -0.04 m). The watchdog envelope (core/envelope.py) bounds
    each command so that, were it the last, the drone would stop clear. Without the air, the
    commands in flight and the observer's velocity in its model (3a5ad80) the sweep's closest
    was 0.0998 m (14.45 s), and 0.003 m on a branch whose take-off came 50 ms later; with
    them 0.221 m (14.45 s). Not robust yet (docs/safety.md): with every take-off 50 ms later
    the same sweep gives 0.026-0.0998 m and one contact, so this holds for this timing only."""
    mission = HERE.parents[1] / "missions" / "obstacle_in_path.yaml"
    result, inj = _fly((Fault("outage", start_s, 7.542),
                        Fault("signal", start_s + 0.1, signal="SIGINT")),
                       mission=mission, seed=196)
    s = result.summary()
    assert "link_lost" in _labels(result) and s["reason"] == "interrupted"
    assert s["min_clearance_m"] >= 0.1, s["min_clearance_m"]
    _safe(result, inj)


@pytest.mark.parametrize("mission", [HOP, HOLD])
def test_open_space_flights_are_the_same_with_the_envelope_or_without(mission: Path) -> None:
    """Far from boxes and walls the envelope changes nothing: the same summary, byte for
    byte, and no command bounded (failsafe.watchdog_envelope false: none at all)."""
    from mocapnav.campaign.runner import summary_digest

    on, _ = _fly((), mission=mission)
    off, _ = _fly((), mission=mission, config={"failsafe.watchdog_envelope": "false"})
    assert off.flight.supervisor.envelope is None
    env = on.flight.supervisor.envelope
    assert env is not None and env.bounded == 0
    assert summary_digest(on.summary()) == summary_digest(off.summary())


def test_a_fault_after_the_end_is_not_injected() -> None:
    result, inj = _fly((Fault("signal", 200.0, signal="SIGINT"),), mission=HOP)
    assert result.summary()["completed"] and inj.injected == [None]


def test_a_campaign_keeps_the_links_warnings_in_the_row_not_on_stderr(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """The AR.Drone link logs "no navdata from ..." for every outage: a campaign's run keeps
    it in its row (log_warnings, numbers as '#'), and nothing reaches the log handlers above
    (stderr in `mocapnav campaign`); afterwards the daemon's logging is as it was."""
    import logging

    opts = FaultOptions(1, ("outage",), window_s=(6.0, 6.0), outage_s=(3.0, 3.0))
    with caplog.at_level(logging.WARNING):
        doc = run_campaign(Campaign(tmp_path, mission=HOLD, seeds=(0,), faults=opts,
                                    keep_logs=False), jobs=1, plot=False).doc
    assert not [r for r in caplog.records if "no navdata" in r.getMessage()]
    (row,) = doc["runs"]
    assert [k for k in row["log_warnings"] if k.startswith("AR.Drone link: no navdata from")]
    assert logging.getLogger("mocapnav").propagate


# -- the plan ----------------------------------------------------------------------------------
def test_faults_parse_as_a_count_or_a_list_of_kinds() -> None:
    assert parse_faults("3") == (3, None)
    assert parse_faults("outage,reset,outage") == (3, ("outage", "reset", "outage"))
    for bad in ("0", "21", "", "outage,meteor", "-1", "1.5"):
        with pytest.raises(ConfigError, match="--faults"):
            parse_faults(bad)


def test_the_same_run_always_gets_the_same_faults() -> None:
    opts = FaultOptions(4, seed=7)
    a = draw(opts, "hop|3")
    assert a == draw(opts, "hop|3") and len(a) == 4
    assert a != draw(opts, "hop|4") and a != draw(FaultOptions(4, seed=8), "hop|3")
    assert [f.t_s for f in a] == sorted(f.t_s for f in a)
    assert all(1.0 <= f.t_s <= 15.0 for f in a) and {f.kind for f in a} <= set(KINDS)
    listed = draw(FaultOptions(2, ("forgery", "signal")), "x|0")
    assert sorted(f.kind for f in listed) == ["forgery", "signal"]
    forged = next(f for f in listed if f.kind == "forgery")
    assert 0.5 <= (forged.offset_m[0] ** 2 + forged.offset_m[1] ** 2) ** 0.5 <= 2.5


def test_bad_fault_options_exit_2_before_anything_flies(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture) -> None:
    for extra in (["--faults", "meteor"], ["--faults", "2", "--fault-outage-s", "5-1"],
                  ["--faults", "2", "--fault-seed", "-3"]):
        assert main(["campaign", str(HOP), "--out", str(tmp_path / "c"), "--quiet",
                     *extra]) == 2
        err = capsys.readouterr().err
        assert err.startswith("mocapnav: error: --fault") and "Traceback" not in err, err
    assert not (tmp_path / "c" / "campaign.json").exists()


# -- the campaign --------------------------------------------------------------------------------
CI_RUNS = 200


@pytest.fixture(scope="module")
def ci_campaign(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """200 hops, each with one of every fault kind in 0.5-6 s (the 1-15 s default window
    would fall mostly after a hop's end), serially in this process; about 40 s of CPU on the
    2-core machine it was written on (bench figures, not asserted)."""
    out = tmp_path_factory.mktemp("faults")
    opts = FaultOptions(len(KINDS), KINDS, seed=0, window_s=(0.5, 6.0), outage_s=(0.2, 4.0),
                        reset_s=(1.5, 3.0))
    result = run_campaign(Campaign(out, mission=HOP, seeds=tuple(range(CI_RUNS)),
                                   faults=opts, keep_logs=False), jobs=1, plot=False)
    return {"doc": result.doc, "json": (out / "campaign.json").read_text(),
            "md": (out / "campaign.md").read_text()}


def test_a_fault_campaign_of_200_flights_has_no_unsafe_outcome(ci_campaign: dict) -> None:
    doc = ci_campaign["doc"]
    assert doc["complete"] and doc["runs_done"] == CI_RUNS
    f = doc["faults"]
    assert set(f["injected"]) == set(KINDS)          # every kind happened ...
    assert min(f["injected"].values()) >= CI_RUNS // 4  # ... in many flights
    assert f["unsafe_runs"] == 0 and f["unsafe"] == {}, [
        (r["id"], r["unsafe"], r["faults"]) for r in doc["runs"] if r["unsafe"]]
    assert doc["runs_passed"] == CI_RUNS
    for r in doc["runs"]:
        assert r["exit_code"] in (0, 1, 129, 130, 143) and r["faults"]
    assert "**Unsafe runs: 0**" in ci_campaign["md"]


def test_a_fault_campaign_writes_the_same_bytes_again(ci_campaign: dict, tmp_path: Path
                                                      ) -> None:
    """campaign.json depends on the runs alone: the first 3 runs flown again give their rows
    byte for byte, faults included."""
    opts = FaultOptions(len(KINDS), KINDS, seed=0, window_s=(0.5, 6.0), outage_s=(0.2, 4.0),
                        reset_s=(1.5, 3.0))
    again = run_campaign(Campaign(tmp_path, mission=HOP, seeds=(0, 1, 2), faults=opts,
                                  keep_logs=False), jobs=1, plot=False).doc
    first = {r["seed"]: r for r in ci_campaign["doc"]["runs"]}

    def row(r: dict) -> str:   # the id's zero padding follows the seeds' width
        return json.dumps({k: v for k, v in r.items() if k != "id"}, sort_keys=True)

    assert [r["seed"] for r in again["runs"]] == [0, 1, 2]
    for r in again["runs"]:
        assert row(r) == row(first[r["seed"]])
