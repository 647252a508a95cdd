"""The CLI runs numpy's OpenBLAS on one thread unless the environment says otherwise
(cli._one_blas_thread; docs/configuration.md, "Environment")."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PROBE = ("import os; from mocapnav.cli import _one_blas_thread; _one_blas_thread(); "
         "import numpy; print(os.environ.get('OPENBLAS_NUM_THREADS'), "
         "len(os.listdir('/proc/self/task')))")


def _probe(**env: str) -> tuple[str, int]:
    base = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**base, **env,
                         "PYTHONPATH": str(REPO)}, capture_output=True, text=True,
                         check=True, timeout=60).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="counts threads in /proc")
def test_numpy_starts_no_blas_threads_unless_asked() -> None:
    assert _probe() == ("1", 1)           # the process's one thread: no OpenBLAS pool
    value, threads = _probe(OPENBLAS_NUM_THREADS="2")
    assert value == "2" and threads == 2  # the user's setting is kept (and honoured)
