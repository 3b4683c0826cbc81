"""Speed of every wiring on this machine, in one run: docs/performance.md, "The node graph".

Run: ``.venv/bin/python bench/bench_graph.py [--quick] [--json out/bench_graph.json]``.
- realtime mode (the bridge on the wall clock), walk at 1.35 and 2.8 km/h, ``--seeds`` seeds of
  ``--realtime-s`` s each: fell, physics steps started > 1 ms late or without the servo's
  torque, 5 ms ticks whose joint command came more than one tick late, sim time / wall time,
  each process's share of a core (``--processes separate``: per node; ``--realtime-priority``
  gives every node that SCHED_FIFO priority, as config/realtime.yaml does);
- lockstep real-time factor of a ``--lockstep-s`` s walk in each process layout (single, the
  default; composed; separate);
- the one-process loop's real-time factor and a bare ``mj_step`` loop's, measured here too
  (the share says how much of the machine the controllers leave to the physics);
- after each realtime run, ``--host-s`` s of ``bench/bench_host.py`` (a 1 kHz loop with the
  realtime scheduling and nothing else, each step a fixed amount of computation fitted so that
  its median takes what the run's took, with a 5 ms tick and without: the record's
  ``step_duration_ms``): the late starts the machine itself gives a loop of that work in the
  same minutes; what the run has beyond them comes from its own work's variation.
Not a test: it asserts nothing. ``--quick``: 20 s of realtime, one seed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from hrp2_suspension.core.errors import GraphError
from hrp2_suspension.graph import run_graph
from hrp2_suspension.loop import ClosedLoop
from hrp2_suspension.spec import RunSpec


def bare_mj_step_rtf(seconds: float) -> float:
    """Real-time factor of MuJoCo stepping the model with zero control (no Python per step
    but the loop)."""
    import mujoco

    from hrp2_suspension.core.robot import model_path

    model = mujoco.MjModel.from_xml_path(str(model_path()))
    data = mujoco.MjData(model)
    n = int(seconds / model.opt.timestep)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return seconds / (time.perf_counter() - t0)


def host_loop(seconds: float, durations: dict[str, dict[str, float]]) -> dict:
    """``bench/bench_host.py`` for ``seconds`` s, in a process of its own (its SCHED_FIFO and
    CPU latency request end with it), its steps as busy as a realtime run's ``durations``
    (its record's ``step_duration_ms``: the median step with a tick and without)."""
    work_us = {kind: f"{1e3 * durations[kind]['median']:.0f}" for kind in ("tick", "other")}
    out = subprocess.run([sys.executable, str(Path(__file__).with_name("bench_host.py")),
                          "--duration", str(seconds), "--work-us", work_us["other"],
                          "--tick-work-us", work_us["tick"], "--json", "-"],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def pct(num: float, den: float) -> str:
    return f"{100.0 * num / den:.2f} %" if den else "-"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--realtime-s", type=float, default=60.0)
    parser.add_argument("--speeds", type=float, nargs="+", default=[1.35, 2.8])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--lockstep-s", type=float, default=10.0)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", metavar="PATH", help="write every run's figures here")
    parser.add_argument("--processes", default="single",
                        help="process layout of the realtime runs (graph.LAYOUTS)")
    parser.add_argument("--realtime-priority", type=int, default=0,
                        help="every node's realtime_priority in the realtime runs (config/"
                             "realtime.yaml gives 80 to nodes started by hand; 0: the normal "
                             "scheduler)")
    parser.add_argument("--host-s", type=float, default=10.0,
                        help="s of bench_host.py after each realtime run (0: none)")
    args = parser.parse_args()
    if args.quick:
        args.realtime_s, args.seeds = 20.0, 1
    from hrp2_suspension.params.table import NODES

    priority = ({n: {"realtime_priority": str(args.realtime_priority)} for n in NODES}
                if args.realtime_priority else None)
    runs: list[tuple[str, dict]] = []
    todo = len(args.speeds) * args.seeds + 4
    done = 0

    def progress(what: str) -> None:
        nonlocal done
        done += 1
        print(f"[{done}/{todo}] {what}", file=sys.stderr, flush=True)

    hosts: list[dict] = []
    failed: list[tuple[str, str]] = []  # (row, why): printed in the table, exit status 1

    def attempt(label: str, run: Callable[[], dict]) -> dict | None:
        """One row's run; a run that fails is reported, and the bench goes on."""
        try:
            return run()
        except GraphError as exc:
            failed.append((label, str(exc)))
            print(f"{label}: FAILED\n{exc}", file=sys.stderr, flush=True)
            return None

    for speed in args.speeds:
        for seed in range(args.seeds):
            label = f"realtime {speed} km/h seed {seed}"
            r = attempt(label, lambda speed=speed, seed=seed: run_graph(RunSpec(
                scenario="walk", speed_kmh=speed, duration=args.realtime_s, seed=seed),
                "realtime", layout=args.processes, node_params=priority))
            if r is None:
                progress(f"{label}: failed")
                continue
            runs.append((label, r))
            if args.host_s > 0:
                hosts.append(host_loop(args.host_s, r["step_duration_ms"]))
            progress(f"realtime walk {speed} km/h seed {seed}: fell {r['fell']}, "
                     f"{r['deadline_misses']} of {r['physics_steps']} steps late")
    lock = {}
    for layout in ("single", "composed", "separate"):
        r = attempt(f"lockstep {layout}", lambda layout=layout: run_graph(RunSpec(
            scenario="walk", speed_kmh=1.35, duration=args.lockstep_s), "lockstep",
            layout=layout))
        if r is not None:
            lock[layout] = r
        progress(f"lockstep {layout}: " + (f"{r['real_time_factor']:.2f}x" if r else "failed"))
    one = ClosedLoop(RunSpec(scenario="walk", speed_kmh=1.35, duration=args.lockstep_s)).run()
    bare = bare_mj_step_rtf(args.lockstep_s)
    progress(f"one process {one['real_time_factor']:.1f}x, bare mj_step {bare:.0f}x")

    print("| measure | value | goal |")
    print("|---|---:|---|")
    for label, r in runs:
        fell = f"fell at {r['t_fall']:.2f} s" if r["fell"] else "no fall"
        stop = (f"suspended by {r['trigger']} at {r['t_judge']:.2f} s" if r["suspended"]
                else "not suspended")
        print(f"| {label}, {args.realtime_s:.0f} s ({args.processes}"
              f"{f', SCHED_FIFO {args.realtime_priority}' if args.realtime_priority else ''}"
              f") | {fell}, {stop}, "
              f"{r['steps']} steps, "
              f"{r['distance_m']:.2f} m | no fall, not suspended, walking |")
    if runs:  # (none when every realtime row failed)
        steps = sum(r["physics_steps"] for _, r in runs)
        late = sum(r["deadline_misses"] for _, r in runs)
        ticks = sum(r.get("late_command_ticks", 0) for _, r in runs)
        n_ticks = steps // 5
        ratios = [r["real_time_factor"] for _, r in runs]
        print(f"| realtime: physics steps started > 1 ms late or without the servo's torque | "
              f"{pct(late, steps)} ({late} of {steps}) | < 0.1 % |")
        print(f"| realtime: 5 ms ticks whose command came > one tick late | "
              f"{pct(ticks, n_ticks)} ({ticks} of {n_ticks}) | < 1 % |")
        print(f"| realtime: sim time / wall time | {min(ratios):.3f} - {max(ratios):.3f} | "
              "1.00 +- 0.01 |")
        print(f"| realtime: re-syncs (> 0.1 s behind) | {sum(r['resyncs'] for _, r in runs)} | 0 |")
        # each process's share of one core while the runs went on (graph.CpuMeter)
        names = sorted({n for _, r in runs for n in r.get("process_cpu", {})})
        for name in names:
            shares = [r["process_cpu"][name] for _, r in runs if name in r.get("process_cpu", {})]
            print(f"| realtime: CPU of the process {name} (one core = 100 %) | "
                  f"{100 * min(shares):.0f} - {100 * max(shares):.0f} % | |")
        totals = [sum(r.get("process_cpu", {}).values()) for _, r in runs]
        print(f"| realtime: CPU of all its processes | {100 * min(totals):.0f} - "
              f"{100 * max(totals):.0f} % | <= 100 % |")
        for kind, label in (("tick", "with a 5 ms tick"), ("other", "without a tick")):
            d = [r["step_duration_ms"][kind] for _, r in runs]
            print(f"| realtime: each step's own work {label}, median (p99, max) | "
                  f"{min(x['median'] for x in d):.2f} - {max(x['median'] for x in d):.2f} ms "
                  f"({max(x['p99'] for x in d):.2f}, {max(x['max'] for x in d):.1f}) | |")
        stolen = sum(r.get("cpu_steal_s", 0.0) for _, r in runs)
        secs = sum(r.get("seconds_measured", 0) for _, r in runs)
        with_steal = sum(r.get("seconds_with_cpu_steal", 0) for _, r in runs)
        late_in = sum(r.get("late_start_steps_in_seconds_with_steal", 0) for _, r in runs)
        late_all = sum(r["late_start_steps"] for _, r in runs)
        print(f"| realtime: CPU time stolen by the hypervisor (both cores) | {stolen:.1f} s in "
              f"{with_steal} of {secs} s; {late_in} of the {late_all} late starts in those seconds"
              " | |")
        # the goal as far as this program, not the host, decides it (a "second" is 1000 steps)
        calm = (secs - with_steal) * 1000
        print(f"| realtime: steps started > 1 ms late in the seconds it took none | "
              f"{pct(late_all - late_in, calm)} ({late_all - late_in} of {calm}) | < 0.1 % |")
    if hosts:
        h_steps = sum(h["physics_steps"] for h in hosts)
        h_late = sum(h["late_start_steps"] for h in hosts)
        h_in = sum(h["late_start_steps_in_seconds_with_steal"] for h in hosts)
        h_secs = sum(h["seconds_measured"] for h in hosts)
        h_with = sum(h["seconds_with_cpu_steal"] for h in hosts)
        h_calm = (h_secs - h_with) * 1000
        tick_us = sorted(h["tick_work_us"] for h in hosts)
        other_us = sorted(h["work_us"] for h in hosts)
        h_tick = [h["step_duration_ms"]["tick"] for h in hosts]
        print(f"| the host alone after each run ({args.host_s:.0f} s of bench_host.py, its "
              f"steps' computation fitted to the run's medians, {tick_us[0]}-{tick_us[-1]} us "
              f"with a tick, {other_us[0]}-{other_us[-1]} us without; its own with a tick "
              f"{min(d['median'] for d in h_tick):.2f} - {max(d['median'] for d in h_tick):.2f}"
              f" ms, p99 {max(d['p99'] for d in h_tick):.2f}): steps started > 1 ms late | "
              f"{pct(h_late, h_steps)} ({h_late} of {h_steps}), worst "
              f"{max(h['worst_late_start_ms'] for h in hosts):.1f} ms; "
              f"{sum(h['cpu_steal_s'] for h in hosts):.1f} s stolen in {h_with} of {h_secs} s | "
              "|")
        print(f"| the host alone: in the seconds without stolen time | "
              f"{pct(h_late - h_in, h_calm)} ({h_late - h_in} of {h_calm}) | |")
    for layout, r in lock.items():
        print(f"| lockstep real-time factor, {args.lockstep_s:.0f} s walk ({layout}) | "
              f"{r['real_time_factor']:.2f} | >= 1.0 |")
    print(f"| one-process real-time factor, {args.lockstep_s:.0f} s walk | "
          f"{one['real_time_factor']:.1f} | >= 10 |")
    print(f"| bare mj_step loop real-time factor | {bare:.0f} | |")
    print(f"| one process / bare mj_step | {pct(one['real_time_factor'], bare)} | >= 15 % |")
    for label, why in failed:
        first = why.splitlines()[0] if why else ""
        print(f"| {label} | FAILED: {first} | |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(
            {"realtime": {k: dict(v) for k, v in runs}, "host_alone": hosts,
             "lockstep": {k: dict(v) for k, v in lock.items()}, "one_process": one,
             "failed": dict(failed),
             "bare_mj_step_rtf": bare}, indent=1,
            default=str) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
