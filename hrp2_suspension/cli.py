"""``hrp2-suspension``: the project's command line (works without ros2cli)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

SCENARIOS = ("walk",)
MAX_SPEED_KMH = 5.0


class UsageError(ValueError):
    """A command-line value that cannot be run; reported without a traceback."""


def _positive(name: str, value: float) -> float:
    if not math.isfinite(value) or value <= 0.0:
        raise UsageError(f"--{name} must be a positive number, got {value}")
    return value


def _check_run_args(args: argparse.Namespace) -> None:
    if args.scenario not in SCENARIOS:
        raise UsageError(
            f"unknown scenario '{args.scenario}'; choose one of: {', '.join(SCENARIOS)}"
        )
    if not math.isfinite(args.speed_kmh) or not 0.0 < args.speed_kmh <= MAX_SPEED_KMH:
        raise UsageError(
            f"--speed-kmh must be in (0, {MAX_SPEED_KMH}] km/h, got {args.speed_kmh}"
        )
    _positive("duration", args.duration)
    if args.duration > 3600:
        raise UsageError(f"--duration must be at most 3600 s, got {args.duration}")
    if args.step_period is not None:
        _positive("step-period", args.step_period)
    if args.ds_ratio is not None and not 0.05 <= args.ds_ratio <= 0.6:
        raise UsageError(f"--ds-ratio must be in [0.05, 0.6], got {args.ds_ratio}")


def _summary(result: dict) -> str:
    return (
        f"{result['scenario']} at {result['speed_kmh']:.2f} km/h, seed {result['seed']}: "
        f"{result['sim_time_s']:.2f} s simulated in {result['wall_time_s']:.1f} s "
        f"({result['real_time_factor']:.1f}x real time); fell {result['fell']}; "
        f"distance {result['distance_m']:.3f} m of {result['commanded_distance_m']:.3f} m "
        f"commanded; {result['steps']} touchdowns; ZMP inside the support polygon "
        f"{100 * result['zmp_inside_ratio']:.1f} % of ticks; suspended {result['suspended']}"
    )


def cmd_run(args: argparse.Namespace) -> int:
    _check_run_args(args)
    from .loop import ClosedLoop, RunSpec

    spec = RunSpec(
        scenario=args.scenario,
        speed_kmh=args.speed_kmh,
        duration=args.duration,
        seed=args.seed,
        noise=not args.no_noise,
        step_period=args.step_period,
        ds_ratio=args.ds_ratio,
    )
    loop = ClosedLoop(spec)
    result = loop.run()
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2) + "\n")
    if args.plot:
        from .plots import plot_walk

        g = loop.robot.geometry
        plot_walk(loop.log, result, Path(args.plot), (g.sole_half_length, g.sole_half_width))
    print(_summary(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hrp2-suspension",
        description="HRP-2-class humanoid with AIST's motion suspension system, in MuJoCo.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario in one process and report the result")
    run.add_argument("scenario", help=f"scenario name: {', '.join(SCENARIOS)}")
    run.add_argument("--speed-kmh", type=float, default=1.35, help="walking speed, km/h")
    run.add_argument("--duration", type=float, default=20.0, help="simulated time, s")
    run.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    run.add_argument("--no-noise", action="store_true", help="turn sensor noise off")
    run.add_argument("--step-period", type=float, default=None, help="step period, s")
    run.add_argument("--ds-ratio", type=float, default=None, help="double-support ratio")
    run.add_argument("--json", metavar="PATH", help="write the result record here")
    run.add_argument("--plot", metavar="PATH", help="write a Fig 6(a)-style picture here")
    run.set_defaults(func=cmd_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except UsageError as exc:
        print(f"hrp2-suspension: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
