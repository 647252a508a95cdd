"""The one error hierarchy of mocapnav.

Callers catch :class:`MocapnavError`; the CLI maps :class:`ConfigError` to exit code 2 and any
other :class:`MocapnavError` to exit code 1. Each codec raises only its own subclass of
:class:`CodecError`, on any input whatsoever.
"""

from __future__ import annotations


class MocapnavError(Exception):
    """Base of every error mocapnav raises on purpose."""


class ConfigError(MocapnavError, ValueError):
    """A config or mission file is invalid: the message names file, key path and expectation."""


class CodecError(MocapnavError, ValueError):
    """Bytes from a peer could not be decoded (remote misbehaviour), or a command could not be
    encoded (local misuse). Each codec subclasses this once."""


class LinkError(MocapnavError):
    """A drone link or mocap source failed at run time (timeout, refusal, lost peer)."""
