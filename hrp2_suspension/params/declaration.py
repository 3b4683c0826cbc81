"""What one declared parameter is (:class:`ParamSpec`) and how a value is checked against it.

Values are checked the way ROS 2 would check them, plus ranges: in a YAML file a float parameter
must be written as a float (``50.0``, not ``50``: ROS 2 refuses an integer for a double
parameter); booleans are never numbers; lists have a fixed length; floats are finite. Ranges are
:class:`~hrp2_suspension.core.bounds.Bounds`, the same objects the core dataclasses check with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from ..core.bounds import Bounds
from ..core.errors import ParameterError

Kind = Literal["float", "int", "bool", "str", "float_list", "str_list"]
"""Parameter kinds; they map to ROS 2 DOUBLE, INTEGER, BOOL, STRING, DOUBLE_ARRAY, STRING_ARRAY."""


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    Attributes:
        name: Parameter name; dotted for groups (``kalman.gyro_noise``).
        kind: Value kind (see :data:`Kind`).
        default: Default value (a tuple for list kinds).
        description: One line, with units.
        minimum: Inclusive lower bound (per element for ``float_list``), or None.
        maximum: Inclusive upper bound (per element for ``float_list``), or None.
        read_only: Fixed once the node has started (``ParameterDescriptor.read_only``): a set
            on a running node is refused. False (live) only where the node applies a new
            value from its next tick (docs/parameters.md).
        length: Required number of elements for list kinds, or None for any length.
        exclusive_minimum: The lower bound itself is not allowed (``value > minimum``). ROS 2
            ranges are inclusive: a node declares ``minimum`` as the range's ``from_value`` and
            rejects the bound itself in its set-parameters callback (via :func:`validate`).
    """

    name: str
    kind: Kind
    default: Any
    description: str
    minimum: float | int | None = None
    maximum: float | int | None = None
    read_only: bool = True
    length: int | None = None
    exclusive_minimum: bool = False

    def check(self, node: str, value: Any, *, strict_types: bool = False) -> Any:
        """Return ``value`` converted to this parameter's Python type, or raise.

        Args:
            node: Node name, used in error messages.
            value: The candidate value.
            strict_types: Refuse integers for float kinds (what ROS 2 does with a YAML file).

        Returns:
            A ``float``, ``int``, ``bool``, ``str`` or a tuple of floats / strings.

        Raises:
            ParameterError: Wrong type, wrong length, non-finite or out of range.
        """
        where = f"{node}.{self.name}"
        if self.kind == "float":
            return self._check_float(where, value, strict_types)
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(f"{where}: expected an integer, got {_describe(value)}")
            self._check_range(where, value)
            return int(value)
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ParameterError(f"{where}: expected true or false, got {_describe(value)}")
            return value
        if self.kind == "str":
            if not isinstance(value, str):
                raise ParameterError(f"{where}: expected a string, got {_describe(value)}")
            return value
        # list kinds
        if isinstance(value, str | bytes) or not isinstance(value, list | tuple):
            raise ParameterError(f"{where}: expected a list, got {_describe(value)}")
        if self.length is not None and len(value) != self.length:
            raise ParameterError(f"{where}: expected {self.length} values, got {len(value)}")
        if self.kind == "float_list":
            return tuple(
                self._check_float(f"{where}[{i}]", v, strict_types) for i, v in enumerate(value)
            )
        for i, v in enumerate(value):
            if not isinstance(v, str):
                raise ParameterError(f"{where}[{i}]: expected a string, got {_describe(v)}")
        return tuple(value)

    def range_text(self) -> str:
        """The range as a reader writes it: ``[0.0, 0.1]``, ``(0.0, 5.0]``, ``>= 0.0``, ``-``."""
        low, high = self.minimum, self.maximum
        if low is not None and high is not None:
            return f"{'(' if self.exclusive_minimum else '['}{low}, {high}]"
        if low is not None:
            return f"{'>' if self.exclusive_minimum else '>='} {low}"
        return "-" if high is None else f"<= {high}"

    def _check_float(self, where: str, value: Any, strict_types: bool) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{where}: expected a float, got {_describe(value)}")
        if isinstance(value, int) and strict_types:
            raise ParameterError(
                f"{where}: expected a float, got the integer {value} (write {value}.0: ROS 2 "
                "refuses an integer for a double parameter)"
            )
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"{where}: {value} is not a finite number")
        self._check_range(where, value)
        return value

    def _check_range(self, where: str, value: float | int) -> None:
        Bounds(self.minimum, self.maximum, self.exclusive_minimum).check(where, value)


def _describe(value: Any) -> str:
    """A short 'the <type> <value>' for error messages."""
    kind = {bool: "boolean", int: "integer", float: "float", str: "string"}.get(
        type(value), type(value).__name__
    )
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"the {kind} {text}"
