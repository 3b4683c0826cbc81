"""Test session setup: keep ROS 2 / DDS traffic on loopback and per-process.

Runs at import time, before any test module imports rclpy, so that every
participant created by the tests uses the shipped loopback Fast DDS profile and
a ROS domain id that does not collide with parallel test runs.
"""

import os
from pathlib import Path

_REPO = Path(__file__).resolve().parent.parent

os.environ.setdefault(
    'FASTRTPS_DEFAULT_PROFILES_FILE', str(_REPO / 'config' / 'fastdds_loopback.xml')
)
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MUJOCO_GL', 'egl')
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))


def pytest_unconfigure(config) -> None:
    """Leave no temp folder behind: with ``tmp_path_retention_policy = failed`` (setup.cfg)
    pytest removes its ``pytest-N`` when every test passed, but not the then empty
    ``pytest-of-<user>`` above it; a failed test's folder stays, and so do its parents."""
    factory = getattr(config, '_tmp_path_factory', None)
    basetemp = getattr(factory, '_basetemp', None) if factory is not None else None
    if basetemp is None:
        return
    for folder in (Path(basetemp), Path(basetemp).parent):
        if not folder.exists():  # pytest removed it (every test passed)
            continue
        try:
            folder.rmdir()  # only when empty
        except OSError:
            return
