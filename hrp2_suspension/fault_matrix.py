"""The fault matrix (``hrp2-suspension faults``): every injected fault at each speed, with what
the robot did, checked against what must be true:

* it did not fall, and no step applied zero torque to every joint while it stood;
* it was not suspended before the fault came (every later check would hold for nothing);
* a fault the judge can see was suspended by the expected source, at most one step after the
  judgement;
* a killed stabilizer or motion_suspension left the servo holding its last command, a killed
  servo switched the bridge to its damped hold;
* after a killed node every surviving node exited 0 (:func:`~hrp2_suspension.graph.run_graph`
  raises otherwise; the row then records the error and fails).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

from .core.servo_stop import STOP_LOG_MARK
from .sim.faults import FAULTS, KILL_FAULTS
from .spec import RunSpec, Settings

SPEEDS_KMH = (1.35, 2.8)
DURATION_S = 8.0  # the fault at 5.3 s (2.3 s into the walk) leaves 2.7 s to stop and rest


def expected_source(kind: str) -> str | None:
    return FAULTS[kind][2]


def check_row(row: dict) -> list[str]:
    """What is wrong with one outcome (empty: the row holds)."""
    problems = []
    if row.get("error"):
        return [f"run failed: {row['error'].splitlines()[0]}"]
    if row["fell"]:
        problems.append("fell")
    if row["zero_torque_steps"]:
        problems.append(f"{row['zero_torque_steps']} steps of zero torque on every joint")
    if (row["suspended"] and row.get("t_judge") is not None and row.get("fault_at_s") is not None
            and row["t_judge"] < row["fault_at_s"]):
        # whatever was checked next would hold for the wrong reason
        problems.append(f"suspended by {row['trigger']} at {row['t_judge']:.3f} s, before the "
                        f"fault at {row['fault_at_s']:.3f} s")
    want = row["expected_source"]
    if want is not None:
        if not row["suspended"]:
            problems.append(f"not suspended (expected source {want})")
        elif row["trigger"] != want:
            problems.append(f"suspended by {row['trigger']}, expected {want}")
        if row["steps_after_judge"] is not None and row["steps_after_judge"] > 1:
            problems.append(f"{row['steps_after_judge']} steps after the judgement")
    kind = row["fault"]
    if kind in ("kill_motion_suspension", "kill_stabilizer") and not row.get("servo_held"):
        problems.append("joint_servo did not stop by itself")
    if kind == "kill_joint_servo" and row.get("watchdog") != "damped_hold":
        problems.append("the bridge did not switch to its damped hold")
    return problems


def servo_held(result: dict) -> bool | None:
    """Whether the graph's joint_servo logged a stop of its own (None: no graph)."""
    node_logs = getattr(result, "node_logs", None)  # a GraphResult: the logs it read
    if node_logs:
        return STOP_LOG_MARK in node_logs.get("joint_servo", "")
    log_dir = result.get("graph_log_dir")  # logs kept in a folder
    if not log_dir:
        return None
    # joint_servo.log, or the log of the process it shares (mujoco_bridge+joint_servo.log)
    paths = [p for p in Path(log_dir).glob("*.log") if "joint_servo" in p.stem.split("+")]
    if not paths:
        return None
    return STOP_LOG_MARK in paths[0].read_text(errors="replace")


def outcome(kind: str, speed: float, wiring: str, result: dict | None, wall: float,
            error: str | None = None, mode: str = "lockstep") -> dict:
    """One row of the matrix from a run's result record."""
    r = result or {}
    row = {
        "fault": kind, "speed_kmh": speed, "wiring": wiring,
        "mode": "in-process" if wiring == "in-process" else mode,
        "expected_source": expected_source(kind),
        "fault_at_s": r.get("fault_at_s"),
        "suspended": r.get("suspended"), "trigger": r.get("trigger"),
        "t_judge": r.get("t_judge"), "t_start": r.get("t_start"),
        "steps_after_judge": r.get("steps_after_judge"), "fell": r.get("fell"),
        "state": r.get("state"), "killed": r.get("killed"),
        "watchdog": (r.get("watchdog") or {}).get("action"),
        "zero_torque_steps": r.get("zero_torque_steps", 0),
        "exit_codes": r.get("exit_codes"), "servo_held": servo_held(r),
        "wall_s": round(wall, 1), "error": error,
    }
    row["judge_delay_s"] = (round(row["t_judge"] - row["fault_at_s"], 4)
                            if row["t_judge"] is not None and row["fault_at_s"] is not None
                            else None)
    row["problems"] = check_row(row)
    row["ok"] = not row["problems"]
    return row


def run_one(kind: str, speed: float, wiring: str, duration: float = DURATION_S,
            seed: int = 0, fault_at: float | None = None, mode: str = "lockstep",
            settings: Settings | None = None, layout: str = "single",
            node_params: dict[str, dict[str, str]] | None = None,
            robot: str = "hrp2c") -> dict:
    """Run the walk with fault ``kind`` at ``speed`` km/h (at ``fault_at`` s, default the
    scenario's): ``graph`` (the five nodes, in ``mode``) or ``in-process`` (not for kill_*).
    ``settings`` (default: config/*.yaml's) only for the in-process wiring; ``layout`` and
    ``node_params`` for the graph (``run_graph``'s); ``robot``: a robot's name or file."""
    from .sim.scenarios import ScenarioOptions

    if settings is not None and (wiring == "graph" or kind in KILL_FAULTS):
        raise ValueError(f"{kind}: settings other than the YAML's only for the in-process wiring")

    spec = RunSpec(scenario="walk", speed_kmh=speed, duration=duration, seed=seed,
                   options=ScenarioOptions(fault=kind, fault_at=fault_at), robot=robot)
    wall0 = time.monotonic()
    try:
        if wiring == "graph" or kind in KILL_FAULTS:
            from .graph import run_graph

            result = run_graph(spec, mode, layout=layout, node_params=node_params)
            wiring = "graph"
        else:
            from .loop import ClosedLoop

            result = ClosedLoop(spec, settings).run()
            result.update(killed=None, watchdog=None, exit_codes=None)
    except Exception as exc:  # a failed row is recorded, not hidden; the command fails
        row = outcome(kind, speed, wiring, None, time.monotonic() - wall0,
                      f"{type(exc).__name__}: {exc}", mode)
        row["fault_at_s"] = fault_at
        return row
    return outcome(kind, speed, wiring, result, time.monotonic() - wall0, mode=mode)


def run_matrix(kinds: tuple[str, ...] = tuple(FAULTS), speeds: tuple[float, ...] = SPEEDS_KMH,
               wiring: str = "graph", duration: float = DURATION_S,
               on_row: Callable[[dict], None] | None = None,
               mode: str = "lockstep", layout: str = "single",
               node_params: dict[str, dict[str, str]] | None = None,
               robot: str = "hrp2c") -> list[dict]:
    rows = []
    for speed in speeds:
        for kind in kinds:
            row = run_one(kind, speed, wiring, duration, mode=mode, layout=layout,
                          node_params=node_params, robot=robot)
            row["processes"] = layout
            rows.append(row)
            if on_row is not None:
                on_row(row)
    return rows


def _cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def markdown(rows: list[dict]) -> str:
    """The matrix as a Markdown table (docs/faults.md, "The fault matrix")."""
    head = ("fault", "km/h", "wiring / mode", "expected", "suspended", "source",
            "judged after fault, s", "steps after judge", "fell", "killed / watchdogs", "holds")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        extra = " / ".join(v for v in (r["killed"] and f"killed {r['killed']}", r["watchdog"],
                                       r.get("servo_held") and "servo's own stop")
                           if v) or "-"
        lines.append("| " + " | ".join(_cell(v) for v in (
            r["fault"], r["speed_kmh"],
            r["wiring"] if r["wiring"] == "in-process" else f"graph, {r.get('mode', 'lockstep')}",
            r["expected_source"], r["suspended"],
            r["trigger"], r["judge_delay_s"], r["steps_after_judge"], r["fell"], extra,
            "yes" if r["ok"] else "NO: " + "; ".join(r["problems"]))) + " |")
    return "\n".join(lines)


def write(rows: list[dict], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"rows": rows, "all_ok": all(r["ok"] for r in rows)},
                               indent=2) + "\n")


def main_rows(kinds: tuple[str, ...], speeds: tuple[float, ...], wiring: str,
              duration: float, json_path: Path | None, plot_path: Path | None = None,
              mode: str = "lockstep", layout: str = "single",
              node_params: dict[str, dict[str, str]] | None = None,
              robot: str = "hrp2c") -> int:
    """Run, print each row as it comes and the table at the end; 0 when every row holds."""
    def show(row: dict) -> None:
        print(f"[faults] {row['fault']} at {row['speed_kmh']} km/h ({row['mode']}): "
              f"{'ok' if row['ok'] else 'FAILED: ' + '; '.join(row['problems'])} "
              f"({row['wall_s']} s)", file=sys.stderr, flush=True)

    rows = run_matrix(kinds, speeds, wiring, duration, show, mode, layout, node_params, robot)
    if json_path is not None:
        write(rows, json_path)
    if plot_path is not None:
        from .plots import plot_fault_matrix

        plot_fault_matrix(rows, plot_path)
    print(markdown(rows))
    return 0 if all(r["ok"] for r in rows) else 1

