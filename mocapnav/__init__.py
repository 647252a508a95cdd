"""mocapnav: fly a low-cost drone indoors from motion capture."""

__version__ = "0.1.0"
