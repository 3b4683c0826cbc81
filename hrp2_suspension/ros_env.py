"""ROS 2 environment defaults for hrp2_suspension (pure Python, no ROS imports).

The package ships a Fast DDS profile (``config/fastdds_loopback.xml``) that keeps
all DDS traffic on 127.0.0.1. :func:`default_ros_env` builds an environment for
child processes (or the current one) that uses it unless the user already chose
a profile. :func:`find_share_file` finds the package's data files (config, launch
file, models) in a checkout, a colcon install or a pip install (:func:`share_dirs`).
"""

from __future__ import annotations

import os
import site
import sys
import sysconfig
from collections.abc import Mapping
from pathlib import Path

PACKAGE_NAME = 'hrp2_suspension'
LOOPBACK_PROFILE = 'config/fastdds_loopback.xml'
DEFAULT_RMW = 'rmw_fastrtps_cpp'
# a plain checkout or an editable install: the repository root beside the package
SOURCE_ROOT = Path(__file__).resolve().parent.parent


def share_dirs(env: Mapping[str, str] | None = None) -> list[Path]:
    """Where the package's data files may lie, in the order :func:`find_share_file` looks.

    1. The source tree: the repository root next to the package directory (a plain
       checkout or an editable install).
    2. ``<prefix>/share/hrp2_suspension`` for each prefix of ``AMENT_PREFIX_PATH``, in its
       order (a colcon install, sourced).
    3. The install prefixes of the running Python, where pip puts a wheel's ``data_files``:
       the prefix this copy of the package was installed under
       (``<prefix>/lib/pythonX.Y/site-packages/hrp2_suspension``), ``sys.prefix`` (the venv
       inside one), sysconfig's ``data`` path, and the user scheme's (``pip install --user``)
       when user site-packages are enabled.

    Args:
        env: Environment to read ``AMENT_PREFIX_PATH`` from; defaults to ``os.environ``.

    Returns:
        The candidate folders, each once; they need not exist.
    """
    env = os.environ if env is None else env
    share = Path('share') / PACKAGE_NAME
    dirs = [SOURCE_ROOT]
    dirs += [Path(p) / share for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    package = Path(__file__).resolve().parent
    site_dir = package.parent  # <prefix>/lib/pythonX.Y/site-packages
    if site_dir.name == 'site-packages' and site_dir.parent.parent.name == 'lib':
        dirs.append(site_dir.parent.parent.parent / share)
    prefixes = [sys.prefix, sysconfig.get_path('data')]
    if site.ENABLE_USER_SITE:
        prefixes.append(sysconfig.get_path('data', sysconfig.get_preferred_scheme('user')))
    dirs += [Path(p) / share for p in prefixes if p]
    out: list[Path] = []
    for folder in dirs:
        if folder not in out:
            out.append(folder)
    return out


def find_share_file(relpath: str, env: Mapping[str, str] | None = None) -> Path | None:
    """Locate a data file shipped with the package: the first of :func:`share_dirs` that
    holds it.

    Args:
        relpath: Path relative to the repository root / share directory,
            e.g. ``'config/fastdds_loopback.xml'``.
        env: Environment to read ``AMENT_PREFIX_PATH`` from; defaults to ``os.environ``.

    Returns:
        The absolute path of the file, or ``None`` if it cannot be found.
    """
    for folder in share_dirs(env):
        candidate = folder / relpath
        if candidate.is_file():
            return candidate.absolute()
    return None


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
