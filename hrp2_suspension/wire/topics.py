"""Topic and service names of the node graph (docs/contracts.md, "Topics and QoS").

Every stream is a standard message. References are split into five topics per stage
(``pattern/*`` from the Pattern Generator, ``suspension/*`` from the Motion Suspension System),
all stamped with the reference time t (the reference the joints reach at t); a consumer assembles
a reference once all five parts with one stamp have arrived:

- ``joint_reference`` (sensor_msgs/JointState): the 12 reference joint angles (position), rad.
- ``zmp_reference`` (geometry_msgs/PointStamped): the ZMP reference (x, y; z = 0), m.
- ``body`` (geometry_msgs/PoseArray): [0] body pose (p_b, phi as a quaternion); the positions
  of [1] body velocity (m/s), [2] body acceleration (m/s^2), [3] CoM (m), [4] CoM velocity (m/s).
- ``feet`` (geometry_msgs/PoseArray): [0] right sole pose, [1] left sole pose.
- ``phase`` (std_msgs/Header): stamp = reference time, frame_id = support phase (standing,
  double, right_support, left_support).

Sensors (from ``mujoco_bridge``, stamped with sim time, every 1 ms physics step): ``joint_states``
(JointState: position, velocity, effort = applied torque), ``imu/data_raw`` (Imu: angular_velocity,
linear_acceleration, orientation_covariance[0] = -1: no orientation), ``foot/right/wrench`` and
``foot/left/wrench`` (WrenchStamped: what the ground applies to the foot at the ankle F/T sensor,
foot frame). ``servo/effort_command`` (JointState: effort, stamped with the step it is for),
``servo/setpoint`` (JointState: position = the joint command the motor driver's PD law moves to
over one command period from the step of the stamp; no positions: the servo holds its last
command, see :mod:`hrp2_suspension.nodes.joint_servo`), ``servo/law`` (JointState: position =
kp, velocity = kd, effort = torque limit per joint; transient-local, the latest only),
``sensors/tick`` (Float64MultiArray, at each 5 ms tick's instant while someone listens: the
samples of the four streams since the previous tick, :mod:`hrp2_suspension.wire.bundle`; what
the 5 ms nodes in another process read), ``servo/error`` (JointState: position = tracking
error q_cmd - q, effort = torque, velocity = 1.0 where the torque saturated, 0.0 elsewhere;
published the step before each 5 ms tick),
``stabilizer/joint_command`` (JointState: position, stamped with the reference time),
``zmp`` (PointStamped: measured ZMP), ``motion_suspension/status`` (DiagnosticArray).
The simulator also publishes what only it knows, for scoring and bags: ``sim/ground_truth``
(JointState whose ``name`` lists channels and ``position`` their values: waist pose, CoM, sole
poses, contact flags, the MuJoCo qpos; every 5 ms) and ``sim/run_spec`` (String, JSON, once,
transient-local). ``motion_suspension/suspend_events`` (Header: the sim time, a description in
frame_id) marks each operator request (a stop or a release).
``motion_suspension/restart`` (PoseArray: body, right sole, left sole; stamped with the time after
which the references walk on) tells the Pattern Generator where to walk on from after an
operator's release (``motion_suspension/release``).
For viewers (RViz, Foxglove; :mod:`hrp2_suspension.wire.markers`): ``viz/robot`` (MarkerArray,
from the bridge: the robot's bodies and the terrain) and ``viz/suspension`` (MarkerArray, from
``motion_suspension``: ZMP reference and measured, CoM, capture point, support polygon,
footprints, the judge's state), both at 50 Hz of sim time, world frame.

QoS: :mod:`hrp2_suspension.wire.qos`.
"""

from __future__ import annotations

JOINT_STATES = "joint_states"
IMU = "imu/data_raw"
WRENCH = {"right": "foot/right/wrench", "left": "foot/left/wrench"}
EFFORT_COMMAND = "servo/effort_command"
SERVO_SETPOINT = "servo/setpoint"
SERVO_LAW = "servo/law"
SERVO_ERROR = "servo/error"
JOINT_COMMAND = "stabilizer/joint_command"
ZMP = "zmp"
STATUS = "motion_suspension/status"
SUSPEND_SERVICE = "motion_suspension/suspend"
RELEASE_SERVICE = "motion_suspension/release"  # std_srvs/Trigger: the operator's release
# geometry_msgs/PoseArray, from motion_suspension on a granted release: where and from when the
# Pattern Generator walks on (convert.restart_msg)
RESTART = "motion_suspension/restart"
# diagnostic_msgs/DiagnosticArray, ROS's diagnostics topic: the bridge's timing and memory once a
# second of sim time (convert.health_msg), while someone listens
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"
GROUND_TRUTH = "sim/ground_truth"  # JointState of named channels, see convert.ground_truth_msg
RUN_SPEC = "sim/run_spec"  # std_msgs/String: the run's RunSpec as JSON (transient-local)
SUSPEND_EVENTS = "motion_suspension/suspend_events"  # std_msgs/Header per operator request
ROBOT_MARKERS = "viz/robot"
SUSPENSION_MARKERS = "viz/suspension"
# the sensor samples of a tick in one message (wire.bundle), for the 5 ms nodes apart from the
# bridge; not in TOPIC_TYPES: bags record the four streams it carries
SENSOR_BUNDLE = "sensors/tick"
SENSOR_BUNDLE_TYPE = "std_msgs/msg/Float64MultiArray"
REFERENCE_PARTS = ("joint_reference", "zmp_reference", "body", "feet", "phase")
PATTERN = "pattern"
SUSPENSION = "suspension"
# a tick's five reference parts in one message (wire.reference_tick), for the next stage apart;
# not in TOPIC_TYPES either: bags record the parts
PATTERN_TICK = f"{PATTERN}/tick"
SUSPENSION_TICK = f"{SUSPENSION}/tick"
REFERENCE_TICK_TYPE = "std_msgs/msg/UInt8MultiArray"

# every topic of the graph with its message type (bags record exactly these)
TOPIC_TYPES: dict[str, str] = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    IMU: "sensor_msgs/msg/Imu",
    WRENCH["right"]: "geometry_msgs/msg/WrenchStamped",
    WRENCH["left"]: "geometry_msgs/msg/WrenchStamped",
    EFFORT_COMMAND: "sensor_msgs/msg/JointState",
    SERVO_SETPOINT: "sensor_msgs/msg/JointState",
    SERVO_LAW: "sensor_msgs/msg/JointState",
    SERVO_ERROR: "sensor_msgs/msg/JointState",
    JOINT_COMMAND: "sensor_msgs/msg/JointState",
    ZMP: "geometry_msgs/msg/PointStamped",
    STATUS: "diagnostic_msgs/msg/DiagnosticArray",
    GROUND_TRUTH: "sensor_msgs/msg/JointState",
    RUN_SPEC: "std_msgs/msg/String",
    SUSPEND_EVENTS: "std_msgs/msg/Header",
    RESTART: "geometry_msgs/msg/PoseArray",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    ROBOT_MARKERS: "visualization_msgs/msg/MarkerArray",
    SUSPENSION_MARKERS: "visualization_msgs/msg/MarkerArray",
}
_PART_TYPES = {
    "joint_reference": "sensor_msgs/msg/JointState",
    "zmp_reference": "geometry_msgs/msg/PointStamped",
    "body": "geometry_msgs/msg/PoseArray",
    "feet": "geometry_msgs/msg/PoseArray",
    "phase": "std_msgs/msg/Header",
}
for _stage in (PATTERN, SUSPENSION):
    for _part, _type in _PART_TYPES.items():
        TOPIC_TYPES[f"{_stage}/{_part}"] = _type


def normalize_topic(topic: str) -> str:
    """The fully qualified form of a root-namespace topic name (``zmp`` -> ``/zmp``)."""
    return topic if topic.startswith("/") else "/" + topic
