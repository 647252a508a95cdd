"""Start-up stays light: the CLI module, --help and check import no numpy, no asyncio, no
codec and no simulator (each command imports what it needs when it runs), and the protocol
registry's standard ports, written out so that reading it imports no codec, are the codecs'."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("numpy", "asyncio", "mocapnav.codecs", "mocapnav.sim", "mocapnav.adapters",
         "mocapnav.runtime.flight", "pymavlink", "mcap")


def _loaded_after(code: str, heavy: tuple[str, ...] = HEAVY) -> list[str]:
    probe = (f"import sys, json\n{code}\n"
             f"print(json.dumps(sorted({{m.split('.')[0] if not m.startswith('mocapnav') else "
             f"'.'.join(m.split('.')[:2]) for m in sys.modules}})))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=60)
    loaded = set(json.loads(out.stdout.strip().splitlines()[-1]))
    return sorted(h for h in heavy if h in loaded or any(m.startswith(h + ".") for m in loaded))


def test_cli_module_and_help_import_nothing_heavy() -> None:
    assert _loaded_after("import mocapnav.cli") == []
    code = ("import contextlib, io\nfrom mocapnav.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n    assert main(['--help']) == 0")
    assert _loaded_after(code) == []


def test_check_imports_nothing_heavy() -> None:
    code = ("import contextlib, io\nfrom mocapnav.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['check', 'missions/hover.yaml']) == 0")
    assert _loaded_after(code) == []


def test_check_starts_without_logging_or_shutil() -> None:
    """check opens no link, so it sets up no logging; no command imports shutil (argparse's
    own formatter does, with bz2 and lzma, for every argument added)."""
    code = ("import contextlib, io\nfrom mocapnav.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['check', 'missions/hover.yaml']) == 0")
    assert _loaded_after(code, ("logging", "shutil")) == []


def test_help_width_is_shutils(monkeypatch) -> None:
    import shutil

    from mocapnav.cli import _columns

    for columns in ("57", "213"):
        monkeypatch.setenv("COLUMNS", columns)
        assert _columns() == shutil.get_terminal_size().columns == int(columns)
    monkeypatch.delenv("COLUMNS")
    assert _columns() == shutil.get_terminal_size().columns


def test_fly_still_imports_what_it_needs() -> None:
    """The probe can fail: a command that runs a flight does load asyncio and the simulator
    (the codecs come with the flight's protocols, when it is built)."""
    code = "from mocapnav.runtime.assembly import fly"
    assert {"asyncio", "mocapnav.sim", "numpy"} <= set(_loaded_after(code))


def test_registry_ports_are_the_codecs() -> None:
    from mocapnav.codecs.ardrone import AT_PORT, NAVDATA_PORT
    from mocapnav.codecs.mavlink import PX4_SITL_OFFBOARD_PORT
    from mocapnav.codecs.natnet import COMMAND_PORT
    from mocapnav.codecs.vrpn import DEFAULT_PORT
    from mocapnav.runtime import protocols as P

    assert P.PROTOCOLS["natnet"].ports == {"command": COMMAND_PORT}
    assert P.PROTOCOLS["vrpn"].ports == {"tcp": DEFAULT_PORT}
    assert P.PROTOCOLS["ardrone"].ports == {"at": AT_PORT, "navdata": NAVDATA_PORT}
    assert P.PROTOCOLS["mavlink"].ports == {"udp": PX4_SITL_OFFBOARD_PORT}


def test_a_simulated_ardrone_flight_loads_no_other_vehicle_nor_reader() -> None:
    """``fly --fast --headless`` on the AR.Drone simulator imports neither the PX4 nor the
    ArduCopter model, nor the joystick's or keyboard's reader, nor rich nor the dashboard (the
    summary is printed without it, ui/summary.py): start-up is a share of every short
    simulated flight."""
    from pathlib import Path

    mission = Path(__file__).resolve().parents[2] / "missions" / "square_xy.yaml"
    probe = ("import contextlib, io, json, sys\nfrom mocapnav.cli import main\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             f"    code = main(['fly', {str(mission)!r}, '--fast', '--headless', '--no-log'])\n"
             "print(json.dumps([code, sorted(sys.modules)]))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=120)
    code, loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert code == 0
    assert "mocapnav.sim.model.ardrone" in loaded and "mocapnav.operator.input" in loaded
    unwanted = ("mocapnav.sim.model.px4", "mocapnav.sim.model.ardupilot",
                "mocapnav.operator.joystick", "mocapnav.operator.keyboard", "rich._emoji_codes",
                "mocapnav.ui.dashboard", "mocapnav.ui.map")
    assert [m for m in unwanted if m in loaded] == []
    assert [m for m in loaded if m == "rich" or m.startswith("rich.")] == []
