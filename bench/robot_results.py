"""The paper's experiments on one robot, in one process, as one markdown table.

Run: ``.venv/bin/python bench/robot_results.py --robot jvrc1`` (1-2 minutes on 2 cores;
``--json PATH`` keeps every run's record). Rows: 20 s walks at each ``--speeds``; the 1 cm
object at 1.35 km/h (Fig 8); operator stops at 8 instants of a gait cycle with the paper's stop
and with the capture-point stop; the in-process rows of the fault matrix at 1.35 km/h. Each
row says what held; a run that fails (a fall, a judgement on a plain walk, a stop later than
one step) is shown, not hidden. Not a test: nothing is asserted (docs/new-robot.md quotes it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from hrp2_suspension.core.errors import Hrp2Error
from hrp2_suspension.core.gait import default_gait
from hrp2_suspension.loop import ClosedLoop
from hrp2_suspension.sim.scenarios import ScenarioOptions
from hrp2_suspension.spec import RunSpec

INSTANTS = 8


def run(spec: RunSpec, settings: object = None) -> dict:
    """One run's record, or the error that stopped it (``error``)."""
    try:
        return ClosedLoop(spec, settings).run()
    except Hrp2Error as exc:  # a walk that cannot be planned or a leg out of reach
        return {"error": f"{type(exc).__name__}: {exc}"}


def _stops(records: list[dict]) -> str:
    if any("error" in r for r in records):
        return next(r["error"] for r in records if "error" in r)
    held = [r for r in records if not r["fell"] and r["suspended"]
            and r["steps_after_judge"] is not None and r["steps_after_judge"] <= 1]
    return (f"{len(held)} of {len(records)} stopped within one step without a fall "
            f"(steps after: {sorted({r['steps_after_judge'] for r in records})})")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robot", default="hrp2c")
    parser.add_argument("--speeds", default="1.35,2.0,2.5", help="walk speeds, km/h")
    parser.add_argument("--json", metavar="PATH", help="write every run's record here")
    args = parser.parse_args()
    robot = args.robot
    rows: list[tuple[str, str]] = []
    records: dict[str, object] = {}
    started = time.monotonic()

    def note(name: str, text: str) -> None:
        rows.append((name, text))
        print(f"[{time.monotonic() - started:5.0f} s] {name}: {text}", file=sys.stderr,
              flush=True)

    for speed in (float(v) for v in args.speeds.split(",")):
        r = run(RunSpec(speed_kmh=speed, duration=20.0, seed=1, robot=robot))
        records[f"walk_{speed:g}"] = r
        note(f"walk {speed:g} km/h, 20 s", r.get("error") or (
            f"fell {r['fell']}, {r['distance_m']:.2f} m of {r['commanded_distance_m']:.2f}, "
            f"{r['steps']} steps, ZMP inside {100 * r['zmp_inside_ratio']:.1f} %, judged "
            f"{r['trigger'] or 'never'}" + (f" at {r['t_judge']:.3f} s" if r["suspended"]
                                            else "")))
    r = run(RunSpec(scenario="obstacle", speed_kmh=1.35, duration=12.0, robot=robot))
    records["obstacle"] = r
    note("1 cm object, 1.35 km/h (Fig 8)", r.get("error") or (
        f"trigger {r['trigger']}, object at {r['t_disturbance']:.3f} s, judged at "
        f"{r['t_judge']:.3f} s, {r['steps_after_judge']} step after, fell {r['fell']}"
        if r["suspended"] else f"never judged, fell {r['fell']}"))
    period, _ = default_gait(1.35)
    for strategy, gate in (("linear_deceleration", "aflag"), ("capture_point", "immediate")):
        from dataclasses import replace

        from hrp2_suspension.params import robot_settings

        settings = robot_settings(robot)
        settings.suspension = replace(settings.suspension, strategy=strategy, gate=gate)
        stops = []
        for k in range(INSTANTS):
            t = round(4.6 + 2.0 * period * k / INSTANTS, 3)
            stops.append(run(RunSpec(scenario="operator", speed_kmh=1.35, duration=9.0,
                                     options=ScenarioOptions(stop_at=t), robot=robot),
                             settings))
        records[f"operator_{strategy}"] = stops
        note(f"operator stop at {INSTANTS} instants, 1.35 km/h, {strategy}/{gate}",
             _stops(stops))
    from hrp2_suspension.fault_matrix import run_matrix
    from hrp2_suspension.sim.faults import FAULTS, KILL_FAULTS

    kinds = tuple(k for k in FAULTS if k not in KILL_FAULTS)
    fault_rows = run_matrix(kinds, (1.35,), "in-process", robot=robot)
    records["faults"] = fault_rows
    failed = [r["fault"] for r in fault_rows if not r["ok"]]
    note(f"{len(kinds)} faults in one process, 1.35 km/h",
         f"{len(kinds) - len(failed)} of {len(kinds)} hold" + (f" (not: {failed})" if failed
                                                               else ""))
    print(f"| {robot}: experiment | result |")
    print("|---|---|")
    for name, text in rows:
        print(f"| {name} | {text} |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(records, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
