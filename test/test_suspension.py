"""Suspension Motion Generator (eqs 10-13) and the Motion Suspension System."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_judge import inputs

from hrp2_suspension.core.gait import GaitParameters, Phase
from hrp2_suspension.core.judge import JudgeOfSuspension
from hrp2_suspension.core.pattern import PatternConfig, PatternGenerator
from hrp2_suspension.core.robot import SIDES, RobotModel
from hrp2_suspension.core.suspension import (
    LinearDecelerationStop,
    Memorised,
    MotionSuspensionSystem,
    SuspensionConfig,
    SuspensionState,
    eq13,
)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


def memorised(v: np.ndarray, t_s: float = 1.0) -> Memorised:
    return Memorised(
        t_s=t_s,
        soles={"right": np.array([0.15, -0.06, 0.0]), "left": np.array([-0.15, 0.06, 0.0])},
        sole_rpy={s: np.zeros(3) for s in SIDES},
        body_pos=np.array([0.0, 0.0, 0.7]),
        body_vel=v,
        body_rpy=np.zeros(3),
        com_offset=np.array([0.01, 0.0, 0.0]),
    )


@settings(max_examples=50, deadline=None)
@given(vx=st.floats(0.0, 1.0), vy=st.floats(-0.2, 0.2), t_e=st.floats(0.1, 1.0))
def test_eqs_10_11_continuity_and_monotone_deceleration(vx: float, vy: float, t_e: float) -> None:
    stop = LinearDecelerationStop(RobotModel.__new__(RobotModel), t_e, 0.77, 0.12)
    m = memorised(np.array([vx, vy, 0.0]))
    stop.start(m)
    pos, vel, _ = stop.body(m.t_s)
    np.testing.assert_allclose(pos, m.body_pos, atol=1e-12)  # continuity of eq 11
    np.testing.assert_allclose(vel, m.body_vel, atol=1e-12)  # continuity of eq 10
    speeds = []
    last = pos
    for k in range(1, 400):
        t = m.t_s + k * 0.005
        p, v, _ = stop.body(t)
        speeds.append(float(np.linalg.norm(v)))
        # eq 11 is the integral of eq 10
        assert np.linalg.norm(p - last) <= np.linalg.norm(v) * 0.005 + np.linalg.norm(
            m.body_vel) * 0.005 * 0.005 / t_e + 1e-12
        last = p
    assert all(b <= a + 1e-12 for a, b in zip(speeds, speeds[1:], strict=False))  # never speeds up
    final, v_end, _ = stop.body(m.t_s + t_e + 1.0)
    np.testing.assert_allclose(final, m.body_pos + t_e / 2 * m.body_vel, atol=1e-12)
    assert np.all(v_end == 0.0)


def test_eq13_both_sides() -> None:
    m = memorised(np.array([0.6, 0.0, 0.0]))
    e = eq13(m, 0.4, 0.8, 0.12)
    d = np.hypot(0.30, 0.12)
    axis = np.array([0.30, -0.12]) / d
    v_y = abs(0.6 * axis[0])
    assert e.v_y == pytest.approx(v_y)
    assert e.lhs == pytest.approx(0.8 * v_y / (9.81 * 0.4) + 0.4 / 2 * v_y)
    assert e.rhs == pytest.approx(d / 2 + 0.12)
    assert e.satisfied == (e.lhs <= e.rhs)


def test_bad_suspension_config() -> None:
    with pytest.raises(ValueError, match="t_e"):
        SuspensionConfig(t_e=0.01)  # 0 is "chosen by eq 13"; else >= 0.05 s
    with pytest.raises(ValueError, match="t_e"):
        SuspensionConfig(t_e=-0.3)
    with pytest.raises(ValueError, match="strategy"):
        SuspensionConfig(strategy="teleport")


def test_system_passes_the_pattern_through_then_holds_the_feet(robot: RobotModel) -> None:
    gait = GaitParameters(speed=1.35 / 3.6, step_period=0.8, ds_ratio=0.1875, stand_time=3.0)
    pattern = PatternGenerator(robot, gait, PatternConfig())
    system = MotionSuspensionSystem(
        JudgeOfSuspension(), LinearDecelerationStop(robot, 0.3, pattern.z_c, 0.12)
    )
    t_request = 4.3
    outputs, states = [], []
    for _ in range(int(7.0 / 0.005)):
        ref = pattern.tick()
        if abs(ref.t - t_request) < 1e-9:
            assert system.request_stop()
        out, _ = system.step(ref, inputs(ref.t))
        if system.memorised is None:
            assert out is ref  # Basic Idea II: untouched before t_s
        outputs.append(out)
        states.append(system.state)
    t_s = system.judge.state.t_s
    assert t_s is not None and t_s > t_request
    i_s = next(i for i, o in enumerate(outputs) if o.t >= t_s)
    held = outputs[i_s].soles
    assert outputs[i_s].phase is Phase.DOUBLE
    for o in outputs[i_s:]:
        for side in SIDES:
            np.testing.assert_array_equal(o.soles[side], held[side])  # feet do not move
    # eq 12: the joint references place the held soles under the modified body
    o = outputs[i_s + 20]
    q = robot.configuration(o.body_pos, np.eye(3), o.joints)
    robot.forward(q)
    for side in SIDES:
        np.testing.assert_allclose(robot.sole_pose(side)[0], held[side], atol=1e-9)
    assert states[-1] is SuspensionState.STOPPED
    assert SuspensionState.JUDGED in states and SuspensionState.SUSPENDING in states


# ------------------------------------------------------------------------------ T_e by eq 13
@given(v=st.floats(0.01, 1.5), z_c=st.floats(0.5, 1.0), other=st.floats(0.05, 2.0))
def test_best_t_e_has_eq_13_s_largest_margin(v: float, z_c: float, other: float) -> None:
    from hrp2_suspension.core.robot import GRAVITY
    from hrp2_suspension.core.suspension import best_t_e

    def lhs(t_e: float) -> float:
        return z_c * v / (GRAVITY * t_e) + t_e / 2.0 * v

    assert lhs(best_t_e(z_c)) <= lhs(other) + 1e-12


def test_t_e_zero_is_chosen_by_eq_13_and_a_tiny_one_is_refused() -> None:
    from hrp2_suspension.core.errors import ParameterError
    from hrp2_suspension.core.suspension import SuspensionConfig, best_t_e, resolve_t_e

    assert resolve_t_e(SuspensionConfig(t_e=0.0).t_e, 0.77) == pytest.approx(best_t_e(0.77))
    assert best_t_e(0.814) == pytest.approx(0.407, abs=1e-3)
    assert resolve_t_e(0.3, 0.77) == 0.3
    with pytest.raises(ParameterError, match="suspension.t_e.*0: chosen by eq 13"):
        SuspensionConfig(t_e=0.01)


def test_run_with_t_e_auto_reports_the_t_e_it_used(tmp_path) -> None:
    """`run obstacle --t-e auto`: the stop uses sqrt(2 z_c / g), the result says so, and eq 13's
    margin is larger than with the default 0.3 s."""
    import json

    from hrp2_suspension.cli import main
    from hrp2_suspension.core.suspension import best_t_e

    out = {}
    for name, t_e in (("auto", "auto"), ("fixed", "0.3")):
        path = tmp_path / f"{name}.json"
        assert main(["run", "obstacle", "--duration", "7.5", "--t-e", t_e,
                     "--json", str(path)]) in (0, None)
        out[name] = json.loads(path.read_text())
    auto, fixed = out["auto"], out["fixed"]
    assert fixed["t_e_s"] == 0.3
    assert auto["t_e_s"] == pytest.approx(best_t_e(0.7716), abs=2e-3)
    assert auto["suspended"] and not auto["fell"] and auto["eq13_satisfied"]
    assert auto["eq13_rhs_m"] - auto["eq13_lhs_m"] > fixed["eq13_rhs_m"] - fixed["eq13_lhs_m"]
