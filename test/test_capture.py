"""Issue 13: the capture-point stop and the immediate gate (core properties, then whole runs)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_judge import inputs

from hrp2_suspension.core.capture import (
    CP_REACH,
    MAX_STEP,
    CapturePointStop,
    capture_point,
    choose_landing,
    plan_capture,
)
from hrp2_suspension.core.errors import ParameterError
from hrp2_suspension.core.geometry import signed_distance, support_polygon
from hrp2_suspension.core.judge import JudgeOfSuspension
from hrp2_suspension.core.robot import GRAVITY, SIDES, RobotModel
from hrp2_suspension.core.suspension import (
    Memorised,
    MotionSuspensionSystem,
    StepCompletion,
    SuspensionConfig,
)

Z_C = 0.814
OMEGA = math.sqrt(GRAVITY / Z_C)
HL, HW = 0.12, 0.07  # the shipped model's sole half length and width


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


def test_the_capture_point_of_a_pendulum_at_rest_is_its_com() -> None:
    assert np.array_equal(capture_point(np.array([0.3, -0.1, 0.8]), np.zeros(3), Z_C),
                          [0.3, -0.1])
    moving = capture_point(np.array([0.0, 0.0, 0.8]), np.array([0.5, 0.0, 0.0]), Z_C)
    assert moving == pytest.approx([0.5 / OMEGA, 0.0])
    with pytest.raises(ValueError, match="z_c"):
        capture_point(np.zeros(3), np.zeros(3), 0.0)


@settings(max_examples=200, deadline=None)
@given(xi_x=st.floats(-0.6, 0.9), planned_x=st.floats(-0.3, 0.6), planned_y=st.floats(-0.25, 0.25),
       body_x=st.floats(-0.2, 0.4))
def test_a_landing_is_within_reach_and_never_on_the_support_foot(xi_x, planned_x, planned_y,
                                                                 body_x) -> None:
    support = np.array([0.1, 0.09, 0.0])
    xi = np.array([xi_x, 0.0])
    land = choose_landing(support, np.array([planned_x, planned_y, 0.0]), xi, body_x, HL, HW)
    assert abs(land[0] - support[0]) <= MAX_STEP + 1e-12
    at_max = abs(land[0] - support[0]) >= MAX_STEP - 1e-12
    assert abs(land[0] - body_x) <= CP_REACH + 1e-12 or at_max
    apart_x = abs(land[0] - support[0]) >= 2 * HL - 1e-12
    apart_y = abs(land[1] - support[1]) >= 2 * HW - 1e-12
    assert apart_x or apart_y  # the two sole rectangles do not overlap
    assert land[2] == support[2]


def test_a_landing_centres_the_double_support_on_the_capture_point() -> None:
    support = np.array([0.0, 0.09, 0.0])
    planned = np.array([0.25, -0.09, 0.0])
    land = choose_landing(support, planned, np.array([0.12, 0.0]), 0.1, HL, HW)
    assert land[0] == pytest.approx(0.24) and land[1] == planned[1]  # (0 + 0.24) / 2 = 0.12
    # a capture point far ahead: as far as a step goes
    far = choose_landing(support, planned, np.array([0.60, 0.0]), 0.5, HL, HW)
    assert far[0] == pytest.approx(MAX_STEP)
    # pushed towards the swing side: the landing moves out under it, the sole centred on it
    wide = choose_landing(support, planned, np.array([0.12, -0.25]), 0.1, HL, HW, margin=0.02)
    assert wide[1] == pytest.approx(-0.25)


def test_a_sideways_push_measured_at_t_s_moves_the_capture_step_out(robot) -> None:
    """Standing in double support, the references still; the capture-point source measured the
    body 0.4 m/s to the left of them: the left foot steps out under the capture point (the right
    one, farther from it, could only cross in front of it), which ends inside the new double
    support; no step without the measurement, nor for one a sole absorbs."""
    def standing(lateral: float) -> Memorised:
        soles = {"right": np.array([0.0, -0.06, 0.0]), "left": np.array([0.0, 0.06, 0.0])}
        return Memorised(
            t_s=1.0, soles=soles, sole_rpy={s: np.zeros(3) for s in SIDES},
            body_pos=np.array([-0.02, 0.0, 0.66]), body_vel=np.zeros(3), body_rpy=np.zeros(3),
            com_offset=np.array([0.02, 0.0, 0.0]),
            measured_lateral_xi=lateral / OMEGA)  # the lateral speed as a capture point
    pushed = CapturePointStop(robot, Z_C, 0.12)
    pushed.start(standing(0.4))
    c = pushed.memorised.completion
    assert c is not None and c.foot == "left"
    assert c.target[1] > 0.06 + 0.05  # out to the left, beyond the planned width
    assert pushed.memorised.body_vel[1] == pytest.approx(0.4)
    assert pushed.capture_margin is not None and pushed.capture_margin >= 0.0
    for lateral in (0.0, 0.1, float("nan")):  # nothing, what a sole absorbs, no estimate
        still = CapturePointStop(robot, Z_C, 0.12)
        still.start(standing(lateral))
        assert still.memorised.completion is None
        assert still.memorised.body_vel[1] == 0.0


@settings(max_examples=60, deadline=None)
@given(cx=st.floats(-0.1, 0.1), vx=st.floats(-0.4, 0.6), vy=st.floats(-0.2, 0.2))
def test_a_capture_plan_is_a_pendulum_with_its_zmp_in_the_feet(cx, vx, vy) -> None:
    soles = {"right": np.array([0.15, -0.09, 0.0]), "left": np.array([-0.1, 0.09, 0.0])}
    inside = support_polygon(soles, {s: 0.0 for s in SIDES}, list(SIDES), HL, HW, 0.02)
    com = np.array([cx, 0.0])
    vel = np.array([vx, vy])
    xi = com + vel / OMEGA
    plan = plan_capture(com, vel, xi, inside, OMEGA)
    c0, v0, _ = plan.state(0.0)
    assert c0 == pytest.approx(com, abs=1e-12) and v0 == pytest.approx(vel, abs=1e-12)
    for tau in np.linspace(0.0, plan.settle, 25):
        c, _, a = plan.state(float(tau))
        zmp = c - a / OMEGA**2  # the linear inverted pendulum's ZMP of this motion
        assert zmp == pytest.approx(plan.zmp(float(tau)), abs=1e-9)
        if signed_distance(xi, inside) >= 0.0:
            assert signed_distance(zmp, inside) >= -1e-9  # inside the inset feet
    c_end, v_end, _ = plan.state(plan.settle)
    # at rest then: the speed down to a few per cent of the motion's own scale
    scale = np.linalg.norm(vel) + OMEGA * np.linalg.norm(plan.d)
    assert np.linalg.norm(v_end) <= 0.05 * scale + 1e-9


def _memorised(support_lifted: bool, vel: float) -> Memorised:
    soles = {"right": np.array([0.25, -0.06, 0.0]), "left": np.array([0.0, 0.06, 0.0])}
    if support_lifted:
        soles["right"] = np.array([0.15, -0.06, 0.03])
    return Memorised(t_s=1.0, soles=soles, sole_rpy={s: np.zeros(3) for s in SIDES},
                     body_pos=np.array([0.1, 0.0, 0.7]), body_vel=np.array([vel, 0.0, 0.0]),
                     body_rpy=np.zeros(3), com_offset=np.array([0.01, 0.0, 0.0]))


def test_single_support_finishes_the_step_where_the_capture_point_lies(robot) -> None:
    stop = CapturePointStop(robot, Z_C, 0.12)
    m = replace(_memorised(True, 0.5), completion=StepCompletion(
        duration=0.2, target=np.array([0.3, -0.06, 0.0]), zmp=np.array([0.0, 0.06])))
    stop.start(m)
    landed = stop.memorised.soles["left"], stop.memorised.completion.target
    assert landed[1][2] == 0.0 and stop.capture_margin is not None and stop.capture_margin > 0
    # the swing foot is down at the end of the completion; both stay where they are after
    late = stop.references(1.0 + 0.2 + stop.t_e + 0.5, _template(robot))
    assert late.support is None and np.allclose(late.soles["right"], landed[1])
    assert np.allclose(late.body_vel, 0.0)
    assert stop.finished(1.0 + 0.2 + stop.t_e)


def test_double_support_with_the_capture_point_at_the_toes_takes_one_step(robot) -> None:
    stop = CapturePointStop(robot, Z_C, 0.12)
    fast = _memorised(False, 0.9)  # xi far ahead of the front sole
    stop.start(fast)
    c = stop.memorised.completion
    assert c is not None and c.foot == "left"  # the rear foot steps
    assert c.target[0] > fast.soles["right"][0]
    slow = CapturePointStop(robot, Z_C, 0.12)
    slow.start(_memorised(False, 0.1))
    assert slow.memorised.completion is None  # held in this double support


def _touching_down(front_x: float, lift: float, body_x: float, vel: float,
                   duration: float) -> Memorised:
    """The left (walking) foot ``lift`` m above the floor at ``front_x``, ``duration`` s from
    its landing there; the right one on the floor at 0; the body at ``body_x`` moving at
    ``vel`` m/s."""
    soles = {"right": np.array([0.0, -0.06, 0.0]), "left": np.array([front_x, 0.06, lift])}
    return Memorised(
        t_s=1.0, soles=soles, sole_rpy={s: np.zeros(3) for s in SIDES},
        body_pos=np.array([body_x, 0.0, 0.66]), body_vel=np.array([vel, 0.0, 0.0]),
        body_rpy=np.zeros(3), com_offset=np.array([0.02, 0.0, 0.0]),
        completion=StepCompletion(duration=duration, target=np.array([front_x, 0.06, 0.0]),
                                  zmp=np.array([0.0, -0.06])))


def test_a_foot_touching_down_with_the_capture_point_at_its_toe_lets_the_other_step(
        robot) -> None:
    """The walking foot is 5 mm from the floor, 0.06 s from its landing, at 1.04 m/s (as at
    3.6 km/h): set down where it is, the capture point would sit at its toe, so the rear foot
    takes the one step; at a walking speed the foot just lands and the stop holds there."""
    fast = CapturePointStop(robot, Z_C, 0.12)
    fast.start(_touching_down(0.43, 0.005, 0.11, 1.04, 0.06))
    c = fast.memorised.completion
    assert c is not None and c.foot == "right"  # the rear foot steps, once
    assert fast.memorised.soles["left"][2] == 0.0  # the front foot set down where it was
    assert fast.capture_margin is not None and fast.capture_margin > 0.02
    slow = CapturePointStop(robot, Z_C, 0.12)
    slow.start(_touching_down(0.43, 0.005, 0.11, 0.5, 0.06))
    assert slow.memorised.completion.foot is None  # the walking step just lands
    assert slow.memorised.completion.target[0] == pytest.approx(0.43)


def test_a_foot_touching_down_that_no_landing_lets_cover_lets_the_other_step(robot) -> None:
    """At 1.11 m/s (4.0 km/h) the walking foot, 4 mm from the floor, lands at the longest step
    (0.455 m): no landing within reach covers the capture point (it would sit at the toe, and
    the robot tipped over it), so the foot is set down where it is and the rear foot steps."""
    stop = CapturePointStop(robot, Z_C, 0.12)
    stop.start(_touching_down(0.455, 0.004, 0.14, 1.11, 0.055))
    c = stop.memorised.completion
    assert c is not None and c.foot == "right"
    assert stop.memorised.soles["left"][2] == 0.0
    assert stop.capture_margin is not None and stop.capture_margin > 0.02


def _template(robot: RobotModel):
    from hrp2_suspension.core.gait import GaitParameters
    from hrp2_suspension.core.pattern import PatternConfig, PatternGenerator

    gait = GaitParameters(speed=1.35 / 3.6, step_period=0.8, ds_ratio=0.1875, stand_time=3.0)
    return PatternGenerator(robot, gait, PatternConfig()).tick()


def test_the_immediate_gate_starts_the_stop_at_the_jflag(robot) -> None:
    from hrp2_suspension.core.suspension import LinearDecelerationStop

    ref = _template(robot)
    for gate, started in (("aflag", False), ("immediate", True)):
        system = MotionSuspensionSystem(
            JudgeOfSuspension(), LinearDecelerationStop(robot, 0.3, Z_C, 0.12), gate)
        ref_off = replace(ref, soles={**ref.soles, "right": ref.soles["right"] + [0.1, 0, 0]})
        system.request_stop()
        _, state = system.step(ref_off, inputs(t=ref.t))
        assert state.jflag and (state.t_s is not None) == started, gate
    with pytest.raises(ParameterError, match="suspension.gate"):
        SuspensionConfig(gate="now")
    with pytest.raises(ParameterError, match="suspension.strategy"):
        SuspensionConfig(strategy="brake")


@pytest.mark.parametrize("scenario, speed", [("operator", 1.35), ("obstacle", 2.8)])
def test_capture_point_stop_from_any_phase_in_one_step(scenario: str, speed: float) -> None:
    """Whole runs: the stop begins within a tick of the judgement, lands at most one step and
    the robot does not fall (obstacle at 2.8 km/h: the paper's strategy falls there)."""
    from hrp2_suspension.loop import ClosedLoop
    from hrp2_suspension.params import settings_from_config
    from hrp2_suspension.spec import RunSpec

    settings = settings_from_config()
    settings.suspension = replace(settings.suspension, strategy="capture_point",
                                  gate="immediate")
    result = ClosedLoop(RunSpec(scenario=scenario, speed_kmh=speed, duration=8.0),
                        settings).run()
    assert result["suspended"] and not result["fell"], result
    assert result["t_start"] - result["t_judge"] <= 0.1
    assert result["steps_after_judge"] <= 1
    assert result["stop_strategy"] == "capture_point"


def test_strategy_and_gate_change_live_until_the_stop_begins(robot) -> None:
    from hrp2_suspension.core.estimation import KalmanConfig
    from hrp2_suspension.core.judge import JudgeConfig
    from hrp2_suspension.core.units import MotionSuspensionUnit

    unit = MotionSuspensionUnit(robot, JudgeConfig(), KalmanConfig(), SuspensionConfig(), Z_C,
                                0.005)
    assert unit.system.strategy.name == "linear_deceleration" and unit.system.gate == "aflag"
    cp = SuspensionConfig(strategy="capture_point", gate="immediate")
    unit.reconfigure(JudgeConfig(), cp)
    assert unit.system.strategy.name == "capture_point" and unit.system.gate == "immediate"
    unit.system.judge.state.t_s = 1.0  # the stop has begun
    with pytest.raises(ParameterError, match="suspension.strategy, suspension.gate"):
        unit.reconfigure(JudgeConfig(), SuspensionConfig())
    assert unit.system.strategy.name == "capture_point"  # nothing changed


def test_a_push_is_a_force_on_the_waist_for_a_tenth_of_a_second() -> None:
    from hrp2_suspension.core.errors import ScenarioError
    from hrp2_suspension.core.gait import GaitParameters, GaitPlan
    from hrp2_suspension.sim.scenarios import ScenarioOptions, build_scenario

    plan = GaitPlan(GaitParameters(speed=1.35 / 3.6, step_period=0.8, ds_ratio=0.1875,
                                   stand_time=3.0), 10.0)
    setup = build_scenario("push", ScenarioOptions(push_at=5.0, push_impulse=30.0,
                                                   push_direction=90.0), plan, 10.0)
    start, end = setup.events
    assert (start.kind, end.kind) == ("push", "push") and end.t - start.t == pytest.approx(0.1)
    assert start.force == pytest.approx((0.0, 300.0, 0.0), abs=1e-9)  # 30 N s over 0.1 s
    assert end.force == (0.0, 0.0, 0.0)
    for options, match in [(dict(push_impulse=0.0), "push-impulse"),
                           (dict(push_impulse=150.0), "collision"),
                           (dict(push_direction=math.nan), "push-direction"),
                           (dict(push_at=9.95), "must end before")]:
        with pytest.raises(ScenarioError, match=match):
            build_scenario("push", ScenarioOptions(**options), plan, 10.0)


def _run(scenario: str, speed: float, duration: float, source: bool, **options):
    from hrp2_suspension.loop import ClosedLoop
    from hrp2_suspension.params import settings_from_config
    from hrp2_suspension.sim.scenarios import ScenarioOptions
    from hrp2_suspension.spec import RunSpec

    settings = settings_from_config()
    settings.judge = replace(settings.judge, capture_point_source=source)
    spec = RunSpec(scenario=scenario, speed_kmh=speed, duration=duration,
                   options=ScenarioOptions(**options))
    return ClosedLoop(spec, settings).run()


def test_the_capture_point_source_judges_a_push_before_the_posture() -> None:
    """docs/beyond-the-paper.md: a 40 N s push forward at 1.35 km/h is judged at 5.43 s by
    the capture-point source, 5.46 s by the posture (each within 10 ms: two ticks)."""
    paper = _run("push", 1.35, 7.0, False, push_impulse=40.0)
    with_cp = _run("push", 1.35, 7.0, True, push_impulse=40.0)
    assert paper["trigger"] == "posture"
    assert with_cp["trigger"] == "capture_point"
    assert paper["t_judge"] == pytest.approx(5.46, abs=0.01 + 1e-9)
    assert with_cp["t_judge"] == pytest.approx(5.43, abs=0.01 + 1e-9)
    assert with_cp["t_judge"] < paper["t_judge"] - 0.01
    assert not with_cp["fell"]


def test_the_capture_point_source_lets_a_fast_walk_be() -> None:
    """At 2.8 km/h the measured capture point stays within 0.07 m of the reference's (the
    touchdowns included): the source does not judge a plain walk."""
    assert _run("walk", 2.8, 12.0, True)["suspended"] is False


def test_the_capture_point_source_switched_on_mid_walk_does_not_judge_it() -> None:
    """judge.capture_point_source is live: switched on at 5 s of a 2.8 km/h walk, the measured
    capture point starts afresh and is judged once its velocity filter has caught up with the
    walk (units.CP_SETTLE). Judged at once, its filter starting from rest while the body moved
    at 0.8 m/s, it raised a false Jflag at once."""
    from hrp2_suspension.loop import ClosedLoop
    from hrp2_suspension.params import settings_from_config
    from hrp2_suspension.spec import RunSpec

    settings = settings_from_config()
    loop = ClosedLoop(RunSpec(speed_kmh=2.8, duration=8.0), settings)
    unit, tick = loop.suspension_unit, loop.control_tick

    def switching(sensors):
        if sensors.t >= 5.0 and not unit.system.judge.config.capture_point_source:
            unit.reconfigure(replace(settings.judge, capture_point_source=True),
                             settings.suspension)
        tick(sensors)

    loop.control_tick = switching
    result = loop.run()
    assert unit.system.judge.config.capture_point_source
    assert result["suspended"] is False, result["trigger"]
    errors = [v for t, v in zip(loop.log.t, loop.log.value["capture_point"], strict=True)
              if t >= 5.0]
    assert 0.0 < max(errors) < 0.08  # measured, and within the threshold


def test_non_finite_encoders_are_the_sensor_sources_not_a_crash_of_the_capture_point() -> None:
    result = _run("walk", 1.35, 7.0, True, fault="joint_nan", fault_at=5.0)
    assert result["trigger"] == "sensor" and not result["fell"]


def test_the_node_graph_carries_the_strategy_the_gate_and_the_source() -> None:
    """The graph's motion_suspension takes the new parameters from its node parameters and
    gives the one-process run's stop (lockstep)."""
    from hrp2_suspension.graph import run_graph
    from hrp2_suspension.loop import ClosedLoop
    from hrp2_suspension.params import settings_from_config
    from hrp2_suspension.sim.scenarios import ScenarioOptions
    from hrp2_suspension.spec import RunSpec

    spec = RunSpec(scenario="push", speed_kmh=1.35, duration=7.0,
                   options=ScenarioOptions(push_impulse=40.0))
    settings = settings_from_config()
    settings.suspension = replace(settings.suspension, strategy="capture_point",
                                  gate="immediate")
    settings.judge = replace(settings.judge, capture_point_source=True)
    alone = ClosedLoop(spec, settings).run()
    graph = run_graph(spec, "lockstep", node_params={"motion_suspension": {
        "suspension.strategy": "capture_point", "suspension.gate": "immediate",
        "judge.capture_point_source": "true"}})
    assert graph["trigger"] == alone["trigger"] == "capture_point"
    for key in ("t_judge", "t_start", "steps_after_judge", "fell", "stop_strategy"):
        assert graph[key] == alone[key], key


@pytest.mark.parametrize(("speed", "disturbance", "instant"),
                         [(3.6, "operator", 2), (3.6, "operator", 3), (3.6, "obstacle", 2),
                          (3.8, "operator", 2), (4.0, "operator", 1)])
def test_the_capture_point_stop_holds_at_1_m_per_s(speed: float, disturbance: str,
                                                   instant: int) -> None:
    """At 3.6 km/h: an operator request 0.065 s before a landing (the foot touching down, the
    capture point at its toe: the other foot steps) and one just after a landing (a capture
    step from double support, over STEP_TIME); a 1 cm object that pitches the body forward
    (the landing after it up to MAX_STEP ahead); at 3.8 km/h the other foot's capture step
    must really step (it was held on the floor); at 4.0 km/h a request 0.06 s before a landing
    that no landing within reach lets cover (the rear foot steps). All five fell before, tipped
    over a toe."""
    from hrp2_suspension import envelope

    height = 0.01 if disturbance == "obstacle" else 0.0
    cell = envelope.run_cell(envelope.Cell(speed, disturbance, height, instant, 8,
                                           "capture_point", "immediate"))
    assert cell["holds"] and cell["outcome"] == "held", cell
    assert cell["steps_after_judge"] <= 1 and cell["fell"] is False
