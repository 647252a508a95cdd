"""The flight summary as the terminal shows it after a flight: a two-column table (key, value)
in box-drawing characters, the way the dashboard's tables look, written with ``print``.

No rich: a ``--headless`` flight (every campaign run, every script) never loads the dashboard's
library, which was a tenth of a short simulated flight's start-up. Values are printed as
they are (no markup, no emoji codes); a value too wide for the terminal wraps inside its cell.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from typing import Any, TextIO

TITLE = "flight summary"
MIN_VALUE_WIDTH = 10


def summary_lines(summary: Mapping[str, Any], columns: int = 80) -> list[str]:
    """The table's lines (``events`` left out: the log and --summary-json hold them), at most
    ``columns`` characters wide unless even a 10-character value column does not fit."""
    rows = [(str(k), str(v)) for k, v in summary.items() if k != "events"]
    kw = max([len("key"), *(len(k) for k, _ in rows)])
    vw = max([len("value"), *(len(v) for _, v in rows)])
    if kw + vw + 7 > columns:                 # 7: the borders and padding; wrap the values
        vw = max(MIN_VALUE_WIDTH, columns - kw - 7)
    width = kw + vw + 7
    left = max(0, width - len(TITLE)) // 2
    lines = [" " * left + TITLE.ljust(width - left),
             f"┏{'━' * (kw + 2)}┳{'━' * (vw + 2)}┓",
             f"┃ {'key'.ljust(kw)} ┃ {'value'.ljust(vw)} ┃",
             f"┡{'━' * (kw + 2)}╇{'━' * (vw + 2)}┩"]
    for k, v in rows:
        parts = (textwrap.wrap(v, vw, break_on_hyphens=False, replace_whitespace=True)
                 if len(v) > vw else [v]) or [""]
        for i, part in enumerate(parts):
            lines.append(f"│ {(k if i == 0 else '').ljust(kw)} │ {part.ljust(vw)} │")
    lines.append(f"└{'─' * (kw + 2)}┴{'─' * (vw + 2)}┘")
    return lines


def print_summary(summary: Mapping[str, Any], file: TextIO | None = None,
                  columns: int = 80) -> None:
    print("\n".join(summary_lines(summary, columns)), file=file)
