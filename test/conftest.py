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
