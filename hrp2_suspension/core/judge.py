"""Judge of Suspension (Kaneko et al., §4.1-4.2, eqs 1-9).

Every source of trouble gives an error flag Eflag each 5 ms tick; each flag drives an accumulative
counter clamped to [0, count_max] (eq 3); a source's judge flag Jflag latches once its counter
reaches count_max (eq 4) and is never reset by the judge itself ("due to safety first").
Suspension may start only near the middle of double support: Aflag (eqs 6-8) compares the
horizontal distances from the body to both reference feet and requires equal foot heights.
Sflag (eq 9) latches once some Jflag and Aflag are 1 together; t_s is the tick it rises.

One source is this package's addition to the paper's list: ``reference``, the Pattern Generator's
references missing for a tick (a dead or late pattern generator). With no pattern there is no
future middle of double support to wait for, so its Jflag starts the suspension at once (an
exception to eq 9, documented at :meth:`JudgeOfSuspension.step`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from .bounds import bounded, check_fields
from .types import References


class Source(StrEnum):
    """Sources of a suspension judgement (the result record's ``trigger`` values)."""

    POSTURE = "posture"  # body-posture error, eqs 1-2
    IMPACT = "impact"  # excessive foot force
    SLIP = "slip"  # slip observer
    SERVO = "servo"  # servo tracking error or torque saturation
    SENSOR = "sensor"  # invalid (NaN/Inf) or stale ("disconnected") sensor data
    OPERATOR = "operator"  # stop request from the operator terminal
    REFERENCE = "reference"  # the pattern generator's references missing (dead or late)
    CAPTURE_POINT = "capture_point"  # the measured capture point off the reference one (a push)


def _positive(default: float) -> float:
    return bounded(default, 0.0, exclusive_minimum=True)


def _count(default: int) -> int:
    return bounded(default, 1, 100000)


@dataclass(frozen=True)
class JudgeConfig:
    """Thresholds and count_max per source (count_max in 5 ms ticks)."""

    posture_threshold: float = _positive(0.035)  # phi_threshold, rad (eq 2)
    posture_count_max: int = _count(4)  # count_phi_max (eq 3-2): 20 ms held
    impact_threshold: float = _positive(800.0)  # N, vertical force on a foot (weight: 569 N)
    impact_count_max: int = _count(1)
    slip_threshold: float = _positive(0.1)  # m/s, relative speed of the two loaded soles
    slip_count_max: int = _count(4)
    slip_min_force: float = _positive(100.0)  # N, both feet must carry this for the observer
    servo_error_threshold: float = _positive(0.15)  # rad, tracking error of any joint
    servo_count_max: int = _count(4)  # ticks of saturation or excessive tracking error
    stale_ticks: int = _count(4)  # no new (or bit-identical) IMU/F-T sample for this many ticks
    sensor_count_max: int = _count(2)
    reference_count_max: int = _count(2)  # ticks without a new pattern reference before Jflag
    aflag_margin: float = _positive(0.01)  # epsilon of eq 8, m
    foot_height_tolerance: float = _positive(1e-4)  # m, "equal" foot heights of eq 8
    # beyond the paper, off by default (it keeps the paper's results): the measured capture
    # point (estimated CoM and its velocity) |xi - xi_ref| m from the reference's is an error
    # (a push or a trip, judged before the posture error grows)
    capture_point_source: bool = False
    capture_point_threshold: float = _positive(0.08)
    capture_point_count_max: int = _count(4)

    def __post_init__(self) -> None:
        check_fields(self, "judge")

    def count_max(self, source: Source) -> int:
        return {
            Source.POSTURE: self.posture_count_max,
            Source.IMPACT: self.impact_count_max,
            Source.SLIP: self.slip_count_max,
            Source.SERVO: self.servo_count_max,
            Source.SENSOR: self.sensor_count_max,
            Source.OPERATOR: 1,  # the operator's request latches at once
            Source.REFERENCE: self.reference_count_max,
            Source.CAPTURE_POINT: self.capture_point_count_max,
        }[source]


@dataclass
class JudgeInputs:
    """What the judge sees at one tick (already converted from sensors by the caller)."""

    t: float
    attitude: np.ndarray  # estimated body (roll, pitch), rad (Kalman filter)
    foot_force_z: dict[str, float]  # measured vertical force per foot, N
    slip_speed: float | None  # slip observer: relative speed of the loaded soles, m/s
    servo_error_max: float  # max |q_cmd - q| over the joints, rad
    servo_saturated: bool  # any joint at its torque limit
    sensor_fault: bool  # non-finite or stale sensor data seen this tick
    operator_request: bool  # the operator asked to stop (edge or level)
    reference_lost: bool = False  # no new pattern reference this tick (the last one reused)
    capture_point_error: float = 0.0  # m, |measured capture point - the reference's|


@dataclass
class SourceState:
    """Eflag, counter and Jflag of one source (eqs 2-4)."""

    eflag: bool = False
    count: int = 0
    jflag: bool = False
    value: float = 0.0  # the monitored quantity (phi_err, force, ...) for plots


@dataclass
class JudgeState:
    """Every flag of Fig 5 after a tick."""

    t: float = 0.0
    sources: dict[Source, SourceState] = field(
        default_factory=lambda: {s: SourceState() for s in Source}
    )
    aflag: bool = False
    epsilon_j: float = 0.0
    sflag: bool = False
    t_judge: float | None = None  # first Jflag
    trigger: Source | None = None  # the source whose Jflag latched first
    t_s: float | None = None  # Sflag rising edge

    @property
    def jflag(self) -> bool:
        return any(s.jflag for s in self.sources.values())


def acceptable_period(
    ref: References, margin: float, height_tolerance: float
) -> tuple[bool, float]:
    """Aflag of eqs 6-8 and epsilon_j from the reference feet and body.

    ^b p_Rf = p_Rf^ref - p_b^ref, ^b p_Lf = p_Lf^ref - p_b^ref (eq 6);
    eps_j = | |(x, y)_R| - |(x, y)_L| | (eq 7); Aflag = eps_j <= eps and equal heights (eq 8).
    """
    b_r = ref.soles["right"] - ref.body_pos
    b_l = ref.soles["left"] - ref.body_pos
    eps_j = abs(math.hypot(b_r[0], b_r[1]) - math.hypot(b_l[0], b_l[1]))
    same_height = abs(b_r[2] - b_l[2]) <= height_tolerance
    return bool(eps_j <= margin and same_height), eps_j


def posture_error(ref_rpy: np.ndarray, attitude: np.ndarray) -> float:
    """phi_err = sqrt((phi_r^ref - phi_r)^2 + (phi_p^ref - phi_p)^2) (eq 1), rad."""
    return math.hypot(float(ref_rpy[0] - attitude[0]), float(ref_rpy[1] - attitude[1]))


class JudgeOfSuspension:
    """Accumulative judgement per source, Aflag and Sflag; one :meth:`step` per 5 ms tick."""

    def __init__(self, config: JudgeConfig | None = None) -> None:
        self.config = config or JudgeConfig()
        self.state = JudgeState()
        self._count_max: tuple[JudgeConfig, dict[Source, int]] | None = None

    def _eflags(self, ref: References, inputs: JudgeInputs) -> dict[Source, tuple[bool, float]]:
        c = self.config
        phi_err = posture_error(ref.body_rpy, inputs.attitude)
        force = max(inputs.foot_force_z.values())
        slip = inputs.slip_speed
        return {
            Source.POSTURE: (phi_err >= c.posture_threshold, phi_err),  # eq 2
            Source.IMPACT: (force >= c.impact_threshold, force),
            Source.SLIP: (slip is not None and slip >= c.slip_threshold, slip or 0.0),
            Source.SERVO: (
                inputs.servo_saturated or inputs.servo_error_max >= c.servo_error_threshold,
                inputs.servo_error_max,
            ),
            Source.SENSOR: (inputs.sensor_fault, float(inputs.sensor_fault)),
            Source.OPERATOR: (inputs.operator_request, float(inputs.operator_request)),
            Source.REFERENCE: (inputs.reference_lost, float(inputs.reference_lost)),
            Source.CAPTURE_POINT: (c.capture_point_source
                                   and inputs.capture_point_error >= c.capture_point_threshold,
                                   inputs.capture_point_error),
        }

    def request_stop(self) -> bool:
        """Latch the operator source now (the operator terminal's request). Returns whether the
        request was new."""
        src = self.state.sources[Source.OPERATOR]
        if src.jflag:
            return False
        src.eflag, src.count, src.jflag = True, 1, True
        self._note_jflag(Source.OPERATOR, self.state.t)
        return True

    def raised(self) -> list[Source]:
        """The sources whose Eflag the last tick raised (the operator's aside: its request is
        an event, not a condition that lasts)."""
        return [src for src, st in self.state.sources.items()
                if st.eflag and src is not Source.OPERATOR]

    def release(self) -> None:
        """Clear every counter, Eflag, Jflag and Sflag and the first trigger, as at the start.
        Eq 4's latch is never reset by the judge itself: only this call, the operator's release
        of a robot at rest (:meth:`~.suspension.MotionSuspensionSystem.release`), clears it."""
        self.state = JudgeState(t=self.state.t)

    def _note_jflag(self, source: Source, t: float) -> None:
        if self.state.trigger is None:
            self.state.trigger = source
            self.state.t_judge = t

    def step(self, ref: References, inputs: JudgeInputs, immediate: bool = False) -> JudgeState:
        """Update every flag for this tick (the reference is the Pattern Generator's).
        ``immediate``: Sflag rises with the first Jflag, in any phase (``suspension.gate``), not
        only at Aflag (eq 9)."""
        st = self.state
        st.t = inputs.t
        if self._count_max is None or self._count_max[0] is not self.config:
            # count_max per source, built once per config rather than once per source and tick
            self._count_max = (self.config, {s: self.config.count_max(s) for s in Source})
        count_max = self._count_max[1]
        for source, (eflag, value) in self._eflags(ref, inputs).items():
            s = st.sources[source]
            s.eflag, s.value = bool(eflag), float(value)
            if s.jflag:
                continue  # latched: eq 4 never resets
            cmax = count_max[source]
            s.count = min(s.count + 1, cmax) if eflag else max(s.count - 1, 0)  # eq 3
            if s.count >= cmax:  # eq 4
                s.jflag = True
                self._note_jflag(source, inputs.t)
        st.aflag, st.epsilon_j = acceptable_period(
            ref, self.config.aflag_margin, self.config.foot_height_tolerance
        )
        # eq 9; a lost pattern will never bring the middle of double support (Aflag), so its
        # Jflag alone starts the stop (the generator then lands a lifted foot)
        no_pattern = st.sources[Source.REFERENCE].jflag
        if not st.sflag and st.jflag and (st.aflag or no_pattern or immediate):
            st.sflag = True
            st.t_s = inputs.t
        return st
