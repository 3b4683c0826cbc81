"""Every sensor and reference fault at instants spread over one gait cycle (one process,
2 workers): what the fault matrix's single fault time cannot show.

Run: ``.venv/bin/python bench/sweep_fault_phase.py [--speeds 1.35 2.8] [--faults ft_dead ...]
[--strategy capture_point --gate immediate] [--json PATH]``. Prints, per fault and speed, how
many of the runs held (no fall, suspended by the expected source, at most one step after the
judgement) and the fault times that did not. The stop is config/*.yaml's (the paper's) unless
``--strategy`` / ``--gate`` name another.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from dataclasses import replace
from pathlib import Path

from hrp2_suspension import fault_matrix
from hrp2_suspension.core.gait import default_gait
from hrp2_suspension.core.suspension import GATES, STRATEGIES
from hrp2_suspension.params import settings_from_config
from hrp2_suspension.sim.faults import REFERENCE_FAULTS, SENSOR_FAULTS
from hrp2_suspension.spec import Settings

INSTANTS = 8  # fault times per gait cycle (two steps)
FAULTS_SWEPT = SENSOR_FAULTS + REFERENCE_FAULTS


def run_one(job: tuple[str, float, float, Settings]) -> dict:
    kind, speed, t, settings = job
    return fault_matrix.run_one(kind, speed, "in-process", duration=t + 3.0, fault_at=t,
                                settings=settings)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--speeds", type=float, nargs="+", default=[1.35, 2.8])
    parser.add_argument("--faults", nargs="+", choices=FAULTS_SWEPT, default=list(FAULTS_SWEPT))
    parser.add_argument("--strategy", choices=STRATEGIES, default=None)
    parser.add_argument("--gate", choices=GATES, default=None)
    parser.add_argument("--json", default="out/fault_phase.json")
    args = parser.parse_args()
    stop = {k: v for k, v in (("strategy", args.strategy), ("gate", args.gate)) if v}
    settings = settings_from_config()  # read once, not per run
    settings.suspension = replace(settings.suspension, **stop)
    jobs = []
    for speed in args.speeds:
        period, _ = default_gait(speed)
        cycle = 2.0 * period
        times = [round(5.3 + cycle * k / INSTANTS, 3) for k in range(INSTANTS)]
        jobs += [(kind, speed, t, settings) for kind in args.faults for t in times]
    with mp.Pool(2) as pool:
        rows = pool.map(run_one, jobs)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    print("| fault | km/h | runs held | fault times that failed (why) |")
    print("|---|---|---|---|")
    for speed in args.speeds:
        for kind in args.faults:
            mine = [r for r in rows if r["fault"] == kind and r["speed_kmh"] == speed]
            bad = [f"{r['fault_at_s']:.3f} ({'; '.join(r['problems'])})" for r in mine
                   if not r["ok"]]
            print(f"| {kind} | {speed:g} | {len(mine) - len(bad)} / {len(mine)} | "
                  f"{', '.join(bad) or '-'} |")


if __name__ == "__main__":
    main()
