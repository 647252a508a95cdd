"""The pilot's input devices at run time: joystick and keyboard readers (asyncio I/O only).

Each reader is an :class:`InputDevice` (all the flight asks of a device) and publishes
:class:`OperatorInput` values into a ``Mailbox``; the mapping from device state to requests and
velocity is pure (:mod:`mocapnav.core.pilot`), the joystick's bytes go through
:mod:`mocapnav.codecs.joystick`.
"""

from mocapnav.operator.input import InputDevice, OperatorInput, disconnected
from mocapnav.operator.joystick import JoystickReader, JoystickStats, ReaderStatus
from mocapnav.operator.keyboard import KeyboardReader, KeyboardStats, KeyboardStatus, terminal_mode
from mocapnav.operator.show import format_event, show

__all__ = [
    "InputDevice",
    "JoystickReader",
    "JoystickStats",
    "KeyboardReader",
    "KeyboardStats",
    "KeyboardStatus",
    "OperatorInput",
    "ReaderStatus",
    "disconnected",
    "format_event",
    "show",
    "terminal_mode",
]
