"""The rich ``Console`` mocapnav writes to stdout with: rich's own, on a reader gone
(``mocapnav fly ... | tee`` and tee stopped), points stdout at the null device and raises
``SystemExit(1)`` from whatever write found it, the control step of a flight in the air
included; this one raises ``BrokenPipeError``, an ``OSError``, which the dashboard's callers
treat as a terminal gone (the flight goes on and lands) and the CLI as stdout's reader gone."""

from __future__ import annotations

from rich.console import Console


class PipeConsole(Console):
    """A ``Console`` whose broken pipe is an ``OSError`` to its caller, not an exit; it writes
    nothing more (``quiet``) once stdout's reader is gone."""

    def on_broken_pipe(self) -> None:
        self.quiet = True
        raise BrokenPipeError(32, "Broken pipe: stdout's reader is gone")
