"""Per-tick cost of what the one-process graph publishes and keeps, as messages and as bytes.

Run: ``.venv/bin/python bench/bench_messages.py [--rounds 7] [--calls 300]``. In this process,
on the project's loopback DDS setup and a domain of its own, with a publisher per topic and the
topic's lockstep QoS (no reader, as the judge's status in the single layout): each round times
``--calls`` ticks of the judge's status, the ground truth and the three reference parts the
bridge keeps for the run log, built as messages (``wire.convert``) against packed as bytes
(``wire.cdr``), and what a simulated millisecond asked before ``heard()`` read matched events
(eight ``get_subscription_count()`` calls). Prints the median and the spread of the rounds in
microseconds per tick. Not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import timeit

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from hrp2_suspension.graph import close_session, ros_session
from hrp2_suspension.loop import ClosedLoop, RunSpec
from hrp2_suspension.nodes.motion_suspension import KEPT_PARTS
from hrp2_suspension.ros_env import default_ros_env
from hrp2_suspension.wire import cdr, convert, topics
from hrp2_suspension.wire.qos import qos_for

KEPT = set(KEPT_PARTS)  # the reference parts the bridge keeps for the run log


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--calls", type=int, default=300)
    args = parser.parse_args()

    # a walk's state 4 s in: a reference of the walk, the truth and the judge's fields
    loop = ClosedLoop(RunSpec(speed_kmh=1.35, duration=4.0))
    loop.run()
    ref = loop.pattern.tick()
    truth, _ = loop.plant.take_truth(loop.hw.read_sensors())
    fields = convert.status_fields(loop.suspension.judge.state, "walking", None,
                                   {"references_missed": "0", "t_e_s": "0.3",
                                    "stop_strategy": "linear_deceleration"})

    session = ros_session(default_ros_env(domain_id=100 + os.getpid() % 100), "bench_messages")
    try:
        node = session[2]
        status = node.create_publisher(DiagnosticArray, topics.STATUS, qos_for(topics.STATUS))
        ground = node.create_publisher(JointState, topics.GROUND_TRUTH,
                                       qos_for(topics.GROUND_TRUTH))

        def as_messages() -> None:
            status.publish(convert.status_msg_of(ref.t, fields))
            ground.publish(convert.ground_truth_msg(truth))
            convert.references_to_msgs(ref, parts=KEPT)

        def as_bytes() -> None:
            status.publish(cdr.status_cdr(ref.t, fields))
            ground.publish(cdr.ground_truth_cdr(truth))
            cdr.references_cdr(ref, parts=KEPT)

        def asked() -> None:
            for _ in range(8):
                status.get_subscription_count()

        cases = {"status + ground truth + kept parts, messages": as_messages,
                 "status + ground truth + kept parts, bytes": as_bytes,
                 "8 x get_subscription_count()": asked}
        times: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.rounds):  # the cases in turn, round after round
            for name, call in cases.items():
                times[name].append(timeit.timeit(call, number=args.calls) / args.calls * 1e6)
    finally:
        close_session(*session)
    print("| per tick | median us | min - max us |")
    print("|---|---:|---|")
    for name, values in times.items():
        print(f"| {name} | {statistics.median(values):.1f} | "
              f"{min(values):.1f} - {max(values):.1f} |")


if __name__ == "__main__":
    main()
