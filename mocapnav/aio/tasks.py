"""Failures out of task groups: ``asyncio.TaskGroup`` wraps whatever its tasks raise in a
(possibly nested) ``ExceptionGroup``; the user and the flight log want the failure itself."""

from __future__ import annotations


def leaves(exc: BaseException) -> list[BaseException]:
    """The exceptions inside (nested) exception groups, in order (``[exc]`` for a plain one)."""
    if isinstance(exc, BaseExceptionGroup):
        return [leaf for e in exc.exceptions for leaf in leaves(e)]
    return [exc]


def first_leaf(exc: BaseException,
               kinds: type[BaseException] | tuple[type[BaseException], ...] = BaseException
               ) -> BaseException | None:
    """The first exception of ``kinds`` inside ``exc`` (itself when it is not a group)."""
    return next((e for e in leaves(exc) if isinstance(e, kinds)), None)
