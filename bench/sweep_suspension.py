"""Sweep of the paper's experiments and the other emergencies (one process, 2 workers).

Run: ``.venv/bin/python bench/sweep_suspension.py [--quick] [--json out/sweep.json]``. Prints the
docs/results.md's table of the paper's experiments and the checks of the motion-suspension issue:
- operator stop at >= 10 instants spread over one gait cycle at 1.35 and 2.0 km/h;
- obstacle heights 0.8-1.5 cm and several positions under a landing foot at 1.35 km/h;
- impact at 2.8 km/h, slip, IMU fault, servo fault; walk 60 s x 5 seeds (no false suspension).
The checks: no run falls; every disturbance is suspended by its own source (EXPECTED_TRIGGER)
with at most one step after the judgement; no walk is suspended.
Not a test: it asserts nothing; it reports.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from pathlib import Path

from hrp2_suspension.core.gait import GaitParameters, GaitPlan, default_gait
from hrp2_suspension.loop import ClosedLoop, RunSpec
from hrp2_suspension.sim.scenarios import ScenarioOptions

# the judge's source each disturbance must be suspended by (its own)
EXPECTED_TRIGGER = {"operator": "operator", "obstacle": "posture", "impact": "impact",
                    "slip": "slip", "imu_fault": "sensor", "servo_fault": "servo"}
KEYS = (
    "scenario", "speed_kmh", "seed", "fell", "suspended", "trigger", "t_disturbance", "t_judge",
    "t_start", "t_stopped", "steps_after_judge", "stop_distance_m", "zmp_margin_min_m",
    "eq13_lhs_m", "eq13_rhs_m", "eq13_satisfied", "zmp_inside_ratio", "sim_time_s",
    "wall_time_s",
)


def run_one(job: dict) -> dict:
    options = ScenarioOptions(**job.get("options", {}))
    spec = RunSpec(scenario=job["scenario"], speed_kmh=job["speed_kmh"],
                   duration=job["duration"], seed=job.get("seed", 0), options=options)
    result = ClosedLoop(spec).run()
    out = {k: result.get(k) for k in KEYS}
    out["options"] = job.get("options", {})
    out["label"] = job.get("label", job["scenario"])
    return out


def plan(speed_kmh: float) -> GaitPlan:
    period, ratio = default_gait(speed_kmh)
    return GaitPlan(GaitParameters(speed=speed_kmh / 3.6, step_period=period, ds_ratio=ratio,
                                   stand_time=3.0, walk_until=60.0))


def jobs(quick: bool) -> list[dict]:
    out: list[dict] = []
    n_phase = 4 if quick else 10
    for v in (1.35, 2.0):
        p = plan(v)
        period = p.params.step_period
        t0 = p.params.stand_time + 2 * period  # a steady-state cycle
        for i in range(n_phase):
            t = t0 + 2 * period * i / n_phase  # one gait cycle = two steps
            out.append({"scenario": "operator", "speed_kmh": v, "duration": t + 3.5,
                        "options": {"stop_at": round(t, 3)}, "label": f"operator@{t:.3f}"})
    p = plan(1.35)
    heights = (0.008, 0.015) if quick else (0.008, 0.01, 0.012, 0.015)
    for h in heights:
        out.append({"scenario": "obstacle", "speed_kmh": 1.35, "duration": 9.0,
                    "options": {"obstacle_height": h}, "label": f"obstacle h={h}"})
    for k, dx in ((2, 0.0), (3, 0.07), (4, -0.05)) if not quick else ((3, 0.07),):
        x = float(p.steps[k].position[0] + dx)
        out.append({"scenario": "obstacle", "speed_kmh": 1.35, "duration": 10.0,
                    "options": {"obstacle_x": round(x, 3)}, "label": f"obstacle x={x:.2f}"})
    out.append({"scenario": "impact", "speed_kmh": 2.8, "duration": 9.0})
    out.append({"scenario": "slip", "speed_kmh": 1.35, "duration": 9.0})
    out.append({"scenario": "imu_fault", "speed_kmh": 1.35, "duration": 9.0})
    out.append({"scenario": "servo_fault", "speed_kmh": 1.35, "duration": 9.0})
    seeds = range(2) if quick else range(5)
    for seed in seeds:
        out.append({"scenario": "walk", "speed_kmh": 1.35, "duration": 20.0 if quick else 60.0,
                    "seed": seed, "label": f"walk seed {seed}"})
    out.append({"scenario": "walk", "speed_kmh": 2.8, "duration": 10.0, "label": "walk 2.8"})
    return out


def fmt(v: object) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer runs (about 3 minutes)")
    parser.add_argument("--json", default="out/sweep.json")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    todo = jobs(args.quick)
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(run_one, todo, chunksize=1)
    wall = time.perf_counter() - t0
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    print(f"{len(results)} runs in {wall:.0f} s")
    print("| run | km/h | trigger | t_judge | t_s | steps after judge | stop distance | "
          "min ZMP margin | eq 13 lhs <= rhs | fell | suspended |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        eq = (f"{fmt(r['eq13_lhs_m'])} <= {fmt(r['eq13_rhs_m'])}: {r['eq13_satisfied']}"
              if r["eq13_lhs_m"] is not None else "-")
        print(f"| {r['label']} | {r['speed_kmh']} | {fmt(r['trigger'])} | {fmt(r['t_judge'])} | "
              f"{fmt(r['t_start'])} | {fmt(r['steps_after_judge'])} | "
              f"{fmt(r['stop_distance_m'])} | {fmt(r['zmp_margin_min_m'])} | {eq} | "
              f"{r['fell']} | {r['suspended']} |")
    bad = [r["label"] for r in results if r["fell"]]
    bad += [r["label"] for r in results if r["scenario"] != "walk"
            and (not r["suspended"] or (r["steps_after_judge"] or 0) > 1
                 or r["trigger"] != EXPECTED_TRIGGER[r["scenario"]])]
    bad += [r["label"] for r in results if r["scenario"] == "walk" and r["suspended"]]
    print("all checks hold" if not bad else f"checks failed: {bad}")


if __name__ == "__main__":
    main()
