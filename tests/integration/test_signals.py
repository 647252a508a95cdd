"""A real ``mocapnav fly`` process over loopback sockets, signalled mid-flight: SIGINT and
SIGTERM land the drone in the simulator, write the summary and a readable log, and exit 130 /
143; a second SIGINT cuts the motors and still exits 130 without a traceback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import ROOT
from mocapnav.flightlog.reader import read_log

AIRBORNE_TIMEOUT_S = 30.0
EXIT_TIMEOUT_S = 30.0


def _phases(log: Path) -> list[str]:
    """The phases the (still growing) log has recorded so far."""
    try:
        return [r.payload["kind"] for r in read_log(log) if r.channel == "/event"
                and r.payload["kind"].startswith("phase:")]
    except Exception:   # noqa: BLE001 - the file may not hold a whole record yet
        return []


def _fly_until_mission(tmp_path: Path) -> tuple[subprocess.Popen, Path, Path]:
    log, summary = tmp_path / "flight.mcap", tmp_path / "s.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mocapnav", "fly", str(ROOT / "missions" / "hover.yaml"),
         "--headless", "--log", str(log), "--summary-json", str(summary)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.monotonic() + AIRBORNE_TIMEOUT_S
    while "phase:mission" not in _phases(log):
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            out, err = proc.communicate()
            raise AssertionError(f"the flight never reached its mission:\n{out}\n{err}")
        time.sleep(0.2)
    return proc, log, summary


@pytest.mark.parametrize(("signum", "code", "reason"), [
    (signal.SIGINT, 130, "interrupted"),
    (signal.SIGTERM, 143, "terminated"),
], ids=["SIGINT", "SIGTERM"])
def test_a_signal_lands_the_drone(tmp_path: Path, signum: int, code: int, reason: str) -> None:
    proc, log, summary = _fly_until_mission(tmp_path)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=EXIT_TIMEOUT_S)
    assert proc.returncode == code, out + err
    assert "Traceback" not in err
    s = json.loads(summary.read_text())
    assert s["reason"] == reason and s["final_state"] == "landed"
    phases = _phases(log)
    assert phases[-2:] == ["phase:landing", "phase:done"]
    assert any(r.channel == "/summary" for r in read_log(log))   # closed with its summary


def test_a_second_ctrl_c_stops_the_motors(tmp_path: Path) -> None:
    proc, log, summary = _fly_until_mission(tmp_path)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=EXIT_TIMEOUT_S)
    assert proc.returncode == 130, out + err
    assert "Traceback" not in err and "CancelledError" not in err
    s = json.loads(summary.read_text())
    assert s["reason"] == "interrupted" and s["final_state"] == "emergency"
    assert any(r.channel == "/command" and r.payload["action"] == "emergency"
               for r in read_log(log))
