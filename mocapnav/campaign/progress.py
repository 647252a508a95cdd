"""How a campaign shows its progress on stderr: a rich bar with ETA on a terminal, one line per
finished run otherwise, nothing with ``--quiet``."""

from __future__ import annotations

import sys
from typing import TextIO


class RunProgress:
    """A context manager; ``advance(row)`` after each run. ``total`` is set by ``start``."""

    def __init__(self, quiet: bool = False, stream: TextIO | None = None) -> None:
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.bar = None
        self.task = None
        self.done = 0
        self.failed = 0
        self.total = 0

    def start(self, total: int) -> None:
        self.total = total
        if self.quiet or not self.stream.isatty():
            return
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.bar = Progress(TextColumn("campaign"), BarColumn(), MofNCompleteColumn(),
                            TextColumn("{task.fields[failed]} failing"), TimeElapsedColumn(),
                            TextColumn("eta"), TimeRemainingColumn(),
                            console=Console(file=self.stream), transient=True)
        self.bar.start()
        self.task = self.bar.add_task("campaign", total=total, failed=0)

    def advance(self, row: dict) -> None:
        self.done += 1
        self.failed += 0 if row["passed"] else 1
        if self.bar is not None:
            self.bar.update(self.task, advance=1, failed=self.failed)
        elif not self.quiet:
            print(f"mocapnav campaign: {self.done}/{self.total} {row['id']}: "
                  f"{'pass' if row['passed'] else 'FAIL ' + row['reason']}",
                  file=self.stream, flush=True)

    def stop(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None
