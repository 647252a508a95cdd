"""``log plot`` draws what the log holds: one band per run of coasted estimates, the flown
path labelled truth or estimate, metres and degrees on separate axes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mocapnav.analysis import plots
from mocapnav.config import Config
from mocapnav.core.types import Estimate
from mocapnav.flightlog.writer import FlightLog
from mocapnav.mission import load_mission

pytest.importorskip("matplotlib")

COASTS_S = [(3.0, 3.3), (7.0, 7.2), (11.0, 11.5), (15.0, 15.1)]   # four isolated coasts
LINE = "name: line\nwaypoints:\n  - {x_m: 0, y_m: 2, z_m: 1}\n"
HOVER = "name: hold\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, hold_s: 12}\n"


def _lab_log(tmp_path: Path, mission_text: str, coasts: list[tuple[float, float]]) -> Path:
    """A flight log as a lab flight writes it: estimates at 10 Hz, no /truth."""
    mpath = tmp_path / "m.yaml"
    mpath.write_text(mission_text, encoding="utf-8")
    mission = load_mission(mpath, Config())
    log_path = tmp_path / "lab.mcap"
    log = FlightLog.open(log_path, config=Config(), mission=mission, fsync=False,
                         meta={"mission_file": str(mpath), "mission_text": mission_text})
    for k in range(200):
        t = k * 0.1
        coasting = any(a - 1e-9 <= t <= b + 1e-9 for a, b in coasts)
        log.estimate(Estimate(t, (0.0, t / 10.0, 1.0), 0.01 * math.sin(t), (0.0, 0.1, 0.0), 0.0,
                              (1e-4,) * 3, 1e-4, (1e-3,) * 3, 1e-3, coasting=coasting))
    log.event(0.0, "phase:mission")
    log.close(t_s=20.0)
    return log_path


def _labels(ax) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def test_coast_spans_are_the_runs() -> None:
    t = np.arange(10) * 0.5
    c = np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool)
    assert plots.coast_spans(t, c) == [(0.5, 1.0), (2.5, 2.5), (3.5, 4.5)]
    assert plots.coast_spans(t, np.zeros(10, dtype=bool)) == []


def test_a_lab_log_draws_one_band_per_coast_and_labels_the_estimate(tmp_path: Path) -> None:
    import matplotlib
    import matplotlib.pyplot as plt

    matplotlib.use("Agg")
    mission, tr, rec, extra, truth = plots.log_arrays(_lab_log(tmp_path, LINE, COASTS_S))
    assert truth is False
    fig = plots.figure(mission.name, mission, tr, rec, extra, truth)
    path_ax, time_ax = fig.axes
    bands = [p for p in time_ax.patches if p.get_facecolor()[0] == 1.0]   # red spans
    assert len(bands) == 4
    spans = sorted((p.get_x(), p.get_x() + p.get_width()) for p in bands)
    assert np.allclose(spans, COASTS_S)
    assert "flown (estimate)" in _labels(path_ax) and "flown (truth)" not in _labels(path_ax)
    assert "truth y" not in _labels(time_ax)
    plt.close(fig)
    out = plots.plot_log(tmp_path / "lab.mcap", tmp_path / "lab.png")
    assert out.stat().st_size > 0


def test_hover_errors_keep_metres_and_degrees_apart(tmp_path: Path) -> None:
    import matplotlib
    import matplotlib.pyplot as plt

    matplotlib.use("Agg")
    mission, tr, rec, extra, truth = plots.log_arrays(_lab_log(tmp_path, HOVER, []))
    assert "hover_err_w_m" in extra
    fig = plots.figure(mission.name, mission, tr, rec, extra, truth)
    _, pos_ax, yaw_ax = fig.axes
    assert pos_ax.get_xlabel() == "position error (m)"
    assert sorted(_labels(pos_ax)) == ["x error", "y error", "z error"]
    assert yaw_ax.get_xlabel() == "yaw error (deg)" and _labels(yaw_ax) == ["yaw error"]
    # the yaw errors are drawn in degrees: 0.01 rad of sine is about 0.57 deg at most
    lo = yaw_ax.patches[0].get_x()
    hi = yaw_ax.patches[-1].get_x() + yaw_ax.patches[-1].get_width()
    assert -1.0 < lo < 0.0 < hi < 1.0
    plt.close(fig)
