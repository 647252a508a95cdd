"""The campaign's terminal table fits the terminal: missions and sets are heading rows, at 80
columns it leaves columns out (and says which), numbers never wrap; a wide terminal gets
every column; campaign.md keeps them all whatever the width."""

from __future__ import annotations

import io
import re

import pytest
from rich.console import Console

from mocapnav.campaign.report import HEADER, TERMINAL_DROP, markdown, rich_table


def _criterion(group: str, metric: str, threshold: str | None, s: int | None,
               value: float) -> dict:
    return {"group": group, "set": s, "metric": metric, "threshold": threshold, "n": 64,
            "pass_rate": 0.984375, "mean": value, "p5": value * 0.9, "p50": value,
            "p95": value * 1.1,
            "worst": {"value": value * 1.3, "run": f"{group}-{'' if s is None else f'o{s}-'}s17"}}


def _doc(sets: bool) -> dict:
    labels = ["controller.y.kp_per_s=1.0", "controller.y.kp_per_s=2.5"] if sets else []
    crit = []
    for s in (range(len(labels)) if sets else [None]):
        for group in ("obstacles_near_path", "hover_60s"):
            crit += [_criterion(group, "RMS 3-D position error (m)", "<= 0.02", s, 0.0151),
                     _criterion(group, "path efficiency (flown / shortest)", None, s, 1.0764),
                     _criterion(group, "estimate error at the end of the gap (m)",
                                "<= 0.05", s, 125.857)]
    return {"campaign": {"what": "the thesis suite", "seeds": "0-63",
                         "sets": [{"label": lb, "values": {}} for lb in labels]},
            "complete": True, "criteria": crit, "runs": [], "runs_done": 128,
            "runs_planned": 128, "runs_passed": 126, "pass_rate": 126 / 128, "fired": {}}


def _render(doc: dict, width: int) -> list[str]:
    out = io.StringIO()
    Console(file=out, width=width, color_system=None).print(rich_table(doc, width))
    return out.getvalue().splitlines()


@pytest.mark.parametrize("sets", [False, True])
def test_at_80_columns_the_table_fits_and_names_what_it_left_out(sets: bool) -> None:
    lines = _render(_doc(sets), 80)
    assert max(len(line) for line in lines) <= 80
    text = "\n".join(lines)
    left = re.search(r"left out at 80 columns: (.*) \(campaign.md has them\)", text)
    assert left is not None
    assert {"mean", "p5", "p95"} <= set(left.group(1).split(", ")) <= set(TERMINAL_DROP)
    head = next(line for line in lines if "criterion" in line)
    assert "p50" in head and "pass" in head and "worst (run)" in head and "mean" not in head
    worst = "163.614 (o1-s17)" if sets else "163.614 (s17)"
    for value in ("0.015", "1.076", "125.857", "98 %", worst):   # whole, unwrapped
        assert value in text, value
    assert "obstacles_near_path" in text and "(obstacles_near_path-" not in text
    if sets:   # sets by number, their labels below the table
        assert "set 1: controller.y.kp_per_s=2.5" in text


def test_a_wide_terminal_gets_every_column() -> None:
    lines = _render(_doc(True), 200)
    head = next(line for line in lines if "criterion" in line)
    assert all(h in head for h in HEADER if h not in ("mission", "set"))   # headings
    assert "left out" not in "\n".join(lines)


def test_the_markdown_keeps_every_column() -> None:
    md = markdown(_doc(True), [], None)
    assert "| " + " | ".join(HEADER) + " |" in md
    assert "| hover_60s | controller.y.kp_per_s=2.5 | RMS 3-D position error (m) | <= 0.02 |" in md
