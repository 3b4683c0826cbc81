"""``hrp2-suspension``: the project's command line (works without ros2cli)."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from .lifecycle import StopRequested, stop_signals

# offscreen rendering for --frames: MuJoCo reads this when it is first imported (below, lazily:
# main() installs its SIGINT/SIGTERM handlers before the second of imports)
os.environ.setdefault("MUJOCO_GL", "egl")

from .core.errors import GraphError, Hrp2Error, ParameterError  # noqa: E402


def _scenarios() -> tuple[dict[str, str], dict[str, float]]:
    """SCENARIOS, DEFAULT_SPEED_KMH (imported when needed: numpy, the gait, ...)."""
    from .sim.scenarios import DEFAULT_SPEED_KMH, SCENARIOS

    return SCENARIOS, DEFAULT_SPEED_KMH


def _faults() -> dict[str, tuple[str, ...]]:
    from .sim.faults import FAULTS

    return FAULTS


class UsageError(Hrp2Error, ValueError):
    """A command-line value that cannot be run; reported without a traceback."""


def _positive(name: str, value: float) -> float:
    if not math.isfinite(value) or value <= 0.0:
        raise UsageError(f"--{name} must be a positive number, got {value}")
    return value


def _param(option: str, node: str, name: str, value: object) -> None:
    """Check a command-line value by the node parameter it sets (the one range there is)."""
    from .params import validate

    try:
        validate(node, {name: value})
    except ParameterError as exc:
        raise UsageError(f"--{option}: {exc}") from exc


def robot_of(value: str) -> str:
    """A ``--robot`` value as every process reads it: a shipped robot's name as it is, a
    robot file's path made absolute; the file read and checked (its error names the field)."""
    from .robots.description import load_description, robot_file

    path = robot_file(value)  # DescriptionError: no such robot or file
    load_description(path)
    is_name = "/" not in value and not value.endswith((".yaml", ".yml"))
    return value if is_name else str(path.resolve())


def add_robot_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="hrp2c", metavar="NAME|FILE",
                        help="the robot: a shipped one (hrp2c, jvrc1) or a robot file "
                             "(docs/new-robot.md); default hrp2c")


def _speed(option: str, value: float) -> None:
    _param(option, "pattern_generator", "speed_kmh", value)


def _scenario(name: str) -> None:
    SCENARIOS, _ = _scenarios()  # noqa: N806
    if name not in SCENARIOS:
        raise UsageError(f"unknown scenario '{name}'; choose one of: {', '.join(SCENARIOS)}")


def _speed_of(args: argparse.Namespace) -> float:
    """``--speed-kmh``, or the scenario's own speed when none is given (checked), km/h."""
    _scenario(args.scenario)
    speed = args.speed_kmh if args.speed_kmh is not None else _scenarios()[1].get(
        args.scenario, 1.35)
    _speed("speed-kmh", speed)
    return speed


def _check_run_args(args: argparse.Namespace) -> None:
    args.speed_kmh = _speed_of(args)
    _positive("duration", args.duration)
    if args.duration > 3600:
        raise UsageError(f"--duration must be at most 3600 s, got {args.duration}")
    if args.step_period is not None:
        _param("step-period", "pattern_generator", "step_period", args.step_period)
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    if args.ds_ratio is not None:
        _param("ds-ratio", "pattern_generator", "ds_ratio", args.ds_ratio)
    if args.t_e is not None:
        _param("t-e", "motion_suspension", "suspension.t_e", args.t_e)
        from .core.suspension import SuspensionConfig

        try:  # the core's rule beside the range: 0 (auto) or at least 0.05 s
            SuspensionConfig(t_e=args.t_e)
        except ParameterError as exc:
            raise UsageError(f"--t-e: {exc}") from None
    _positive("frame-dt", args.frame_dt)


def _stop_options(args: argparse.Namespace) -> dict[str, object]:
    """The suspension settings given on the command line (--t-e, --strategy, --gate)."""
    given = {"t_e": args.t_e, "strategy": args.strategy, "gate": args.gate}
    return {k: v for k, v in given.items() if v is not None}


def _fmt(value: object, unit: str = "", digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}{unit}"
    return f"{value}{unit}"


def realtime_line(result: dict) -> str:
    """The deadline figures of a realtime run's record, in one line."""
    steps = max(int(result["physics_steps"]), 1)
    late = int(result["late_start_steps"])
    line = (f"  realtime: {late} of {steps} steps started > 1 ms late "
            f"({100.0 * late / steps:.2f} %), {result.get('resyncs', 0)} re-syncs")
    if result.get("seconds_measured"):
        line += (f"; {result['cpu_steal_s']:.2f} s of CPU stolen by the hypervisor in "
                 f"{result['seconds_with_cpu_steal']} of {result['seconds_measured']} s, "
                 f"{result['late_start_steps_in_seconds_with_steal']} of the late starts then")
    durations = result.get("step_duration_ms") or {}
    if durations:
        line += f"; each step's own work {step_durations_text(durations)}"
    return line


def step_durations_text(durations: dict[str, dict[str, float]]) -> str:
    """A record's ``step_duration_ms`` (the steps with a tick and without), in words."""
    labels = {"tick": "with a 5 ms tick", "other": "without"}
    return ", ".join(f"{d['median']:.2f} ms median {labels.get(kind, kind)} (p99 {d['p99']:.2f}, "
                     f"max {d['max']:.1f} ms)" for kind, d in durations.items())


def summary(result: dict) -> str:
    """A short human-readable account of a run (and of its stop, if any)."""
    lines = [
        f"{result['scenario']} of {Path(result.get('robot', 'hrp2c')).stem} at "
        f"{result['speed_kmh']:.2f} km/h, seed {result['seed']} "
        f"({result['mode']}): {result['sim_time_s']:.2f} s simulated"
        + (f" in {result['wall_time_s']:.1f} s ({result['real_time_factor']:.1f}x real time)"
           if result.get("real_time_factor") else ""),
        f"  fell {result['fell']}; distance {result['distance_m']:.3f} m "
        f"({result['commanded_distance_m']:.3f} m commanded); {result['steps']} steps; "
        f"ZMP inside the support polygon {100 * result['zmp_inside_ratio']:.1f} % of ticks",
    ]
    if result.get("mode") == "realtime" and "late_start_steps" in result:
        lines.append(realtime_line(result))
    if result.get("fault"):
        wd = result.get("watchdog")
        lines.append(
            f"  fault {result['fault']} at {_fmt(result['t_disturbance'], ' s')}"
            + (f"; {result['killed']} killed" if result.get("killed") else "")
            + (f"; bridge watchdog: {wd['action']} at {wd['t']:.3f} s" if wd else "")
            + f"; zero-torque steps {result.get('zero_torque_steps', '-')}")
    if result["suspended"]:
        lines += [
            f"  suspended: trigger {result['trigger']}; disturbance at "
            f"{_fmt(result['t_disturbance'], ' s')}, judged at {_fmt(result['t_judge'], ' s')}, "
            f"t_s {_fmt(result['t_start'], ' s')}, at rest {_fmt(result['t_stopped'], ' s')}",
            f"  {result['steps_after_judge']} step(s) after the judgement; stop distance "
            f"{_fmt(result['stop_distance_m'], ' m')}; min ZMP margin "
            f"{_fmt(result['zmp_margin_min_m'], ' m')}; eq 13 {_fmt(result['eq13_lhs_m'], ' m')} "
            f"<= {_fmt(result['eq13_rhs_m'], ' m')}: {result['eq13_satisfied']}",
        ]
    else:
        lines.append(f"  suspended False (judge: {result['trigger'] or 'no source fired'})")
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    _check_run_args(args)
    from dataclasses import fields, replace

    from .loop import ClosedLoop, RunSpec
    from .params import settings_from_config
    from .run_setup import RunSetup
    from .sim.scenarios import ScenarioOptions

    # every scenario knob is a `run` option of the same name
    options = ScenarioOptions(**{f.name: getattr(args, f.name) for f in fields(ScenarioOptions)})
    robot = robot_of(args.robot)
    spec = RunSpec(scenario=args.scenario, speed_kmh=args.speed_kmh, duration=args.duration,
                   seed=args.seed, noise=not args.no_noise, step_period=args.step_period,
                   ds_ratio=args.ds_ratio, options=options, robot=robot)
    settings = settings_from_config(Path(args.config) if args.config else None, robot=robot)
    settings.suspension = replace(settings.suspension, **_stop_options(args))
    if args.capture_point_source:
        settings.judge = replace(settings.judge, capture_point_source=True)
    if args.graph:
        RunSetup.from_spec(spec, settings)  # the one-process run's checks, before any process
        return _run_graph(args, spec, settings)
    loop = ClosedLoop(spec, settings, _bag_target(args.bag, args) if args.bag else None)
    result = loop.run()
    return _write_outputs(args, result, loop.log, loop.hw.model, loop.settings)


def _write_outputs(args: argparse.Namespace, result: dict, log: object, model: object,
                   settings: object) -> int:
    """Record, pictures, summary; 1 when a picture could not be made, else 0."""
    code = 0
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2) + "\n")
    if args.plot:
        from .plots import plot_run

        plot_run(log, result, settings.judge, Path(args.plot))
    if args.frames:
        from .frames import frame_times, render_strip

        times = frame_times(result, args.frame_dt, result["sim_time_s"])
        try:
            render_strip(model, log.qpos, log.t, times, Path(args.frames))
        except RuntimeError as exc:  # no OpenGL context: the message says what to set
            print(f"hrp2-suspension: --frames: {exc}", file=sys.stderr)
            code = 1
    print(summary(result))
    return code


def _run_graph(args: argparse.Namespace, spec: object, settings: object) -> int:
    from .core.robot import RobotModel
    from .graph import run_graph
    from .run_setup import RunSetup
    from .sim.plant import Plant

    params: dict[str, dict[str, str]] = {}
    stop = {f"suspension.{k}": (repr(float(v)) if k == "t_e" else str(v))
            for k, v in _stop_options(args).items()}
    if args.capture_point_source:
        stop["judge.capture_point_source"] = "true"
    if stop:
        params["motion_suspension"] = stop
    configs = Path(args.config) if args.config else None
    keep = Path(args.keep_logs) if args.keep_logs else None
    try:
        result = run_graph(spec, args.mode, configs, progress=sys.stderr.isatty(),
                           node_params=params,
                           bag=_bag_target(args.bag, args) if args.bag else None,
                           keep_logs=keep, layout=args.processes)
    except GraphError as exc:
        print(f"hrp2-suspension: the node graph failed: {exc}", file=sys.stderr)
        if keep is not None:
            print(f"hrp2-suspension: the nodes' logs are in {keep}", file=sys.stderr)
        return 1
    model = None
    if args.frames:  # the world of the run, for rendering only
        robot = RobotModel(spec.robot)
        model = Plant(RunSetup.from_spec(spec, settings, robot), robot).hw.model
    return _write_outputs(args, result, result.log, model, settings)


def cmd_faults(args: argparse.Namespace) -> int:
    from .fault_matrix import main_rows

    kinds = tuple(args.fault) if args.fault else tuple(_faults())
    for speed in args.speeds:
        _speed("speeds", speed)
    _positive("duration", args.duration)
    if args.duration < 6.0:
        raise UsageError(f"--duration must be >= 6 s (the faults come at 5.3 s), got "
                         f"{args.duration}")
    if args.mode == "realtime" and args.wiring == "in-process":
        raise UsageError("--mode realtime runs on the graph: drop --wiring in-process")
    if args.processes != "single" and args.wiring == "in-process":
        raise UsageError(f"--processes {args.processes} runs on the graph: drop --wiring "
                         "in-process")
    if not 0 <= args.realtime_priority <= 98:
        raise UsageError(f"--realtime-priority must be 0-98 (SCHED_FIFO), got "
                         f"{args.realtime_priority}")
    priority = None
    if args.realtime_priority:
        from .params.table import NODES

        priority = {n: {"realtime_priority": str(args.realtime_priority)} for n in NODES}
    return main_rows(kinds, tuple(args.speeds), args.wiring, args.duration,
                     Path(args.json) if args.json else None,
                     Path(args.plot) if args.plot else None, args.mode, args.processes,
                     priority, robot_of(args.robot))


def cmd_bringup(args: argparse.Namespace) -> int:
    from .graph import bringup
    from .run_setup import RunSetup
    from .sim.scenarios import ScenarioOptions
    from .spec import RunSpec

    speed = _speed_of(args)
    _positive("duration", args.duration)
    spec = RunSpec(scenario=args.scenario, speed_kmh=speed, duration=args.duration,
                   seed=args.seed, options=ScenarioOptions(), robot=robot_of(args.robot))
    RunSetup.from_spec(spec)
    params_file = _params_file(args.params_file) if args.params_file else None
    return bringup(spec, args.mode, Path(args.config) if args.config else None,
                   keep_logs=Path(args.keep_logs) if args.keep_logs else None,
                   layout=args.processes, params_file=params_file,
                   result=Path(args.json) if args.json else None)


def _params_file(text: str) -> Path:
    """``--params-file``: a ROS 2 parameter file (a section per node), every value checked
    as the node will (UsageError naming the first bad one)."""
    from .params import load_yaml

    path = Path(text)
    if not path.is_file():
        raise UsageError(f"--params-file: no file {path}")
    try:
        load_yaml(path)  # every node's section checked (names, types, ranges)
    except ParameterError as exc:
        raise UsageError(f"--params-file {path}: {exc}") from None
    return path


def cmd_suspend(args: argparse.Namespace) -> int:
    from .graph import suspend

    _positive("timeout", args.timeout)
    ok, message = suspend(args.timeout)
    print(message, file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 1


def cmd_release(args: argparse.Namespace) -> int:
    from .graph import release

    _positive("timeout", args.timeout)
    ok, message = release(args.timeout)
    print(message, file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 1


def cmd_envelope(args: argparse.Namespace) -> int:
    from . import envelope

    try:
        speeds = envelope.parse_range(args.speeds)
        strategies: list[tuple[str, str]] = []
        for mode in args.modes.split(","):
            strategy, slash, gate = mode.partition("/")
            if not slash:
                raise ValueError(f"--modes: {mode!r} is not STRATEGY/GATE")
            strategies.append((strategy, gate))
        disturbances = []
        for item in args.disturbances.split(","):
            kind, _, rest = item.partition(":")
            magnitude, _, direction = rest.partition("@")
            default = {"operator": 0.0, "obstacle": 0.01, "push": 20.0}.get(kind)
            if default is None:
                raise ValueError(f"unknown disturbance {kind!r} "
                                 f"({', '.join(envelope.DISTURBANCES)})")
            disturbances.append((kind, float(magnitude) if magnitude else default,
                                 float(direction) if direction else 0.0))
        cells = envelope.grid(speeds, disturbances, args.instants, strategies,
                              robot_of(args.robot))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    from .core.suspension import GATES, STRATEGIES

    for strategy, gate in strategies:
        if strategy not in STRATEGIES or gate not in GATES:
            raise UsageError(f"--modes: {strategy}/{gate}: strategy one of {STRATEGIES}, "
                             f"gate one of {GATES}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    out = Path(args.json)
    rows = envelope.sweep(cells, out.with_suffix(".cells.jsonl"), args.workers, args.cluster,
                          progress=True)
    result = {"cells": rows, "summary": envelope.summary(rows)}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    if args.plot:
        envelope.plot(rows, Path(args.plot))
    for mode, s in result["summary"].items():
        up_to = s["every_cell_held_up_to_kmh"]
        wait = s["worst_t_s_minus_t_judge_s"]
        print(f"{mode}: {s['held']}/{s['cells']} cells held; "
              + (f"every cell held up to {up_to:g} km/h" if up_to is not None
                 else "not every cell held at the lowest speed")
              + ("" if wait is None else f"; worst t_s - t_judge {wait:.3f} s"))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from .bags.report import write_report

    result = write_report(Path(args.bag), Path(args.json) if args.json else None,
                          Path(args.plot) if args.plot else None,
                          Path(args.frames) if args.frames else None, args.frame_dt)
    print(summary(result))
    return 0


def cmd_robot_check(args: argparse.Namespace) -> int:
    from .robots.check import check

    if not (0.0 <= args.stand <= 60.0):
        raise ParameterError(f"--stand: {args.stand} s; between 0 and 60")
    text, stood = check(args.robot, args.stand)
    print(text)
    return 0 if stood else 1


def cmd_robot_params(args: argparse.Namespace) -> int:
    """The robot file's values of the nodes' parameters as a ROS 2 parameter file: what a
    node started by hand takes after its ``config/<node>.yaml`` (``--params-file``)."""
    from .graph import robot_params_file, robot_params_text

    robot = robot_of(args.robot)
    if args.output:
        robot_params_file(robot, Path(args.output))
    else:
        print(robot_params_text(robot), end="")
    return 0


def cmd_docs(args: argparse.Namespace) -> int:
    """docs/parameters.md and the comments of config/*.yaml from the parameter table (the
    YAML values stay as they are); ``--check``: exit 1 naming the stale files, writing none."""
    from .params import docs

    root = Path(args.root) if args.root else docs.SOURCE_ROOT
    if not (root / "config").is_dir():
        raise UsageError(f"--root: {root} has no config/ folder (the source tree's root)")
    if args.check:
        stale = docs.stale(root)
        for path in stale:
            print(f"stale: {path} (make docs writes it)", file=sys.stderr)
        return 1 if stale else 0
    for path in docs.write(root):
        print(f"wrote {path}")
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    from .graph import record

    return record(_bag_target(args.output, args), args.topics or None,
                  args.mode == "realtime", args.max_rate)


def _bag_split_arguments(parser: argparse.ArgumentParser) -> None:
    """rosbag2's split options (``ros2 bag record -b / -d``)."""
    parser.add_argument("--max-bag-size", type=int, default=0, metavar="BYTES",
                        help="split the bag: a new file once one holds this many bytes "
                             "(rosbag2's folder layout; 0: no limit)")
    parser.add_argument("--max-bag-duration", type=float, default=0.0, metavar="S",
                        help="split the bag: a new file once one spans this much time, s "
                             "(0: no limit)")


def _bag_target(path: str, args: argparse.Namespace) -> object:
    """The bag to write: one file, or a folder split by ``--max-bag-size/-duration``
    (a bad value is a BagError naming it: exit 2)."""
    from .bags.folder import BagTarget

    return BagTarget(Path(path), args.max_bag_size, args.max_bag_duration)


def cmd_replay(args: argparse.Namespace) -> int:
    from .graph import replay

    if not (math.isfinite(args.rate) and args.rate > 0) and args.rate != math.inf:
        raise UsageError(f"--rate must be > 0, got {args.rate}")
    if not math.isfinite(args.start) or args.start < 0:
        raise UsageError(f"--start must be >= 0 s, got {args.start}")
    return replay(Path(args.bag), args.rate, args.topics or None, args.start, args.loop)


def _t_e_arg(text: str) -> float:
    """``--t-e``: seconds, or ``auto`` (0, the parameter's "chosen by eq 13")."""
    if text.strip().lower() == "auto":
        return 0.0
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds or auto, got {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    from .core.suspension import GATES, STRATEGIES

    SCENARIOS, _ = _scenarios()  # noqa: N806
    FAULTS = _faults()  # noqa: N806
    parser = argparse.ArgumentParser(
        prog="hrp2-suspension",
        description="HRP-2-class humanoid with AIST's motion suspension system, in MuJoCo.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario in one process and report the result")
    run.add_argument(
        "scenario",
        help="; ".join(f"{name}: {text}" for name, text in SCENARIOS.items()),
    )
    run.add_argument("--speed-kmh", type=float, default=None,
                     help="walking speed, km/h (default 1.35; impact: 2.8)")
    run.add_argument("--duration", type=float, default=20.0, help="simulated time, s")
    run.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    add_robot_option(run)
    run.add_argument("--no-noise", action="store_true", help="turn sensor noise off")
    run.add_argument("--step-period", type=float, default=None,
                     help="step period, s (0 or none: from the speed)")
    run.add_argument("--ds-ratio", type=float, default=None, help="double-support ratio")
    run.add_argument("--json", metavar="PATH", help="write the result record here")
    run.add_argument("--plot", metavar="PATH",
                     help="write Fig 6(a) (and, after a stop, Fig 5 and Fig 6(b)) here")
    run.add_argument("--frames", metavar="PATH", help="write a PNG strip of the robot here")
    run.add_argument("--frame-dt", type=float, default=0.25, help="time between frames, s")
    run.add_argument("--config", metavar="DIR", help="folder of <node>.yaml parameter files")
    run.add_argument("--strategy", choices=STRATEGIES, default=None,
                     help="stop strategy (suspension.strategy; default the paper's "
                          "linear_deceleration)")
    run.add_argument("--gate", choices=GATES, default=None,
                     help="when the stop begins after a Jflag (suspension.gate): aflag, eq 9's "
                          "middle of double support (default), or immediate, in any phase")
    run.add_argument("--capture-point-source", action="store_true",
                     help="judge by the measured capture point too (judge.capture_point_source)")
    run.add_argument("--t-e", type=_t_e_arg, default=None, metavar="S|auto",
                     help="T_e of eqs 10-11, s; auto: the one with eq 13's largest margin, "
                          "sqrt(2 z_c / g), 0.40 s for this robot (the result's t_e_s says which)")
    run.add_argument("--graph", action="store_true",
                     help="run on the ROS 2 node graph (the five nodes; --processes) instead "
                          "of the one-process loop")
    run.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                     help="graph mode (with --graph)")
    run.add_argument("--processes", choices=("single", "composed", "separate"),
                     default="single",
                     help="with --graph: which nodes share a process: all five (single, "
                          "default), the hardware side and the controllers (composed), or one "
                          "process per node (separate)")
    run.add_argument("--bag", metavar="PATH", help="record every topic into this MCAP file "
                     "(a folder with --max-bag-size or --max-bag-duration)")
    _bag_split_arguments(run)
    run.add_argument("--keep-logs", metavar="DIR",
                     help="with --graph: keep the nodes' logs (and the bridge's files) in DIR "
                          "(default: a temp folder, removed at the end)")
    sc = run.add_argument_group("scenario options")
    sc.add_argument("--obstacle-x", type=float, help="obstacle: centre of the object, m")
    sc.add_argument("--obstacle-height", type=float, default=0.01, help="obstacle: height, m")
    sc.add_argument("--drop-height", type=float, help="impact: step down by this much, m")
    sc.add_argument("--rise-height", type=float, help="impact: step up by this much, m (0.02)")
    sc.add_argument("--drop-x", type=float, help="impact: where the floor level changes, m")
    sc.add_argument("--stop-at", type=float, help="operator: stop request time, s")
    sc.add_argument("--release-after", type=float,
                    help="operator: release the robot this long after it is at rest, s "
                         "(it walks on from where it stopped)")
    sc.add_argument("--stop-every", type=float,
                    help="operator, with --release-after: stop again this long after each "
                         "release, s")
    sc.add_argument("--push-at", type=float, help="push: when the shove begins, s")
    sc.add_argument("--push-impulse", type=float, default=20.0,
                    help="push: impulse, N s (the force acts 0.1 s)")
    sc.add_argument("--push-direction", type=float, default=0.0,
                    help="push: direction in the floor plane, deg (0 forward, 90 to the left)")
    sc.add_argument("--slip-x", type=float, help="slip: start of the low-friction patch, m")
    sc.add_argument("--friction", type=float, default=0.05, help="slip: patch friction")
    sc.add_argument("--fault-at", type=float,
                    help="--fault, imu_fault, servo_fault: fault time, s (default: 2.3 s into "
                         "the walk)")
    sc.add_argument("--fault", choices=tuple(FAULTS), default=None,
                    help="inject a fault (any scenario; kill_* need --graph): "
                         + "; ".join(f"{k}: {v[0]}" for k, v in FAULTS.items()))
    sc.add_argument("--fault-duration", type=float, default=None,
                    help="how long the fault lasts, s (default: the kind's own)")
    sc.add_argument("--fault-delay", type=float, default=None,
                    help="ref_delay: how late the references arrive, s (default 0.05)")
    sc.add_argument("--fault-joint", default="",
                    help="servo_fault: a leg joint's name (default: the right knee)")
    sc.add_argument("--fault-fraction", type=float, default=0.25,
                    help="servo_fault: remaining share of the torque limit")
    run.set_defaults(func=cmd_run)

    fm = sub.add_parser("faults", help="the fault matrix: every fault at each speed, checked "
                        "(exit 1 when a row fails)")
    fm.add_argument("--json", help="write the rows here")
    fm.add_argument("--plot", help="draw the matrix as a grid (PNG)")
    fm.add_argument("--fault", action="append", choices=tuple(FAULTS),
                    help="only this fault (repeatable; default: all)")
    fm.add_argument("--speeds", type=float, nargs="+", default=[1.35, 2.8],
                    help="walking speeds, km/h")
    fm.add_argument("--wiring", choices=("graph", "in-process"), default="graph",
                    help="where the sensor and reference faults run (kill_* always on the graph)")
    fm.add_argument("--duration", type=float, default=8.0, help="simulated time per run, s")
    add_robot_option(fm)
    fm.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                    help="graph mode of the rows (realtime: the watchdogs on sim-time "
                         "timeouts, the bridge on the wall clock)")
    fm.add_argument("--processes", choices=("single", "composed", "separate"),
                    default="single",
                    help="which nodes of the graph share a process (a killed node always "
                         "runs alone)")
    fm.add_argument("--realtime-priority", type=int, default=0, metavar="PRIO",
                    help="every node's SCHED_FIFO priority (config/realtime.yaml's 80 for "
                         "nodes by hand; 0: the normal scheduler)")
    fm.set_defaults(func=cmd_faults)

    up = sub.add_parser("bringup", help="start the five nodes (ROS_DOMAIN_ID default 42) and "
                        "stop them all on SIGINT (Ctrl-C), SIGTERM or when the run ends")
    up.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    up.add_argument("--scenario", default="walk", help="scenario the bridge simulates")
    up.add_argument("--speed-kmh", type=float, default=None, help="walking speed, km/h")
    up.add_argument("--duration", type=float, default=120.0, help="simulated time, s")
    up.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    add_robot_option(up)
    up.add_argument("--config", metavar="DIR", help="folder of <node>.yaml parameter files")
    up.add_argument("--params-file", metavar="FILE",
                    help="a ROS 2 parameter file (a section per node) over those files, as "
                         "the launch file's params_file:=")
    up.add_argument("--processes", choices=("single", "composed", "separate"),
                    default="single",
                    help="which nodes share a process: all five (default), the hardware side "
                         "and the controllers (composed), or one per node (separate)")
    up.add_argument("--keep-logs", metavar="DIR",
                    help="keep the nodes' logs in DIR (default: a temp folder, removed at the "
                         "end)")
    up.add_argument("--json", metavar="PATH",
                    help="the run's result record, written by the bridge when the run ends "
                         "(--duration; not after Ctrl-C)")
    up.set_defaults(func=cmd_bringup)

    stop = sub.add_parser("suspend", help="the operator terminal: ask the running graph to stop "
                          "(motion_suspension/suspend)")
    stop.add_argument("--timeout", type=float, default=10.0, help="wait this long, s")
    stop.set_defaults(func=cmd_suspend)

    go = sub.add_parser("release", help="the operator terminal: release the stopped robot, which "
                        "walks on from where it stands (motion_suspension/release; refused while "
                        "walking, stopping or with an error flag raised)")
    go.add_argument("--timeout", type=float, default=10.0, help="wait this long, s")
    go.set_defaults(func=cmd_release)

    rec = sub.add_parser("record", help="record the running graph's topics into an MCAP bag "
                         "until Ctrl-C")
    rec.add_argument("--output", default="run.mcap", help="bag file to write (a folder with "
                     "--max-bag-size or --max-bag-duration)")
    _bag_split_arguments(rec)
    rec.add_argument("--topics", nargs="*", help="topics to record (default: all of the graph)")
    rec.add_argument("--max-rate", type=float, default=0.0, metavar="HZ",
                     help="keep at most HZ messages a second per topic (200: the 1 kHz streams "
                          "at the 5 ms ticks, what report needs; 0: every message)")
    rec.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                     help="the graph's mode (realtime: its sensor streams are best-effort)")
    rec.set_defaults(func=cmd_record)

    rep = sub.add_parser("replay", help="publish a bag's messages with their timing and /clock")
    rep.add_argument("bag", help="MCAP file or bag folder")
    rep.add_argument("--rate", type=float, default=1.0, help="speed factor (inf: as fast as "
                     "possible)")
    rep.add_argument("--topics", nargs="*", help="only these topics")
    rep.add_argument("--start", type=float, default=0.0, help="skip the first S seconds")
    rep.add_argument("--loop", action="store_true", help="play again and again")
    rep.set_defaults(func=cmd_replay)

    env = sub.add_parser("envelope", help="the stop envelope: speeds x disturbances x instants "
                         "in the gait cycle x strategies, in parallel, resumable")
    env.add_argument("--speeds", default="1.0:3.0:0.2", help="LO:HI:STEP or a list, km/h")
    env.add_argument("--disturbances", default="operator,obstacle:0.01",
                     help="operator, obstacle[:HEIGHT m], push[:IMPULSE N s[@DIRECTION deg]], "
                          "comma-separated")
    env.add_argument("--instants", type=int, default=8, help="instants over a gait cycle")
    add_robot_option(env)
    env.add_argument("--modes", default="linear_deceleration/aflag,capture_point/immediate",
                     help="STRATEGY/GATE pairs, comma-separated")
    env.add_argument("--workers", type=int, default=None,
                     help="worker processes (default: this machine's cores)")
    env.add_argument("--cluster", metavar="ADDRESS", default=None,
                     help="run the cells on this Dask cluster (e.g. tcp://127.0.0.1:8786)")
    env.add_argument("--json", default="out/envelope.json",
                     help="the result; the cells also go, one by one, to *.cells.jsonl "
                          "(an interrupted sweep resumes from it)")
    env.add_argument("--plot", metavar="PATH", default=None, help="the envelope picture (PNG)")
    env.set_defaults(func=cmd_envelope)

    rpt = sub.add_parser("report", help="result record and pictures from a bag alone")
    rpt.add_argument("bag", help="MCAP file or bag folder")
    rpt.add_argument("--json", metavar="PATH")
    rpt.add_argument("--plot", metavar="PATH")
    rpt.add_argument("--frames", metavar="PATH",
                     help="a PNG strip drawn from the bag's viz/robot and viz/suspension markers")
    rpt.add_argument("--frame-dt", type=float, default=0.25, help="time between frames, s")
    rpt.set_defaults(func=cmd_report)

    rob = sub.add_parser("robot", help="robot files (config/robots, docs/new-robot.md)")
    rob_sub = rob.add_subparsers(dest="robot_command", required=True)
    chk = rob_sub.add_parser("check", help="what a robot file gives (mass, CoM, legs, soles, "
                             "the joint map), and a stand in MuJoCo; exit 2 naming the field "
                             "of a bad file, 1 if the robot does not stand")
    chk.add_argument("robot", help="a shipped robot's name (hrp2c) or a robot file's path")
    chk.add_argument("--stand", type=float, default=2.0, metavar="S",
                     help="seconds to stand it in MuJoCo (0: none)")
    chk.set_defaults(func=cmd_robot_check)
    prm = rob_sub.add_parser("params", help="the robot file's values of the nodes' parameters "
                             "as a ROS 2 parameter file (for nodes started by hand)")
    prm.add_argument("robot", help="a shipped robot's name (hrp2c, jvrc1) or a robot file")
    prm.add_argument("--output", metavar="FILE", help="write it here (default: print it)")
    prm.set_defaults(func=cmd_robot_params)

    dcs = sub.add_parser("docs", help="write docs/parameters.md and the comments of "
                         "config/*.yaml from the parameter table (make docs)")
    dcs.add_argument("--check", action="store_true",
                     help="write nothing; exit 1 naming the files that are not up to date")
    dcs.add_argument("--root", metavar="DIR", default=None,
                     help="the tree holding config/ and docs/ (default: this package's source "
                     "tree)")
    dcs.set_defaults(func=cmd_docs)
    return parser


def main(argv: list[str] | None = None) -> int:
    # SIGINT and SIGTERM handled from the start, whatever was inherited (a background job of a
    # non-interactive shell ignores SIGINT): the commands that own processes (bringup,
    # run --graph, record, replay) stop them all in their finally; the previous handlers come
    # back on return (main() also runs inside other programs, the tests)
    words = sys.argv[1:] if argv is None else argv
    with stop_signals() as stop:
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            return int(args.func(args))
        except GraphError as exc:  # a run that failed, not a request that cannot run
            print(f"hrp2-suspension: the node graph failed: {exc}", file=sys.stderr)
            return 1
        except Hrp2Error as exc:  # a value, scenario, parameter file or bag that cannot be used
            print(f"hrp2-suspension: error: {exc}", file=sys.stderr)
            return 2
        except StopRequested as exc:
            return _stopped(words, exc)
        except Exception as exc:
            # the signal's exception, raised in the middle of an import or of a C extension's
            # call into Python, can come out as another one (an ImportError from MuJoCo's
            # initialisation, a RuntimeError from rclpy): after a signal, it is the stop
            if stop.signum is None:
                raise
            return _stopped(words, StopRequested(stop.signum), exc)


def _stopped(words: list[str], stop: StopRequested, exc: Exception | None = None) -> int:
    """The exit code of a command stopped by a signal: 0 for the commands that run until one
    (bringup, record, replay), 128 + the signal's number for the others (a run cut short)."""
    print(f"hrp2-suspension: stopped by {stop.name}" + (f" ({type(exc).__name__})" if exc
                                                         else ""), file=sys.stderr)
    return 0 if words[:1] and words[0] in ("bringup", "record", "replay") else 128 + stop.signum


if __name__ == "__main__":
    sys.exit(main())
