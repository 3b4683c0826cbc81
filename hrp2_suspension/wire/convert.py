"""Messages <-> core types. Pure functions, no node state; every decoder validates its input and
raises :class:`MessageError` (never anything else) for a message it cannot use."""

from __future__ import annotations

import math
from collections.abc import Collection

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, WrenchStamped
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header

from ..core.errors import MessageError
from ..core.gait import Phase
from ..core.judge import JudgeState
from ..core.robot import SIDES, matrix_to_rpy, quaternion_xyzw, rpy_to_matrix
from ..core.types import FootWrench, References
from .joints import JointOrder
from .joints import order_or_default as _order

NS_PER_S = 1_000_000_000


# ---------------------------------------------------------------------------------- time
def to_ns(t: float) -> int:
    """Seconds to integer nanoseconds, rounded to the microsecond (ticks are whole ms)."""
    return int(round(t * 1e6)) * 1000


def stamp(t: float) -> Time:
    ns = to_ns(t)
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def stamp_ns(msg_stamp: Time) -> int:
    return int(msg_stamp.sec) * NS_PER_S + int(msg_stamp.nanosec)


def seconds(ns: int) -> float:
    return ns / NS_PER_S


def header(t: float, frame: str = "world") -> Header:
    return Header(stamp=stamp(t), frame_id=frame)


# ---------------------------------------------------------------------------------- checks
# no quantity this robot exchanges comes near this (rad, rad/s, m, m/s^2, N, Nm): a larger
# finite value is a corrupt message, rejected like a malformed one
IMPLAUSIBLE = 1e6


def _fine(arr: np.ndarray) -> bool:
    """Every value finite and none beyond :data:`IMPLAUSIBLE`, on plain floats (a sum is finite
    only when every term is; numpy's reductions cost more than that on these short vectors)."""
    values = arr.ravel().tolist()
    return math.isfinite(sum(values)) and max(map(abs, values), default=0.0) <= IMPLAUSIBLE


def _plausible(arr: np.ndarray, what: str) -> np.ndarray:
    """MessageError for a finite value beyond :data:`IMPLAUSIBLE` (NaN/Inf pass: the caller
    decides about those)."""
    if _fine(arr):
        return arr
    finite = arr[np.isfinite(arr)]
    if finite.size and float(np.max(np.abs(finite))) > IMPLAUSIBLE:
        raise MessageError(f"{what}: implausible value {float(np.max(np.abs(finite))):.3g}")
    return arr


def _finite(values: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if _fine(arr):
        return arr
    if not np.all(np.isfinite(arr)):
        raise MessageError(f"{what}: non-finite value")
    return _plausible(arr, what)


def _joint_vector(msg: JointState, field: str, what: str, allow_nan: bool = False, *,
                  joints: JointOrder | None = None) -> np.ndarray:
    order = _order(joints)
    names = list(msg.name)
    values = list(getattr(msg, field))
    if tuple(names) != order.names:
        raise MessageError(f"{what}: joint names {names[:3]}... are not the robot's "
                           f"{order.count} leg joints in order ({list(order.names[:3])}...)")
    if len(values) != order.count:
        raise MessageError(f"{what}: {field} has {len(values)} values, expected {order.count}")
    arr = np.asarray(values, dtype=float)
    if not allow_nan and not np.all(np.isfinite(arr)):
        raise MessageError(f"{what}: non-finite {field}")
    return _plausible(arr, f"{what}: {field}")


def _point(v: np.ndarray) -> Point:
    return Point(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def pose_of(pos: np.ndarray, rpy: np.ndarray) -> tuple[float, ...]:
    """(x, y, z, qx, qy, qz, qw) of a position and roll-pitch-yaw: the numbers of a reference's
    pose, for its message (:func:`references_to_msgs`) and its bytes (``cdr.references_cdr``)."""
    qx, qy, qz, qw = quaternion_xyzw(rpy_to_matrix(rpy))
    return (float(pos[0]), float(pos[1]), float(pos[2]), qx, qy, qz, qw)


def _pose(pos: np.ndarray, rpy: np.ndarray) -> Pose:
    x, y, z, qx, qy, qz, qw = pose_of(pos, rpy)
    pose = Pose()
    pose.position = Point(x=x, y=y, z=z)
    pose.orientation.x, pose.orientation.y = qx, qy
    pose.orientation.z, pose.orientation.w = qz, qw
    return pose


def pose_values(pose: Pose) -> tuple[float, ...]:
    """(x, y, z, qx, qy, qz, qw) of a pose."""
    p, o = pose.position, pose.orientation
    return (p.x, p.y, p.z, o.x, o.y, o.z, o.w)


def _pose_rpy(values: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(position, roll-pitch-yaw) of a pose's :func:`pose_values`."""
    x, y, z, w = (float(v) for v in values[3:7])
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-6:
        raise MessageError("pose: invalid quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    return _finite(np.array(values[:3], dtype=float), "pose position"), matrix_to_rpy(rot)


# ---------------------------------------------------------------------------------- references
def references_to_msgs(ref: References, frame: str = "world",
                       parts: Collection[str] | None = None, *,
                       joints: JointOrder | None = None) -> dict[str, object]:
    """The five messages of one reference sample (see wire/topics.py), keyed by topic suffix;
    only those of ``parts`` when given."""
    h = header(ref.t, frame)
    names = list(_order(joints).names)
    build = {
        "joint_reference": lambda: JointState(header=h, name=names,
                                              position=[float(v) for v in ref.joints]),
        "zmp_reference": lambda: PointStamped(
            header=h, point=Point(x=float(ref.zmp[0]), y=float(ref.zmp[1]), z=0.0)),
        "body": lambda: PoseArray(header=h, poses=[_pose(ref.body_pos, ref.body_rpy)] + [
            Pose(position=_point(v)) for v in (ref.body_vel, ref.body_acc, ref.com, ref.com_vel)]),
        "feet": lambda: PoseArray(header=h,
                                  poses=[_pose(ref.soles[s], ref.sole_rpy[s]) for s in SIDES]),
        "phase": lambda: Header(stamp=h.stamp, frame_id=ref.phase.value),
    }
    return {part: make() for part, make in build.items() if parts is None or part in parts}


def part_types() -> dict[str, type]:
    """Message class of each reference part (see topics.py)."""
    return {"joint_reference": JointState, "zmp_reference": PointStamped, "body": PoseArray,
            "feet": PoseArray, "phase": Header}


_SUPPORT = {Phase.RIGHT: "right", Phase.LEFT: "left"}


def references_from_msgs(parts: dict[str, object], *,
                         joints: JointOrder | None = None) -> References:
    """Assemble a reference from its five messages (all with one stamp)."""
    try:
        joints_msg = parts["joint_reference"]
        zmp_msg = parts["zmp_reference"]
        body_msg = parts["body"]
        feet_msg = parts["feet"]
        phase_msg = parts["phase"]
    except KeyError as exc:
        raise MessageError(f"reference part {exc} missing") from exc
    return references_from_values(
        stamp_ns(joints_msg.header.stamp),
        _joint_vector(joints_msg, "position", "joint_reference", joints=joints),
        (zmp_msg.point.x, zmp_msg.point.y),
        [pose_values(p) for p in body_msg.poses], [pose_values(p) for p in feet_msg.poses],
        phase_msg.frame_id)


def references_from_values(t_ns: int, joints: np.ndarray, zmp_xy: tuple[float, float],
                           body: list[tuple[float, ...]], feet: list[tuple[float, ...]],
                           frame_id: str) -> References:
    """A reference from the numbers of its five messages (the joints already checked; a
    pose as its :func:`pose_values`): :func:`references_from_msgs` and the CDR decoder of
    :mod:`.cdr` both end here, so they check and compute alike."""
    t = seconds(t_ns)
    if len(body) != 5:
        raise MessageError(f"body: {len(body)} poses, expected 5")
    if len(feet) != 2:
        raise MessageError(f"feet: {len(feet)} poses, expected 2")
    body_pos, body_rpy = _pose_rpy(body[0])
    vel, acc, com, com_vel = (
        _finite(np.array(p[:3], dtype=float), "body") for p in body[1:5]
    )
    soles, sole_rpy = {}, {}
    for side, pose in zip(SIDES, feet, strict=True):
        soles[side], sole_rpy[side] = _pose_rpy(pose)
    try:
        phase = Phase(frame_id)
    except ValueError as exc:
        raise MessageError(f"phase: unknown '{frame_id}'") from exc
    zmp = _finite(np.array(zmp_xy, dtype=float), "zmp_reference")
    return References(
        t=t, joints=joints, body_pos=body_pos, body_vel=vel, body_acc=acc, body_rpy=body_rpy,
        soles=soles, sole_rpy=sole_rpy, zmp=zmp, com=com, com_vel=com_vel, phase=phase,
        support=_SUPPORT.get(phase),
    )


# ---------------------------------------------------------------------------------- sensors
def joint_state_msg(t: float, position: np.ndarray, velocity: np.ndarray | None = None,
                    effort: np.ndarray | None = None, *,
                    joints: JointOrder | None = None) -> JointState:
    msg = JointState(header=header(t, "base"), name=list(_order(joints).names))
    msg.position = [float(v) for v in position]
    if velocity is not None:
        msg.velocity = [float(v) for v in velocity]
    if effort is not None:
        msg.effort = [float(v) for v in effort]
    return msg


def effort_msg(t: float, torque: np.ndarray, *, joints: JointOrder | None = None
               ) -> JointState:
    """``servo/effort_command``: the torque of the step at t (positions 0: not a target)."""
    return joint_state_msg(t, np.zeros(len(torque)), None, torque, joints=joints)


def setpoint_msg(t: float, q_cmd: np.ndarray | None, *,
                 joints: JointOrder | None = None) -> JointState:
    """``servo/setpoint``: from the step at t the motor driver's PD law moves to ``q_cmd`` (rad)
    over one command period, as the servo's own law does; None (no positions): the servo holds
    its last command (lockstep: its answer for the tick at t)."""
    if q_cmd is None:
        return JointState(header=header(t, "base"), name=list(_order(joints).names))
    return joint_state_msg(t, q_cmd, joints=joints)


def setpoint_from_msg(msg: JointState, *, joints: JointOrder | None = None
                      ) -> tuple[int, np.ndarray | None]:
    """(stamp ns, joint command rad or None for a hold) of a ``servo/setpoint``."""
    order = _order(joints)
    if tuple(msg.name) != order.names:
        raise MessageError(f"servo/setpoint: joint names are not the robot's {order.count} "
                           "leg joints in order")
    q = (_joint_vector(msg, "position", "servo/setpoint", joints=order) if len(msg.position)
         else None)
    return stamp_ns(msg.header.stamp), q


def servo_law_msg(t: float, kp: np.ndarray, kd: np.ndarray, limit: np.ndarray, *,
                  joints: JointOrder | None = None) -> JointState:
    """``servo/law``: the servo's PD gains (position = kp, N m/rad; velocity = kd, N m s/rad)
    and torque limits (effort, N m) per joint, in force from sim time t."""
    return joint_state_msg(t, kp, kd, limit, joints=joints)


def servo_law_from_msg(msg: JointState, *, joints: JointOrder | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(kp, kd, torque limit) of a ``servo/law``; MessageError unless all are finite and
    non-negative."""
    values = tuple(_joint_vector(msg, field, "servo/law", joints=joints)
                   for field in ("position", "velocity", "effort"))
    if any(np.any(v < 0.0) for v in values):
        raise MessageError("servo/law: negative gain or torque limit")
    return values


def joint_command_msg(t: float, q_cmd: np.ndarray, *, joints: JointOrder | None = None
                      ) -> JointState:
    """``stabilizer/joint_command``: the joint angles for reference time t, rad."""
    return joint_state_msg(t, q_cmd, joints=joints)


def suspend_event_msg(t: float, text: str) -> Header:
    """``motion_suspension/suspend_events``: an operator request received after the tick of
    time t, s (the stamp; it acts from the next tick: a bag logs it at t and a replay calls the
    service once the judge has run that tick), described in frame_id."""
    return header(t, text)


def restart_msg(t: float, soles: dict[str, np.ndarray], body_pos: np.ndarray) -> PoseArray:
    """``motion_suspension/restart``: the Pattern Generator walks on, from the references
    after time ``t`` (s, the stamp), from where a stop left the robot: poses [0] the body,
    [1] the right sole, [2] the left sole (positions, m; upright and flat)."""
    msg = PoseArray(header=header(t, "world"))
    msg.poses = [_pose(p, np.zeros(3)) for p in (body_pos, soles["right"], soles["left"])]
    return msg


def restart_from_msg(msg: PoseArray) -> tuple[int, dict[str, np.ndarray], np.ndarray]:
    """(restart time ns, sole positions, body position) of :func:`restart_msg`; MessageError
    for another layout or a non-finite or implausible position."""
    if len(msg.poses) != 3:
        raise MessageError(f"motion_suspension/restart: {len(msg.poses)} poses, expected 3 "
                           "(body, right sole, left sole)")
    body, right, left = (np.array([p.position.x, p.position.y, p.position.z])
                         for p in msg.poses)
    values = np.concatenate([body, right, left])
    if not (np.all(np.isfinite(values)) and np.max(np.abs(values)) <= IMPLAUSIBLE):
        raise MessageError(f"motion_suspension/restart: positions {values.tolist()}")
    return stamp_ns(msg.header.stamp), {"right": right, "left": left}, body


def zmp_msg(t: float, zmp: np.ndarray) -> PointStamped:
    """``zmp``: the measured ZMP (x, y) at reference time t, m."""
    return PointStamped(header=header(t, "world"),
                        point=Point(x=float(zmp[0]), y=float(zmp[1]), z=0.0))


def joints_from_msg(msg: JointState, what: str = "joint_states",
                    allow_nan: bool = False, *, joints: JointOrder | None = None
                    ) -> tuple[float, np.ndarray, np.ndarray]:
    """(t, position, velocity) of a JointState; velocity may be empty (zeros)."""
    order = _order(joints)
    pos = _joint_vector(msg, "position", what, allow_nan, joints=order)
    vel = (_joint_vector(msg, "velocity", what, allow_nan, joints=order) if len(msg.velocity)
           else np.zeros(order.count))
    return seconds(stamp_ns(msg.header.stamp)), pos, vel


def effort_from_msg(msg: JointState, what: str = "effort", *,
                    joints: JointOrder | None = None) -> tuple[float, np.ndarray]:
    return (seconds(stamp_ns(msg.header.stamp)),
            _joint_vector(msg, "effort", what, joints=joints))


def imu_msg(t: float, gyro: np.ndarray, accel: np.ndarray) -> Imu:
    msg = Imu(header=header(t, "imu"))
    msg.orientation_covariance[0] = -1.0  # no orientation estimate in this message
    g, a = msg.angular_velocity, msg.linear_acceleration
    g.x, g.y, g.z = (float(v) for v in gyro)
    a.x, a.y, a.z = (float(v) for v in accel)
    return msg


def imu_from_msg(msg: Imu) -> tuple[float, np.ndarray, np.ndarray]:
    """(t, gyro, accel); NaN/Inf are passed through: the monitor, not the decoder, judges them.
    MessageError for an implausible finite value."""
    g, a = msg.angular_velocity, msg.linear_acceleration
    gyro = np.array([g.x, g.y, g.z], dtype=float)
    accel = np.array([a.x, a.y, a.z], dtype=float)
    _plausible(np.concatenate([gyro, accel]), "imu")
    return seconds(stamp_ns(msg.header.stamp)), gyro, accel


def wrench_msg(t: float, side: str, w: FootWrench) -> WrenchStamped:
    msg = WrenchStamped(header=header(t, f"{side[0]}_ft"))
    f, tq = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = (float(v) for v in w.force)
    tq.x, tq.y, tq.z = (float(v) for v in w.torque)
    return msg


def wrench_from_msg(msg: WrenchStamped) -> tuple[float, FootWrench]:
    """(t, wrench); NaN/Inf pass (the monitor's), an implausible finite value is rejected."""
    f, tq = msg.wrench.force, msg.wrench.torque
    force = np.array([f.x, f.y, f.z], dtype=float)
    torque = np.array([tq.x, tq.y, tq.z], dtype=float)
    _plausible(np.concatenate([force, torque]), "wrench")
    return seconds(stamp_ns(msg.header.stamp)), FootWrench(force, torque)


def servo_error_msg(t: float, error: np.ndarray, torque: np.ndarray,
                    saturated: np.ndarray, *, joints: JointOrder | None = None) -> JointState:
    return joint_state_msg(t, error, np.where(saturated, 1.0, 0.0), torque, joints=joints)


def servo_error_from_msg(msg: JointState, *, joints: JointOrder | None = None
                         ) -> tuple[float, float, bool]:
    """(t, max |error|, any saturated)."""
    t, err, sat = joints_from_msg(msg, "servo/error", joints=joints)
    return t, float(np.max(np.abs(err))), bool(np.any(sat > 0.5))


# ---------------------------------------------------------------------------------- status
def status_msg(t: float, state: JudgeState, system_state: str, eq13: object | None,
               extra: dict[str, str] | None = None) -> DiagnosticArray:
    """Every flag and counter of the judge (Fig 5) as one DiagnosticStatus."""
    return status_msg_of(t, status_fields(state, system_state, eq13, extra))


def status_fields(state: JudgeState, system_state: str, eq13: object | None,
                  extra: dict[str, str] | None = None) -> dict[str, str]:
    """The status's key/values, as the judge stands now (the message can be built from them
    later: :func:`status_msg_of`)."""
    values = {
        "state": system_state,
        "trigger": state.trigger.value if state.trigger else "",
        "t_judge": "" if state.t_judge is None else repr(state.t_judge),
        "t_s": "" if state.t_s is None else repr(state.t_s),
        "aflag": str(int(state.aflag)),
        "sflag": str(int(state.sflag)),
        "epsilon_j": repr(state.epsilon_j),
    }
    for source, s in state.sources.items():
        values[f"{source.value}.eflag"] = str(int(s.eflag))
        values[f"{source.value}.count"] = str(s.count)
        values[f"{source.value}.jflag"] = str(int(s.jflag))
        values[f"{source.value}.value"] = repr(s.value)
    if eq13 is not None:
        values["eq13_lhs_m"] = repr(eq13.lhs)
        values["eq13_rhs_m"] = repr(eq13.rhs)
        values["eq13_v_y_mps"] = repr(eq13.v_y)
        values["eq13_satisfied"] = str(bool(eq13.satisfied))
    values.update(extra or {})
    return values


STATUS_NAME = "motion_suspension"  # the DiagnosticStatus of the judge
STATUS_HARDWARE_ID = "hrp2c"
HEALTH_NAME = "mujoco_bridge"  # the DiagnosticStatus of the bridge on /diagnostics


def status_level_message(values: dict[str, str]) -> tuple[bytes, str]:
    """(level, message) of the status of :func:`status_fields`: a warning once Sflag or any
    Jflag is up; the message is the state and its trigger."""
    warn = values["sflag"] == "1" or any(
        v == "1" for k, v in values.items() if k.endswith(".jflag"))
    trigger = values["trigger"]
    return (DiagnosticStatus.WARN if warn else DiagnosticStatus.OK,
            values["state"] + (f" ({trigger})" if trigger else ""))


def health_msg(t: float, values: dict[str, str]) -> DiagnosticArray:
    """``/diagnostics`` from the bridge (ROS's diagnostics topic), once a second of sim time:
    how the run keeps time (``values``: steps, late starts, late commands, sim and wall time,
    its process's memory), stamped with sim time ``t`` (s)."""
    status = DiagnosticStatus(
        level=DiagnosticStatus.OK, name=HEALTH_NAME, hardware_id=STATUS_HARDWARE_ID,
        message="running", values=[KeyValue(key=k, value=v) for k, v in values.items()])
    return DiagnosticArray(header=header(t, ""), status=[status])


def health_values(msg: DiagnosticArray) -> dict[str, str] | None:
    """The bridge's values of a ``/diagnostics`` message, None for another node's."""
    for status in msg.status:
        if status.name == HEALTH_NAME:
            return {kv.key: kv.value for kv in status.values}
    return None


def status_msg_of(t: float, values: dict[str, str]) -> DiagnosticArray:
    """The status message of :func:`status_fields` (its bytes: ``cdr.status_cdr``)."""
    level, message = status_level_message(values)
    status = DiagnosticStatus(
        level=level, name=STATUS_NAME, hardware_id=STATUS_HARDWARE_ID, message=message,
        values=[KeyValue(key=k, value=v) for k, v in values.items()],
    )
    return DiagnosticArray(header=header(t, ""), status=[status])


def status_values(msg: DiagnosticArray) -> dict[str, str]:
    for status in msg.status:
        if status.name == STATUS_NAME:
            return {kv.key: kv.value for kv in status.values}
    raise MessageError("status: no motion_suspension entry")


class ReleaseWatch:
    """The stops the operator released, read from the judge's statuses in stamp order: a
    status whose ``releases`` count went up closes the stop the status before it carried
    (trigger, t_judge, t_s); its stamp is the release's time. What the one-process loop's
    record holds as ``released_stops``, for a node graph or a bag, where only statuses come."""

    def __init__(self) -> None:
        self.released: list[dict] = []
        self._last: tuple[int, dict[str, str]] = (-1, {})

    def see(self, ns: int, values: dict[str, str]) -> bool:
        """A status stamped ``ns`` (one older than the last seen is ignored); True when it
        closed a stop (the last of :attr:`released`)."""
        last_ns, last = self._last
        if ns <= last_ns:
            return False
        closed = False
        count, before = values.get("releases", ""), last.get("releases", "")
        if last and count.isdigit() and before.isdigit() and int(count) > int(before):
            summary = judge_summary_from_status(last)
            self.released.append({"trigger": summary["trigger"], "t_judge": summary["t_judge"],
                                  "t_start": summary["t_start"], "t_release": ns / 1e9})
            closed = True
        self._last = (ns, values)
        return closed


def judge_summary_from_status(values: dict[str, str]) -> dict:
    """The judge's part of the result record from the last status (MessageError for a time or
    eq 13 field that is neither empty nor a number)."""
    def opt(key: str) -> float | None:
        v = values.get(key, "")
        if not v:
            return None
        try:
            return float(v)
        except ValueError as exc:
            raise MessageError(f"status: {key} = {v[:40]!r} is not a number") from exc

    out: dict = {
        "suspended": values.get("sflag") == "1",
        "trigger": values.get("trigger") or None,
        "t_judge": opt("t_judge"),
        "t_start": opt("t_s"),
        "state": values.get("state"),
    }
    if "t_e_s" in values:  # the T_e in use (a recording made before it was carried has none)
        out["t_e_s"] = opt("t_e_s")
    if values.get("releases", "").isdigit():  # stops released (a recording before: none)
        out["release_count"] = int(values["releases"])
    if values.get("stop_strategy"):  # the strategy in use (a live change shows)
        out["stop_strategy"] = values["stop_strategy"]
    if "eq13_lhs_m" in values:
        out.update(eq13_lhs_m=opt("eq13_lhs_m"), eq13_rhs_m=opt("eq13_rhs_m"),
                   eq13_v_y_mps=opt("eq13_v_y_mps"),
                   eq13_satisfied=values.get("eq13_satisfied") == "True")
    return out


# ---------------------------------------------------------------------------------- ground truth
def ground_truth_names(nq: int) -> list[str]:
    """The channel names of ``sim/ground_truth`` for a model of ``nq`` position coordinates."""
    names = [f"waist.{k}" for k in ("x", "y", "z", "qx", "qy", "qz", "qw")]
    names += [f"com.{k}" for k in ("x", "y", "z")]
    for side in SIDES:
        names += [f"{side}_sole.{k}" for k in ("x", "y", "z", "qx", "qy", "qz", "qw")]
    names += ["contact.right", "contact.left", "contact.other", "contact.disturbance"]
    names += [f"qpos.{i}" for i in range(nq)]
    return names


def _quat(rot: np.ndarray) -> list[float]:
    """(x, y, z, w) of a rotation matrix."""
    return list(quaternion_xyzw(np.asarray(rot, dtype=float)))


def _rot(xyzw: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    x, y, z, w = (float(v) for v in xyzw)
    q = pin.Quaternion(w, x, y, z)
    q.normalize()
    return q.toRotationMatrix()


def _floats(values: object) -> list[float]:
    """A vector as plain floats."""
    return np.asarray(values, dtype=float).ravel().tolist()


def ground_truth_values(truth: object) -> list[float]:
    """The channels of ``sim/ground_truth`` (named by ``ground_truth_names``) for a
    :class:`~hrp2_suspension.sim.plant.GroundTruth`: its message's positions and its bytes'."""
    # (tolist: the same floats as float() of each element, without a numpy scalar apiece)
    values = (_floats(truth.waist_pos) + _quat(truth.waist_rot) + _floats(truth.com))
    for side in SIDES:
        pos, rot = truth.soles[side]
        values += _floats(pos) + _quat(rot)
    values += [float("right" in truth.contacts), float("left" in truth.contacts),
               float(truth.other_contact), float(truth.disturbance_contact)]
    if truth.qpos is not None:
        values += _floats(truth.qpos)
    return values


def ground_truth_msg(truth: object) -> JointState:
    """``sim/ground_truth``: a :class:`~hrp2_suspension.sim.plant.GroundTruth` as channels
    (its bytes: ``cdr.ground_truth_cdr``)."""
    values = ground_truth_values(truth)
    nq = 0 if truth.qpos is None else len(truth.qpos)
    return JointState(header=header(truth.t, "world"), name=ground_truth_names(nq), position=values)


def ground_truth_from_msg(msg: JointState) -> object:
    from ..sim.plant import GroundTruth

    names = list(msg.name)
    values = np.asarray(msg.position, dtype=float)
    fixed = ground_truth_names(0)
    n = len(fixed)
    if len(names) != len(values) or names[:n] != fixed:
        raise MessageError("sim/ground_truth: unexpected channels")
    v = dict(zip(names, values, strict=True))

    def vec(prefix: str, keys: str) -> np.ndarray:
        return np.array([v[f"{prefix}.{k}"] for k in keys.split()])

    soles = {side: (vec(f"{side}_sole", "x y z"), _rot(vec(f"{side}_sole", "qx qy qz qw")))
             for side in SIDES}
    nq = len(names) - n
    return GroundTruth(
        t=seconds(stamp_ns(msg.header.stamp)),
        waist_pos=vec("waist", "x y z"), waist_rot=_rot(vec("waist", "qx qy qz qw")),
        com=vec("com", "x y z"), soles=soles,
        contacts={side for side in SIDES if v[f"contact.{side}"] > 0.5},
        other_contact=v["contact.other"] > 0.5,
        disturbance_contact=v["contact.disturbance"] > 0.5,
        qpos=values[n:] if nq else None,
    )
