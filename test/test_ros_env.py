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
