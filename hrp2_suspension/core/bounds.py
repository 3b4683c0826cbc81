"""Ranges of the configurable values, declared once on the core dataclasses' fields.

A field made with :func:`bounded` carries its :class:`Bounds` in its metadata; the dataclass
checks itself with :func:`check_fields`, and the parameter table (``params``) declares the
ROS 2 parameter with the same bounds, so the core, the nodes and the command line refuse the
same values with the same words.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from .errors import ParameterError


@dataclass(frozen=True)
class Bounds:
    """Inclusive ``[minimum, maximum]``; ``exclusive_minimum``: the minimum itself is refused."""

    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False

    def check(self, where: str, value: float) -> None:
        """ParameterError naming ``where`` when ``value`` is non-finite or out of range."""
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(f"{where}: {value} is not a finite number")
        if self.minimum is not None:
            if self.exclusive_minimum and value <= self.minimum:
                raise ParameterError(f"{where}: {value} is not above the minimum {self.minimum}")
            if value < self.minimum:
                raise ParameterError(f"{where}: {value} is below the minimum {self.minimum}")
        if self.maximum is not None and value > self.maximum:
            raise ParameterError(f"{where}: {value} is above the maximum {self.maximum}")

    def as_kwargs(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def bounded(default: Any, minimum: float | None = None, maximum: float | None = None,
            exclusive_minimum: bool = False) -> Any:
    """A dataclass field with a default and its range."""
    return dataclasses.field(default=default, metadata={"bounds": Bounds(
        minimum, maximum, exclusive_minimum)})


def bounds_of(cls: type, name: str) -> Bounds:
    """The range declared on field ``name`` of dataclass ``cls``."""
    field = next(f for f in dataclasses.fields(cls) if f.name == name)
    return field.metadata["bounds"]


def check_fields(obj: object, prefix: str) -> None:
    """Check every bounded field of dataclass instance ``obj``; errors name ``prefix.field``."""
    for field in dataclasses.fields(obj):
        bounds = field.metadata.get("bounds")
        if bounds is not None:
            bounds.check(f"{prefix}.{field.name}", getattr(obj, field.name))
