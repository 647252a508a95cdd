"""The benchmarks run in CI, briefly, so that none can rot unseen (bench/loop_latency.py once
crashed for months): each exits 0 and prints its table. No timing is judged here; the figures
are bench/'s to print and docs/performance.md's to record."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(*argv: str) -> str:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1")
    proc = subprocess.run([sys.executable, "-B", *argv], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.stdout


def test_speed_smoke_prints_its_tables() -> None:
    out = _run("bench/speed.py", "--smoke", "--no-baseline", "--quiet")
    assert out.startswith("mocapnav speed: old = none, new = this tree")
    for row in ("--help", "check hover.yaml", "fly --fast --headless --no-log", "hover seed 0"):
        assert row in out, out
    table = [line for line in out.splitlines() if line.startswith("hover seed 0")]
    wall_s, cpu_s = (float(x) for x in table[0].split()[3:5])
    assert wall_s > 0 and cpu_s > 0


def test_loop_latency_smoke_prints_its_table() -> None:
    out = _run("bench/loop_latency.py", "--smoke")
    for row in ("command age at PCMD send", "frame taken -> next PCMD", "asyncio echo, one hop",
                "own: frame taken -> estimate", "target p99 <= 0.5 ms (the daemon's own time"):
        assert row in out, out


def test_pipeline_smoke_prints_the_ardrone_flight_row() -> None:
    out = _run("bench/pipeline.py", "--frames", "60", "--repeat", "1", "--warmup", "0")
    rows = [line for line in out.splitlines()
            if line.startswith("  as an AR.Drone flight runs it (30 Hz)")]
    assert [int(line.split()[-3]) for line in rows] == [0, 5, 50], out
    assert all(float(line.split()[-2]) > 0 for line in rows), rows


def test_envelope_ab_smoke_replays_with_the_same_answers() -> None:
    out = _run("bench/envelope_ab.py", "--baseline", "HEAD", "--frames", "40", "--repeat", "1")
    assert "a flight's poses, 5 boxes" in out and "the circle, 5 boxes" in out, out
    assert out.rstrip().endswith("(the same answers, bit for bit, from both on every call)")
