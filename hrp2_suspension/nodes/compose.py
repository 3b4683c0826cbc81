"""Several nodes of the graph in one process and one executor (the graph's default for the
bridge and the servo, as ros2_control runs the hardware and its 1 kHz loop together).

``python -m hrp2_suspension.nodes.compose --node NAME --ros-args ... [--node NAME --ros-args
...]``: each ``--node`` section names a node and the ROS arguments of that node alone (its
``--params-file`` and ``-p`` values). With ``mujoco_bridge`` and ``joint_servo`` together the
bridge hands the servo each step's joints and takes its torque by a call
(:meth:`~hrp2_suspension.nodes.mujoco_bridge.MujocoBridgeNode.attach_servo`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from rclpy.node import Node

from .common import exit_process, run_nodes


def _node_classes() -> dict[str, type[Node]]:
    from .joint_servo import JointServoNode
    from .motion_suspension import MotionSuspensionNode
    from .mujoco_bridge import MujocoBridgeNode
    from .pattern_generator import PatternGeneratorNode
    from .stabilizer import StabilizerNode

    return {"mujoco_bridge": MujocoBridgeNode, "pattern_generator": PatternGeneratorNode,
            "motion_suspension": MotionSuspensionNode, "stabilizer": StabilizerNode,
            "joint_servo": JointServoNode}


def parse(argv: list[str]) -> list[tuple[str, list[str]]]:
    """``[--node NAME ARGS...]...`` -> [(NAME, ARGS)]; ValueError for anything else."""
    if not argv or argv[0] != "--node":
        raise ValueError("usage: compose --node NAME [--ros-args ...] [--node NAME ...]")
    sections: list[tuple[str, list[str]]] = []
    for word in argv:
        if word == "--node":
            sections.append(("", []))
        elif not sections[-1][0]:
            sections[-1] = (word, [])
        else:
            sections[-1][1].append(word)
    names = [name for name, _ in sections]
    if "" in names or len(set(names)) != len(names):
        raise ValueError(f"compose: each --node needs a name, once: {names}")
    return sections


def link(nodes: list[Node]) -> None:
    """Connect the nodes that share this process, as rclcpp's intra-process delivery would:
    what one of them gives another goes by a call, and on its topic still for everyone else.

    - the bridge and the servo: each step's joint sample to the servo, its torque back;
    - the 5 ms nodes: one subscription per sensor stream for all of them (the first one's,
      shared with the others); the pattern generator keeps time by those joint samples
      instead of /clock and hands each reference to the motion suspension node, which hands
      its output to the stabilizer, which hands back the measured ZMP (for the markers);
      without the motion suspension node, beside the bridge it keeps time by its steps;
    - the stabilizer's commands to the servo and the servo's errors to the judge;
    - realtime, the bridge beside 5 ms nodes: its sensor samples to them (one loop);
    - all five: the judge's outputs to the bridge (for the run log).
    """
    classes = _node_classes()

    def find(name: str) -> Node | None:
        return next((n for n in nodes if isinstance(n, classes[name])), None)

    bridge, servo = find("mujoco_bridge"), find("joint_servo")
    if bridge is not None and servo is not None:
        bridge.attach_servo(servo)
    pattern, suspension, stabilizer = (find("pattern_generator"), find("motion_suspension"),
                                       find("stabilizer"))
    listeners = [n for n in (suspension, stabilizer) if n is not None]
    for other in listeners[1:]:
        listeners[0].sensors.share(other.sensors)
    if pattern is not None and suspension is not None:
        suspension.refs.close()
        pattern.follow(suspension.sensors, suspension.on_references,
                       suspension.references_made)
    elif pattern is not None and bridge is not None:
        pattern.keep_time_by(bridge)
    if suspension is not None and stabilizer is not None:
        stabilizer.refs.close()
        suspension.hand_to = stabilizer.on_reference
        suspension.zmp_by_call = True  # the measured ZMP, for markers: no subscription
        stabilizer.zmp_to = suspension.take_zmp
    if servo is not None and stabilizer is not None:
        servo.destroy_subscription(servo.command_sub)
        stabilizer.command_to = servo.take_command
    if servo is not None and suspension is not None:
        suspension.destroy_subscription(suspension.servo_sub)
        servo.error_to = suspension.take_servo_error
    if None not in (bridge, servo, pattern, suspension, stabilizer):
        # all five: the bridge keeps the judge's outputs by calls; a command takes effect at
        # the step of its sensors, as in lockstep (no latency to absorb)
        bridge.attach_controllers()
        suspension.keep_to = bridge.keep
        servo.command_delay_ns = 0
    if bridge is not None and listeners:
        # the sensors by calls too, so each tick runs inside its step: four deliveries per
        # step through the executor were the hardware process's largest cost (docs/performance.md).
        # Lockstep steps go back to the executor once a tick; what another process sends
        # comes then
        bridge.hand_sensors_to(listeners[0].sensors)
    if bridge is not None and listeners and bridge.mode == "realtime":
        # realtime: what only others wait for goes out in the bridge's slack (a node's output
        # for the next node, when that is beside it, by call); what another process sends
        # comes between steps
        handed = {suspension: getattr(suspension, "hand_to", None),
                  stabilizer: getattr(stabilizer, "command_to", None),
                  servo: getattr(servo, "error_to", None)}
        for node, by_call in handed.items():
            if node is not None and by_call is not None:
                node.defer = bridge.defer
        if suspension is not None:  # its status and markers: no node waits for them
            suspension.slack = bridge.defer
        if pattern is not None and suspension is not None:
            # a reference is made realtime.reference_lead ticks ahead: it can wait a few steps
            # for the slack (defer_soon), not behind the rest of an overloaded loop's work
            pattern.defer = bridge.defer_soon


def main(argv: list[str] | None = None) -> None:
    try:
        sections = parse(sys.argv[1:] if argv is None else argv)
        classes = _node_classes()
        unknown = [name for name, _ in sections if name not in classes]
        if unknown:
            raise ValueError(f"compose: unknown node {unknown}; choose from {list(classes)}")
    except ValueError as exc:
        print(exc, file=sys.stderr)
        exit_process(2)
    factories: list[Callable[[], Node]] = [
        (lambda cls=classes[name], args=args: cls(cli_args=args)) for name, args in sections]
    exit_process(run_nodes(factories, link=link, init_args=[]))


if __name__ == "__main__":
    main()
