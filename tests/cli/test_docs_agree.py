"""What a newcomer reads agrees with what the code does and what was measured."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mocapnav.config import Config
from mocapnav.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]


def _read(rel: str) -> str:
    return (ROOT / rel).read_text(encoding="utf-8")


def test_a_second_ctrl_c_is_an_emergency_stop_in_every_doc() -> None:
    """The code (runtime/flight.py Flight.interrupt): the second SIGINT asks the supervisor
    for an emergency stop, motors cut."""
    for rel in ("docs/lab.md", "docs/safety.md", "README.md"):
        text = " ".join(_read(rel).split())
        said = [m.group(0) for m in re.finditer(r"second (Ctrl-C|SIGINT)[^.]{0,120}", text)]
        assert said, rel
        assert all(re.search(r"emergency|motors", s, re.IGNORECASE) for s in said), (rel, said)
        assert "hovers by itself" not in text, rel


def test_square_xy_says_the_size_it_flies() -> None:
    for rel in ("missions/square_xy.yaml", "missions/thesis/square_xy.yaml"):
        side_m = float(re.search(r"a (\d+(?:\.\d+)?) m square", _read(rel), re.I).group(1))
        m = load_mission(ROOT / rel, Config())
        xy = np.array([w.p_w_m[:2] for w in m.waypoints])
        assert np.ptp(xy[:, 0]) == pytest.approx(side_m) == np.ptp(xy[:, 1]), rel


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_outputs_are_not_tracked_by_git() -> None:
    for path in ("report/report.md", "logs/square_xy-20261223-000000.mcap"):
        r = subprocess.run(["git", "check-ignore", "-q", path], cwd=ROOT)
        assert r.returncode in (0, 128), path
        if r.returncode == 128:
            pytest.skip("not a git checkout")


def _results(text: str) -> dict[tuple[str, str], float]:
    """The results table: (experiment, metric) -> the seed-0 value."""
    table = text[text.index("## Results"):text.index("## Against the thesis")]
    rows = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and re.fullmatch(r"-?\d+\.\d+", cells[3]):
            rows[(cells[0], cells[1])] = float(cells[3])
    return rows


def test_against_the_thesis_quotes_the_results_table() -> None:
    text = _read("docs/experiments.md")
    res = _results(text)
    against = text[text.index("## Against the thesis"):text.index("## Known limit")]
    row = {line.split("|")[1].strip(): line for line in against.splitlines()
           if line.startswith("| ")}
    assert f"RMS {res[('hover_60s', 'RMS 3-D position error (m)')]:.3f} m" in row["hover 60 s"]
    assert f"max {res[('hover_60s', 'max 3-D position error (m)')]:.3f} m" in row["hover 60 s"]
    gap = res[("occlusion_2s", "estimate error at the end of the gap (m)")]
    assert f"{gap:.3f} m at the end of the gap (seed 0)" in row["2 s occlusion"]
    for name, label in (("obstacle_in_path", "obstacle on the path"),
                        ("obstacles_near_path", "obstacles near the path"),
                        ("moving_obstacle", "moving obstacle")):
        c = res[(name, "min hull clearance (m)")]
        assert f"clearance {c:.2f} m (seed 0)" in row[label], label
    overshoot = max(res[(n, "max waypoint overshoot (m)")]
                    for n in ("single_axis", "square_xy", "double_square"))
    shown = float(re.search(r"overshoot <= (\d\.\d+) m \(seed 0\)",
                            row["single-axis, squares, double square"]).group(1))
    assert overshoot <= shown < overshoot + 0.01


def test_ci_runs_the_readmes_test_command_exactly() -> None:
    """CI (.ci/run) runs the README's quick-start test command, character for character, and
    the README's quick start has exactly two commands (fly on the simulator, the tests)."""
    readme = _read("README.md")
    quick = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = [line.strip() for line in quick.splitlines() if line.startswith("    ")]
    assert len(commands) == 2, commands
    fly, test = commands
    assert "mocapnav fly" in fly and "pytest" in test
    ci = [line for line in _read(".ci/run").splitlines()
          if line.strip() and not line.startswith(("#", "set ", "cd "))]
    assert ci == [test], ci
