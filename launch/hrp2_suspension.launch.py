"""Bring up the five nodes of the HRP-2 motion-suspension graph.

    ros2 launch hrp2_suspension hrp2_suspension.launch.py mode:=lockstep \
        run_spec:='{"scenario": "obstacle", "duration": 10.0}'

Each node loads ``share/hrp2_suspension/config/<node>.yaml`` and gets ``mode`` and ``run_spec``
(the run as JSON, see ``hrp2_suspension.nodes.common.RUN_SPEC``). ``mujoco_bridge`` is the clock
(publishes /clock); the four controllers run on sim time. The launch ends when the bridge ends
(the run is over, or it failed). Keep DDS on loopback as the package does elsewhere:
``FASTRTPS_DEFAULT_PROFILES_FILE=<share>/config/fastdds_loopback.xml``.
"""

# ruff: noqa: I001  (ruff takes launch for this repository's launch/ folder, not the package)
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = 'hrp2_suspension'
# data-flow order; the bridge is the clock (no node reads its ROS clock: every output is
# stamped from its inputs, so none needs a /clock time source)
NODES = ('mujoco_bridge', 'pattern_generator', 'motion_suspension', 'stabilizer', 'joint_servo')


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    # strings as they are: the YAML evaluation of a launch argument would turn '{}' into a map
    mode = ParameterValue(LaunchConfiguration('mode'), value_type=str)
    run_spec = ParameterValue(LaunchConfiguration('run_spec'), value_type=str)
    actions = [
        DeclareLaunchArgument(
            'mode', default_value='lockstep', choices=['lockstep', 'realtime'],
            description='lockstep: the bridge steps when the servo command of the step has '
                        'arrived; realtime: it steps on the wall clock'),
        DeclareLaunchArgument(
            'run_spec', default_value='{}',
            description='the run as a JSON object: scenario, speed_kmh, duration, seed, noise, '
                        'step_period, ds_ratio, options {...}'),
    ]
    nodes = {}
    for name in NODES:
        nodes[name] = Node(
            package=PACKAGE,
            executable=name,
            name=name,
            output='screen',
            parameters=[
                os.path.join(config, name + '.yaml'),
                {
                    'mode': mode,
                    'run_spec': run_spec,
                },
            ],
        )
    actions += [nodes[name] for name in NODES]
    actions.append(RegisterEventHandler(OnProcessExit(
        target_action=nodes['mujoco_bridge'],
        on_exit=[EmitEvent(event=Shutdown(reason='mujoco_bridge ended'))],
    )))
    return LaunchDescription(actions)
