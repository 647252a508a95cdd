"""The cyclic collector is paused while ``fly`` and ``check`` start up and runs again, as it
was, once the flight runs or the command ends (mocapnav/runtime/start_up.py); other commands
run with it."""

from __future__ import annotations

import contextlib
import gc
import io
from pathlib import Path

import pytest

from mocapnav import cli
from mocapnav.config import load_config
from mocapnav.mission import load_mission
from mocapnav.runtime import start_up
from mocapnav.runtime.assembly import FlightOptions, fly

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _collector_on():
    was = gc.isenabled()
    gc.enable()
    yield
    start_up.resume()
    if was:
        gc.enable()
    else:
        gc.disable()


def _main_seeing_gc(monkeypatch, argv: list[str]) -> tuple[int, list[bool]]:
    seen: list[bool] = []
    run = cli._run

    def spy(args):
        seen.append(gc.isenabled())
        return run(args)

    monkeypatch.setattr(cli, "_run", spy)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        code = cli.main(argv)
    return code, seen


def test_check_runs_without_the_collector_and_gives_it_back(monkeypatch) -> None:
    code, seen = _main_seeing_gc(monkeypatch, ["check", str(ROOT / "missions/hover.yaml")])
    assert code == 0 and seen == [False]
    assert gc.isenabled() and not start_up.paused()


def test_other_commands_run_with_it(monkeypatch) -> None:
    argv = ["log", "export", "--csv", "out", str(ROOT / "no-such.mcap")]
    code, seen = _main_seeing_gc(monkeypatch, argv)
    assert code != 0 and seen == [True]
    assert gc.isenabled()


def test_a_caller_who_turned_it_off_keeps_it_off(monkeypatch) -> None:
    gc.disable()
    code, seen = _main_seeing_gc(monkeypatch, ["check", str(ROOT / "missions/hover.yaml")])
    assert code == 0 and seen == [False]
    assert not gc.isenabled()


def test_a_flight_runs_with_it_from_its_first_step() -> None:
    cfg = load_config(None)
    mission = load_mission(ROOT / "missions/square_xy.yaml", cfg)
    seen: list[bool] = []
    start_up.pause()
    assert not gc.isenabled()
    result = fly(cfg, mission, FlightOptions(fast=True, seed=0),
                 on_snapshot=lambda snap: seen.append(gc.isenabled()))
    assert result.exit_code == 0
    assert seen and all(seen)
    assert gc.isenabled() and not start_up.paused()


# -- what a flight freezes (gc.freeze, runtime/assembly.py _freeze_built) ----------------------
@pytest.fixture
def _nothing_frozen():
    was = gc.get_freeze_count()      # the suite's own (tests/conftest.py), given back after
    gc.unfreeze()
    yield
    gc.unfreeze()
    if was:
        gc.freeze()


def _hop(opts: FlightOptions) -> list[int]:
    """The hop flown; the freeze count at every 20th of its snapshots (at every one, the
    count's walk over a test worker's frozen objects, 12 ms a time and more, held the
    wall-clock flight's loop for about half its time). On the wall clock in a loaded test
    worker the preflight may still refuse the take-off, the mocap's rate starved (18 Hz seen
    in a fresh clone's full run; the cause not found): the flight runs as long, and what it
    freezes is the same."""
    cfg = load_config(None)
    mission = load_mission(ROOT / "tests/campaign/hop.yaml", cfg)
    frozen: list[int] = []
    snapshots = 0

    def on_snapshot(snap: object) -> None:
        # every 20th: gc.get_freeze_count() walks the frozen objects (a pytest worker's
        # hundreds of thousands), and a hop has a few hundred snapshots
        nonlocal snapshots
        if snapshots % 20 == 0:
            frozen.append(gc.get_freeze_count())
        snapshots += 1

    result = fly(cfg, mission, opts, on_snapshot=on_snapshot)
    s = result.summary()
    assert result.exit_code == 0 or (not opts.fast and s["reason"] == "preflight_failed"), (
        s["reason"], s["error"])
    return frozen


@pytest.mark.usefixtures("_nothing_frozen")
def test_a_commands_one_flight_is_frozen_and_left_so() -> None:
    start_up.pause()
    frozen = _hop(FlightOptions(fast=True, seed=0))
    assert frozen and min(frozen) > 10_000
    assert gc.get_freeze_count() > 10_000        # left so: the process ends with it


@pytest.mark.usefixtures("_nothing_frozen")
def test_a_simulated_clock_flight_in_a_process_that_goes_on_is_not_frozen() -> None:
    """A campaign's worker, the Python API: freezing each flight and unfreezing it after cost
    a full pass over the whole process per flight."""
    frozen = _hop(FlightOptions(fast=True, seed=0))
    assert frozen and set(frozen) == {0}
    assert gc.get_freeze_count() == 0


@pytest.mark.usefixtures("_nothing_frozen")
def test_a_wall_clock_flight_is_frozen_while_it_flies_and_given_back_at_its_end() -> None:
    frozen = _hop(FlightOptions(fast=False, seed=0))
    assert frozen and min(frozen) > 10_000
    assert gc.get_freeze_count() == 0     # the next flight's garbage is not kept


@pytest.mark.usefixtures("_nothing_frozen")
def test_a_process_that_froze_objects_of_its_own_keeps_them() -> None:
    gc.freeze()
    mine = gc.get_freeze_count()      # (a frozen object freed leaves the count)
    frozen = _hop(FlightOptions(fast=False, seed=0))
    assert frozen and max(frozen) <= mine      # nothing of the flight's added
    assert mine - 1000 < gc.get_freeze_count() <= mine        # and nothing unfrozen
