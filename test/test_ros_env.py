"""Tests for hrp2_suspension.ros_env."""

import xml.etree.ElementTree as ET
from pathlib import Path

from hrp2_suspension.ros_env import LOOPBACK_PROFILE, default_ros_env, find_share_file

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_profile_set_when_absent() -> None:
    env = default_ros_env({'PATH': '/usr/bin'}, domain_id=42)
    profile = Path(env['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert profile.is_file()
    assert profile.name == 'fastdds_loopback.xml'
    assert env['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    assert env['ROS_DOMAIN_ID'] == '42'
    assert env['PATH'] == '/usr/bin'


def test_user_settings_kept() -> None:
    base = {'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profile.xml', 'RMW_IMPLEMENTATION': 'x'}
    env = default_ros_env(base)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/my/profile.xml'
    assert env['RMW_IMPLEMENTATION'] == 'x'
    assert 'ROS_DOMAIN_ID' not in env
    assert base == {'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profile.xml', 'RMW_IMPLEMENTATION': 'x'}


def test_profile_is_loopback_only() -> None:
    path = find_share_file(LOOPBACK_PROFILE)
    assert path is not None
    root = ET.parse(path).getroot()
    whitelist = [a.text for a in root.iterfind('.//f:interfaceWhiteList/f:address', NS)]
    assert whitelist == ['127.0.0.1']
    participant = root.find('.//f:participant', NS)
    assert participant is not None
    assert participant.get('is_default_profile') == 'true'
    assert participant.findtext('f:rtps/f:useBuiltinTransports', namespaces=NS) == 'false'
    assert root.find('.//f:metatrafficMulticastLocatorList', NS) is None


def test_fast_dds_reads_the_whole_profile() -> None:
    """Fast DDS ignores a profile file with one element it does not know, and then talks on
    every interface: a participant made with it must log no XML parser error."""
    import subprocess
    import sys

    # should the file be dropped, ROS's own setting keeps this participant on the host
    env = {**default_ros_env(domain_id=197), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    code = "import rclpy; rclpy.init(); n = rclpy.create_node('x'); n.destroy_node(); " \
           "rclpy.shutdown()"
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'XMLPARSER' not in out.stdout + out.stderr, out.stdout + out.stderr


def test_profile_keeps_a_stalled_reader_from_losing_samples() -> None:
    """A bigger shared-memory port than the default 512 messages and a 50 ms heartbeat (3 s by
    default): see the profile's comments."""
    root = ET.parse(find_share_file(LOOPBACK_PROFILE)).getroot()
    shm = next(d for d in root.iterfind('.//f:transport_descriptor', NS)
               if d.findtext('f:type', namespaces=NS) == 'SHM')
    assert int(shm.findtext('f:port_queue_capacity', namespaces=NS)) >= 4096
    writer = root.find('.//f:data_writer', NS)
    assert writer is not None and writer.get('is_default_profile') == 'true'
    assert writer.findtext('f:times/f:heartbeatPeriod/f:sec', namespaces=NS) == '0'
    assert int(writer.findtext('f:times/f:heartbeatPeriod/f:nanosec', namespaces=NS)) <= 100_000_000
