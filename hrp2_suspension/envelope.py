"""The stop envelope: where each stop strategy stops the robot, over speeds, disturbances and
instants in the gait cycle (``hrp2-suspension envelope``).

A cell is one one-process run: a walking speed, a disturbance (the operator's request, a 1 cm
object under a landing foot, a push on the waist) of some magnitude, at one of ``instants``
instants spread over a gait cycle (two steps) from 5.3 s, with one strategy and gate. For the
operator and the push the instant is when they act; for the object, which acts when a foot
lands on it, it is where along that landing it lies (from 0.1 m behind to 0.1 m ahead of the
sole's centre: heel strike to toe). A cell **holds** when the robot is suspended (not before the
disturbance came: a walk too fast to go unjudged is "judged first"), does not fall and lands at
most one step after the judgement.

Cells run in parallel in worker processes (this machine's cores by default) or, with
``cluster``, on a Dask cluster (``dask.distributed``, an address such as tcp://host:8786). Each
finished cell is appended to ``<json>.cells.jsonl`` at once, so an interrupted sweep resumes
from what it wrote; a run that raises (diverged physics, a speed the robot cannot walk) is a
failed cell with its reason, never a lost sweep.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from .core.errors import Hrp2Error

DISTURBANCES = ("operator", "obstacle", "push")
FIRST_INSTANT_S = 5.3  # the scenarios' default disturbance time (2.3 s into the walk)
SETTLE_S = 4.0  # s of run after the disturbance: the stop, and 1 s at rest to count it
OBSTACLE_SPAN_M = 0.1  # the object lies from this far behind to this far ahead of the sole
STRATEGIES = (("linear_deceleration", "aflag"), ("capture_point", "immediate"))


@dataclass(frozen=True)
class Cell:
    """One run of the envelope."""

    speed_kmh: float
    disturbance: str  # operator | obstacle | push
    magnitude: float  # obstacle height m, push impulse N s, 0 for the operator
    instant: int  # 0 .. instants - 1 over the gait cycle
    instants: int
    strategy: str
    gate: str
    push_direction: float = 0.0  # deg
    robot: str = "hrp2c"  # a shipped robot's name or a robot file's path

    @property
    def key(self) -> str:
        # the default robot's cells keep the keys of the sweeps made before robots had files
        return (f"{self.speed_kmh:g}|{self.disturbance}|{self.magnitude:g}|"
                f"{self.push_direction:g}|{self.instant}/{self.instants}|{self.strategy}|"
                f"{self.gate}" + ("" if self.robot == "hrp2c" else f"|{self.robot}"))


def grid(speeds: Iterable[float], disturbances: Iterable[tuple[str, float, float]],
         instants: int, strategies: Iterable[tuple[str, str]], robot: str = "hrp2c"
         ) -> list[Cell]:
    """Every combination; ``disturbances``: (kind, magnitude, push direction deg)."""
    if instants < 1:
        raise ValueError(f"instants must be >= 1, got {instants}")
    cells = []
    for speed in speeds:
        for kind, magnitude, direction in disturbances:
            if kind not in DISTURBANCES:
                raise ValueError(f"unknown disturbance {kind!r} ({', '.join(DISTURBANCES)})")
            for strategy, gate in strategies:
                cells += [Cell(float(speed), kind, float(magnitude), k, instants, strategy, gate,
                               float(direction), robot) for k in range(instants)]
    return cells


def _spec_and_settings(cell: Cell) -> tuple[Any, Any]:
    from .core.gait import default_gait
    from .params import settings_from_config
    from .sim.scenarios import ScenarioOptions
    from .spec import RunSpec

    period, _ = default_gait(cell.speed_kmh)
    phase = cell.instant / cell.instants
    t = round(FIRST_INSTANT_S + 2.0 * period * phase, 3)
    settings = settings_from_config(robot=cell.robot)
    settings.suspension = replace(settings.suspension, strategy=cell.strategy, gate=cell.gate)
    if cell.disturbance == "push":  # judged by the capture point too (beyond the paper)
        settings.judge = replace(settings.judge, capture_point_source=True)
    if cell.disturbance == "operator":
        options = ScenarioOptions(stop_at=t)
    elif cell.disturbance == "push":
        options = ScenarioOptions(push_at=t, push_impulse=cell.magnitude,
                                  push_direction=cell.push_direction)
    else:
        options = ScenarioOptions(obstacle_height=cell.magnitude)  # placed below
    spec = RunSpec(scenario=cell.disturbance, speed_kmh=cell.speed_kmh, duration=t + SETTLE_S,
                   options=options, robot=cell.robot)
    if cell.disturbance == "obstacle":
        from .run_setup import RunSetup

        setup = RunSetup.from_spec(spec, settings)
        base = setup.scenario.terrain[0].center[0]
        shift = OBSTACLE_SPAN_M * (2.0 * phase - 1.0)
        spec = replace(spec, duration=9.0, options=replace(options, obstacle_x=base + shift))
    return spec, settings


def run_cell(cell: Cell) -> dict:
    """The cell's row: the run's result record fields that matter here and ``holds``; a run
    that raised is a failed row with ``error``."""
    row: dict[str, Any] = {"key": cell.key, **asdict(cell)}
    start = time.perf_counter()
    try:
        from .loop import ClosedLoop

        spec, settings = _spec_and_settings(cell)
        row["t_event_s"] = (spec.options.stop_at if cell.disturbance == "operator" else
                            spec.options.push_at if cell.disturbance == "push" else
                            spec.options.obstacle_x)
        result = ClosedLoop(spec, settings).run()
    except Exception as exc:  # noqa: BLE001 - a failed cell keeps its reason, the sweep goes on
        kind = "refused" if isinstance(exc, Hrp2Error) else "crashed"
        row.update(holds=False, outcome=kind, error=f"{type(exc).__name__}: {exc}",
                   trace=traceback.format_exc(limit=3) if kind == "crashed" else None)
        row["wall_s"] = time.perf_counter() - start
        return row
    for key in ("suspended", "trigger", "fell", "fall_reason", "t_disturbance", "t_judge",
                "t_start", "steps_after_judge", "stop_distance_m", "t_stopped",
                "zmp_margin_min_m"):
        row[key] = result.get(key)
    wait = (result["t_start"] - result["t_judge"]
            if result.get("t_start") is not None and result.get("t_judge") is not None else None)
    row["t_s_minus_t_judge_s"] = wait
    row["holds"], row["outcome"] = classify(result)
    row["wall_s"] = time.perf_counter() - start
    return row


def classify(result: dict) -> tuple[bool, str]:
    """(holds, outcome) of a run's result record: ``held``; ``fell``; ``judged first`` (the
    walk was judged before its disturbance came: too fast to walk unjudged, no stop of the
    disturbance was tested); ``not judged``; ``steps`` (more than one step after the
    judgement)."""
    suspended = bool(result["suspended"])
    early = suspended and (result.get("t_disturbance") is None
                           or result["t_judge"] < result["t_disturbance"] - 1e-6)
    holds = suspended and not early and not result["fell"] and (
        result["steps_after_judge"] is not None and result["steps_after_judge"] <= 1)
    outcome = ("fell" if result["fell"] else "judged first" if early else "held" if holds
               else "not judged" if not suspended else "steps")
    return holds, outcome


# ---------------------------------------------------------------------------------- running
class Progress:
    """One line on a terminal (a bar, cells done, the time per cell and the ETA), a line every
    10 % otherwise."""

    def __init__(self, total: int, done: int, stream: Any = sys.stderr) -> None:
        self.total, self.done, self.stream = total, done, stream
        self.start = time.monotonic()
        self.new = 0
        self._tty = getattr(stream, "isatty", lambda: False)()
        self._next_log = 0.0

    def step(self) -> None:
        self.done += 1
        self.new += 1
        elapsed = time.monotonic() - self.start
        per = elapsed / self.new
        left = (self.total - self.done) * per
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        text = (f"[{bar}] {self.done}/{self.total} cells, {per:.1f} s/cell, "
                f"ETA {_duration(left)}")
        if self._tty:
            self.stream.write("\r" + text + (" \n" if self.done == self.total else ""))
            self.stream.flush()
        elif frac >= self._next_log or self.done == self.total:
            self._next_log = frac + 0.1
            self.stream.write(text + "\n")
            self.stream.flush()


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def _local_map(fn: Callable[[Cell], dict], cells: list[Cell], workers: int) -> Iterator[dict]:
    if workers <= 1:
        yield from map(fn, cells)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: a fresh interpreter per worker (MuJoCo and the numpy threads of a fork are not
    # worth trusting); the pool is shut down on any exit, Ctrl-C included
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(fn, c) for c in cells]
        try:
            for future in as_completed(futures):
                yield future.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _dask_map(fn: Callable[[Cell], dict], cells: list[Cell], address: str,
              timeout_s: float = 20.0) -> Iterator[dict]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise Hrp2Error(f"--cluster {address}: dask.distributed is not installed "
                        "(pip install 'dask[distributed]')") from exc
    try:
        client = Client(address, timeout=f"{timeout_s}s")
    except (OSError, ValueError, TypeError) as exc:  # unreachable, or not an address
        raise Hrp2Error(f"--cluster {address}: no Dask scheduler there ({exc})") from None
    with client:
        futures = client.map(fn, cells, pure=False)
        for future in as_completed(futures):
            yield future.result()


def sweep(cells: list[Cell], jsonl: Path, workers: int | None = None,
          cluster: str | None = None, progress: bool = True,
          fn: Callable[[Cell], dict] = run_cell, cluster_timeout_s: float = 20.0) -> list[dict]:
    """Every cell's row: those already in ``jsonl`` (an earlier, interrupted sweep) and the rest,
    run now and appended there one by one."""
    done: dict[str, dict] = {}
    if jsonl.exists():
        lines = jsonl.read_text().splitlines()
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                if n != len(lines):
                    raise Hrp2Error(f"{jsonl}:{n}: not a cell row; remove the file to start "
                                    "over") from None
                # the last line, cut by an interruption: dropped, its cell runs again
                jsonl.write_text("".join(x + "\n" for x in lines[:-1]))
                break
            done[row["key"]] = row
    wanted = {c.key for c in cells}
    todo = [c for c in cells if c.key not in done]
    bar = Progress(len(cells), len(cells) - len(todo)) if progress else None
    jsonl.parent.mkdir(parents=True, exist_ok=True)
    with open(jsonl, "a") as out:
        rows = (_dask_map(fn, todo, cluster, cluster_timeout_s) if cluster else
                _local_map(fn, todo, workers or os.cpu_count() or 1))
        for row in rows:
            out.write(json.dumps(row) + "\n")
            out.flush()
            done[row["key"]] = row
            if bar is not None:
                bar.step()
    return [done[c.key] for c in cells if c.key in wanted]


# ---------------------------------------------------------------------------------- summary
def summary(rows: list[dict]) -> dict:
    """Per strategy and gate: the cells held, the highest speed up to which every cell held,
    the worst t_s - t_judge, and per speed the mean stop distance of the held cells."""
    out: dict[str, Any] = {}
    for strategy, gate in sorted({(r["strategy"], r["gate"]) for r in rows}):
        mine = [r for r in rows if (r["strategy"], r["gate"]) == (strategy, gate)]
        speeds = sorted({r["speed_kmh"] for r in mine})
        clean = None
        for v in speeds:
            if all(r["holds"] for r in mine if r["speed_kmh"] == v):
                clean = v
            else:
                break
        waits = [r["t_s_minus_t_judge_s"] for r in mine if r.get("t_s_minus_t_judge_s")
                 is not None]
        per_speed = {}
        for v in speeds:
            at = [r for r in mine if r["speed_kmh"] == v]
            dist = [r["stop_distance_m"] for r in at if r["holds"] and r.get("stop_distance_m")
                    is not None]
            per_speed[f"{v:g}"] = {"held": sum(r["holds"] for r in at), "cells": len(at),
                                   "mean_stop_distance_m": (sum(dist) / len(dist) if dist
                                                            else None)}
        out[f"{strategy}/{gate}"] = {
            "held": sum(r["holds"] for r in mine), "cells": len(mine),
            "every_cell_held_up_to_kmh": clean,
            "worst_t_s_minus_t_judge_s": max(waits) if waits else None,
            "per_speed": per_speed,
        }
    return out


OUTCOME_COLOURS = {"held": "#2ca02c", "steps": "#ffbb33", "not judged": "#bbbbbb",
                   "judged first": "#9ecae1", "fell": "#d62728", "refused": "#555555",
                   "crashed": "#7b3294"}


def plot(rows: list[dict], path: Path) -> None:
    """One panel per disturbance (rows) and strategy/gate (columns): speeds up, instants across;
    each cell coloured by its outcome, with the steps after the judgement and the stop
    distance (cm) written in it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    kinds = sorted({(r["disturbance"], r["magnitude"], r["push_direction"]) for r in rows})
    modes = sorted({(r["strategy"], r["gate"]) for r in rows},
                   key=lambda m: (m[0] != "linear_deceleration", m))
    speeds = sorted({r["speed_kmh"] for r in rows})
    instants = max(r["instants"] for r in rows)
    fig, axes = plt.subplots(len(kinds), len(modes), squeeze=False,
                             figsize=(3.2 + 0.55 * instants * len(modes),
                                      1.2 + 0.34 * len(speeds) * len(kinds)))
    index = {(r["disturbance"], r["magnitude"], r["push_direction"], r["strategy"], r["gate"],
              r["speed_kmh"], r["instant"]): r for r in rows}
    for i, (kind, mag, direction) in enumerate(kinds):
        for j, (strategy, gate) in enumerate(modes):
            ax = axes[i][j]
            for y, v in enumerate(speeds):
                for x in range(instants):
                    r = index.get((kind, mag, direction, strategy, gate, v, x))
                    if r is None:
                        continue
                    ax.add_patch(plt.Rectangle((x, y), 1, 1,
                                               color=OUTCOME_COLOURS.get(r["outcome"], "white")))
                    label = ""
                    if r["outcome"] in ("held", "steps"):
                        d = r.get("stop_distance_m")
                        label = f"{r['steps_after_judge']}" + (
                            f"\n{100 * d:.0f}" if d is not None else "")
                    ax.text(x + 0.5, y + 0.5, label, ha="center", va="center", fontsize=5.5)
            ax.set_xlim(0, instants)
            ax.set_ylim(0, len(speeds))
            ax.set_yticks([y + 0.5 for y in range(len(speeds))], [f"{v:g}" for v in speeds],
                          fontsize=6)
            ax.set_xticks([x + 0.5 for x in range(instants)],
                          [f"{x}/{instants}" for x in range(instants)], fontsize=6)
            name = {"operator": "operator", "obstacle": f"object {100 * mag:g} cm",
                    "push": f"push {mag:g} N s at {direction:g} deg"}[kind]
            mine = [r for r in rows if (r["disturbance"], r["magnitude"], r["push_direction"],
                                        r["strategy"], r["gate"]) ==
                    (kind, mag, direction, strategy, gate)]
            held = sum(1 for r in mine if r["holds"])
            ax.set_title(f"{name}\n{strategy}, gate {gate}: {held}/{len(mine)} held",
                         fontsize=7)
            if j == 0:
                ax.set_ylabel("km/h", fontsize=7)
            if i == len(kinds) - 1:
                ax.set_xlabel("instant in the gait cycle (object: heel to toe)", fontsize=7)
    fig.legend(handles=[Patch(color=c, label=k) for k, c in OUTCOME_COLOURS.items()],
               loc="lower center", ncol=len(OUTCOME_COLOURS), fontsize=7, frameon=False)
    fig.suptitle("Stop envelope: in each cell the steps after the judgement and the stop "
                 "distance (cm)", fontsize=8)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def parse_range(text: str) -> list[float]:
    """``1.0:3.6:0.2`` (inclusive) or ``1.35,2.8``."""
    try:
        if ":" in text:
            lo, hi, step = (float(v) for v in text.split(":"))
            if not (step > 0 and hi >= lo and math.isfinite(hi)):
                raise ValueError
            n = int(math.floor((hi - lo) / step + 1e-9)) + 1
            return [round(lo + k * step, 6) for k in range(n)]
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"expected LO:HI:STEP or a comma list, got {text!r}") from None
