"""``mocapnav joystick --show DEVICE``: print what a joystick sends and what it would mean.

One line per decoded event: the kernel's fields, the request the event made (if any) and the
manual velocity after it. Useful to check a stick's numbering and signs before a flight.
"""

from __future__ import annotations

import os
import sys
from typing import TextIO

from mocapnav.aio.mailbox import Mailbox
from mocapnav.codecs.joystick import JsEvent
from mocapnav.core.pilot import JoystickMapping, OperatorRequest
from mocapnav.core.types import VelocityCommand
from mocapnav.operator.input import OperatorInput
from mocapnav.operator.joystick import JoystickReader, ReaderStatus


def format_event(event: JsEvent, requests: list[OperatorRequest],
                 twist_b: VelocityCommand) -> str:
    """One line: ``time kind number value [init] -> twist [requests]``. Buttons show the
    printed number (kernel number + 1), as the mapping counts them."""
    if event.kind == "button":
        what = (f"button {event.number + 1:>3} (js {event.number:>3}) "
                f"{'pressed ' if event.value else 'released'}")
    else:
        what = f"axis   {event.number:>3}          {event.value:>+7d}"
    (vx, vy, vz), yaw = twist_b.v_b_mps, twist_b.yaw_rate_radps
    line = (f"{event.time_ms:>10d} ms  {what}{' init' if event.init else '     '}  "
            f"-> v_b x={vx:+.2f} y={vy:+.2f} z={vz:+.2f} m/s  yaw={yaw:+.2f} rad/s")
    if requests:
        line += "  request: " + ", ".join(r.name for r in requests)
    return line


async def show(path: str | os.PathLike[str], mapping: JoystickMapping | None = None,
               out: TextIO | None = None, count: int | None = None) -> int:
    """Print each event of the joystick at ``path`` (to ``out``, default ``sys.stdout`` at
    call time) until ``count`` events were shown, the device is lost or the task is
    cancelled (Ctrl-C). Returns 0 when ``count`` was reached, 1 when the device was lost or
    could not be opened (after a line saying why)."""
    stream = sys.stdout if out is None else out
    if count is not None and count <= 0:
        return 0
    shown = 0

    def on_event(event: JsEvent, requests: list[OperatorRequest],
                 twist_b: VelocityCommand) -> None:
        nonlocal shown
        if count is not None and shown >= count:
            return
        print(format_event(event, requests, twist_b), file=stream, flush=True)
        shown += 1
        if count is not None and shown >= count:
            reader.stop()

    reader = JoystickReader(path, mapping, on_event=on_event)
    box: Mailbox[OperatorInput] = Mailbox("joystick")
    await reader.run(box)
    if reader.status is ReaderStatus.LOST:
        print(f"joystick lost after {shown} events: {reader.lost_reason}", file=stream,
              flush=True)
        return 1
    return 0
