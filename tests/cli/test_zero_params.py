"""Parameters the config allows at 0 (``ge=0``) fly without a traceback: with
``avoidance.moving_min_mps`` 0 (any velocity is motion) a box standing still had no direction
of motion, 0 / 0, and the control task failed (ZeroDivisionError) in the route's sweep and the
field's lanes."""

from __future__ import annotations

import json
from pathlib import Path

from mocapnav.cli import main

ROOT = Path(__file__).resolve().parents[2]
CROWDED = ROOT / "missions" / "crowded.yaml"


def test_a_campaign_with_moving_min_mps_zero_flies_without_a_task_failure(
        tmp_path: Path, capsys) -> None:
    out = tmp_path / "c"
    rc = main(["campaign", str(CROWDED), "--seeds", "0", "--set", "avoidance.moving_min_mps=0",
               "--jobs", "1", "--no-logs", "--no-plots", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert "Traceback" not in err and "ZeroDivisionError" not in err, err
    (run,) = json.loads((out / "campaign.json").read_text())["runs"]
    assert run["error"] is None and run["reason"] != "task_failed", run
    assert rc == 0 and run["completed"] and run["collisions"] == 0, run
