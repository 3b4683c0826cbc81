"""Benchmark of the node graph (five processes on this machine).

Run: ``.venv/bin/python bench/bench_graph.py [--lockstep-s 10] [--realtime-s 60]``. Reports:
- lockstep real-time factor (goal >= 1.0);
- bridge -> servo -> bridge round trip (bridge publishes a step's sensors until that step's
  effort command arrives), all steps and the 5 ms control ticks (which wait for the whole
  Pattern Generator -> Motion Suspension -> Stabilizer -> Servo chain);
- realtime mode: share of the 1 ms servo deadlines missed over the run (goal < 0.1 %).
Not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse

from hrp2_suspension.graph import run_graph
from hrp2_suspension.spec import RunSpec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--lockstep-s", type=float, default=10.0)
    parser.add_argument("--realtime-s", type=float, default=60.0)
    args = parser.parse_args()
    lock = run_graph(RunSpec(scenario="walk", speed_kmh=1.35, duration=args.lockstep_s),
                     "lockstep")
    rt = lock.get("bridge_servo_bridge_ms", {})
    print("| graph measure | value |")
    print("|---|---:|")
    print(f"| lockstep real-time factor ({args.lockstep_s:.0f} s walk) | "
          f"{lock['real_time_factor']:.2f} |")
    print(f"| bridge -> servo -> bridge, every step: median / p99 | "
          f"{rt.get('median', float('nan')):.2f} / {rt.get('p99', float('nan')):.2f} ms |")
    print(f"| same on 5 ms ticks (sensors -> pattern -> suspension -> stabilizer -> servo): "
          f"median / p99 | {rt.get('tick_median', float('nan')):.2f} / "
          f"{rt.get('tick_p99', float('nan')):.2f} ms |")
    if args.realtime_s > 0:
        real = run_graph(RunSpec(scenario="walk", speed_kmh=1.35, duration=args.realtime_s),
                         "realtime")
        print(f"| realtime mode, {args.realtime_s:.0f} s: 1 ms deadlines missed | "
              f"{100 * real['deadline_miss_ratio']:.2f} % ({real['deadline_misses']}) |")
        print(f"| realtime mode: fell | {real['fell']} (at {real['t_fall']}) |")


if __name__ == "__main__":
    main()
