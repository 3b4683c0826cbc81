"""Judge of Suspension (eqs 1-9): properties over random inputs (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrp2_suspension.core.gait import Phase
from hrp2_suspension.core.judge import (
    JudgeConfig,
    JudgeInputs,
    JudgeOfSuspension,
    Source,
    acceptable_period,
    posture_error,
)
from hrp2_suspension.core.types import References


def make_ref(t: float = 0.0, body_x: float = 0.0, right_x: float = 0.15, left_x: float = -0.15,
             right_z: float = 0.0, left_z: float = 0.0) -> References:
    return References(
        t=t,
        joints=np.zeros(12),
        body_pos=np.array([body_x, 0.0, 0.7]),
        body_vel=np.array([0.4, 0.0, 0.0]),
        body_acc=np.zeros(3),
        body_rpy=np.zeros(3),
        soles={"right": np.array([right_x, -0.06, right_z]),
               "left": np.array([left_x, 0.06, left_z])},
        sole_rpy={"right": np.zeros(3), "left": np.zeros(3)},
        zmp=np.zeros(2),
        com=np.array([body_x, 0.0, 0.78]),
        com_vel=np.zeros(3),
        phase=Phase.DOUBLE,
        support=None,
    )


def inputs(t: float, phi: float = 0.0, force: float = 300.0, slip: float | None = None,
           servo: float = 0.0, saturated: bool = False, sensor: bool = False) -> JudgeInputs:
    return JudgeInputs(t=t, attitude=np.array([phi, 0.0]),
                       foot_force_z={"right": force, "left": 100.0}, slip_speed=slip,
                       servo_error_max=servo, servo_saturated=saturated, sensor_fault=sensor,
                       operator_request=False)


def test_posture_error_is_eq1() -> None:
    assert posture_error(np.array([0.01, -0.02, 0.3]), np.array([0.04, 0.02])) == pytest.approx(
        math.hypot(0.03, 0.04)
    )


def test_aflag_eqs_6_to_8() -> None:
    # body midway between the feet: equal distances -> Aflag
    a, eps = acceptable_period(make_ref(body_x=0.0), 0.01, 1e-4)
    assert a and eps == pytest.approx(0.0, abs=1e-12)
    # body 1 cm off the middle: |d_R - d_L| ~ 2 cm > epsilon
    a, eps = acceptable_period(make_ref(body_x=0.01), 0.01, 1e-4)
    assert not a and eps > 0.01
    # a swing foot in the air: heights differ -> no Aflag even in the middle
    a, _ = acceptable_period(make_ref(body_x=0.0, left_z=0.02), 0.01, 1e-4)
    assert not a


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 0.1), st.booleans(), st.booleans()), min_size=1,
                max_size=120))
def test_counters_latches_and_sflag(seq: list[tuple[float, bool, bool]]) -> None:
    cfg = JudgeConfig()
    judge = JudgeOfSuspension(cfg)
    latched: set[Source] = set()
    sflag_seen = False
    for k, (phi, aflag_wanted, sat) in enumerate(seq):
        t = 0.005 * k
        ref = make_ref(t, body_x=0.0 if aflag_wanted else 0.05)
        state = judge.step(ref, inputs(t, phi=phi, saturated=sat))
        for source, s in state.sources.items():
            assert 0 <= s.count <= cfg.count_max(source)  # eq 3-2
            if source in latched:
                assert s.jflag  # eq 4: never reset
            if s.jflag:
                latched.add(source)
        if state.sflag and not sflag_seen:
            # eq 9: rises only where Aflag and some Jflag are 1 together
            assert state.aflag and state.jflag
            assert state.t_s == pytest.approx(t)
            sflag_seen = True
        if sflag_seen:
            assert state.sflag
    if judge.state.trigger is not None:
        assert judge.state.sources[judge.state.trigger].jflag


def test_counter_needs_count_max_consecutive_net_errors() -> None:
    cfg = JudgeConfig(posture_threshold=0.035, posture_count_max=4)
    judge = JudgeOfSuspension(cfg)
    ref = make_ref(body_x=0.05)  # no Aflag
    pattern = [0.05, 0.05, 0.05, 0.0, 0.05, 0.05]  # +1 +1 +1 -1 +1 +1 -> reaches 4 at the end
    for k, phi in enumerate(pattern):
        state = judge.step(ref, inputs(0.005 * k, phi=phi))
        if k < len(pattern) - 1:
            assert not state.sources[Source.POSTURE].jflag
    assert state.sources[Source.POSTURE].jflag
    assert state.trigger is Source.POSTURE and state.t_judge == pytest.approx(0.025)
    assert not state.sflag  # waiting for Aflag (Basic Idea III)
    state = judge.step(make_ref(0.03, body_x=0.0), inputs(0.03))
    assert state.sflag and state.t_s == pytest.approx(0.03)


def test_operator_latches_at_once_and_only_once() -> None:
    judge = JudgeOfSuspension()
    assert judge.request_stop() is True
    assert judge.state.sources[Source.OPERATOR].jflag
    assert judge.state.trigger is Source.OPERATOR
    for _ in range(1000):
        assert judge.request_stop() is False
    assert judge.state.trigger is Source.OPERATOR


def test_first_source_is_recorded() -> None:
    judge = JudgeOfSuspension(JudgeConfig(impact_count_max=1, posture_count_max=4))
    ref = make_ref(body_x=0.05)
    judge.step(ref, inputs(0.0, phi=0.1))
    judge.step(ref, inputs(0.005, phi=0.1, force=2000.0))  # impact latches at once
    for k in range(2, 6):
        judge.step(ref, inputs(0.005 * k, phi=0.1))
    assert judge.state.trigger is Source.IMPACT
    assert judge.state.sources[Source.POSTURE].jflag


def test_bad_config_is_refused() -> None:
    with pytest.raises(ValueError, match="posture_threshold"):
        JudgeConfig(posture_threshold=-0.1)
    with pytest.raises(ValueError, match="slip_count_max"):
        JudgeConfig(slip_count_max=0)
