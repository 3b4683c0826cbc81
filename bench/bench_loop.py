"""Benchmark of the one-process loop: real-time factor and microseconds per call of each block.

Run: ``make bench`` (both robots) or ``.venv/bin/python bench/bench_loop.py --robot jvrc1``.
Prints a markdown table (docs/performance.md). Each block is timed by wrapping its method with a
perf_counter accumulator, so the numbers include Python call overhead as the loop pays it.
Not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import mujoco

from hrp2_suspension.loop import ClosedLoop, RunSpec


def timed(obj: object, name: str, acc: dict, key: str) -> None:
    fn = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        acc[key][0] += time.perf_counter() - t0
        acc[key][1] += 1
        return out

    setattr(obj, name, wrapper)


def bare_physics_us(robot: str, steps: int = 5000) -> float:
    """mj_step alone on the same model, standing in half-sitting with zero torque."""
    loop = ClosedLoop(RunSpec(duration=1.0, noise=False, robot=robot))
    m, d = loop.hw.model, loop.hw.data
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--speed-kmh", type=float, default=1.35)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--robot", default="hrp2c", help="a shipped robot's name or a file")
    args = parser.parse_args()

    # untimed run first: the real-time factor without wrapper overhead
    loop = ClosedLoop(RunSpec(speed_kmh=args.speed_kmh, duration=args.duration,
                              robot=args.robot))
    result = loop.run()
    rtf = result["real_time_factor"]

    loop = ClosedLoop(RunSpec(speed_kmh=args.speed_kmh, duration=args.duration,
                              robot=args.robot))
    ik = "leg IK, one leg (" + ("closed form" if loop.robot.analytic_ik else "Newton") + ")"
    acc: dict[str, list[float]] = defaultdict(lambda: [0.0, 0])
    timed(loop.hw, "step", acc, "physics (mj_step + checks)")
    timed(loop.hw, "read_sensors", acc, "sensors + noise")
    timed(loop.servo, "step", acc, "joint servo (1 kHz)")
    timed(loop.kalman, "update", acc, "attitude Kalman filter (1 kHz)")
    timed(loop.stabilizer, "step", acc, "stabilizer (200 Hz)")
    timed(loop.pattern, "tick", acc, "pattern generator (200 Hz)")
    timed(loop.plant, "record", acc, "ground truth + metrics (200 Hz)")
    timed(loop.suspension, "step", acc, "motion suspension: judge (200 Hz)")
    timed(loop.slip_observer, "update", acc, "slip observer (200 Hz)")
    timed(loop.monitor, "check", acc, "sensor monitor (200 Hz)")
    timed(loop.robot, "_leg_ik", acc, ik)  # inside the blocks above: also counted there
    timed_result = loop.run()
    sim_ms = timed_result["sim_time_s"] * 1000.0
    bare = bare_physics_us(args.robot)

    print(f"robot {args.robot}, speed {args.speed_kmh} km/h, {args.duration} s simulated, "
          f"fell {result['fell']}")
    print(f"real-time factor (untimed run): {rtf:.2f}x")
    print(f"bare mj_step on this model: {bare:.1f} us per 1 ms step "
          f"({1000.0 / bare:.0f}x real time)")
    loop_us = 1000.0 / rtf
    print(f"whole loop: {loop_us:.1f} us per simulated ms = {bare / loop_us * 100:.0f} % of the "
          "speed of stepping the model alone")
    print()
    print("| block | us per call | calls per sim ms | us per sim ms |")
    print("|---|---:|---:|---:|")
    for key, (total, n) in acc.items():
        per_call = total / n * 1e6
        rate = n / sim_ms
        print(f"| {key} | {per_call:.1f} | {rate:.1f} | {per_call * rate:.1f} |")
    suspension_cost(args.robot)


def suspension_cost(robot: str, duration: float = 9.0) -> None:
    """The paper's argument (§2, §4.2): modifying the pattern costs far less than a second
    pattern generator. Times judge + suspension generator before and after t_s against the
    pattern generator's tick, in an operator-stop run."""
    loop = ClosedLoop(RunSpec(scenario="operator", speed_kmh=1.35, duration=duration,
                              robot=robot))
    system = loop.suspension
    step = system.step
    cost = {"judge only (before t_s)": [0.0, 0], "judge + suspension generator (after t_s)":
            [0.0, 0]}

    def wrapper(ref, inputs):
        key = ("judge only (before t_s)" if system.memorised is None
               else "judge + suspension generator (after t_s)")
        t0 = time.perf_counter()
        out = step(ref, inputs)
        cost[key][0] += time.perf_counter() - t0
        cost[key][1] += 1
        return out

    system.step = wrapper
    pg = [0.0, 0]
    tick = loop.pattern.tick

    def pg_wrapper():
        t0 = time.perf_counter()
        out = tick()
        pg[0] += time.perf_counter() - t0
        pg[1] += 1
        return out

    loop.pattern.tick = pg_wrapper
    loop.run()
    pg_us = pg[0] / pg[1] * 1e6
    print()
    print("| per 5 ms tick | us | share of the pattern generator |")
    print("|---|---:|---:|")
    print(f"| pattern generator (two-stage preview control) | {pg_us:.1f} | 100 % |")
    for key, (total, n) in cost.items():
        us = total / max(n, 1) * 1e6
        print(f"| {key} | {us:.1f} | {100 * us / pg_us:.0f} % |")


if __name__ == "__main__":
    main()
