"""Walking at several speeds and seeds (one process, 2 workers): docs/results.md's walking table.

Run: ``.venv/bin/python bench/sweep_walk.py [--json out/walk_sweep.json]``; faster walks with
``--speeds 3.0 3.3 3.6 [--seeds 0 1 2] [--duration 10]``. Reports distance
against commanded speed x walking time, ZMP inside ratio, tilt and false suspensions.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from pathlib import Path

from hrp2_suspension.loop import ClosedLoop, RunSpec

RUNS = (
    [(1.35, 20.0, s) for s in (0, 1, 2)]
    + [(v, 10.0, s) for v in (1.6, 2.0, 2.4) for s in (0, 1)]
    + [(2.8, 10.0, s) for s in (0, 1, 2)]
)


def run_one(job: tuple[float, float, int]) -> dict:
    v, duration, seed = job
    return ClosedLoop(RunSpec(scenario="walk", speed_kmh=v, duration=duration, seed=seed)).run()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", default="out/walk_sweep.json")
    parser.add_argument("--speeds", type=float, nargs="+", default=None,
                        help="instead of docs/results.md's runs: these speeds, km/h")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    runs = RUNS if args.speeds is None else [(v, args.duration, s) for v in args.speeds
                                             for s in args.seeds]
    with mp.get_context("spawn").Pool(2) as pool:
        results = pool.map(run_one, runs, chunksize=1)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    print("| km/h | s | seed | fell | distance / commanded | ZMP inside | max tilt | steps | "
          "suspended | real-time factor |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        ratio = r["distance_m"] / r["commanded_distance_m"]
        print(f"| {r['speed_kmh']} | {r['sim_time_s']:.0f} | {r['seed']} | {r['fell']} | "
              f"{r['distance_m']:.2f} / {r['commanded_distance_m']:.2f} m ({100 * ratio:.0f} %) | "
              f"{100 * r['zmp_inside_ratio']:.1f} % | {r['max_tilt_deg']:.1f} deg | "
              f"{r['steps']} | {r['suspended']} | {r['real_time_factor']:.1f} |")


if __name__ == "__main__":
    main()
