"""``mocapnav log identify``: it recovers the simulator's own command delay, drag and time
constants from a log flown with them (not the defaults), and refuses bad input with one line."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from mocapnav.analysis.experiments import run_experiment
from mocapnav.analysis.identify import identify_log
from mocapnav.cli import main
from mocapnav.config import load_config

ROOT = Path(__file__).resolve().parents[2]
# a drone unlike the default one (delay 0.10, tau_tilt 0.10, tau_vz 0.71, drag 0.58); no wind
# (the wind is what the horizontal fit cannot tell from drag: docs/experiments.md)
TRUE = {"command_delay_s": 0.14, "tau_tilt_s": 0.13, "tau_vz_s": 0.5, "drag_per_s": 0.8}


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("identify")
    cfg_path = d / "drone.yaml"
    cfg_path.write_text(yaml.safe_dump({
        "sim": {"vehicle": TRUE, "wind": {"sigma_mps": 0.0}},
        "latency": {k: TRUE[k] for k in ("command_delay_s", "tau_tilt_s", "tau_vz_s")},
        "velocity_loop": {"drag_per_s": TRUE["drag_per_s"]}}), encoding="utf-8")
    log = d / "square_yz.mcap"
    o = run_experiment(ROOT / "missions" / "thesis" / "square_yz.yaml", load_config(cfg_path),
                       3, log)
    assert o.result.summary()["completed"]
    return log


def test_identify_recovers_the_simulators_constants_within_10_percent(flown: Path) -> None:
    r = identify_log(flown)
    for key, true in TRUE.items():
        assert getattr(r, key) == pytest.approx(true, rel=0.10), key
    assert r.r2_tilt > 0.99 and r.r2_horizontal > 0.9 and r.r2_climb > 0.9


def test_the_cli_prints_a_block_the_config_loads(flown: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["log", "identify", str(flown)]) == 0
    out = capsys.readouterr().out
    block = tmp_path / "identified.yaml"
    block.write_text(out, encoding="utf-8")
    cfg = load_config(block)
    assert cfg.latency.command_delay_s == pytest.approx(TRUE["command_delay_s"], rel=0.1)
    assert cfg.velocity_loop.drag_per_s == cfg.estimator.ekf.drag_per_s
    assert out.splitlines()[-1].startswith("# fit: R^2 tilt")


@pytest.mark.parametrize(("content", "message"), [
    (None, "no such file"),
    (b"garbage\n", "not an MCAP file"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          content: bytes | None, message: str) -> None:
    path = tmp_path / "flight.mcap"
    if content is not None:
        path.write_bytes(content)
    assert main(["log", "identify", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mocapnav: error: log identify: ") and message in err
    assert len(err.strip().splitlines()) == 1


def test_a_log_without_ardrone_commands_is_refused(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from mocapnav.flightlog.writer import FlightLog

    path = tmp_path / "empty.mcap"
    log = FlightLog.open(path, config=load_config(None), mission=None, meta={}, overwrite=True)
    log.close()
    assert main(["log", "identify", str(path)]) == 2
    assert "no AR.Drone PCMD" in capsys.readouterr().err
