"""Message types by name: their ``.msg`` definitions as rosbag2 stores them, their rclpy
classes, and the exact CDR bytes of a message (for bags written without DDS and for the
templates of :mod:`.markers`)."""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path
from typing import Any

DELIMITER = '=' * 80
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})
# ROS 1 style builtins and the implicit Header, resolved as rosidl does
BUILTIN_ALIASES = {
    'time': 'builtin_interfaces/Time',
    'duration': 'builtin_interfaces/Duration',
    'Header': 'std_msgs/Header',
}
_TYPE_RE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$')


def split_msgtype(msgtype: str) -> tuple[str, str]:
    """Split ``pkg/msg/Name`` or ``pkg/Name`` into ``(pkg, Name)``.

    Raises:
        ValueError: the string is not a message type name.
    """
    match = _TYPE_RE.match(msgtype)
    if match is None:
        raise ValueError(f'not a message type name: {msgtype!r}')
    return match.group(1), match.group(3)


def full_msgtype(msgtype: str) -> str:
    """Return the canonical ``pkg/msg/Name`` form of a message type name."""
    pkg, name = split_msgtype(msgtype)
    return f'{pkg}/msg/{name}'


def share_directory(package: str) -> Path:
    """Share directory of an installed ROS package (ament index, else ``sys.prefix/share``)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(package))
    except Exception:  # no AMENT_PREFIX_PATH (PyPI wheels), or package not indexed
        return Path(sys.prefix) / 'share' / package


def _msg_text(pkg: str, name: str) -> str:
    path = share_directory(pkg) / 'msg' / f'{name}.msg'
    try:
        return path.read_text(encoding='utf-8')
    except OSError as exc:
        raise KeyError(f'no .msg definition for {pkg}/msg/{name} ({path}: {exc})') from None


def msg_dependencies(text: str, package: str) -> list[str]:
    """Complex field types a ``.msg`` text uses, as sorted ``pkg/Name`` strings.

    Handles comments, constants, default values, arrays (``T[]``, ``T[3]``, ``T[<=3]``), bounded
    strings (``string<=8``), ``Header`` and the ROS 1 builtins ``time``/``duration``; a type without
    a package is resolved in ``package``.
    """
    deps: set[str] = set()
    for raw_line in text.splitlines():
        line = raw_line.split('#', 1)[0].strip()
        if not line:
            continue
        token = line.split()[0]
        token = token.split('[', 1)[0].split('<=', 1)[0]
        if token in PRIMITIVE_TYPES:
            continue
        if token in BUILTIN_ALIASES:
            deps.add(BUILTIN_ALIASES[token])
            continue
        if '/' not in token:
            token = f'{package}/{token}'
        dpkg, dname = split_msgtype(token)
        deps.add(f'{dpkg}/{dname}')
    return sorted(deps)


def message_definition(msgtype: str) -> str:
    """Concatenated ``ros2msg`` definition of a message type, as rosbag2 stores it.

    Raises:
        KeyError: the type or one of its dependencies has no ``.msg`` file.
        ValueError: malformed type name.
    """
    seen: set[str] = set()

    def append(pkg: str, name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f'max recursion depth resolving the definition of {msgtype}')
        text = _msg_text(pkg, name)
        out = text
        for dep in msg_dependencies(text, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            dpkg, dname = split_msgtype(dep)
            out += f'\n{DELIMITER}\nMSG: {dep}\n' + append(dpkg, dname, depth - 1)
        return out

    pkg, name = split_msgtype(msgtype)
    return append(pkg, name, 50)


def get_message_class(msgtype: str) -> Any:
    """Import the rclpy message class of ``pkg/msg/Name`` (or ``pkg/Name``).

    Raises:
        KeyError: unknown or not importable message type.
    """
    try:
        pkg, name = split_msgtype(msgtype)
    except ValueError as exc:
        raise KeyError(str(exc)) from None
    try:
        module = importlib.import_module(f'{pkg}.msg')
    except ImportError as exc:
        raise KeyError(f'message package {pkg!r} not importable: {exc}') from None
    cls = getattr(module, name, None)
    if cls is None or not hasattr(cls, 'get_fields_and_field_types'):
        raise KeyError(f'{pkg}.msg has no message {name!r}')
    return cls


def _plain(value: Any) -> Any:
    """An rclpy message as plain Python (dicts, lists, numbers) for the CDR encoder."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {f: _plain(getattr(value, f)) for f in value.get_fields_and_field_types()}
    if isinstance(value, (bytes, bytearray)):
        return value[0] if len(value) == 1 else list(value)
    if hasattr(value, 'tolist'):  # numpy arrays and scalars, array.array: numbers only
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


class MessageEncoder:
    """Exact CDR bytes of rclpy messages, as they travel on the wire.

    ``rclpy.serialization.serialize_message`` returns its buffer with trailing bytes beyond the
    message (up to 8 here, leftover memory) that strict readers such as rosbags reject, so bags
    written without DDS use the MCAP ROS 2 encoder on the message's plain form instead.
    """

    def __init__(self) -> None:
        self._encoders: dict[str, Any] = {}

    def encode(self, msgtype: str, msg: Any) -> bytes:
        msgtype = full_msgtype(msgtype)
        fn = self._encoders.get(msgtype)
        if fn is None:
            from mcap_ros2._dynamic import serialize_dynamic

            fn = serialize_dynamic(msgtype, message_definition(msgtype))[msgtype]
            self._encoders[msgtype] = fn
        return bytes(fn(_plain(msg)))
