"""mocapnav: fly a low-cost drone indoors from motion capture."""

__version__ = "0.1.0"

from mocapnav import dataclass_code as _dataclass_code  # noqa: E402 - after the version

_dataclass_code.install()
