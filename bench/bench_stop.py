"""Stopping stops everything: N bringups, each stopped at a random instant by SIGINT or SIGTERM.

Run: ``.venv/bin/python bench/bench_stop.py [--runs 20] [--latest 20] [--seed 0]
[--processes separate]``. Each run starts ``hrp2-suspension bringup`` (lockstep, in
``--processes``' layout, its own ROS domain, SIGINT restored to its default in the child
whatever this shell passed on), waits a random 0.2 s to ``--latest`` s (from
inside the node imports to walking), sends the signal and measures until bringup has exited
*and* no node process of its domain is left. Prints one row per run and the worst time; the
goal is every child gone within 5 s, every time. Not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hrp2_suspension.lifecycle import node_pids
from hrp2_suspension.ros_env import default_ros_env

GOAL_S = 5.0


def one_run(i: int, delay: float, sig: signal.Signals, domain: int, log: Path,
            processes: str) -> dict:
    env = default_ros_env(domain_id=domain)
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "hrp2_suspension.cli", "bringup", "--duration", "120",
             "--processes", processes],
            env=env, stdout=out, stderr=subprocess.STDOUT,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(delay)
    text = log.read_text(errors="replace")
    stage = ("walking" if "graph connected" in text else
             "starting nodes" if "[bringup] pids" in text else "importing")
    nodes_before = len(node_pids(domain))
    t0 = time.monotonic()
    proc.send_signal(sig)
    try:
        code = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
    while node_pids(domain) and time.monotonic() - t0 < 60:
        time.sleep(0.02)
    left = node_pids(domain)
    return {"run": i, "signal": sig.name, "after_s": delay, "stage": stage,
            "nodes": nodes_before, "stopped_s": time.monotonic() - t0, "exit": code,
            "left": len(left)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--latest", type=float, default=20.0,
                        help="latest instant of the signal after the start, s")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--domain", type=int, default=61)
    parser.add_argument("--processes", default="single",
                        help="bringup's process layout (single, composed, separate: five)")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    rows = []
    with tempfile.TemporaryDirectory(prefix="hrp2_bench_stop_") as tmp:
        for i in range(args.runs):
            sig = rng.choice((signal.SIGINT, signal.SIGTERM))
            delay = rng.uniform(0.2, args.latest)
            row = one_run(i, delay, sig, args.domain, Path(tmp) / f"run{i}.log",
                          args.processes)
            rows.append(row)
            print(f"[{i + 1}/{args.runs}] {row['signal']} after {row['after_s']:.1f} s "
                  f"({row['stage']}, {row['nodes']} node processes): all gone in "
                  f"{row['stopped_s']:.2f} s, exit {row['exit']}, {row['left']} left",
                  file=sys.stderr, flush=True)
    worst = max(r["stopped_s"] for r in rows)
    bad = [r for r in rows if r["stopped_s"] > GOAL_S or r["left"] or r["exit"] != 0]
    print("| run | signal | after, s | stage | node processes up | all gone in, s | exit | left |")
    print("|---:|---|---:|---|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['run']} | {r['signal']} | {r['after_s']:.1f} | {r['stage']} | {r['nodes']} "
              f"| {r['stopped_s']:.2f} | {r['exit']} | {r['left']} |")
    print(f"{len(rows)} stops, worst {worst:.2f} s (goal {GOAL_S:.0f} s); "
          + ("every child gone every time" if not bad else f"{len(bad)} runs missed the goal"))


if __name__ == "__main__":
    main()
