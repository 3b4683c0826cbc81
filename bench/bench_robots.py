"""The one-process loop's cost per simulated second of each robot, and their ratio.

Run: ``.venv/bin/python bench/bench_robots.py`` (part of ``make bench``). The robots' walks run
in turn, A B A B ... (``--pairs`` of them), each timed by the process's CPU time (what the
hypervisor steals from this shared machine is not counted), and the ratio is taken pair by
pair, so that a drift of the machine's speed cancels; the medians are printed as a markdown
table (docs/performance.md). Not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import statistics
import time

from hrp2_suspension.loop import ClosedLoop, RunSpec


def cost_us_per_sim_ms(robot: str, speed_kmh: float, duration: float) -> float:
    """CPU microseconds of one simulated millisecond of a walk (the loop's run alone)."""
    loop = ClosedLoop(RunSpec(speed_kmh=speed_kmh, duration=duration, seed=1, robot=robot))
    start = time.process_time()
    result = loop.run()
    if result["fell"]:
        raise SystemExit(f"{robot} fell at {result['t_fall']} s: no cost to compare")
    return (time.process_time() - start) / (result["sim_time_s"] * 1000.0) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robots", nargs=2, default=["hrp2c", "jvrc1"], metavar="ROBOT")
    parser.add_argument("--speed-kmh", type=float, default=1.35)
    parser.add_argument("--duration", type=float, default=6.0, help="simulated s per walk")
    parser.add_argument("--pairs", type=int, default=5)
    args = parser.parse_args()
    base, other = args.robots
    costs: dict[str, list[float]] = {base: [], other: []}
    ratios = []
    for k in range(args.pairs):
        for robot in (base, other):
            costs[robot].append(cost_us_per_sim_ms(robot, args.speed_kmh, args.duration))
        ratios.append(costs[other][-1] / costs[base][-1])
        print(f"pair {k + 1}/{args.pairs}: {base} {costs[base][-1]:.0f} us, {other} "
              f"{costs[other][-1]:.0f} us per simulated ms", flush=True)
    print()
    print(f"| robot | CPU us per simulated ms (median of {args.pairs}, min-max) |")
    print("|---|---|")
    for robot, values in costs.items():
        low, high = min(values), max(values)
        print(f"| {robot} | {statistics.median(values):.0f} ({low:.0f}-{high:.0f}) |")
    print(f"| {other} / {base} | {statistics.median(ratios):.2f} "
          f"({min(ratios):.2f}-{max(ratios):.2f}), pair by pair |")


if __name__ == "__main__":
    main()
