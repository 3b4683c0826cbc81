"""Record a one-process run into an MCAP bag with the same topics, types and stamps as the node
graph publishes, so ``report`` and ``replay`` treat both alike."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from ..core.judge import JudgeState
from ..core.overlay import suspension_overlay
from ..core.robot import SIDES, LegGeometry
from ..core.types import References, SensorReading
from ..sim.scene import ShapePoser
from ..spec import RunSpec, run_spec_to_json
from ..wire import topics
from ..wire.convert import (
    effort_msg,
    ground_truth_msg,
    imu_msg,
    joint_command_msg,
    joint_state_msg,
    references_to_msgs,
    servo_error_msg,
    servo_law_msg,
    setpoint_msg,
    stamp,
    stamp_ns,
    status_msg,
    suspend_event_msg,
    to_ns,
    wrench_msg,
    zmp_msg,
)
from ..wire.joints import joint_order
from ..wire.markers import MARKER_PERIOD_S, RobotMarkersEncoder, suspension_markers_msg
from .folder import BagTarget
from .mcap_io import MessageEncoder


class RunBag:
    """Writes what the graph's nodes would publish, message for message."""

    def __init__(self, path: BagTarget | Path, spec: RunSpec, model: mujoco.MjModel,
                 geometry: LegGeometry, z_c: float) -> None:
        """``path``: a ``.mcap`` file, or a split bag's folder and limits; ``model``: the
        simulator's (the robot markers are drawn from it and the ground truth's qpos);
        ``geometry``, ``z_c``: the robot's soles and pendulum height (m)."""
        self.writer = BagTarget.of(path).writer()
        self.encoder = MessageEncoder()
        for topic, msgtype in topics.TOPIC_TYPES.items():
            self.writer.add_topic(topic, msgtype)
        self.write(topics.RUN_SPEC, 0.0, String(data=run_spec_to_json(spec)))
        self.joints = joint_order(spec.robot)
        self.poser = ShapePoser(model)
        self.robot_markers = RobotMarkersEncoder(self.poser.shapes)
        self.geometry, self.z_c = geometry, z_c
        self.marker_ns = to_ns(MARKER_PERIOD_S)

    def write(self, topic: str, t: float, msg: object) -> None:
        """Log ``msg`` at its own stamp when it has one (as the graph's recorder does), else
        at sim time ``t``."""
        msgtype = topics.TOPIC_TYPES[topic]
        if hasattr(msg, "header"):
            log_ns = stamp_ns(msg.header.stamp)
        elif hasattr(msg, "clock"):
            log_ns = stamp_ns(msg.clock)
        elif hasattr(msg, "stamp"):
            log_ns = stamp_ns(msg.stamp)
        elif getattr(msg, "markers", None):  # a MarkerArray: its first marker's stamp
            log_ns = stamp_ns(msg.markers[0].header.stamp)
        else:
            log_ns = to_ns(t)
        self.writer.write(topic, log_ns, self.encoder.encode(msgtype, msg))

    def step(self, t: float, sensors: SensorReading, effort: np.ndarray | None,
             dropped: frozenset[str] | set[str] = frozenset()) -> None:
        """The bridge's 1 kHz output at sim time t (``dropped``: streams that sent nothing)."""
        self.write(topics.CLOCK, t, Clock(clock=stamp(t)))
        self.write(topics.JOINT_STATES, t,
                   joint_state_msg(t, sensors.joint_pos, sensors.joint_vel, effort,
                                   joints=self.joints))
        if "imu" not in dropped:
            self.write(topics.IMU, t, imu_msg(t, sensors.gyro, sensors.accel))
        for side in SIDES:
            self.write(topics.WRENCH[side], t, wrench_msg(t, side, sensors.wrenches[side]))

    def servo_law(self, kp: np.ndarray, kd: np.ndarray, limit: np.ndarray) -> None:
        """The servo's gains and limits, as its node sends them once at the start."""
        self.write(topics.SERVO_LAW, 0.0, servo_law_msg(0.0, kp, kd, limit, joints=self.joints))

    def servo(self, t: float, torque: np.ndarray, error: np.ndarray, saturated: np.ndarray,
              with_error: bool) -> None:
        self.write(topics.EFFORT_COMMAND, t, effort_msg(t, torque, joints=self.joints))
        if with_error:
            self.write(topics.SERVO_ERROR, t, servo_error_msg(t, error, torque, saturated,
                                                                   joints=self.joints))

    def tick(self, t: float, pattern: References, out: References, state: JudgeState,
             system_state: str, eq13: object, q_cmd: np.ndarray, truth: object,
             act_zmp: np.ndarray | None) -> None:
        """The 5 ms outputs: references, status, joint command, ground truth."""
        for part, msg in references_to_msgs(pattern, joints=self.joints).items():
            self.write(f"{topics.PATTERN}/{part}", t, msg)
        for part, msg in references_to_msgs(out, joints=self.joints).items():
            self.write(f"{topics.SUSPENSION}/{part}", t, msg)
        self.write(topics.STATUS, t, status_msg(out.t, state, system_state, eq13))
        self.write(topics.JOINT_COMMAND, t, joint_command_msg(out.t, q_cmd, joints=self.joints))
        # the servo takes it at this step, and says so to a motor driver (servo/setpoint)
        self.write(topics.SERVO_SETPOINT, t, setpoint_msg(t, q_cmd, joints=self.joints))
        if act_zmp is not None:
            self.write(topics.ZMP, t, zmp_msg(out.t, act_zmp))
        self.write(topics.GROUND_TRUTH, t, ground_truth_msg(truth))
        if to_ns(t) % self.marker_ns == 0:  # the bridge's and the judge's 50 Hz
            pos, quat = self.poser.poses(truth.qpos)
            self.writer.write(topics.ROBOT_MARKERS, to_ns(t),
                              self.robot_markers.encode(t, pos, quat))
        if to_ns(out.t) % self.marker_ns == 0:
            overlay = suspension_overlay(out, state, system_state, self.geometry, self.z_c)
            measured = None if act_zmp is None else (out.t, act_zmp)
            self.write(topics.SUSPENSION_MARKERS, t, suspension_markers_msg(overlay, measured))

    def event(self, t: float, text: str) -> None:
        self.write(topics.SUSPEND_EVENTS, t, suspend_event_msg(t, text))

    def close(self) -> None:
        self.writer.close()
