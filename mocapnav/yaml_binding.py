"""Build frozen dataclasses from parsed YAML, refusing anything unexpected.

Every error names the file, the key path and what was expected, e.g.
``square.yaml: waypoints[3].yaw_deg: expected a number, got 'north'``. Unknown keys are errors.
Supported field types: bool, int, float, str, Literal[...], fixed and variable tuples of those,
nested dataclasses, tuples of dataclasses, and ``X | None``. A number must be finite and an
integer of sane size (``checked.number_problem``) whatever the field; the field's own bounds are
the dataclass's (:mod:`mocapnav.core.checked`).
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

from mocapnav.core.checked import RangeError, digits, number_problem
from mocapnav.errors import ConfigError

T = TypeVar("T")


def _describe(value: Any) -> str:
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value is None:
        return "nothing (null)"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**20:
        return f"an integer of {digits(value)} digits"   # repr fails beyond 4300 digits
    return repr(value)


def join_path(path: str, key: str | int) -> str:
    """``path`` extended by a mapping key (``a.b``) or a list index (``a[3]``)."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


@functools.lru_cache(maxsize=None)
def _hints(cls: type) -> dict[str, Any]:
    """``get_type_hints`` once per class (it re-evaluates the annotations every call)."""
    return get_type_hints(cls)


class Builder:
    """Converts plain data to typed values for one ``source`` (a file name for messages)."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, message: str) -> ConfigError:
        return ConfigError(f"{self.source}: {path or '<top>'}: {message}")

    def build(self, cls: type[T], data: Any, path: str = "", base: T | None = None) -> T:
        """Build ``cls`` from ``data`` (a mapping). Keys missing from ``data`` come from ``base``
        (an instance to override) or from the field defaults."""
        if not isinstance(data, dict):
            raise self.fail(path, f"expected a mapping, got {_describe(data)}")
        hints = _hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = [k for k in data if k not in fields]
        if unknown:
            raise self.fail(join_path(path, str(unknown[0])),
                            f"unknown key (expected one of: {', '.join(sorted(fields))})")
        kwargs: dict[str, Any] = {}
        for name, f in fields.items():
            sub = join_path(path, name)
            if name in data:
                current = getattr(base, name) if base is not None else None
                kwargs[name] = self.value(hints[name], data[name], sub, current)
            elif base is not None:
                kwargs[name] = getattr(base, name)
            elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise self.fail(sub, "missing required key")
        try:
            return cls(**kwargs)
        except RangeError as e:
            raise self.fail(join_path(path, e.field), e.message) from None
        except (ValueError, TypeError) as e:
            raise self.fail(path, str(e)) from None

    def value(self, tp: Any, v: Any, path: str, current: Any = None) -> Any:
        origin = get_origin(tp)
        if origin in (typing.Union, types.UnionType):
            args = [a for a in get_args(tp) if a is not type(None)]
            if v is None:
                if len(args) < len(get_args(tp)):
                    return None
                raise self.fail(path, "expected a value, got nothing (null)")
            return self.value(args[0], v, path, current)
        if dataclasses.is_dataclass(tp):
            return self.build(tp, v, path, current if dataclasses.is_dataclass(current) else None)
        if origin is Literal:
            choices = get_args(tp)
            if v not in choices:
                raise self.fail(path, f"expected one of {', '.join(map(str, choices))}, "
                                      f"got {_describe(v)}")
            return v
        if origin is tuple:
            args = get_args(tp)
            if not isinstance(v, list):
                raise self.fail(path, f"expected a list, got {_describe(v)}")
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(self.value(args[0], x, join_path(path, i))
                             for i, x in enumerate(v))
            if len(v) != len(args):
                raise self.fail(path, f"expected a list of {len(args)} items, got {len(v)}")
            return tuple(self.value(a, x, join_path(path, i)) for i, (a, x) in
                         enumerate(zip(args, v)))
        if tp is bool:
            if not isinstance(v, bool):
                raise self.fail(path, f"expected true or false, got {_describe(v)}")
            return v
        if tp is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise self.fail(path, f"expected an integer, got {_describe(v)}")
            problem = number_problem(v)
            if problem:
                raise self.fail(path, problem)
            return v
        if tp is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise self.fail(path, f"expected a number, got {_describe(v)}")
            problem = number_problem(v)   # before float(): a huge integer overflows it
            if problem:
                raise self.fail(path, problem)
            return float(v)
        if tp is str:
            if not isinstance(v, str):
                raise self.fail(path, f"expected a string, got {_describe(v)}")
            return v
        raise TypeError(f"schema: unsupported field type {tp!r} at {path}")
