"""Fast constructors for the frozen, slotted dataclasses built once a frame or more.

A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__`` (its own
``__setattr__`` refuses), and a slot's own descriptor, called as ``__set__``, still costs a
generic call a field. :func:`fast_new` makes, once per class, a function that fills a fresh
instance of a plain twin class (the same slots, in the same order, on ``object``: the same
memory layout) with ordinary attribute stores and then gives it the class itself
(``__class__`` assignment, which Python allows exactly between such layouts): a ``BodyPose``
1.19 us by ``__init__``, 0.73 us by the slot setters, 0.33 us so (timeit, this machine). A
subclass of another dataclass (the AT commands) is filled through its slots' setters instead:
a twin on its bases would inherit their frozen ``__setattr__``. What
it returns is an instance of the class itself, equal to, hashing and printing like, and as
frozen as what ``cls(...)`` returns: only the hot paths call it, every interface still sees
the same frozen value type."""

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
    if cls.__bases__ == (object,):
        ns: dict[str, Any] = {"_twin": _twin(cls), "_cls": cls}
        lines = [f"def new_{cls.__name__}({', '.join(names)}):", "    o = _twin()"]
        lines += [f"    o.{name} = {name}" for name in names]
        lines += ["    o.__class__ = _cls", "    return o"]
    else:   # a dataclass's subclass: a twin would inherit its base's frozen __setattr__
        ns = {"_new": object.__new__, "_cls": cls}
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


def _twin(cls: type) -> type:
    """A plain class with ``cls``'s slots (``cls`` derives from ``object`` alone): its
    instances may become ``cls``'s (else TypeError, from the trial made here)."""
    twin = type(f"_{cls.__name__}Fill", (object,), {"__slots__": cls.__slots__,
                                                    "__module__": cls.__module__})
    twin().__class__ = cls    # a layout __class__ assignment refuses fails here, not later
    return twin
