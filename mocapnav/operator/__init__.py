"""The pilot's input devices at run time: joystick and keyboard readers (asyncio I/O only).

Each reader is an :class:`InputDevice` (all the flight asks of a device) and publishes
:class:`OperatorInput` values into a ``Mailbox``; the mapping from device state to requests and
velocity is pure (:mod:`mocapnav.core.pilot`), the joystick's bytes go through
:mod:`mocapnav.codecs.joystick`.
"""

from importlib import import_module
from typing import TYPE_CHECKING, Any

from mocapnav.operator.input import InputDevice, OperatorInput, disconnected

if TYPE_CHECKING:
    from mocapnav.operator.joystick import JoystickReader, JoystickStats, ReaderStatus
    from mocapnav.operator.keyboard import (
        KeyboardReader,
        KeyboardStats,
        KeyboardStatus,
        terminal_mode,
    )
    from mocapnav.operator.show import format_event, show

# The readers' names are imported from their modules when first asked for: a flight imports
# operator.input (the InputDevice it is given), not the joystick's and keyboard's readers.
_LAZY = {"JoystickReader": "joystick", "JoystickStats": "joystick",
         "ReaderStatus": "joystick", "KeyboardReader": "keyboard",
         "KeyboardStats": "keyboard", "KeyboardStatus": "keyboard",
         "terminal_mode": "keyboard", "format_event": "show", "show": "show"}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    loaded = import_module(f"{__name__}.{module}")
    # bind every name of that module here, after the import bound the submodule itself
    # (``show`` is the function, as before, not the module operator/show.py)
    for n, m in _LAZY.items():
        if m == module:
            globals()[n] = getattr(loaded, n)
    return globals()[name]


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
