"""The thesis's experiments, flown with the codecs in the loop and judged against the
simulator's ground truth: every criterion must pass."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mocapnav.analysis.experiments import JUDGES, run_experiment
from mocapnav.config import Config, load_config
from mocapnav.core.supervisor import ExitReason
from mocapnav.cli import main
from mocapnav.flightlog.reader import read_log

ROOT = Path(__file__).resolve().parents[2]


def test_all_experiments_pass(tmp_path: Path) -> None:
    out = tmp_path / "report"
    code = main(["experiments", "--out", str(out), "--missions", str(ROOT / "missions/thesis")])
    metrics = json.loads((out / "metrics.json").read_text())
    failed = {n: [c for c in m["checks"] if not c["passed"]] for n, m in metrics.items()
              if not m["passed"]}
    assert code == 0, failed
    assert set(metrics) == set(JUDGES)
    report = (out / "report.md").read_text()
    assert "| hover_60s | RMS 3-D position error (m) | <= 0.02 |" in report
    assert "**FAIL**" not in report
    # one figure per experiment, in the report
    for name in JUDGES:
        assert (out / f"{name}.png").stat().st_size > 10_000
        assert f"![{name}]({name}.png)" in report
    # each flight left its log, readable to the end
    log = out / "logs" / "occlusion_2s.mcap"
    channels = {r.channel for r in read_log(log)}
    assert {"/mocap/raw", "/link/tx", "/link/rx", "/estimate", "/command", "/truth",
            "/summary"} <= channels


def test_only_and_unknown_names(tmp_path: Path, capsys) -> None:
    assert main(["experiments", "--out", str(tmp_path), "--only", "nope",
                 "--missions", str(ROOT / "missions/thesis")]) == 2
    assert "--only: no mission nope" in capsys.readouterr().err


def test_log_plot_draws_the_experiment_figure(tmp_path: Path) -> None:
    out = tmp_path / "r"
    assert main(["experiments", "--out", str(out), "--only", "occlusion_2s",
                 "--missions", str(ROOT / "missions/thesis")]) == 0
    png = tmp_path / "occ.png"
    assert main(["log", "plot", str(out / "logs" / "occlusion_2s.mcap"), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_log_export_writes_a_csv_per_channel(tmp_path: Path) -> None:
    out = tmp_path / "r"
    main(["experiments", "--out", str(out), "--only", "single_axis",
          "--missions", str(ROOT / "missions/thesis")])
    csv_dir = tmp_path / "csv"
    assert main(["log", "export", str(out / "logs" / "single_axis.mcap"), "--csv",
                 str(csv_dir)]) == 0
    names = {p.name for p in csv_dir.iterdir()}
    assert {"estimate.csv", "command.csv", "mocap_raw.csv", "link_tx.csv", "truth.csv"} <= names


@pytest.mark.parametrize("seed", [17, 36])
def test_moving_obstacle_is_not_landed_by_a_false_heading_alarm(seed: int) -> None:
    """Seeds the 64-seed campaign lost to heading_mismatch on the first leg (issue 18): the
    drone still carried the take-off's drift across the first command."""
    o = run_experiment(ROOT / "missions/thesis/moving_obstacle.yaml", Config(), seed)
    assert o.result.flight.supervisor.reason is ExitReason.COMPLETED, o.result.summary()["error"]
    assert o.passed, [(c.metric, c.measured) for c in o.checks if not c.passed]


@pytest.mark.parametrize(("seed", "config"), [(34, None), (3, "configs/latency.yaml")])
def test_obstacle_in_path_returns_past_the_box_without_a_swing(seed: int, config: str | None
                                                               ) -> None:
    """Seeds that failed the oscillation criterion by one sign change (0.60/s on the defaults,
    0.53/s with configs/latency.yaml, against 0.3): past the box, on the controller's
    saturated diagonal, the drone cut across the line to the goal while the field still
    repelled. Flown back along the line (core/avoidance.py ``along_line``) the lateral
    velocity keeps its side: no sign change, every criterion passes."""
    cfg = load_config(ROOT / config if config else None)
    o = run_experiment(ROOT / "missions/thesis/obstacle_in_path.yaml", cfg, seed)
    assert o.passed, [(c.metric, c.measured) for c in o.checks if not c.passed]
    assert o.extra["smoothness"]["oscillation_changes"] == 0
