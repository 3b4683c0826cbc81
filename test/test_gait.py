"""Footstep plan: step lengths, ZMP inside the support polygon, swing foot, timeline, defaults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrp2_suspension.core.gait import (
    FAST_GAITS,
    MAX_SPEED_KMH,
    GaitParameters,
    GaitPlan,
    Phase,
    default_gait,
    swing_trajectory,
)
from hrp2_suspension.core.geometry import convex_hull, signed_distance, sole_corners
from hrp2_suspension.core.pattern import PatternConfig
from hrp2_suspension.core.robot import SIDES

SOLE_HALF = (0.12, 0.07)
DT = 0.005
SPEEDS_KMH = (0.5, 1.35, 2.0, 2.8, 4.0)


def _params(speed_kmh: float, **kwargs) -> GaitParameters:
    period, ratio = default_gait(speed_kmh)
    args = {"stand_time": 3.0, "walk_until": 8.0}
    args.update(kwargs)
    return GaitParameters(speed_kmh / 3.6, period, ratio, **args)


@pytest.mark.parametrize("speed_kmh", SPEEDS_KMH)
def test_step_length_is_speed_times_period(speed_kmh: float) -> None:
    p = _params(speed_kmh)
    assert p.step_length == pytest.approx(p.speed * p.step_period)
    assert p.t_ds + p.t_ss == pytest.approx(p.step_period)
    plan = GaitPlan(p)
    steps = plan.steps
    assert len(steps) >= 4
    # landings advance by one step length each, except the last (feet brought together)
    xs = [s.position[0] for s in steps]
    np.testing.assert_allclose(np.diff(xs[:-1]), p.step_length, atol=1e-12)
    assert xs[-1] == pytest.approx(xs[-2], abs=1e-12)
    # the first step is a half stride (from the feet side by side), then full strides
    assert steps[0].position[0] - steps[0].start[0] == pytest.approx(p.step_length)
    for s in steps[1:-1]:
        assert s.position[0] - s.start[0] == pytest.approx(2 * p.step_length)
    # feet keep their lateral place; timing is periodic
    for s in steps:
        assert s.position[1] == pytest.approx(plan.initial[s.side][1])
        assert s.position[2] == 0.0
        assert s.t_land - s.t_lift == pytest.approx(p.t_ss)
    np.testing.assert_allclose(np.diff(plan.touchdown_times()), p.step_period, atol=1e-9)
    assert plan.touchdown_times()[0] == pytest.approx(p.stand_time + p.step_period)


def _support_polygon(state) -> np.ndarray:
    sides = [state.support] if state.support is not None else list(SIDES)
    corners = [sole_corners(state.soles[s], 0.0, *SOLE_HALF) for s in sides]
    return convex_hull(np.vstack(corners))


@pytest.mark.parametrize("speed_kmh", SPEEDS_KMH)
def test_zmp_reference_inside_support_polygon(speed_kmh: float) -> None:
    plan = GaitPlan(_params(speed_kmh))
    worst = math.inf
    phases = set()
    for k in range(int((plan.t_end_walk + 1.0) / DT)):
        state = plan.state_at(k * DT)
        phases.add(state.phase)
        if state.support is not None:
            # the support foot is on the floor, the other one in the air (after lift-off)
            assert state.soles[state.support][2] == 0.0
        worst = min(worst, signed_distance(state.zmp, _support_polygon(state)))
    assert worst > 0.005, f"ZMP reference {worst:.4f} m from the support polygon edge"
    assert phases == {Phase.STANDING, Phase.DOUBLE, Phase.RIGHT, Phase.LEFT}


def test_zmp_reference_on_support_foot_in_single_support() -> None:
    p = _params(1.35)
    plan = GaitPlan(p)
    step = plan.steps[2]
    t = 0.5 * (step.t_lift + step.t_land)
    state = plan.state_at(t)
    support = state.support
    assert support != step.side
    expected = state.soles[support][:2] + np.array([p.zmp_offset_x, 0.0])
    np.testing.assert_allclose(state.zmp, expected, atol=1e-12)


def test_swing_trajectory_ends_and_peak() -> None:
    start = np.array([0.1, -0.06, 0.0])
    end = np.array([0.7, -0.06, 0.0])
    height, duration = 0.04, 0.65
    for s in (0.0, 1.0):
        pos, vel = swing_trajectory(start, end, height, s, duration)
        np.testing.assert_allclose(vel, 0.0, atol=1e-12)
        assert pos[2] == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(pos, start if s == 0.0 else end, atol=1e-12)
    pos, vel = swing_trajectory(start, end, height, 0.5, duration)
    assert pos[2] == pytest.approx(height)
    assert vel[2] == pytest.approx(0.0, abs=1e-12)
    zs = [swing_trajectory(start, end, height, s, duration)[0][2] for s in np.linspace(0, 1, 201)]
    assert max(zs) == pytest.approx(height)
    assert min(zs) >= 0.0
    # clamped outside [0, 1]
    np.testing.assert_allclose(swing_trajectory(start, end, height, 1.5, duration)[0], end)


def test_swing_velocity_is_derivative_of_position() -> None:
    start = np.array([0.0, 0.06, 0.0])
    end = np.array([0.6, 0.06, 0.02])
    duration, h = 0.65, 1e-6
    for s in np.linspace(0.02, 0.98, 25):
        _, vel = swing_trajectory(start, end, 0.05, s, duration)
        plus, _ = swing_trajectory(start, end, 0.05, s + h, duration)
        minus, _ = swing_trajectory(start, end, 0.05, s - h, duration)
        np.testing.assert_allclose(vel, (plus - minus) / (2 * h * duration), atol=1e-5)


def test_swing_margin_lifts_before_moving() -> None:
    start, end = np.zeros(3), np.array([0.6, 0.0, 0.0])
    pos, _ = swing_trajectory(start, end, 0.04, 0.05, 0.6, margin=0.1)
    assert pos[0] == 0.0 and pos[2] > 0.0
    pos, _ = swing_trajectory(start, end, 0.04, 0.95, 0.6, margin=0.1)
    assert pos[0] == pytest.approx(0.6) and pos[2] > 0.0


def test_plan_swing_foot_in_plan() -> None:
    p = _params(1.35, step_height=0.05)
    plan = GaitPlan(p)
    for step in plan.steps[:-1]:
        lift = plan.state_at(step.t_lift)
        assert lift.soles[step.side][2] == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(lift.sole_velocity[step.side], 0.0, atol=1e-12)
        mid = plan.state_at(0.5 * (step.t_lift + step.t_land))
        assert mid.soles[step.side][2] == pytest.approx(p.step_height)
        before_land = plan.state_at(step.t_land - 1e-9)
        assert before_land.soles[step.side][2] == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(before_land.soles[step.side], step.position, atol=1e-6)
        landed = plan.state_at(step.t_land + 1e-9)
        np.testing.assert_allclose(landed.soles[step.side], step.position, atol=1e-12)


def test_right_foot_swings_first() -> None:
    p = _params(1.35)
    plan = GaitPlan(p)
    assert plan.steps[0].side == "right"
    assert [s.side for s in plan.steps[:4]] == ["right", "left", "right", "left"]
    state = plan.state_at(plan.steps[0].t_lift + 0.1)
    assert state.phase == Phase.LEFT
    assert state.support == "left"
    assert state.soles["right"][2] > 0.0
    assert state.soles["left"][2] == 0.0
    assert plan.initial["right"][1] < 0 < plan.initial["left"][1]


def test_timeline_phases() -> None:
    p = _params(1.35)
    plan = GaitPlan(p)
    assert plan.state_at(0.0).phase == Phase.STANDING
    assert plan.state_at(p.stand_time - DT).phase == Phase.STANDING
    assert plan.state_at(p.stand_time + 0.5 * p.t_ds).phase == Phase.DOUBLE
    assert plan.state_at(plan.t_end_walk + 0.1).phase == Phase.STANDING
    # ZMP at the midpoint of the feet while standing
    np.testing.assert_allclose(plan.state_at(1.0).zmp, [0.0, 0.0], atol=1e-12)


def test_zero_speed_plan_stands() -> None:
    p = GaitParameters(0.0, 0.8, 0.2)
    plan = GaitPlan(p)
    assert plan.steps == []
    state = plan.state_at(5.0)
    assert state.phase == Phase.STANDING
    np.testing.assert_allclose(state.zmp, 0.0, atol=1e-12)


@pytest.mark.parametrize("speed_kmh", (1.35, 2.8))
def test_standing_phase_covers_preview_horizons(speed_kmh: float) -> None:
    # the gait the closed loop builds (RunSpec.stand_time = 3 s) with the default pattern config
    from hrp2_suspension.loop import RunSpec

    p = _params(speed_kmh, stand_time=RunSpec().stand_time)
    plan = GaitPlan(p)
    cfg = PatternConfig()
    horizons = cfg.preview_time + cfg.second_stage_time
    first_lift = plan.steps[0].t_lift
    assert first_lift >= horizons
    # the ZMP reference does not move before the stand time
    assert np.allclose(plan.zmp_at(p.stand_time), plan.zmp_at(0.0))
    assert not np.allclose(plan.zmp_at(first_lift), plan.zmp_at(0.0))


def test_default_stand_time_covers_default_horizons() -> None:
    cfg = PatternConfig()
    assert GaitParameters(0.375, 0.8, 0.1875).stand_time >= cfg.preview_time + cfg.second_stage_time


def test_zmp_reference_continuous_at_end_of_walk() -> None:
    p = _params(1.35)
    plan = GaitPlan(p)
    before = plan.zmp_at(plan.t_end_walk - 1e-9)
    after = plan.zmp_at(plan.t_end_walk)
    np.testing.assert_allclose(before, after, atol=1e-6)


def test_default_gait_interpolation() -> None:
    period, ratio = default_gait(1.35)
    assert period == pytest.approx(0.8)
    assert ratio == pytest.approx(0.1875)
    period, ratio = default_gait(2.8)
    assert period == pytest.approx(0.45)
    assert ratio == pytest.approx(0.10 / 0.45)
    assert ratio == pytest.approx(0.222, abs=1e-3)
    # in between: step length interpolated, period from it
    period, ratio = default_gait(2.075)
    assert 0.1875 < ratio < 0.10 / 0.45
    assert period * 2.075 / 3.6 == pytest.approx(0.325)
    # clamped outside the measured range
    assert default_gait(0.0) == (0.8, 0.1875)
    assert default_gait(0.5)[0] == pytest.approx(1.2)
    # above 2.8 km/h: the measured fast gaits, continuous at 2.8 km/h
    assert default_gait(2.8 + 1e-9) == pytest.approx(default_gait(2.8))
    assert default_gait(3.6) == pytest.approx((0.43, 0.06))
    assert default_gait(4.0) == pytest.approx((0.41, 0.07))
    assert FAST_GAITS[-1][0] == MAX_SPEED_KMH  # no run asks for a speed without a gait
    periods = [default_gait(v)[0] for v in np.linspace(2.8, 4.0, 13)]
    assert all(b < a for a, b in zip(periods, periods[1:], strict=False))  # quicker steps
    period, ratio = default_gait(3.6)
    assert period * ratio == pytest.approx(0.026, abs=0.001)  # a double support of 26 ms


@pytest.mark.parametrize(
    "kwargs",
    [
        {"speed": -0.1},
        {"speed": 4.01 / 3.6},
        {"speed": 6.0 / 3.6},
        {"ds_ratio": 0.0},
        {"ds_ratio": 0.04},
        {"ds_ratio": 0.7},
        {"step_period": 0.1},
        {"step_period": 3.5},
        {"stand_time": -1.0},
    ],
)
def test_gait_parameters_reject(kwargs) -> None:
    args = {"speed": 0.375, "step_period": 0.8, "ds_ratio": 0.1875}
    args.update(kwargs)
    with pytest.raises(ValueError):
        GaitParameters(**args)


def test_gait_parameters_accept_limits() -> None:
    assert GaitParameters(0.0, 0.8, 0.05).speed == 0.0
    assert GaitParameters(4.0 / 3.6, 0.45, 0.6).speed == pytest.approx(4.0 / 3.6)


def test_a_fast_walk_starts_gently_on_a_lower_waist() -> None:
    """Above 2.8 km/h the stride grows over the first three steps and the waist is lower (so
    that 3.3 km/h is within the legs' reach); up to 2.8 km/h nothing changes."""
    from hrp2_suspension.core.gait import fast_gait
    from hrp2_suspension.params import settings_from_config
    from hrp2_suspension.run_setup import RunSetup
    from hrp2_suspension.spec import RunSpec

    assert fast_gait(2.8) == (0, 0.0)
    settings = settings_from_config()
    slow = RunSetup.from_spec(RunSpec(scenario="walk", speed_kmh=2.8, duration=8.0), settings)
    fast = RunSetup.from_spec(RunSpec(scenario="walk", speed_kmh=3.3, duration=8.0), settings)
    assert slow.settings.pattern.body_height == settings.pattern.body_height
    assert fast.settings.pattern.body_height == pytest.approx(
        settings.pattern.body_height - 0.025)
    assert fast.z_c < slow.z_c
    def advances(setup: RunSetup) -> list[float]:
        """How far each landing is ahead of the other foot, m."""
        xs = [0.0] + [float(step.position[0]) for step in setup.plan.steps[:6]]
        return [b - a for a, b in zip(xs, xs[1:], strict=False)]

    full = fast.gait.step_length
    assert advances(fast) == pytest.approx([full / 4, full / 2, 3 * full / 4, full, full, full])
    assert advances(slow) == pytest.approx([slow.gait.step_length] * 6)
