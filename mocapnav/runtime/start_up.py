"""The cyclic garbage collector paused while a command starts up.

A simulated flight's start-up (its imports, the config and the mission, building the flight)
allocates a few hundred thousand objects and leaves almost no cyclic garbage, yet the
collector ran about 90 passes over them, 6-7 ms of a square_xy flight's 0.29 s of CPU
(docs/performance.md, "Start-up: the dataclasses' code kept"). :func:`pause` turns it off at
the start of ``fly`` and ``check`` (cli.py); :func:`resume` turns it on again, as it was,
when the flight starts running, right after everything built so far is frozen out of its
passes (``gc.freeze`` in runtime/assembly.py), or when the command ends. Only the
collector's timing changes: what a flight computes does not depend on it.
"""

from __future__ import annotations

import gc

_paused = False


def pause() -> None:
    """Stop the cyclic collector if it runs (a caller who turned it off keeps it off)."""
    global _paused
    if gc.isenabled():
        gc.disable()
        _paused = True


def resume() -> None:
    """Start it again if :func:`pause` stopped it; otherwise nothing."""
    global _paused
    if _paused:
        _paused = False
        gc.enable()


def paused() -> bool:
    return _paused
