"""Bring up the five nodes of the HRP-2 motion-suspension graph.

    ros2 launch hrp2_suspension hrp2_suspension.launch.py mode:=lockstep scenario:=obstacle \
        speed_kmh:=1.35 duration:=10.0 seed:=0 robot:=jvrc1 params_file:=/path/to/params.yaml

The arguments are ``hrp2-suspension bringup``'s options one to one (``--mode``, ``--scenario``,
``--speed-kmh``, ``--duration``, ``--seed``, ``--robot``, ``--params-file``; an empty
``speed_kmh`` is the
scenario's own speed); bringup's ``--config``, ``--processes``, ``--keep-logs`` and ``--json`` have
no launch counterpart (launch starts one process per node and keeps its own logs; the bridge's
``result_path`` parameter writes the result record). Each node loads
``share/hrp2_suspension/config/<node>.yaml``, then what the robot file sets of its parameters
(``hrp2_suspension.params.robot_values``), then ``params_file`` if given, and gets ``mode``,
``robot`` and ``run_spec`` (the run as JSON, see ``hrp2_suspension.params.table.RUN_SPEC``), and
``config_dir`` and ``params_file``, where it reads the other nodes' values it depends on
(``CONFIG_DIR`` and ``PARAMS_FILE`` of ``hrp2_suspension.params.table``).
``mujoco_bridge`` is the clock (publishes /clock); the launch ends when the bridge ends (the run
is over, or it failed). Keep DDS on loopback as the package does elsewhere:
``FASTRTPS_DEFAULT_PROFILES_FILE=<share>/config/fastdds_loopback.xml``.
"""

# ruff: noqa: I001  (ruff takes launch for this repository's launch/ folder, not the package)
import json
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch_ros.actions import Node

PACKAGE = 'hrp2_suspension'
# data-flow order; the bridge is the clock (no node reads its ROS clock: every output is
# stamped from its inputs, so none needs a /clock time source)
NODES = ('mujoco_bridge', 'pattern_generator', 'motion_suspension', 'stabilizer', 'joint_servo')
ARGUMENTS = (
    ('mode', 'lockstep', 'lockstep: the bridge steps when the servo command of the step has '
     'arrived; realtime: it steps on the wall clock (bringup --mode)'),
    ('scenario', 'walk', 'scenario the bridge simulates (bringup --scenario)'),
    ('speed_kmh', '', "walking speed, km/h; empty: the scenario's own (bringup --speed-kmh)"),
    ('duration', '120.0', 'simulated time, s (bringup --duration)'),
    ('seed', '0', 'seed of the sensor noise (bringup --seed)'),
    ('robot', 'hrp2c', 'the robot: a shipped one (hrp2c, jvrc1) or a robot file (bringup --robot)'),
    ('params_file', '', 'a ROS 2 parameter file over each node\'s YAML (bringup --params-file)'),
)


def _nodes(context):
    """The five nodes and the end of the launch, from the arguments' values."""
    # the scenario's own speed, by bringup's rule (the package is installed beside this file)
    from hrp2_suspension.params import robot_values
    from hrp2_suspension.sim.scenarios import DEFAULT_SPEED_KMH

    args = context.launch_configurations
    scenario = args['scenario']
    robot = args['robot']
    spec = {'scenario': scenario, 'duration': float(args['duration']), 'seed': int(args['seed']),
            'robot': robot}
    speed = args['speed_kmh'] or DEFAULT_SPEED_KMH.get(scenario)
    if speed:  # else the run's default walking speed
        spec['speed_kmh'] = float(speed)
    run_spec = json.dumps(spec)
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    extra = [args['params_file']] if args['params_file'] else []
    from_robot = robot_values(robot)
    nodes = {}
    for name in NODES:
        nodes[name] = Node(
            package=PACKAGE,
            executable=name,
            name=name,
            output='screen',
            parameters=[
                os.path.join(config, name + '.yaml'),
                from_robot.get(name, {}),
                *extra,
                {
                    'mode': args['mode'],
                    'robot': robot,
                    'run_spec': run_spec,
                    # where each node reads the other nodes' values it depends on
                    'config_dir': config,
                    'params_file': args['params_file'],
                },
            ],
        )
    return [nodes[name] for name in NODES] + [RegisterEventHandler(OnProcessExit(
        target_action=nodes['mujoco_bridge'],
        on_exit=[EmitEvent(event=Shutdown(reason='mujoco_bridge ended'))],
    ))]


def generate_launch_description():
    actions = [DeclareLaunchArgument(name, default_value=default, description=text)
               for name, default, text in ARGUMENTS]
    actions[0] = DeclareLaunchArgument('mode', default_value='lockstep',
                                       choices=['lockstep', 'realtime'],
                                       description=ARGUMENTS[0][2])
    actions.append(OpaqueFunction(function=_nodes))
    return LaunchDescription(actions)
