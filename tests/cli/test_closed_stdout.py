"""A reader that closes stdout early (``mocapnav sim | head``) stops mocapnav quietly, as
well-behaved Unix tools stop: exit 141 (128 + SIGPIPE), no message, no traceback (it was
``mocapnav: error: [Errno 32] Broken pipe`` and exit 1, or an "Exception ignored" at exit)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXIT_STDOUT_CLOSED = 141   # mocapnav.cli.EXIT_STDOUT_CLOSED, and the README's exit codes

REPO = Path(__file__).resolve().parents[2]
LOG = REPO / "tests" / "data" / "replay_hover.mcap"


def _with_reader_gone(args: list[str], unbuffered: bool,
                      **more_env: str) -> subprocess.CompletedProcess:
    """``mocapnav ARGS`` with stdout a pipe whose read end is closed before it starts (what
    ``| head`` does once it has its lines, without the race)."""
    return _run_with_reader_gone(["-m", "mocapnav", *args], unbuffered, **more_env)


def _argparse_swallows_its_write() -> bool:
    """Whether this interpreter's argparse ignores the OSError of its own print (``--version``)
    to a closed, unbuffered stdout: 3.11.7 does (``_print_message`` catches it), Debian 12's
    3.11.2 does not, and mocapnav then stops on the broken pipe itself."""
    probe = ("import argparse; p = argparse.ArgumentParser(); "
             "p.add_argument('--version', action='version', version='1'); p.parse_args()")
    r = _run_with_reader_gone(["-c", probe, "--version"], unbuffered=True)
    assert r.returncode == 0 or "BrokenPipeError" in r.stderr, r
    return r.returncode == 0


def _run_with_reader_gone(argv: list[str], unbuffered: bool,
                          **more_env: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONUNBUFFERED", "FORCE_COLOR", "TTY_COMPATIBLE")}
    env.update(PYTHONPATH=str(REPO), **more_env)
    if unbuffered:
        env["PYTHONUNBUFFERED"] = "1"
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        return subprocess.run([sys.executable, *argv], stdout=write_end,
                              stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, env=env,
                              cwd=REPO, text=True, timeout=60)
    finally:
        os.close(write_end)


@pytest.mark.parametrize("unbuffered", [False, True], ids=["buffered", "unbuffered"])
@pytest.mark.parametrize("args", [
    ["--version"],                                      # argparse's own print
    ["check", "missions/square_xy.yaml"],               # one print, flushed at the end
    ["log", "export", str(LOG), "--csv", "{tmp}"],      # a line per file
    ["sim", "--ports", "auto"],                         # flush=True prints in the event loop
], ids=["version", "check", "log-export", "sim"])
def test_a_closed_stdout_stops_quietly(args: list[str], unbuffered: bool,
                                       tmp_path: Path) -> None:
    r = _with_reader_gone([a.format(tmp=tmp_path) for a in args], unbuffered)
    # where argparse swallows the OSError of its own write (--version), unbuffered, nothing
    # is left for mocapnav to flush: 0, quietly too
    swallowed = args == ["--version"] and unbuffered and _argparse_swallows_its_write()
    code = 0 if swallowed else EXIT_STDOUT_CLOSED
    assert (r.returncode, r.stderr) == (code, "")


def test_the_constant_is_the_documented_code() -> None:
    from mocapnav.cli import EXIT_STDOUT_CLOSED as code

    assert code == EXIT_STDOUT_CLOSED


def test_a_broken_pipe_elsewhere_is_still_an_error(capsys, monkeypatch) -> None:
    """A BrokenPipeError with stdout still read (a peer's, say) is reported as before."""
    from mocapnav import cli

    def broken(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(cli, "_run", broken)
    assert cli.main(["check", "missions/square_xy.yaml"]) == 1
    assert capsys.readouterr().err == "mocapnav: error: [Errno 32] Broken pipe\n"


@pytest.mark.parametrize("unbuffered", [False, True], ids=["buffered", "unbuffered"])
def test_a_flight_keeps_its_own_exit_code(unbuffered: bool, tmp_path: Path) -> None:
    """``fly`` ends with the flight's code, as when the terminal hangs up: it has landed, and
    its summary is written (--summary-json); stdout's reader gone is no failure of it."""
    summary = tmp_path / "s.json"
    r = _with_reader_gone(["fly", "missions/hover.yaml", "--fast", "--headless", "--no-log",
                           "--summary-json", str(summary)], unbuffered)
    assert (r.returncode, r.stderr) == (0, "")
    assert '"final_state": "landed"' in summary.read_text(encoding="utf-8")


@pytest.mark.parametrize("terminal", [False, True], ids=["pipe", "tty-compatible"])
def test_a_flight_with_the_dashboard_and_stdout_gone(terminal: bool, tmp_path: Path) -> None:
    """The dashboard on a pipe writes only at its end: the flight flies, lands, keeps its code;
    told the pipe is a terminal (TTY_COMPATIBLE=1, as FORCE_COLOR) it writes at its start,
    finds stdout gone and nothing flies: quietly, 141 (it was an internal error, IndexError,
    or rich's SystemExit(1) with no summary)."""
    summary = tmp_path / "s.json"
    r = _with_reader_gone(["fly", "missions/hover.yaml", "--fast", "--no-log",
                           "--summary-json", str(summary)], True,
                          **({"TTY_COMPATIBLE": "1"} if terminal else {}))
    assert (r.returncode, r.stderr) == (EXIT_STDOUT_CLOSED if terminal else 0, "")
    assert summary.exists() is not terminal
