"""Faults on the five-process graph (lockstep): a killed node, a sensor that sends nothing.

Each run walks at 1.35 km/h and gets its fault 2.3 s into the walk (5.3 s); the fault matrix
(``hrp2-suspension faults``) runs every kind at both speeds.
"""

from __future__ import annotations

import pytest

from hrp2_suspension.core.servo_stop import STOP_LOG_MARK
from hrp2_suspension.graph import run_graph
from hrp2_suspension.sim.scenarios import ScenarioOptions
from hrp2_suspension.spec import RunSpec

FAULT_AT = 5.3


def run(kind: str) -> dict:
    spec = RunSpec(speed_kmh=1.35, duration=7.5, options=ScenarioOptions(fault=kind))
    return run_graph(spec, "lockstep")


def log_text(result: dict, node: str) -> str:
    return result.node_logs[node]  # read by run_graph before it removed its temp folder


def assert_survived(result: dict, victim: str | None) -> None:
    assert result["fell"] is False
    assert result["zero_torque_steps"] == 0  # never limp while standing
    assert result["killed"] == victim
    codes = result["exit_codes"]
    if victim is not None:
        assert codes[victim] == -9  # SIGKILL
    assert all(code == 0 for name, code in codes.items() if name != victim), codes


def test_killed_pattern_generator_motion_suspension_stops_from_its_last_reference() -> None:
    result = run("kill_pattern_generator")
    assert_survived(result, "pattern_generator")
    assert result["suspended"] is True and result["trigger"] == "reference"
    assert FAULT_AT <= result["t_judge"] <= FAULT_AT + 0.05
    assert result["t_start"] == result["t_judge"]  # no Aflag to wait for
    assert result["steps_after_judge"] <= 1
    assert result["state"] == "stopped"
    assert "running on the last one" in log_text(result, "motion_suspension")


def test_killed_stabilizer_servo_stops_by_itself() -> None:
    result = run("kill_stabilizer")
    assert_survived(result, "stabilizer")
    assert result["watchdog"] is None  # the servo kept commanding: no damped hold needed
    servo_log = log_text(result, "joint_servo")
    assert STOP_LOG_MARK in servo_log
    # lockstep: the stop comes within the patience of the tick after the fault
    line = next(x for x in servo_log.splitlines() if STOP_LOG_MARK in x)
    assert "no joint command for 5.3" in line, line
    stop = result["servo_stop"]  # the servo shares the bridge's process here
    assert stop["mode"] == "land_and_hold" and 5.29 <= stop["t"] <= 5.4, stop


def test_killed_joint_servo_bridge_switches_to_a_damped_hold_and_reports_it() -> None:
    result = run("kill_joint_servo")
    assert_survived(result, "joint_servo")
    watchdog = result["watchdog"]
    assert watchdog["action"] == "damped_hold"
    assert FAULT_AT <= watchdog["t"] <= FAULT_AT + 0.1
    # the judge sees the silent servo (no servo/error: a servo error) and suspends, although
    # nothing carries its stop out (at 2.8 km/h the hold's landing impact can come first)
    assert result["suspended"] is True and result["trigger"] in ("servo", "impact")
    assert result["sim_time_s"] == pytest.approx(7.5, abs=0.01)  # ran to the end


def test_imu_dropout_is_judged_from_the_stale_imu() -> None:
    result = run("imu_dropout")
    assert_survived(result, None)
    assert result["suspended"] is True and result["trigger"] == "sensor"
    assert result["steps_after_judge"] <= 1
    assert FAULT_AT <= result["t_judge"] <= FAULT_AT + 0.05
    assert "no imu sample" in log_text(result, "motion_suspension")
