"""Self-validating frozen dataclasses: numeric ranges declared beside each field.

``num(0.5, gt=0)`` declares a field with its bound; :class:`Checked` verifies every bound in
``__post_init__`` and raises :class:`RangeError` naming the field. The config loader turns that
into a ConfigError with the file and the key path.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any


class RangeError(ValueError):
    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def num(default: Any, *, ge: float | None = None, gt: float | None = None,
        le: float | None = None, lt: float | None = None) -> Any:
    """A dataclass field with bounds (applied to a number or to every number of a tuple).
    ``default`` ``...`` makes the field required."""
    bounds = {k: v for k, v in (("ge", ge), ("gt", gt), ("le", le), ("lt", lt)) if v is not None}
    if default is Ellipsis:
        return dataclasses.field(metadata={"bounds": bounds})
    return dataclasses.field(default=default, metadata={"bounds": bounds})


def _check(value: Any, bounds: dict[str, float]) -> str | None:
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        if not math.isfinite(v):
            return f"expected a finite number, got {v}"
        if "ge" in bounds and not v >= bounds["ge"]:
            return f"expected a number >= {bounds['ge']}, got {v}"
        if "gt" in bounds and not v > bounds["gt"]:
            return f"expected a number > {bounds['gt']}, got {v}"
        if "le" in bounds and not v <= bounds["le"]:
            return f"expected a number <= {bounds['le']}, got {v}"
        if "lt" in bounds and not v < bounds["lt"]:
            return f"expected a number < {bounds['lt']}, got {v}"
    return None


class Checked:
    """Mixin: verify the declared bounds of every field after construction."""

    __slots__ = ()

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            bounds = f.metadata.get("bounds")
            if bounds:
                problem = _check(getattr(self, f.name), bounds)
                if problem:
                    raise RangeError(f.name, problem)
