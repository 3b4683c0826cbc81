"""What this machine itself allows a 1 kHz loop: the realtime bridge's pacing with nothing else.

Run: ``.venv/bin/python bench/bench_host.py [--duration 30] [--work-us 300]
[--tick-work-us 800] [--json PATH]``.
A loop with the realtime node processes' scheduling (SCHED_FIFO at the hardware's priority
where permitted, idle CPUs polling: ``nodes.common``) sleeps until each 1 ms instant, busies
itself for ``--work-us`` (a stand-in for a step's work; ``--tick-work-us`` on every step that
carries a 5 ms controller tick, as a realtime record's ``step_duration_ms`` gives them: a fixed
amount of Python computation, fitted to take that long at the median, which time taken in the
middle of a step stretches as it stretches the controllers'; ``--spin``: spinning until the
time is up), and paces itself as the bridge does
(``mujoco_bridge.steps_due``): steps that start late run back to back, and 0.1 s behind
it re-syncs. It counts the steps started more than 1 ms late, beside the CPU time the
hypervisor stole in each second (``StealMeter``), as a realtime run's record does: late
starts here are the host's, not the controllers'. ``bench/bench_graph.py`` runs it beside its
realtime rows. Not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from hrp2_suspension.cli import step_durations_text
from hrp2_suspension.graph import REALTIME_CPU_LATENCY_US, REALTIME_PRIORITY
from hrp2_suspension.nodes.common import hold_cpu_latency, set_realtime_priority
from hrp2_suspension.sim.realtime import LATE_START_S, StealMeter, StepDurations, steps_due
from hrp2_suspension.spec import Settings

_SETTINGS = Settings()  # the periods every run starts from
PERIOD_S = _SETTINGS.physics_dt  # the physics step, s
STEPS_PER_TICK = round(_SETTINGS.pattern.dt / PERIOD_S)  # physics steps per controller tick


def work_unit() -> float:
    """A few microseconds of the kind of work the controllers do: Python float arithmetic,
    math calls and small objects made and dropped."""
    x = 0.0
    for i in range(40):
        v = [i * 0.01, x, 1.0]
        x = x * 0.5 + math.sin(v[0]) * v[2]
    return x


def unit_seconds(rounds: int = 30, units: int = 200) -> float:
    """The time of one :func:`work_unit` on this machine at its fastest (the least of
    ``rounds`` timings of ``units`` units each, so a busy moment does not lengthen it)."""
    best = math.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(units):
            work_unit()
        best = min(best, (time.perf_counter() - t0) / units)
    return best


WARMUP_S = 0.5  # s of steps per pass that fits the computation to the step times asked


def paced_loop(duration: float, work_s: float, tick_work_s: float | None = None,
               compute: bool = True) -> dict[str, float | int | str]:
    """Run the loop for ``duration`` s of steps, each busy for ``work_s`` (every
    STEPS_PER_TICK-th, the one that ends at a tick's instant as in the bridge, for
    ``tick_work_s`` if given); its figures, named as a realtime record's.

    ``compute``: the work is a fixed number of :func:`work_unit` calls, which time taken from
    the loop in the middle of a step (the hypervisor's, another thread's) stretches as it
    stretches the controllers' work; the number is fitted in two passes of WARMUP_S so that the
    median step takes what was asked, and the variation about it is then the machine's. Else
    the loop spins until the time is up (the wake-ups alone: a step's work never runs long)."""
    if tick_work_s is None:
        tick_work_s = work_s
    target = {"tick": tick_work_s, "other": work_s}
    units: dict[str, int] | None = None  # None: spin
    if compute:
        unit_s = unit_seconds()
        units = {kind: max(1, round(w / unit_s)) for kind, w in target.items()}
    # the bridge's process's scheduling in a realtime graph
    scheduling = set_realtime_priority(REALTIME_PRIORITY["mujoco_bridge"])
    fd, latency = hold_cpu_latency(REALTIME_CPU_LATENCY_US)
    try:
        for _ in range(2 if units is not None else 0):
            fit = _steps(WARMUP_S, target, units)["durations"].figures()
            units = {kind: max(1, round(n * 1e3 * target[kind] / fit[kind]["median"]))
                     for kind, n in units.items()}
        run = _steps(duration, target, units)
    finally:
        if fd is not None:
            os.close(fd)
    return {"physics_steps": run["steps"], "late_start_steps": run["late"],
            "resyncs": run["resyncs"], "worst_late_start_ms": round(run["worst"] * 1e3, 2),
            "work_us": round(work_s * 1e6), "tick_work_us": round(tick_work_s * 1e6),
            "work": (f"computation ({units['tick']} / {units['other']} units of "
                     f"{unit_s * 1e6:.2f} us at their fastest)" if units is not None else "spin"),
            "scheduling": f"{scheduling}; {latency}", **run["steal"].figures(),
            "step_duration_ms": run["durations"].figures()}


def _steps(duration: float, target: dict[str, float],
           units: dict[str, int] | None) -> dict[str, Any]:
    """``duration`` s of paced steps, each doing ``units[kind]`` work units (None: spinning
    for ``target[kind]`` s), kind "tick" on every step that ends at a tick's instant."""
    n = int(round(duration / PERIOD_S))
    steal = StealMeter(int(round(1.0 / PERIOD_S)))
    durations = StepDurations(STEPS_PER_TICK)
    late = resyncs = step = 0
    worst = 0.0
    wall0 = time.perf_counter() + PERIOD_S
    while step < n:
        wait = wall0 + step * PERIOD_S - time.perf_counter()
        if wait > 0.0:
            time.sleep(wait)
            continue  # due now (or still not: a wake-up before its time)
        due, resynced = steps_due(wall0, step, PERIOD_S)
        if resynced is not None:
            resyncs += 1
            wall0 = resynced
        for _ in range(due):
            start = time.perf_counter()
            lateness = start - (wall0 + step * PERIOD_S)
            worst = max(worst, lateness)
            late += lateness > LATE_START_S
            kind = "tick" if (step + 1) % STEPS_PER_TICK == 0 else "other"
            if units is not None:  # the step's work
                for _ in range(units[kind]):
                    work_unit()
            else:
                end = start + target[kind]
                while time.perf_counter() < end:
                    pass
            durations.add(step, time.perf_counter() - start)
            step += 1
            if step >= n:
                break
        steal.at_step(step, late)
    return {"steps": step, "late": late, "resyncs": resyncs, "worst": worst, "steal": steal,
            "durations": durations}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=30.0, help="seconds of steps")
    parser.add_argument("--work-us", type=float, default=300.0,
                        help="busy time per 1 ms step, us (0: the bare wake-ups)")
    parser.add_argument("--tick-work-us", type=float, default=None,
                        help="busy time of every step that carries a 5 ms tick, us "
                             "(default: --work-us)")
    parser.add_argument("--spin", action="store_true",
                        help="spin until each step's work time is up instead of computing")
    parser.add_argument("--json", metavar="PATH", help="write the figures here ('-': stdout)")
    args = parser.parse_args()
    if args.duration <= 0.0:
        parser.error(f"--duration must be > 0 s, got {args.duration}")
    if not 0.0 <= args.work_us < PERIOD_S * 1e6:
        parser.error(f"--work-us must be in [0, {PERIOD_S * 1e6:.0f}) us, got {args.work_us}")
    tick_us = args.work_us if args.tick_work_us is None else args.tick_work_us
    if not 0.0 <= tick_us < 2 * PERIOD_S * 1e6:
        parser.error(f"--tick-work-us must be in [0, {2 * PERIOD_S * 1e6:.0f}) us, got {tick_us}")
    figures = paced_loop(args.duration, args.work_us * 1e-6, tick_us * 1e-6,
                         compute=not args.spin)
    if args.json == "-":
        print(json.dumps(figures))
        return
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(figures, indent=1) + "\n")
    steps, late = figures["physics_steps"], figures["late_start_steps"]
    print(f"{steps} steps of 1 ms with {figures['work_us']} us of work each "
          f"({figures['tick_work_us']} us on a tick's; {figures['work']}) "
          f"({figures['scheduling']}): {late} started > 1 ms late "
          f"({100.0 * late / max(steps, 1):.3f} %), worst {figures['worst_late_start_ms']} ms, "
          f"{figures['resyncs']} re-syncs; {figures['cpu_steal_s']:.2f} s stolen in "
          f"{figures['seconds_with_cpu_steal']} of {figures['seconds_measured']} s, "
          f"{figures['late_start_steps_in_seconds_with_steal']} of the late starts in those; "
          f"each step {step_durations_text(figures['step_duration_ms'])}", file=sys.stdout)


if __name__ == "__main__":
    main()
