"""The fuzz suite's helpers (mutate.py, formats.py, targets.py) sit beside the tests and are
imported by name, as bench/fuzz.py imports them: make sure this folder is on the path."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:
    sys.path.insert(0, HERE)
