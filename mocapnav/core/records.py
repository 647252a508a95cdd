"""Fast constructors for the frozen, slotted dataclasses built once a frame or more.

A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__`` (its own
``__setattr__`` refuses), which costs about twice what setting the slots directly does: an
``Estimate`` 2.0 us against 1.1 us, ``BodyPose`` 1.3 against 0.6 (timeit, this machine).
:func:`fast_new` makes, once per class, a function that fills a fresh instance's slots from
its arguments. What it returns is an instance of the class itself, equal to, hashing and
printing like, and as frozen as what ``cls(...)`` returns: only the hot paths call it, every
interface still sees the same frozen value type."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


def fast_new(cls: type[T]) -> Callable[..., T]:
    """``make(f1, f2, ...)``: ``cls(f1, f2, ...)`` without running ``cls.__init__``; every
    field positional and required, in declaration order (defaults are not filled in).

    Only for a frozen dataclass with ``slots=True``, no ``__post_init__``, no ``InitVar`` and
    every field in ``__init__`` (else TypeError): there ``cls(...)`` does nothing but set the
    fields, so the two are the same value."""
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen:
        raise TypeError(f"{cls.__name__}: not a frozen dataclass")
    if "__slots__" not in vars(cls) or hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__}: needs slots=True and no __post_init__")
    fields = dataclasses.fields(cls)
    code = cls.__init__.__code__      # type: ignore[misc]
    if any(not f.init for f in fields) or (
            code.co_argcount - 1 + code.co_kwonlyargcount != len(fields)):   # an InitVar
        raise TypeError(f"{cls.__name__}: every field, and only they, in __init__")
    names = [f.name for f in fields]
    ns: dict[str, Any] = {"_new": object.__new__, "_cls": cls}
    lines = [f"def new_{cls.__name__}({', '.join(names)}):", "    o = _new(_cls)"]
    for i, name in enumerate(names):
        ns[f"_s{i}"] = getattr(cls, name).__set__     # the slot's own descriptor
        lines.append(f"    _s{i}(o, {name})")
    lines.append("    return o")
    exec("\n".join(lines), ns)   # noqa: S102 - our own field names, checked identifiers
    make = ns[f"new_{cls.__name__}"]
    make.__doc__ = f"{cls.__name__}(...) without __init__: every field, positionally."
    make.__qualname__ = make.__name__
    make.__module__ = cls.__module__
    return make
