"""A stdout whose reader is gone is an OSError to the dashboard's callers, never rich's
``SystemExit(1)``: raised from the control step of a flight in the air, that ended the daemon
without a landing (``mocapnav fly ... | tee`` on a terminal-compatible pipe, tee stopped)."""

from __future__ import annotations

import contextlib
import io
import os
import sys

import pytest

from mocapnav.config import Config
from mocapnav.mission import Mission
from mocapnav.runtime.assembly import fly_simulated
from mocapnav.ui.dashboard import Dashboard

from test_map import _busy_snapshot


@contextlib.contextmanager
def stdout_pipe(monkeypatch):
    """sys.stdout a pipe, and rich told it is a terminal (as FORCE_COLOR or TTY_COMPATIBLE tell
    it) so that the dashboard writes at every update; yields the function that closes the
    pipe's reader (in the test's body: pytest puts its own sys.stdout back after a fixture's
    setup)."""
    read_end, write_end = os.pipe()
    pipe = io.TextIOWrapper(io.FileIO(write_end, "w"), write_through=True)   # no buffer left
    try:
        with monkeypatch.context() as m:
            m.setattr(sys, "stdout", pipe)
            m.setenv("TTY_COMPATIBLE", "1")
            yield lambda: os.close(read_end)
    finally:
        pipe.close()


def test_a_reader_gone_is_an_oserror_not_an_exit(monkeypatch) -> None:
    with stdout_pipe(monkeypatch) as close_reader:
        dash = Dashboard(Mission.hover(name="hover"))
        dash.start()
        close_reader()
        with pytest.raises(OSError):
            dash.update(_busy_snapshot())   # rich's own Console: SystemExit(1)
        dash.stop()                         # quiet from then on: no second error


def test_the_flight_goes_on_and_lands_when_stdout_goes(monkeypatch) -> None:
    """The dashboard itself on a stdout gone mid-flight (Flight._show): a warning, and the
    mission flown and landed."""
    mission = Mission.hover(name="hover")
    with stdout_pipe(monkeypatch) as close_reader:
        dash = Dashboard(mission)
        dash.start()
        close_reader()
        result = fly_simulated(Config(), mission, fast=True, seed=0, on_snapshot=dash.update)
        dash.stop()
    s = result.summary()
    assert (s["completed"], s["final_state"]) == (True, "landed")
    assert any("dashboard stopped: " in e["detail"] for e in s["events"])
