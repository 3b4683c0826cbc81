"""What a run is: its specification, every block's settings and the logged time series.

Shared by the one-process loop, the node graph and the benchmarks.
"""

from __future__ import annotations

import itertools
import json
import sys
from collections import deque
from collections.abc import Iterator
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
    robot: str = "hrp2c"  # a shipped robot's name or a robot file's path (config/robots)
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


# s of per-tick history a run keeps for its pictures and the fields of its record that need the
# ticks themselves (mujoco_bridge.log_window): about 12 MB (24000 ticks of 490 bytes)
LOG_WINDOW_S = 120.0
# the per-tick series of a Log: the ground truth's (RunRecorder.add), the controllers' (the
# judge and the references: the one-process loop's record_judge, the bridge's and a bag's
# complete_tick), the judge's per source
TRUTH_SERIES = ("t", "com", "zmp", "zmp_margin", "tilt", "contacts", "soles", "qpos")
JUDGE_SERIES = ("com_ref", "zmp_ref", "attitude", "phase", "aflag", "sflag", "state")
SOURCE_SERIES = ("value", "eflag", "count", "jflag")


@dataclass
class Log:
    """Time series at the 5 ms control rate (ground truth and what the controllers saw).

    A run's log keeps the last ticks only (:func:`windowed_log`: each series a :class:`Ring`
    or a deque, a tick in and the oldest out in constant time, whatever the length of the
    run) and hands its consumers lists (:meth:`settled`). ``truth_ticks`` and ``judge_ticks``
    count the ticks ever appended to each group, so that a window's series line up by tick."""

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
    truth_ticks: int = 0  # ticks ever appended to the ground truth's series
    judge_ticks: int = 0  # ... to the controllers' series

    def settled(self) -> Log:
        """The log as lists, every series over the same ticks: the last ones each group still
        holds (the whole run when nothing was dropped). A log of lists is its own."""
        if isinstance(self.t, list):
            return self
        first_truth = self.truth_ticks - len(self.t)
        first_judge = self.judge_ticks - len(self.state)
        judged = self.judge_ticks > 0
        first = max(first_truth, first_judge) if judged else first_truth
        end = min(self.truth_ticks, self.judge_ticks) if judged else self.truth_ticks

        def cut(series: Ring | deque, group_first: int) -> list:
            if not series:
                return []
            return list(itertools.islice(series, first - group_first, end - group_first))

        out = Log(**{name: cut(getattr(self, name), first_truth) for name in TRUTH_SERIES},
                  **{name: cut(getattr(self, name), first_judge) for name in JUDGE_SERIES},
                  **{name: {k: cut(v, first_judge) for k, v in getattr(self, name).items()}
                     for name in SOURCE_SERIES})
        t0 = out.t[0] if out.t else float("inf")
        out.touchdowns = [td for td in self.touchdowns if td[0] >= t0 - 1e-9]
        out.truth_ticks = out.judge_ticks = len(out.t)
        return out


def complete_tick(log: Log, st: dict[str, str], z: object | None, b: object | None,
                  p: object | None) -> None:
    """The references and judge flags of the next logged tick, from its status values ``st``
    and the suspension's ``zmp_reference``, ``body`` and ``phase`` messages (None: not come;
    NaN, empty or false in their place)."""
    nan2 = np.full(2, np.nan)
    log.zmp_ref.append(np.array([z.point.x, z.point.y]) if z else nan2)
    log.com_ref.append(np.array([b.poses[3].position.x, b.poses[3].position.y,
                                 b.poses[3].position.z]) if b else np.full(3, np.nan))
    # interned: a window holds one string per phase and state, not one a tick
    log.phase.append(sys.intern(p.frame_id) if p else "")
    log.attitude.append(nan2)
    for source in log.value:
        log.value[source].append(float(st.get(f"{source}.value", "nan")))
        log.eflag[source].append(st.get(f"{source}.eflag") == "1")
        log.count[source].append(int(st.get(f"{source}.count", "0")))
        log.jflag[source].append(st.get(f"{source}.jflag") == "1")
    log.aflag.append(st.get("aflag") == "1")
    log.sflag.append(st.get("sflag") == "1")
    log.state.append(sys.intern(st.get("state", "")))
    log.judge_ticks += 1


class Ring:
    """The last ``maxlen`` values of a numeric series in one array, the oldest overwritten.

    A window's numbers and vectors at their own size (8 bytes a float): a deque of small
    arrays and boxed floats costs about 4 times that, 0.5 MB a simulated second for a whole
    Log. Takes what the series holds (a number, an array of a fixed shape, or a dict of
    arrays with fixed keys, as the soles) and gives the same kind back: a Python number, a
    copy of the row, a dict of copies. The array is allocated zeroed at the first value, so
    its pages become resident as the window fills."""

    def __init__(self, maxlen: int, dtype: type = float) -> None:
        self.maxlen = maxlen
        self.dtype = np.dtype(dtype)
        self._rows: np.ndarray | None = None
        self._keys: tuple[str, ...] | None = None  # a dict series: its keys, in row order
        self._next = 0  # the row the next value goes to
        self._len = 0

    def append(self, value: object) -> None:
        if self._rows is None:
            self._allocate(value)
        rows, i = self._rows, self._next
        if self._keys is not None:
            if len(value) != len(self._keys):
                raise ValueError(f"Ring: keys {tuple(value)}, expected {self._keys}")
            for k, key in enumerate(self._keys):
                try:
                    rows[i, k] = value[key]
                except (KeyError, TypeError) as exc:
                    raise ValueError(f"Ring: keys {tuple(value)}, expected {self._keys}") from exc
        else:
            rows[i] = value  # a value of another shape: numpy's ValueError
        self._next = 0 if i + 1 == self.maxlen else i + 1
        if self._len < self.maxlen:
            self._len += 1

    def _allocate(self, first: object) -> None:
        if isinstance(first, dict):
            self._keys = tuple(first)
            shape = (len(self._keys), *np.shape(next(iter(first.values()))))
        else:
            shape = np.shape(first)
        self._rows = np.zeros((self.maxlen, *shape), dtype=self.dtype)

    def __len__(self) -> int:
        return self._len

    def _out(self, row: np.ndarray) -> object:
        if self._keys is not None:
            return {k: row[i].copy() for i, k in enumerate(self._keys)}
        if row.ndim:
            return row.copy()
        return row.item()

    def __getitem__(self, i: int) -> object:
        if not -self._len <= i < self._len:
            raise IndexError(f"Ring index {i} out of range ({self._len} values)")
        return self._out(self._rows[(self._next - self._len + i % self._len) % self.maxlen])

    def __iter__(self) -> Iterator[object]:
        for i in range(self._len):
            yield self._out(self._rows[(self._next - self._len + i) % self.maxlen])


# the Log series a window keeps in a Ring (numbers, vectors, flags), and their dtype; the
# others (phases, states, contact tuples) are references to shared objects, kept in deques
RING_SERIES = {"t": float, "com": float, "zmp": float, "zmp_margin": float, "tilt": float,
               "soles": float, "qpos": float, "com_ref": float, "zmp_ref": float,
               "attitude": float, "value": float, "count": np.int64, "eflag": bool,
               "jflag": bool, "aflag": bool, "sflag": bool}


def windowed_log(ticks: int) -> Log:
    """A Log whose series keep the last ``ticks`` ticks (and touchdowns)."""
    if ticks < 1:
        raise ParameterError(f"mujoco_bridge.log_window: {ticks} ticks; at least one")

    def series(name: str) -> Ring | deque:
        return Ring(ticks, RING_SERIES[name]) if name in RING_SERIES else deque(maxlen=ticks)

    return Log(**{name: series(name) for name in TRUTH_SERIES + JUDGE_SERIES},
               **{name: {s.value: series(name) for s in Source} for name in SOURCE_SERIES},
               touchdowns=deque(maxlen=ticks))
