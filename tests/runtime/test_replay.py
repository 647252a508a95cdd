"""Replay: the committed flight log's inputs through today's pipeline give the recorded
commands exactly; a changed gain does not."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import pytest

from mocapnav.cli import main
from mocapnav.config import Config
from mocapnav.flightlog.reader import LogRecord, log_header, read_log
from mocapnav.flightlog.writer import FlightLog
from mocapnav.mission import load_mission
from mocapnav.runtime.protocols import Choice
from mocapnav.runtime.replay import ReplayError, _addr, _split, compare, replay
from mocapnav.runtime.assembly import FlightOptions, fly, fly_simulated
from mocapnav.yaml_binding import Builder

DATA = Path(__file__).resolve().parents[1] / "data"
LOG = DATA / "replay_hover.mcap"


def test_committed_log_replays_identically(capsys) -> None:
    assert main(["replay", str(LOG)]) == 0
    out = capsys.readouterr().out
    assert "replay identical" in out


def test_changed_gain_diverges(tmp_path: Path, capsys) -> None:
    cfg_file = tmp_path / "gain.yaml"
    cfg_file.write_text("controller: {x: {kp_per_s: 1.4}}\n")
    assert main(["replay", str(LOG), "--config", str(cfg_file)]) == 1
    out = capsys.readouterr().out
    assert "replay diverges: command" in out and "recorded" in out and "replayed" in out
    logged = Builder("log").build(Config, log_header(LOG)["config"])
    changed = dataclasses.replace(logged, controller=dataclasses.replace(
        logged.controller, x=dataclasses.replace(logged.controller.x, kp_per_s=1.4)))
    r = replay(LOG, changed)
    assert not r.identical and r.divergence.field.startswith("v_b_mps")


def test_a_fresh_flight_replays_identically(tmp_path: Path) -> None:
    """Record now, replay now: with an occlusion, obstacles and the escape in play."""
    log = tmp_path / "f.mcap"
    cfg = Config()
    mission = load_mission(Path(__file__).resolve().parents[2] / "missions" /
                           "obstacle_in_path.yaml", cfg)
    fly_simulated(cfg, mission, fast=True, seed=2, log_path=log)
    r = replay(log)
    assert r.identical, str(r.divergence)
    assert r.commands_recorded > 600    # one per 30 Hz cycle of the AR.Drone link (~25 s)


@pytest.mark.parametrize(("mocap", "link"), [("vrpn", "mavlink"), ("natnet", "mavlink"),
                                             ("vrpn", "ardrone")])
def test_every_protocol_pair_replays_identically(tmp_path: Path, mocap: str, link: str) -> None:
    """MAVLink logs once crashed replay; a vehicle's reply recorded at the very instant of its
    request must also reach the replayed link after the request, as it did in flight."""
    log = tmp_path / f"{mocap}-{link}.mcap"
    cfg = Config()
    mission = load_mission(Path(__file__).resolve().parents[2] / "missions" / "square_xy.yaml",
                           cfg)
    flown = fly(cfg, mission, FlightOptions(Choice(mocap), Choice(link), fast=True,
                                            log_path=log))
    assert flown.summary()["completed"]
    r = replay(log)
    assert r.identical, str(r.divergence)
    # MAVLink: a command per estimate (120 Hz); AR.Drone: one per 30 Hz cycle
    assert r.commands_recorded == r.commands_replayed > (1000 if link == "mavlink" else 500)


def test_compare_reports_first_divergence() -> None:
    a = [(0.0, {"action": "fly", "v": [1.0, 2.0]}), (0.1, {"action": "fly", "v": [1.0, 2.0]})]
    b = [(0.0, {"action": "fly", "v": [1.0, 2.0]}), (0.1, {"action": "fly", "v": [1.0, 2.5]})]
    d = compare(a, b)
    assert d is not None and d.index == 1 and d.field == "v[1]"
    assert d.recorded == 2.0 and d.replayed == 2.5
    assert compare(a, a) is None
    assert compare(a, a[:1]).field == "count"


# -- damaged logs with a valid header: a clear error, never a traceback -------------------------

def _damaged_log(tmp_path: Path, packets: list[tuple[str, dict]] = (),
                 meta: object = None) -> Path:
    """The committed flight's header (``meta`` replacing its meta when given), its first
    records, then ``packets`` written as they are."""
    h = log_header(LOG)
    path = tmp_path / "damaged.mcap"
    with FlightLog.open(path, config=h["config"], mission=h["mission"],
                        meta=h["meta"] if meta is None else meta, fsync=False) as log:
        for rec in itertools.islice(read_log(LOG), 60):
            log.write(rec.channel, rec.t_s, rec.payload)
        for channel, payload in packets:
            log.write(channel, 0.5, payload)
    return path


RAW = {"direction": "rx", "protocol": "natnet", "peer": "127.0.0.1:40000", "size_bytes": 4,
       "data": "BAAAAA==", "t_wire_s": 0.5}


@pytest.mark.parametrize(("packet", "words"), [
    # (the damage, what the message says); before: the exception in the comment
    ({k: v for k, v in RAW.items() if k != "direction"}, "direction None"),        # KeyError
    ({**RAW, "data": "not base64!"}, "data is not base64"),                           # binascii
    ({**RAW, "peer": "127.0.0.1:port"}, "peer '127.0.0.1:port' is not 'host:port'"),  # ValueError
    ({**RAW, "peer": "127.0.0.1:99999"}, "with a port 0..65535"),     # (replayed to nowhere)
    ({**RAW, "peer": None}, "peer None is not"),                                      # Attribute
    ({**RAW, "t_wire_s": "soon"}, "t_wire_s 'soon', expected a finite number"),       # TypeError
    ({**RAW, "data": 17}, "data is int, expected base64 text"),                       # TypeError
])
def test_a_damaged_packet_record_is_a_replay_error(tmp_path: Path, capsys, packet: dict,
                                                   words: str) -> None:
    path = _damaged_log(tmp_path, [("/mocap/raw", packet)])
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: {path}: message ") and "/mocap/raw" in err, err
    assert words in err and "Traceback" not in err, err


@pytest.mark.parametrize(("meta_change", "words"), [
    ({"mocap": ["natnet"]}, "meta.mocap is a list, expected text or null"),           # TypeError
    ({"mission_text": 5}, "meta.mission_text is a number, expected text"),            # TypeError
    ({"timeouts_hold_s": "long"}, "meta.timeouts_hold_s is text, expected a number"),
    ({"timeouts_hold_s": -1.0}, "meta.timeouts_hold_s is -1.0, expected a number >= 0"),
    ({"mission_file": 3}, "meta.mission_file is a number"),                           # TypeError
])
def test_a_damaged_header_meta_is_a_flight_log_error(tmp_path: Path, capsys,
                                                      meta_change: dict, words: str) -> None:
    path = _damaged_log(tmp_path, meta={**log_header(LOG)["meta"], **meta_change})
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: {path}: the header's meta") and words in err, err
    assert "Traceback" not in err


def test_a_header_meta_that_is_not_an_object_is_an_error(tmp_path: Path, capsys) -> None:
    path = _damaged_log(tmp_path, meta=["not", "an", "object"])                     # Attribute
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert "the header's meta is a list, expected an object" in err, err


def test_a_logged_mission_that_does_not_load_names_the_log(tmp_path: Path, capsys) -> None:
    meta = {**log_header(LOG)["meta"], "mission_text": "name: x\nwaypoints: 3\n"}
    path = _damaged_log(tmp_path, meta=meta)
    assert main(["replay", str(path)]) == 2        # a config error: the logged mission's
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: {path}:mission: waypoints"), err
    assert "/tmp" not in err.replace(str(path), "")   # not the temporary copy's path


def test_the_record_splitting_checks_every_raw_record() -> None:
    ok = LogRecord("/mocap/raw", 0.25, {**RAW, "t_wire_s": None})     # null: the log time
    mocap_rx, link_rx, tx, commands = _split([ok, LogRecord("/command", 0.3, {})])
    assert mocap_rx == {"127.0.0.1:40000": [(0.25, b"\x04\x00\x00\x00", 0)]}
    assert not link_rx and not tx and len(commands) == 1
    assert _addr("::1:5000") == ("::1", 5000)
    for peer in ("", ":1", "host:", "host: 1", "host:1_0", "host:\u0661", "h:123456", 5):
        with pytest.raises(ReplayError, match="is not 'host:port'"):
            _addr(peer)  # type: ignore[arg-type]
    with pytest.raises(ReplayError, match=r"^L: message 0 \(/link/rx at log time "):
        _split([LogRecord("/link/rx", 1.0, {**RAW, "t_wire_s": 10**400})], "L")
