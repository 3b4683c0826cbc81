"""The paper's experiments and the other emergencies, run in one process (issue: motion
suspension). The full sweep (10 operator phases per speed, 60 s walks x 5 seeds, more obstacle
heights and positions) is ``bench/sweep_suspension.py``; these are its fast representatives."""

from __future__ import annotations

import pytest

from hrp2_suspension.cli import main
from hrp2_suspension.loop import ClosedLoop, RunSpec
from hrp2_suspension.sim.scenarios import ScenarioOptions


def run(scenario: str, speed: float, duration: float, seed: int = 0, **options: object) -> dict:
    spec = RunSpec(scenario=scenario, speed_kmh=speed, duration=duration, seed=seed,
                   options=ScenarioOptions(**options))
    return ClosedLoop(spec).run()


def assert_stopped_within_one_step(r: dict, trigger: str) -> None:
    assert r["fell"] is False, r
    assert r["suspended"] is True, r
    assert r["trigger"] == trigger, r
    assert r["steps_after_judge"] is not None and r["steps_after_judge"] <= 1, r
    assert r["t_judge"] <= r["t_start"], r


@pytest.mark.parametrize("height", [0.008, 0.015])
def test_obstacle_is_judged_from_posture_and_stopped(height: float) -> None:
    r = run("obstacle", 1.35, 10.0, obstacle_height=height)
    assert_stopped_within_one_step(r, "posture")
    assert r["t_disturbance"] is not None and r["t_disturbance"] <= r["t_judge"]
    assert r["t_stopped"] is not None  # at rest in double support
    assert r["eq13_lhs_m"] is not None and r["eq13_rhs_m"] is not None


def test_impact_at_2_8_kmh_is_judged_from_foot_force() -> None:
    r = run("impact", 2.8, 8.0)
    assert_stopped_within_one_step(r, "impact")


@pytest.mark.parametrize(("speed", "stop_at"), [(1.35, 5.0), (1.35, 5.4), (2.0, 4.45)])
def test_operator_stop_waits_for_mid_double_support(speed: float, stop_at: float) -> None:
    r = run("operator", speed, stop_at + 3.0, stop_at=stop_at)
    assert_stopped_within_one_step(r, "operator")
    assert r["t_judge"] == pytest.approx(stop_at, abs=0.006)
    # t_s is the next Aflag: within one step period after the request
    assert r["t_start"] - r["t_judge"] <= 0.8 + 1e-6


@pytest.mark.parametrize(("scenario", "trigger"),
                         [("slip", "slip"), ("imu_fault", "sensor"), ("servo_fault", "servo")])
def test_other_emergencies_are_judged_by_their_source(scenario: str, trigger: str) -> None:
    r = run(scenario, 1.35, 8.5)
    assert_stopped_within_one_step(r, trigger)


def test_walk_has_no_false_suspension() -> None:
    r = run("walk", 1.35, 20.0, seed=4)
    assert r["suspended"] is False and r["trigger"] is None and r["fell"] is False


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "obstacle", "--obstacle-height", "-0.01"], "--obstacle-height"),
        (["run", "impact", "--drop-height", "-0.02"], "--drop-height"),
        (["run", "impact", "--rise-height", "0"], "--rise-height"),
        (["run", "operator", "--stop-at", "30", "--duration", "10"], "--stop-at"),
        (["run", "operator", "--stop-at", "-1"], "--stop-at"),
        (["run", "slip", "--friction", "0"], "--friction"),
        (["run", "slip", "--friction", "-0.3"], "--friction"),
        (["run", "servo_fault", "--fault-joint", "NECK"], "--fault-joint"),
        (["run", "servo_fault", "--fault-fraction", "1.5"], "--fault-fraction"),
        (["run", "imu_fault", "--fault-at", "99", "--duration", "5"], "--fault-at"),
        (["run", "obstacle", "--t-e", "0.01"], "--t-e"),
    ],
)
def test_bad_scenario_values_are_refused(argv: list[str], needle: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
