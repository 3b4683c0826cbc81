"""ROS 2 environment defaults for hrp2_suspension (pure Python, no ROS imports).

The package ships a Fast DDS profile (``config/fastdds_loopback.xml``) that keeps
all DDS traffic on 127.0.0.1. :func:`default_ros_env` builds an environment for
child processes (or the current one) that uses it unless the user already chose
a profile.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

PACKAGE_NAME = 'hrp2_suspension'
LOOPBACK_PROFILE = 'config/fastdds_loopback.xml'
DEFAULT_RMW = 'rmw_fastrtps_cpp'


def find_share_file(relpath: str) -> Path | None:
    """Locate a data file shipped with the package.

    Looks first in the source tree (the repository root next to the package
    directory, i.e. a plain checkout or an editable install), then in the
    ament share directory ``share/hrp2_suspension`` of a colcon install if
    ``ament_index_python`` is importable.

    Args:
        relpath: Path relative to the repository root / share directory,
            e.g. ``'config/fastdds_loopback.xml'``.

    Returns:
        The absolute path of the file, or ``None`` if it cannot be found.
    """
    candidate = Path(__file__).resolve().parent.parent / relpath
    if candidate.is_file():
        return candidate
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        share = Path(get_package_share_directory(PACKAGE_NAME))
    except Exception:  # PackageNotFoundError, or no AMENT_PREFIX_PATH at all
        return None
    candidate = share / relpath
    return candidate if candidate.is_file() else None


def default_ros_env(
    env: Mapping[str, str] | None = None, domain_id: int | None = None
) -> dict[str, str]:
    """Return a copy of ``env`` with hrp2_suspension's ROS 2 defaults applied.

    * ``FASTRTPS_DEFAULT_PROFILES_FILE`` is set to the shipped loopback profile
      only when ``env`` has none (a user-provided profile is kept).
    * ``RMW_IMPLEMENTATION`` defaults to ``rmw_fastrtps_cpp`` (the profile is a
      Fast DDS one).
    * ``ROS_DOMAIN_ID`` is set to ``domain_id`` when given (overriding ``env``).

    Args:
        env: Base environment; defaults to ``os.environ``. It is not modified.
        domain_id: Optional ROS domain id to force.

    Returns:
        A new ``dict`` suitable for ``subprocess`` or ``os.environ.update``.
    """
    out = dict(os.environ if env is None else env)
    if not out.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
        profile = find_share_file(LOOPBACK_PROFILE)
        if profile is not None:
            out['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    out.setdefault('RMW_IMPLEMENTATION', DEFAULT_RMW)
    if domain_id is not None:
        out['ROS_DOMAIN_ID'] = str(domain_id)
    return out
