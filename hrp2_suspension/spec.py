"""What a run is: its specification, every block's settings and the logged time series.

Shared by the one-process loop, the node graph and the benchmarks.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from .core.errors import ParameterError
from .core.estimation import JUDGE_KALMAN, KalmanConfig
from .core.judge import JudgeConfig, Source
from .core.pattern import PatternConfig
from .core.servo import ServoConfig
from .core.stabilizer import StabilizerConfig
from .core.suspension import SuspensionConfig
from .sim.scenarios import ScenarioOptions


@dataclass
class Settings:
    """Every block's configuration (defaults match config/*.yaml)."""

    pattern: PatternConfig = field(default_factory=PatternConfig)
    stabilizer: StabilizerConfig = field(default_factory=StabilizerConfig)
    servo: ServoConfig = field(default_factory=ServoConfig.nominal)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    judge: JudgeConfig = field(default_factory=JudgeConfig)
    judge_kalman: KalmanConfig = JUDGE_KALMAN  # frozen: shared safely
    suspension: SuspensionConfig = field(default_factory=SuspensionConfig)
    physics_dt: float = 0.001
    settle_time: float = 0.5  # s the robot stands on its servos before t = 0

    def periods(self) -> dict[str, dict[str, float]]:
        """Every period of the run under the parameter that sets it (``params.check_periods``)."""
        return {"mujoco_bridge": {"timestep": self.physics_dt},
                "joint_servo": {"dt": self.servo.dt, "command_period": self.servo.command_period},
                "pattern_generator": {"dt": self.pattern.dt},
                "stabilizer": {"dt": self.stabilizer.dt}}


@dataclass
class RunSpec:
    """What to run: a scenario at a speed for a duration, seeded."""

    scenario: str = "walk"
    speed_kmh: float = 1.35
    duration: float = 20.0
    seed: int = 0
    noise: bool = True
    step_period: float | None = None
    ds_ratio: float | None = None
    stand_time: float = 3.0
    step_height: float = 0.04
    swing_margin: float = 0.1
    zmp_offset_x: float = -0.015
    options: ScenarioOptions = field(default_factory=ScenarioOptions)


def run_spec_from_json(text: str) -> RunSpec:
    """A RunSpec from its JSON (the nodes' ``run_spec`` parameter, a bag's ``sim/run_spec``);
    unknown keys are an error."""
    try:
        data = json.loads(text or "{}")
    except json.JSONDecodeError as exc:
        raise ParameterError(f"run_spec: not JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ParameterError("run_spec: expected a JSON object")
    options = data.pop("options", {}) or {}
    unknown = set(data) - ({f.name for f in fields(RunSpec)} - {"options"})
    if unknown:
        raise ParameterError(f"run_spec: unknown keys {sorted(unknown)}")
    unknown = set(options) - {f.name for f in fields(ScenarioOptions)}
    if unknown:
        raise ParameterError(f"run_spec.options: unknown keys {sorted(unknown)}")
    return RunSpec(**data, options=ScenarioOptions(**options))


def run_spec_to_json(spec: RunSpec) -> str:
    return json.dumps(asdict(spec))


@dataclass
class Log:
    """Time series at the 5 ms control rate (ground truth and what the controllers saw)."""

    t: list[float] = field(default_factory=list)
    com: list[np.ndarray] = field(default_factory=list)
    com_ref: list[np.ndarray] = field(default_factory=list)
    zmp_ref: list[np.ndarray] = field(default_factory=list)
    zmp: list[np.ndarray] = field(default_factory=list)  # measured (F/T) ZMP, nan when airborne
    zmp_margin: list[float] = field(default_factory=list)
    attitude: list[np.ndarray] = field(default_factory=list)  # estimated roll, pitch
    tilt: list[float] = field(default_factory=list)
    phase: list[str] = field(default_factory=list)
    contacts: list[tuple[str, ...]] = field(default_factory=list)
    touchdowns: list[tuple[float, str, np.ndarray]] = field(default_factory=list)
    # Judge of Suspension, per tick (Fig 5)
    value: dict[str, list[float]] = field(default_factory=lambda: {s.value: [] for s in Source})
    eflag: dict[str, list[bool]] = field(default_factory=lambda: {s.value: [] for s in Source})
    count: dict[str, list[int]] = field(default_factory=lambda: {s.value: [] for s in Source})
    jflag: dict[str, list[bool]] = field(default_factory=lambda: {s.value: [] for s in Source})
    aflag: list[bool] = field(default_factory=list)
    sflag: list[bool] = field(default_factory=list)
    state: list[str] = field(default_factory=list)
    soles: list[dict[str, np.ndarray]] = field(default_factory=list)  # true sole positions
    qpos: list[np.ndarray] = field(default_factory=list)  # full MuJoCo state, for frames
