"""Stop, release and walk again (the operator's release, in one process): the judge's latch is
cleared only by the release of a robot at rest, and the Pattern Generator walks on from the
stance where the stop left it."""

from __future__ import annotations

import numpy as np
import pytest

from hrp2_suspension.core.errors import ScenarioError
from hrp2_suspension.core.gait import GaitParameters, GaitPlan, Phase
from hrp2_suspension.loop import ClosedLoop
from hrp2_suspension.run_setup import RunSetup
from hrp2_suspension.sim.scenarios import ScenarioOptions, StopAndGo
from hrp2_suspension.spec import RunSpec


def _ticks(log, t0: float, t1: float) -> np.ndarray:
    t = np.asarray(log.t)
    return np.flatnonzero((t >= t0 - 1e-9) & (t <= t1 + 1e-9))


@pytest.fixture(scope="module")
def stop_and_go():
    """1.35 km/h: stopped at 5.3 s, released 1 s after rest, stopped again 6 s later."""
    spec = RunSpec(scenario="operator", speed_kmh=1.35, duration=14.0, seed=3,
                   options=ScenarioOptions(stop_at=5.3, release_after=1.0, stop_every=6.0))
    loop = ClosedLoop(spec)
    outputs: list = []  # every tick's references to the stabilizer
    tick = loop.suspension_unit.tick

    def recording(*args, **kwargs):
        out, state = tick(*args, **kwargs)
        outputs.append(out)
        return out, state

    loop.suspension_unit.tick = recording
    result = loop.run()
    loop.outputs = outputs
    return result, loop


def test_a_released_robot_walks_on_and_stops_again_within_a_step(stop_and_go) -> None:
    result, loop = stop_and_go
    assert not result["fell"]
    assert result["refused_releases"] == []
    (first,) = result["released_stops"]
    assert first["trigger"] == "operator"
    assert first["t_judge"] == pytest.approx(5.305, abs=0.006)
    assert first["steps_after_judge"] <= 1
    # the second stop: the operator again, 6 s after the release, within one step
    assert result["suspended"] and result["trigger"] == "operator"
    assert result["t_judge"] == pytest.approx(first["t_release"] + 6.0, abs=0.011)
    assert result["steps_after_judge"] <= 1
    assert result["state"] == "stopped"
    # it walked between the two stops: steps landed after the release
    touchdowns = [td[0] for td in loop.log.touchdowns]
    assert sum(first["t_release"] < t < result["t_judge"] for t in touchdowns) >= 3


def test_the_release_clears_the_latch_and_nothing_is_judged_in_the_next_two_seconds(
        stop_and_go) -> None:
    result, loop = stop_and_go
    log = loop.log
    t_release = result["released_stops"][0]["t_release"]
    before = _ticks(log, t_release - 0.2, t_release - 0.005)
    assert all(log.jflag["operator"][i] for i in before)  # latched until the release
    after = _ticks(log, t_release + 0.005, t_release + 2.0)
    assert len(after) >= 390
    for source, flags in log.jflag.items():
        assert not any(flags[i] for i in after), source
        assert max(log.count[source][i] for i in after) <= 2, source
    assert not any(log.sflag[i] for i in after)
    assert {log.state[i] for i in after} == {"walking"}


def test_the_references_go_on_from_the_stance_without_a_jump(stop_and_go) -> None:
    """Around the release the body and joint references move as little as at rest (the
    restarted preview starts from the stance's CoM at rest), the soles stay where they stood,
    and the robot stands before it steps. The CoM reference goes from the stop's (the CoM
    carried with the body from t_s, eqs 10-11) to the model's of the same stance."""
    result, loop = stop_and_go
    t_release = result["released_stops"][0]["t_release"]
    near = [o for o in loop.outputs if t_release - 0.1 <= o.t <= t_release + 0.1]
    body = np.array([o.body_pos for o in near])
    joints = np.array([o.joints for o in near])
    assert len(near) >= 40
    assert np.max(np.linalg.norm(np.diff(body, axis=0), axis=1)) < 1e-4  # m a tick
    assert np.max(np.abs(np.diff(joints, axis=0))) < 5e-4  # rad a tick
    stand = [o for o in loop.outputs if t_release < o.t <= t_release + 2.0]
    for side in ("right", "left"):
        np.testing.assert_allclose([o.soles[side] for o in stand],
                                   [near[0].soles[side]] * len(stand), atol=1e-9)
    assert {o.phase for o in stand} == {Phase.STANDING}
    com = np.array([o.com[:2] for o in near])
    assert np.max(np.linalg.norm(np.diff(com, axis=0), axis=1)) < 0.02


class _Operator(StopAndGo):
    """Asks for a release at given instants (then at rest as StopAndGo does)."""

    def __init__(self, at: list[float]) -> None:
        super().__init__(release_after=1.0, stop_every=None)
        self.at = at

    def action(self, t: float, state: str) -> str | None:
        if self.at and t >= self.at[0] - 1e-9:
            self.at.pop(0)
            return "release"
        return super().action(t, state)


def test_a_release_while_walking_or_while_stopping_is_refused_with_the_reason() -> None:
    spec = RunSpec(scenario="operator", speed_kmh=1.35, duration=8.5, seed=1,
                   options=ScenarioOptions(stop_at=5.3, release_after=1.0))
    loop = ClosedLoop(spec)
    loop.stop_and_go = _Operator([4.0, 5.5])  # walking; stopping (t_s 5.3 s + T_e)
    result = loop.run()
    assert not result["fell"]
    walking, stopping = result["refused_releases"]
    assert walking.startswith("4.000 s: refused: walking, not stopped")
    assert "still stopping" in stopping or "the stop has not begun" in stopping
    assert len(result["released_stops"]) == 1  # the release at rest was granted


def test_a_stop_by_a_fault_is_released_only_once_the_fault_has_cleared() -> None:
    """imu_nan for 4 s: the sensor source stops the robot; a release 1 s after rest is refused
    while the IMU still sends NaN, and granted after it recovered."""
    spec = RunSpec(scenario="operator", speed_kmh=1.35, duration=14.0, seed=2,
                   options=ScenarioOptions(stop_at=13.0, release_after=1.0, fault="imu_nan",
                                           fault_at=4.5, fault_duration=4.0))
    result = ClosedLoop(spec).run()
    assert not result["fell"]
    first = result["released_stops"][0]
    assert first["trigger"] == "sensor"
    assert first["t_release"] > 8.5  # not before the fault ended
    assert result["refused_releases"]
    assert all("error flags still raised by sensor" in r for r in result["refused_releases"])


def test_an_operator_at_given_instants_stops_only_a_walking_robot_and_releases_at_rest(
) -> None:
    """bench_soak's operator: a stop at each instant that finds the robot walking (one that
    comes while it is stopped waits for the walk), a release 3 s after rest."""
    plan = StopAndGo(3.0, None, stops_at=[12.0, 10.0, 13.0])
    states = [(9.9, "walking"), (10.0, "walking"), (10.1, "stopping"), (11.0, "stopped"),
              (12.5, "stopped"), (14.0, "stopped"), (14.1, "walking"), (14.2, "walking"),
              (14.3, "walking")]
    actions = [(t, plan.action(t, state)) for t, state in states]
    assert [a for a in actions if a[1]] == [(10.0, "stop"), (14.0, "release"),
                                            (14.1, "stop"), (14.2, "stop")]
    assert plan.stops_at == []


def test_release_options_are_checked_before_the_run() -> None:
    with pytest.raises(ScenarioError, match="--release-after is for the operator scenario"):
        RunSetup.from_spec(RunSpec(scenario="walk", options=ScenarioOptions(release_after=1.0)))
    with pytest.raises(ScenarioError, match="--stop-every needs --release-after"):
        RunSetup.from_spec(RunSpec(scenario="operator", options=ScenarioOptions(stop_every=2.0)))
    with pytest.raises(ScenarioError, match="--release-after must be a positive number"):
        RunSetup.from_spec(RunSpec(scenario="operator",
                                   options=ScenarioOptions(release_after=-1.0)))


def test_a_plan_from_a_stance_stands_then_steps_with_the_rear_foot_first() -> None:
    params = GaitParameters(speed=0.375, step_period=0.8, ds_ratio=0.1875)
    default = GaitPlan(params)
    assert default.steps[0].side == "right" and default.t_first_step == 3.0
    stance = {"right": np.array([1.0, -0.06, 0.0]), "left": np.array([1.2, 0.06, 0.0])}
    plan = GaitPlan(params, initial=stance, t0=10.0, first_step=7)
    assert plan.t_first_step == pytest.approx(13.0)
    assert plan.state_at(12.9).phase is Phase.STANDING
    np.testing.assert_allclose(plan.zmp_at(12.0), [1.1, 0.0])
    first = plan.steps[0]
    assert first.side == "right"  # the rear foot
    assert first.position[0] == pytest.approx(1.2 + params.step_length)
    assert first.t_land == pytest.approx(13.8)
    assert plan.state_at(13.5).step_index == 8
    ramp = GaitPlan(params, initial=stance, t0=10.0, initial_zmp=np.array([1.05, 0.01]))
    np.testing.assert_allclose(ramp.zmp_at(10.0), [1.05, 0.01])
    np.testing.assert_allclose(ramp.zmp_at(12.9), [1.05, 0.01])
    # the first double support shifts it from there to the support foot (the left, in front)
    t_ds = params.t_ds
    np.testing.assert_allclose(ramp.zmp_at(13.0 + t_ds / 2),
                               [0.5 * (1.05 + 1.2 + params.zmp_offset_x), 0.5 * (0.01 + 0.06)])


def test_the_node_graph_releases_through_the_service_and_walks_on() -> None:
    """Lockstep, the five nodes: the runner, as the operator, asks motion_suspension/release 1 s
    after rest; the judge grants it, the pattern generator walks on from the stance, and the
    operator's next stop 4 s later comes within one step."""
    from hrp2_suspension.graph import run_graph

    spec = RunSpec(scenario="operator", speed_kmh=1.35, duration=12.0, seed=3,
                   options=ScenarioOptions(stop_at=5.3, release_after=1.0, stop_every=4.0))
    result = run_graph(spec, "lockstep")
    assert not result["fell"]
    granted = [r for r in result["release_requests"] if r["granted"]]
    assert len(granted) == 1, result["release_requests"]
    assert granted[0]["message"].startswith("release granted")
    assert result["release_count"] == 1
    (stop,) = result["released_stops"]  # read from the judge's statuses by the bridge
    assert stop["trigger"] == "operator" and stop["steps_after_judge"] <= 1
    assert stop["t_judge"] < stop["t_release"] == pytest.approx(granted[0]["t"] + 0.1, abs=0.05)
    assert result["suspended"] and result["trigger"] == "operator"
    assert result["t_judge"] >= granted[0]["t"] + 4.0 - 0.011
    assert result["steps_after_judge"] <= 1
    assert result["state"] == "stopped"


def test_the_released_stops_are_read_from_the_statuses() -> None:
    """A status whose release count went up closes the stop the one before it carried; an
    older status than the last is ignored."""
    from hrp2_suspension.wire.convert import ReleaseWatch

    watch = ReleaseWatch()
    stopped = {"releases": "0", "trigger": "operator", "t_judge": "5.3", "t_s": "5.305"}
    assert not watch.see(10, {"releases": "0"})
    assert not watch.see(20, stopped)
    assert not watch.see(15, {"releases": "1"})  # older: ignored
    assert watch.see(30_000_000_000, {"releases": "1", "trigger": ""})
    assert watch.released == [{"trigger": "operator", "t_judge": 5.3, "t_start": 5.305,
                               "t_release": 30.0}]
    assert not watch.see(40_000_000_000, {"releases": "1"})


def test_a_restart_far_down_the_floor_starts_at_rest() -> None:
    """A walk restarted 97 m from the world's origin: the preview works relative to the
    stance, so its CoM stays at rest through the standing and the walk goes on (from the
    world's origin the truncated gains' residual times 97 m flung the CoM 24 cm in 0.2 s, a
    leg out of reach: found by bench/bench_soak.py at 262 s of a walk)."""
    from hrp2_suspension.core.pattern import PatternGenerator
    from hrp2_suspension.core.robot import RobotModel

    spec = RunSpec(scenario="walk", speed_kmh=1.35, duration=272.0)
    robot = RobotModel()
    setup = RunSetup.from_spec(spec, None, robot)
    pattern = PatternGenerator(robot, setup.gait, setup.settings.pattern)
    soles = {"right": np.array([96.9, -0.06, 0.0]), "left": np.array([97.2, 0.06, 0.0])}
    body = np.array([97.1242567, 0.0332872579, 0.7])
    pattern.restart(soles, body)
    refs = [pattern.tick() for _ in range(1200)]  # 3 s standing, then 3 s of steps
    standing = np.array([r.body_pos for r in refs[:400]])
    assert np.max(np.abs(np.diff(standing, axis=0))) < 1e-4
    assert np.max(np.abs(standing - body)) < 2e-3
    assert refs[-1].com[0] > 98.0  # walked on
