"""A long realtime run: memory and timing minute by minute (docs/performance.md, "Long runs").

Starts ``hrp2-suspension bringup --mode realtime`` (its own ROS_DOMAIN_ID, the loopback DDS
profile), reads the bridge's ``/diagnostics`` (steps, late starts, late commands, sim and wall
time) and every node process's resident memory from /proc, and prints a row each minute: the
RSS of each process, the steps started late and the commands late in that minute, the stolen
CPU time, sim/wall. ``--stops N`` has the operator stop the robot N times at random instants
(seeded) and release it ``--release-after`` s after it is at rest, through the services; each
release's first 2 s are watched for a judgement. At the end: each process's growth after the
first minute, and the totals; ``--json`` writes every row. Not a test: it asserts nothing.

Run: ``.venv/bin/python bench/bench_soak.py --minutes 60 [--processes separate] [--stops 20]``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hrp2_suspension.graph import close_session, ros_session
from hrp2_suspension.lifecycle import node_pids, resident_mb, stop_signals
from hrp2_suspension.ros_env import default_ros_env

MINUTE_S = 60.0
END_WAIT_S = 60.0  # for the run to end by itself after the soak's last minute
AFTER_RELEASE_S = 2.0  # a judgement this soon after a release is a false one


def process_name(pid: int) -> str:
    """The node(s) a process runs: its module, or the composed nodes."""
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return str(pid)
    words = [a.decode(errors="replace") for a in args]
    nodes = [words[i + 1] for i, w in enumerate(words[:-1]) if w == "--node"]
    if nodes:
        return "+".join(nodes)
    module = next((w for w in words if w.startswith("hrp2_suspension.nodes.")), str(pid))
    return module.rsplit(".", 1)[-1]


class Operator:
    """The operator of ``--stops``, through the services: a stop at each of the given sim
    instants, a release ``release_after`` s after the robot is at rest (the run's own
    :class:`~hrp2_suspension.sim.scenarios.StopAndGo` decides when), and a watch on the 2 s
    after each release for a judgement."""

    def __init__(self, node: object, stops: list[float], release_after: float) -> None:
        from std_srvs.srv import Trigger

        from hrp2_suspension.sim.scenarios import StopAndGo
        from hrp2_suspension.wire import topics

        self.trigger = Trigger
        self.clients = {"stop": node.create_client(Trigger, topics.SUSPEND_SERVICE),
                        "release": node.create_client(Trigger, topics.RELEASE_SERVICE)}
        self.plan = StopAndGo(release_after, None, stops_at=stops)
        self.released_at: float | None = None
        self.walking_since: float | None = None  # walking again after the last release
        self.calls: list[tuple[str, float, object]] = []  # (kind, sim t, future)
        self.events: list[dict] = []  # each stop: asked, judged, released, false judgements

    def on_status(self, t: float, values: dict[str, str]) -> None:
        state = values["state"]
        if self.released_at is not None:  # the release acts 0.1 s on: watch from then
            if state == "walking":
                self.walking_since = self.walking_since or t
            elif (self.walking_since is not None and t - self.walking_since <= AFTER_RELEASE_S
                  and values.get("trigger")):
                self.events[-1]["false_judgement_after_release"] = values["trigger"]
        if state == "stopped" and self.events and "judged_s" not in self.events[-1]:
            self.events[-1].update(judged_s=float(values.get("t_judge") or "nan"),
                                   trigger=values.get("trigger"))
        action = self.plan.action(t, state)
        if action is None:
            return
        self.calls.append((action, t, self.clients[action].call_async(self.trigger.Request())))
        if action == "stop":
            self.events.append({"asked_s": t})
        else:
            self.released_at, self.walking_since = t, None

    def answers(self) -> None:
        for kind, t, future in list(self.calls):
            if future.done():
                self.calls.remove((kind, t, future))
                answer = future.result()
                if kind == "release" and self.events:
                    self.events[-1].update(released_s=t, granted=bool(answer.success),
                                           release_answer=str(answer.message))


def folder_mb(path: Path, suffixes: tuple[str, ...] | None = None) -> float:
    """Megabytes of the files under ``path`` (those ending in one of ``suffixes``, if given)."""
    return sum(f.stat().st_size for f in path.rglob("*")
               if f.is_file() and (suffixes is None or f.name.endswith(suffixes))) / 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--processes", choices=("single", "composed", "separate"),
                        default="single")
    parser.add_argument("--speed-kmh", type=float, default=1.35)
    parser.add_argument("--stops", type=int, default=0,
                        help="operator stops at random instants, each released")
    parser.add_argument("--release-after", type=float, default=3.0,
                        help="s after rest that the operator releases the robot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", metavar="PATH", help="write every minute's row here")
    args = parser.parse_args()
    if args.minutes <= 0 or args.stops < 0 or args.release_after <= 0:
        parser.error("--minutes and --release-after must be positive, --stops >= 0")
    duration = args.minutes * MINUTE_S
    domain = 150 + os.getpid() % 50
    # the nodes' output, the ROS log files and the result record: measured, then removed
    work = Path(tempfile.mkdtemp(prefix="bench_soak_"))
    try:
        return _soak_in(args, duration, domain, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _soak_in(args: argparse.Namespace, duration: float, domain: int, work: Path) -> int:
    env = default_ros_env(domain_id=domain)
    env["ROS_LOG_DIR"] = str(work / "ros_log")
    result_path = work / "result.json"
    # the run ends by itself at the soak's end (the bridge then writes its record)
    cmd = [sys.executable, "-m", "hrp2_suspension.cli", "bringup", "--mode", "realtime",
           "--processes", args.processes, "--speed-kmh", str(args.speed_kmh),
           "--duration", str(duration), "--seed", str(args.seed),
           "--keep-logs", str(work / "logs"), "--json", str(result_path)]
    log_path = work / "bringup.log"
    with open(log_path, "w") as log_file:
        proc = subprocess.Popen(cmd, env=env, stdout=log_file, stderr=subprocess.STDOUT)
    rclpy, context, node, executor = ros_session(env, "hrp2_soak")
    from diagnostic_msgs.msg import DiagnosticArray

    from hrp2_suspension.wire import topics
    from hrp2_suspension.wire.convert import health_values, status_values

    health: dict[str, str] = {}

    def on_health(msg: DiagnosticArray) -> None:
        values = health_values(msg)
        if values is not None:
            health.clear()
            health.update(values)

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_health, 10)
    operator = None
    if args.stops:
        rng = random.Random(args.seed)
        # after the first minute, at least 15 s apart (a stop, its rest and release, a walk)
        span = max(duration - 2 * MINUTE_S, 1.0)
        stops = sorted(MINUTE_S + rng.uniform(0, span) for _ in range(args.stops))
        for i in range(1, len(stops)):
            stops[i] = max(stops[i], stops[i - 1] + 15.0)
        operator = Operator(node, stops, args.release_after)
        node.create_subscription(
            DiagnosticArray, topics.STATUS,
            lambda m: operator.on_status(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                                         status_values(m)), 50)
    rows: list[dict] = []
    start = time.monotonic()
    with stop_signals(raising=False) as stop:  # Ctrl-C / SIGTERM: the summary so far
        code = _soak(stop, executor, operator, proc, log_path, health, rows, domain, start,
                     duration)
    close_session(rclpy, context, node, executor)
    if code == 0:  # the run's last seconds (it started after the soak's clock did)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=END_WAIT_S)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    record = json.loads(result_path.read_text()) if result_path.is_file() else None
    # the nodes' output (their .log files) apart from the bridge's record and log window
    logs = {"nodes_output_mb": round(folder_mb(work / "logs", (".log", ".txt")), 3),
            "record_and_window_mb": round(folder_mb(work / "logs", (".json", ".pkl")), 3),
            "ros_log_mb": round(folder_mb(work / "ros_log"), 3)}
    return _summary(args, rows, operator, code, record, logs)


def _soak(stop: object, executor: object, operator: Operator | None, proc: subprocess.Popen,
          log_path: Path, health: dict[str, str], rows: list[dict], domain: int, start: float,
          duration: float) -> int:
    """The minute rows (into ``rows``) until ``duration`` or a stop; the exit code."""
    previous: dict[str, float] | None = None
    next_row = start + MINUTE_S
    code = 0
    shown = -1  # the second of the last progress line
    try:
        while time.monotonic() - start < duration and not stop.requested:
            executor.spin_once(timeout_sec=0.05)
            if operator is not None:
                operator.answers()
            if proc.poll() is not None:
                print(f"bringup ended early (exit {proc.returncode}):\n{log_path.read_text()}",
                      file=sys.stderr)
                code = 1
                break
            now = time.monotonic()
            if now >= next_row and health:
                next_row += MINUTE_S
                counts = {k: float(health[k]) for k in (
                    "sim_time_s", "wall_time_s", "physics_steps", "late_start_steps",
                    "command_ticks", "late_command_ticks", "cpu_steal_s", "resyncs",
                    "late_start_steps_in_seconds_with_steal")}
                rss = {process_name(p): resident_mb(p) for p in node_pids(domain)}
                row = {"minute": len(rows) + 1, **counts, "rss_mb": rss}
                rss_text = ", ".join(f"{k} {v:.0f} MB" for k, v in rss.items() if v)
                if previous is None:
                    print(f"\rminute {row['minute']:3d}: sim {counts['sim_time_s']:.0f} s, "
                          f"RSS {rss_text}" + " " * 10, flush=True)
                else:
                    d = {k: counts[k] - previous[k] for k in counts}
                    row.update(
                        late_steps=int(d["late_start_steps"]), steps=int(d["physics_steps"]),
                        # ... of them, those in seconds without stolen CPU: the loop's own
                        late_steps_unstolen=int(d["late_start_steps"]
                                                - d["late_start_steps_in_seconds_with_steal"]),
                        late_commands=int(d["late_command_ticks"]),
                        commands=int(d["command_ticks"]), stolen_s=round(d["cpu_steal_s"], 2),
                        sim_per_wall=d["sim_time_s"] / d["wall_time_s"] if d["wall_time_s"]
                        else None)
                    print(f"\rminute {row['minute']:3d}: sim/wall {row['sim_per_wall']:.4f}, "
                          f"late steps {row['late_steps']} of {row['steps']} "
                          f"({row['late_steps_unstolen']} outside stolen seconds), late commands "
                          f"{row['late_commands']} of {row['commands']}, stolen "
                          f"{row['stolen_s']} s, RSS {rss_text}", flush=True)
                previous = counts
                rows.append(row)
            elif int(now - start) % 10 == 0 and int(now - start) != shown:
                shown = int(now - start)
                left = duration - (now - start)
                print(f"\r  soak: {now - start:6.0f} s of {duration:.0f} s ({left:.0f} s left)",
                      end="", file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        code = 130
    if stop.requested:
        code = 130
    return code


def _summary(args: argparse.Namespace, rows: list[dict], operator: Operator | None,
             code: int, record: dict | None, logs: dict[str, float]) -> int:
    print(file=sys.stderr)
    summary: dict = {"minutes": len(rows), "processes": args.processes,
                     "speed_kmh": args.speed_kmh, **logs}
    if record is None:
        print("no result record: the run did not reach its end", file=sys.stderr)
        code = code or 1
    else:
        released = record.get("released_stops", [])
        counted = [r["steps_after_judge"] for r in released
                   if r.get("steps_after_judge") is not None]
        summary.update(
            fell=record["fell"], distance_m=record["distance_m"], steps=record["steps"],
            releases=record.get("release_count", len(released)),
            refused_releases=len(record.get("refused_releases", [])),
            max_steps_after_judge=max(counted + [record.get("steps_after_judge") or 0]),
            # stops whose steps the bridge could not count (none while its window held them)
            uncounted_stops=len(released) - len(counted))
    if len(rows) >= 2:
        first, last = rows[0], rows[-1]
        summary["rss_growth_after_minute_1_mb"] = {
            k: round(last["rss_mb"][k] - v, 1) for k, v in first["rss_mb"].items()
            if v and last["rss_mb"].get(k)}
        summary["worst_minute_late_step_ratio"] = max(
            r["late_steps"] / max(r["steps"], 1) for r in rows[1:])
        summary["worst_minute_late_step_ratio_outside_stolen_seconds"] = max(
            r["late_steps_unstolen"] / max(r["steps"], 1) for r in rows[1:])
        summary["sim_per_wall_over_the_run"] = (
            (last["sim_time_s"] - first["sim_time_s"])
            / max(last["wall_time_s"] - first["wall_time_s"], 1e-9))
        summary["resyncs"] = int(last["resyncs"])
    print(json.dumps(summary, indent=2))
    if operator is not None:
        summary["stops"] = operator.events
        print(f"{sum(1 for e in operator.events if e.get('granted'))} of {len(operator.events)} "
              "stops released; false judgements after a release: "
              f"{sum(1 for e in operator.events if 'false_judgement_after_release' in e)}")
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "rows": rows}, indent=2))
    return code


if __name__ == "__main__":
    sys.exit(main())
