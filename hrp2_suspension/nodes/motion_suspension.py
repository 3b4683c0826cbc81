"""``motion_suspension`` node: Judge of Suspension + Suspension Motion Generator (Fig 4) between
``pattern/*`` and ``suspension/*``, the operator's stop service and the status topic."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseArray
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ..core.errors import ReleaseRefused
from ..core.judge import JudgeState
from ..core.overlay import SuspensionOverlay, suspension_overlay
from ..core.robot import RobotModel
from ..core.types import References
from ..core.units import MotionSuspensionUnit
from ..run_setup import RunSetup
from ..spec import Settings
from ..startup import ARM_AFTER
from ..wire import topics
from ..wire.cdr import status_cdr
from ..wire.convert import (
    MessageError,
    restart_msg,
    seconds,
    servo_error_from_msg,
    stamp_ns,
    status_fields,
    suspend_event_msg,
    to_ns,
)
from ..wire.markers import MARKER_PERIOD_S, suspension_markers_msg
from ..wire.qos import publisher, subscription
from ..wire.reference_tick import KEPT_PARTS
from .base import ControllerNode, ReferencePublisher
from .common import exit_process, heard, run_node

# the topics whose unreadable messages are the judge's sensor source
_SENSOR_TOPICS = (topics.IMU, topics.JOINT_STATES, *topics.WRENCH.values(), topics.SENSOR_BUNDLE)

# a release acts this long after it is granted (s): the Pattern Generator makes its references
# ahead (realtime.reference_lead ticks; 0.1 s at its start), and its restarted ones must be the
# first the judge passes on
RELEASE_LEAD_S = 0.1
RELEASE_LEAD_NS = to_ns(RELEASE_LEAD_S)
# m: the restarted reference's soles and body this close to the stance, or no release (a jump)
RESTART_TOLERANCE_M = 0.005


class MotionSuspensionNode(ControllerNode):
    stand_in_missing = True  # a dead or late pattern generator: suspend from its last reference

    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""
        super().__init__("motion_suspension", **kwargs)
        settings = self.settings
        robot = RobotModel(self.spec.robot)
        self.geometry = robot.geometry
        self.z_c = z_c = RunSetup.from_spec(self.spec, settings, robot).z_c
        self.unit = MotionSuspensionUnit(robot, settings.judge, settings.judge_kalman,
                                         settings.suspension, z_c, settings.pattern.dt)
        self.physics_ns = to_ns(settings.physics_dt)
        self.servo_error = (0.0, False)  # the latest (realtime mode)
        self.servo_error_ns: int | None = None  # its step's stamp
        self.servo_error_timeout_ns = to_ns(float(self.params["watchdog.servo_error_timeout"]))
        self.servo_silent = False  # realtime: no servo error for longer than that
        self.servo_errors: dict[int, tuple[float, bool]] = {}  # by stamp (lockstep)
        self.listen(topics.PATTERN)
        self.servo_sub = subscription(self, JointState, topics.SERVO_ERROR, self.on_servo)
        self.out = ReferencePublisher(self, topics.SUSPENSION)  # suspension/tick and the parts
        self.status_pub = publisher(self, DiagnosticArray, topics.STATUS)
        self.events_pub = publisher(self, Header, topics.SUSPEND_EVENTS)
        self.create_service(Trigger, topics.SUSPEND_SERVICE, self.on_suspend)
        self.create_service(Trigger, topics.RELEASE_SERVICE, self.on_release)
        self.restart_pub = publisher(self, PoseArray, topics.RESTART)
        # a granted release: the reference time (ns) after which the pattern walks on, and
        # the stance it walks on from (soles, body); the judge releases at the first tick past it
        self.release_at_ns: int | None = None
        self.release_stance: tuple[dict[str, np.ndarray], np.ndarray] | None = None
        # viz/suspension: the measured ZMP is the stabilizer's (its latest, by its own stamp)
        self.markers_pub = publisher(self, MarkerArray, topics.SUSPENSION_MARKERS)
        self.marker_ns = to_ns(MARKER_PERIOD_S)
        self.measured_zmp: bytes | tuple[float, np.ndarray] | None = None
        # subscribed only while someone hears the markers (:meth:`_follow_zmp`): read every
        # tick for nothing, it was a delivery a tick here and a publish a tick in the stabilizer
        self.zmp_sub: object | None = None
        self.zmp_by_call = False  # the stabilizer in this process hands it on (compose)
        self.ticks = 0
        self.last_tick_ns = 0  # the tick time (ns) of the last tick run
        self._sensor_rejects_seen = 0
        self.servo_absent = False  # no servo/error in time (lockstep): not waited for
        self.servo_seen = False  # a servo that never spoke is starting, not failed
        self.servo_errors_taken = 0  # realtime: its silence counts from the ARM_AFTER-th on
        # the stabilizer in this process takes each output by a call (compose)
        self.hand_to: Callable[[References], None] | None = None
        # the bridge in this process takes the outputs it logs by a call (compose)
        self.keep_to: Callable[[str, object], None] | None = None

    def on_servo(self, msg: JointState) -> None:
        try:
            _, err, sat = servo_error_from_msg(msg, joints=self.joints)
        except MessageError as exc:
            self._reject(topics.SERVO_ERROR, exc)
            # unreadable word from the servo: failing (a servo error) until it speaks again
            self.servo_error = (math.inf, True)
            return
        self.take_servo_error(stamp_ns(msg.header.stamp), err, sat)

    def on_zmp(self, data: bytes) -> None:
        self.measured_zmp = data  # read only when markers are drawn (50 Hz, and heard)

    def take_zmp(self, t: float, xy: np.ndarray) -> None:
        """The stabilizer's measured ZMP of reference time ``t`` (s), by a call (compose)."""
        self.measured_zmp = (t, xy)

    def _measured_zmp(self, data: bytes | tuple[float, np.ndarray] | None
                      ) -> tuple[float, np.ndarray] | None:
        """(its tick's time s, (x, y) m) of the stabilizer's latest ``zmp``; None without one
        or for a message that cannot be used (counted in ``rejected.zmp``)."""
        if data is None or isinstance(data, tuple):
            return data
        try:
            msg = deserialize_message(data, PointStamped)
        except Exception as exc:  # noqa: BLE001 - rclpy raises several kinds for bad bytes
            self._reject(topics.ZMP, MessageError(f"zmp: {exc}"))
            return None
        xy = np.array([msg.point.x, msg.point.y])
        if not np.all(np.isfinite(xy)):
            self._reject(topics.ZMP, MessageError(f"zmp: non-finite {xy.tolist()}"))
            return None
        return seconds(stamp_ns(msg.header.stamp)), xy

    def take_servo_error(self, t_ns: int, err: float, sat: bool) -> None:
        """The servo's step at ``t_ns``: its largest |tracking error| (rad) and whether a joint
        saturated; from the topic, or by a call from the servo in this process."""
        self.servo_error = (err, sat)
        self.servo_error_ns = t_ns
        if self.lockstep:  # by stamp for its tick (realtime takes the latest: kept, it grew)
            self.servo_errors[t_ns] = (err, sat)
        self.servo_absent = False
        self.servo_seen = True
        self.servo_errors_taken += 1
        self._try_tick()

    def apply_settings(self, settings: Settings) -> None:
        """Live: the judge's thresholds and counts, T_e, alpha, the strategy and the gate (not
        once the stop began)."""
        self.unit.reconfigure(settings.judge, settings.suspension)

    def on_suspend(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        new = self.unit.request_stop()
        state = self.unit.system.state.value
        trigger = self.unit.system.judge.state.trigger
        response.success = True
        response.message = (
            f"{'new stop request' if new else 'already latched, nothing changed'}; "
            f"state {state}; first source {trigger.value if trigger else '-'}"
        )
        # stamped with the last tick this node ran (the request acts from the next): where a
        # replay must call (a recorder's /clock may lag the graph by a second in lockstep)
        self.events_pub.publish(suspend_event_msg(self.last_tick_ns / 1e9,
                                                  f"suspend new={new} state={state}"))
        return response

    def on_release(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        """The operator's release: granted at rest after a stop with no error flag raised
        (the reason otherwise). The Pattern Generator is told to walk on from the stance after
        RELEASE_LEAD_S (``motion_suspension/restart``: it makes its references ahead, and those
        of the walk it kept planning during the stop must not reach the stabilizer); the judge
        clears its flags at the first tick of the restarted references."""
        system = self.unit.system
        reason = system.release_refusal()
        if reason is None and self.release_at_ns is not None:
            reason = f"refused: a release is under way (at {self.release_at_ns / 1e9:.3f} s)"
        t = self.last_tick_ns / 1e9
        if reason is not None:
            response.success, response.message = False, reason
            self.events_pub.publish(suspend_event_msg(t, f"release {reason}"))
            return response
        stance = system.stance()
        self.release_stance = (stance.soles, stance.body_pos)
        self.release_at_ns = self.last_tick_ns + RELEASE_LEAD_NS
        t_r = self.release_at_ns / 1e9
        self.restart_pub.publish(restart_msg(t_r, stance.soles, stance.body_pos))
        self.events_pub.publish(suspend_event_msg(t, f"release granted, walks on after "
                                                     f"{t_r:.3f} s"))
        self.get_logger().info(f"release granted at {t:.3f} s: the pattern walks on from the "
                               f"stance after {t_r:.3f} s")
        response.success = True
        response.message = (f"release granted: the robot walks on from where it stands, with "
                            f"the references after {t_r:.3f} s")
        return response

    def _complete_release(self, ref: References | None, t_ns: int) -> None:
        """The first tick after a granted release's time: released if the pattern's reference
        starts from the stance (the generator restarted) and nothing was raised since."""
        soles, body = self.release_stance
        self.release_at_ns = self.release_stance = None
        t = t_ns / 1e9
        if ref is None or any(np.linalg.norm(ref.soles[s] - soles[s]) > RESTART_TOLERANCE_M
                              for s in soles) or np.linalg.norm(
                                  ref.body_pos - body) > RESTART_TOLERANCE_M:
            self.get_logger().error(
                f"release at {t:.3f} s: the pattern's reference does not start from the "
                "stance (the generator did not restart): still stopped")
            return
        try:
            self.unit.release()
        except ReleaseRefused as exc:
            self.get_logger().error(f"release at {t:.3f} s: {exc}: still stopped")
            return
        self.get_logger().info(f"released at {t:.3f} s: counters, Jflags and Sflag cleared, "
                               "walking on")

    # ------------------------------------------------------------------ the 5 ms tick
    def _sensors_ready(self, ns: int) -> bool:
        """Lockstep also needs the servo's error of the step before the tick's sensors (or,
        when the servo is gone, the patience to run out: the latest is used)."""
        if not super()._sensors_ready(ns):
            return False
        if (not self.lockstep or ns == 0 or self.servo_absent
                or (ns - self.physics_ns) in self.servo_errors):
            return True
        if not self.servo_seen or not self.patience.expired(("servo", ns)):
            return False
        self.servo_absent = True
        self.get_logger().error(f"no servo/error for {ns / 1e9:.3f} s within "
                                f"{self.patience.seconds} s: the servo counts as failed")
        return True

    def _latest_servo_error(self, ns: int) -> tuple[float, bool]:
        """Realtime: the servo's latest (max |error| rad, saturated) for a tick whose sensors
        are at ``ns``; a servo that has spoken and then been silent for more than
        ``watchdog.servo_error_timeout`` is failing, as lockstep's absent servo: (inf, True)."""
        last = self.servo_error_ns  # None: the servo has not spoken yet (starting)
        silent = (last is not None and self.servo_errors_taken >= ARM_AFTER
                  and ns - self.physics_ns - last > self.servo_error_timeout_ns)
        if silent != self.servo_silent:
            self.servo_silent = silent
            if silent:
                self.get_logger().error(
                    f"no servo/error since {last / 1e9:.3f} s at {ns / 1e9:.3f} s: the servo "
                    "counts as failed")
            else:
                self.get_logger().info(f"servo/error again at {ns / 1e9:.3f} s")
        return (math.inf, True) if silent else self.servo_error

    def _sensor_rejects(self) -> int:
        """Malformed sensor messages since the last tick (the judge's sensor source)."""
        total = sum(self.rejected.get(t, 0) for t in _SENSOR_TOPICS)
        new, self._sensor_rejects_seen = total - self._sensor_rejects_seen, total
        return new

    def process(self, ref: References | None, t_ns: int) -> None:
        if self.release_at_ns is not None and t_ns > self.release_at_ns:
            self._complete_release(ref, t_ns)
        reading = self.tick_reading(ref, t_ns)
        if self.lockstep:
            ns = t_ns - self.dt_ns
            # a servo that reports nothing is failing: a servo error (unknown tracking, flagged)
            fallback = (math.inf, True) if self.servo_absent else self.servo_error
            servo = self.servo_errors.pop(ns - self.physics_ns, fallback)
            for old in [k for k in self.servo_errors if k < ns]:
                del self.servo_errors[old]
        else:
            servo = self._latest_servo_error(t_ns - self.dt_ns)
        out, state = self.unit.tick(ref, reading, *servo, t=t_ns / 1e9,
                                    rejected_inputs=self._sensor_rejects())
        self.last_tick_ns = t_ns
        self.ticks += 1
        if self.lockstep:
            # the status first: handing the output on can step the bridge of this process, and
            # its next sensors can run the next tick inside this call (a stand-in for a lost
            # reference runs as soon as they are there), which changes the judge's state: built
            # after it, a lost reference's status showed the next tick's values
            fields = self._status_fields(state)
        if self.hand_to is not None:  # first: the stabilizer's command is what the robot waits for
            self.hand_to(out)
        if not self.lockstep:  # the bridge steps on the wall clock only: no tick in between
            fields = self._status_fields(state)
        msgs: dict[str, bytes] = {}
        self.defer(lambda: self._send(out, msgs))
        self.slack(lambda: self._send_status(msgs, status_cdr(out.t, fields)))
        if t_ns % self.marker_ns == 0 and self._follow_zmp(heard(self.markers_pub)):
            overlay = suspension_overlay(out, state, fields["state"], self.geometry, self.z_c)
            zmp = self.measured_zmp
            self.slack(lambda: self._send_markers(overlay, zmp))

    def _follow_zmp(self, markers_heard: bool) -> bool:
        """Subscribe ``zmp`` while the markers are heard, drop it while they are not; returns
        ``markers_heard``. The first markers after a viewer came show no measured ZMP."""
        if self.zmp_by_call:
            return markers_heard
        if markers_heard and self.zmp_sub is None:
            self.zmp_sub = subscription(self, PointStamped, topics.ZMP, self.on_zmp, raw=True)
        elif not markers_heard and self.zmp_sub is not None:
            self.destroy_subscription(self.zmp_sub)
            self.zmp_sub = None
            self.measured_zmp = None if isinstance(self.measured_zmp, bytes) else self.measured_zmp
        return markers_heard

    def _status_fields(self, state: JudgeState) -> dict[str, str]:
        """The status's key/values: the judge as it stands now (an operator's request may
        change it before the message is built)."""
        extra = {f"rejected.{k}": str(v) for k, v in self.rejected.items()}
        extra["references_missed"] = str(self.unit.references_missed)
        extra["t_e_s"] = repr(self.unit.system.strategy.t_e)  # the T_e in use (eqs 10-11)
        extra["stop_strategy"] = self.unit.system.strategy.name
        extra["releases"] = str(len(self.unit.system.released))  # stops the operator released
        for key, value in self.changed_parameters.items():  # set on the running node
            extra[f"param.{key}"] = str(value)
        return status_fields(state, self.unit.system.state.value, self.unit.system.eq13, extra)

    def _send_markers(self, overlay: SuspensionOverlay,
                      zmp: bytes | tuple[float, np.ndarray] | None) -> None:
        self.markers_pub.publish(suspension_markers_msg(overlay, self._measured_zmp(zmp)))

    def _send(self, out: References, msgs: dict[str, bytes]) -> None:
        """The tick's references (their bytes into ``msgs``, for :meth:`_send_status`): handed
        to the stabilizer by a call, the parts are for whoever else listens."""
        kept = KEPT_PARTS if self.keep_to is not None else {}
        msgs.update(self.out.publish(out, by_call=self.hand_to is not None, also=kept))

    def _send_status(self, msgs: dict[str, bytes], status: bytes) -> None:
        """The status always goes out (a late subscriber gets the judge's latest state); after
        :meth:`_send` of the same tick (the slack runs later jobs after earlier ones)."""
        self.status_pub.publish(status)
        if self.keep_to is not None:  # the bridge in this process keeps them for the run log
            self.keep_to("status", status)
            for part, key in KEPT_PARTS.items():
                self.keep_to(key, msgs[part])


def main() -> None:
    exit_process(run_node(MotionSuspensionNode))


if __name__ == "__main__":
    main()
