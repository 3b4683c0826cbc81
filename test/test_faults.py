"""Faults in the core and the one-process loop: injection, what each block does with bad data,
the reference source and the landing stop, the fault matrix's checks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hrp2_suspension.core.estimation import KalmanConfig
from hrp2_suspension.core.gait import Phase
from hrp2_suspension.core.judge import JudgeConfig, Source
from hrp2_suspension.core.pattern import PatternConfig, PatternGenerator
from hrp2_suspension.core.robot import SIDES, RobotModel
from hrp2_suspension.core.servo import JointServo, ServoConfig
from hrp2_suspension.core.servo_stop import STOP_LOG_MARK
from hrp2_suspension.core.stabilizer import StabilizerConfig
from hrp2_suspension.core.suspension import SuspensionConfig, SuspensionState
from hrp2_suspension.core.types import FootWrench, References, SensorReading
from hrp2_suspension.core.units import MotionSuspensionUnit, StabilizerUnit
from hrp2_suspension.fault_matrix import check_row, markdown, outcome, run_one
from hrp2_suspension.loop import ClosedLoop
from hrp2_suspension.run_setup import gait_parameters
from hrp2_suspension.sim.faults import FAULTS, FaultError, FaultSpec, SensorFaults
from hrp2_suspension.sim.scenarios import ScenarioError, ScenarioOptions
from hrp2_suspension.spec import RunSpec, Settings

DT = 0.005


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def walking_refs(robot) -> list[References]:
    """7 s of the 1.35 km/h pattern (walking starts at 3 s)."""
    pattern = PatternGenerator(robot, gait_parameters(RunSpec(duration=8.0)), PatternConfig())
    return [pattern.tick() for _ in range(int(7.0 / DT))]


def reading(ref: References, rng: np.random.Generator) -> SensorReading:
    """A plausible standing reading for ``ref`` (noisy: identical samples would be stale)."""
    n = lambda k: rng.normal(0.0, 1e-4, k)  # noqa: E731
    load = {s: 570.0 if ref.support == s else 0.0 if ref.support else 285.0 for s in SIDES}
    return SensorReading(
        t=ref.t - DT, joint_pos=ref.joints + n(12), joint_vel=n(12), gyro=n(3),
        accel=np.array([0.0, 0.0, 9.81]) + n(3),
        wrenches={s: FootWrench(np.array([0.0, 0.0, load[s]]) + n(3), n(3)) for s in SIDES})


def suspension_unit(robot) -> MotionSuspensionUnit:
    z_c = float(robot.stance(PatternConfig().body_height)["com"][2])
    return MotionSuspensionUnit(robot, JudgeConfig(), KalmanConfig(accel_angle_noise=0.3),
                                SuspensionConfig(), z_c, DT)


# ---------------------------------------------------------------------------- injection
def test_fault_spec_checks_its_values() -> None:
    with pytest.raises(FaultError, match="unknown fault 'imu_melt'"):
        FaultSpec.make("imu_melt", 1.0)
    with pytest.raises(FaultError, match="--fault-at"):
        FaultSpec("imu_nan", -1.0)
    with pytest.raises(FaultError, match="--fault-duration"):
        FaultSpec("imu_nan", 1.0, duration=0.0)
    with pytest.raises(FaultError, match="--fault-delay"):
        FaultSpec("ref_delay", 1.0, delay=float("nan"))
    f = FaultSpec.make("imu_nan", 2.0)
    assert f.duration == FAULTS["imu_nan"][1] == 0.1
    assert not f.active(1.999) and f.active(2.0) and f.active(2.099) and not f.active(2.1)
    assert FaultSpec.make("imu_freeze", 2.0).active(1e6)  # to the end
    assert f.expected_source == "sensor"
    assert FaultSpec.make("kill_pattern_generator", 1.0).expected_source == "reference"


@pytest.mark.parametrize("kind", ["imu_freeze", "imu_dropout", "imu_nan", "imu_inf",
                                  "joint_nan", "joint_inf", "wrench_nan", "wrench_inf",
                                  "ft_dead"])
def test_sensor_faults_alter_only_their_stream_and_only_while_active(walking_refs, kind) -> None:
    rng = np.random.default_rng(1)
    faults = SensorFaults(FaultSpec(kind, 1.0, 0.05))
    refs = walking_refs
    before = faults.apply(reading(refs[190], rng))  # t = 0.95 s
    assert faults.injected == 0 and faults.dropped == set()
    clean = reading(refs[201], rng)  # t = 1.0 s
    bad = faults.apply(clean)
    assert faults.injected == 1
    assert faults.dropped == ({"imu"} if kind == "imu_dropout" else set())
    imu_changed = not (np.array_equal(bad.gyro, clean.gyro)
                       and np.array_equal(bad.accel, clean.accel))
    assert imu_changed == kind.startswith("imu")
    if kind in ("imu_freeze", "imu_dropout"):  # the last sent sample again
        np.testing.assert_array_equal(bad.gyro, before.gyro)
    assert np.array_equal(bad.joint_pos, clean.joint_pos, equal_nan=True) == (kind != "joint_nan")
    if kind == "joint_nan":
        assert np.isnan(bad.joint_pos).sum() == 1
    assert np.isinf(bad.joint_vel).sum() == (kind == "joint_inf")
    right_changed = not np.array_equal(bad.wrenches["right"].force, clean.wrenches["right"].force)
    assert right_changed == (kind in ("wrench_nan", "wrench_inf", "ft_dead"))
    assert faults.clean is clean  # what the sensors really measured, for the scoring
    np.testing.assert_array_equal(bad.wrenches["left"].force, clean.wrenches["left"].force)
    after = reading(refs[220], rng)  # t = 1.095 s: over (0.05 s)
    assert faults.apply(after) is after


def test_bad_fault_options_are_scenario_errors() -> None:
    spec = RunSpec(duration=6.0, options=ScenarioOptions(fault="imu_nan", fault_at=7.0))
    with pytest.raises(ScenarioError, match="--fault-at 7.0 s is not before the end"):
        ClosedLoop(spec)
    spec = RunSpec(duration=6.0, options=ScenarioOptions(fault="imu_nan", fault_duration=-1.0))
    with pytest.raises(ScenarioError, match="--fault-duration"):
        ClosedLoop(spec)
    spec = RunSpec(duration=6.0, options=ScenarioOptions(fault="kill_stabilizer"))
    with pytest.raises(ScenarioError, match="run it with --graph"):
        ClosedLoop(spec)


# ---------------------------------------------------------------------------- blocks
def test_servo_dead_reckons_a_corrupt_joint_and_leaves_the_others_alone() -> None:
    config = ServoConfig.nominal()
    q0 = np.linspace(-0.3, 0.3, 12)
    clean, faulty = JointServo(config, q0), JointServo(config, q0)
    target = q0 + 0.05
    for servo in (clean, faulty):
        servo.set_command(target)
    dq = np.full(12, 0.2)
    for k in range(5):
        q = q0 + dq * config.dt * k
        t_clean = clean.step(q, dq)
        q_bad = q.copy()
        q_bad[3] = np.nan if k >= 2 else q_bad[3]
        t_bad = faulty.step(q_bad, dq)
        assert np.all(np.isfinite(t_bad))
        mask = np.arange(12) != 3
        np.testing.assert_allclose(t_bad[mask], t_clean[mask])
        # the knee: its last angle carried on at its measured speed = the true angle here
        np.testing.assert_allclose(t_bad[3], t_clean[3], atol=1e-9)
    assert faulty.invalid_samples == 3 and clean.invalid_samples == 0
    both = faulty.step(np.full(12, np.nan), np.full(12, np.nan))
    assert np.all(np.isfinite(both)) and np.any(both != 0.0)


@pytest.mark.parametrize("defect", ["imu_nan", "wrench_nan", "ft_dead", "joint_nan", "all"])
def test_stabilizer_command_stays_finite_whatever_the_sensors(robot, walking_refs,
                                                              defect) -> None:
    unit = StabilizerUnit(robot, StabilizerConfig(), KalmanConfig(), 4)
    rng = np.random.default_rng(2)
    for ref in walking_refs[600:700]:
        r = reading(ref, rng)
        if defect in ("imu_nan", "all"):
            r.gyro[:] = np.nan
        if defect in ("wrench_nan", "all"):
            r.wrenches["right"] = FootWrench(np.full(3, np.nan), np.full(3, np.nan))
        if defect == "ft_dead":
            r.wrenches["right"] = FootWrench(np.zeros(3), np.zeros(3))
        if defect in ("joint_nan", "all"):
            r.joint_pos[3] = np.nan
            r.joint_vel[3] = np.nan if defect == "all" else r.joint_vel[3]
        unit.on_imu(r.gyro, r.accel, DT)
        q_cmd = unit.tick(ref, r)
        assert np.all(np.isfinite(q_cmd)), defect
        assert np.max(np.abs(q_cmd - ref.joints)) < 0.3
    if defect in ("imu_nan", "all"):
        assert "imu" in unit.monitor.faults
    if defect in ("wrench_nan", "ft_dead", "all"):
        assert "foot/right/wrench" in unit.monitor.faults


def test_a_stand_in_wrench_has_no_centre_of_pressure_to_feed_back(robot, walking_refs) -> None:
    """A dead F/T sensor's stand-in is a load, not a measurement: the ankle damping of that
    foot is not driven by its made-up centre of pressure (it stays at rest here, where it was
    driven to its limit before), and no measured ZMP is fed back while it stands in."""
    unit = StabilizerUnit(robot, StabilizerConfig(), KalmanConfig(), 4)
    rng = np.random.default_rng(4)
    for ref in walking_refs[600:800]:
        r = reading(ref, rng)
        r.wrenches["right"] = FootWrench(np.zeros(3), np.zeros(3))
        unit.on_imu(r.gyro, r.accel, DT)
        unit.tick(ref, r)
    assert "foot/right/wrench" in unit.monitor.faults
    assert np.all(unit.stabilizer.ankle["right"] == 0.0)
    assert np.any(unit.stabilizer.ankle["left"] != 0.0)  # the live foot is still controlled
    assert unit.stabilizer.act_zmp is None


@pytest.mark.parametrize("fault_at", [5.300, 6.087])
def test_a_dead_ft_sensor_at_2_8_kmh_is_stopped_by_the_capture_point_stop(fault_at) -> None:
    """Two of the eight instants over a gait cycle at which the stop fell 2 s later, while the
    stand-in wrench's centre of pressure drove the dead foot's ankle to its limit."""
    settings = Settings()
    settings.suspension = replace(settings.suspension, strategy="capture_point",
                                  gate="immediate")
    row = run_one("ft_dead", 2.8, "in-process", duration=fault_at + 3.0, fault_at=fault_at,
                  settings=settings)
    assert row["ok"], row["problems"]  # no fall, judged by the sensor source, <= 1 step
    assert row["fell"] is False and row["trigger"] == "sensor"
    with pytest.raises(ValueError, match="only for the in-process wiring"):
        run_one("ft_dead", 2.8, "graph", settings=settings)


def test_a_non_finite_imu_sample_between_ticks_is_a_sensor_error(robot, walking_refs) -> None:
    """The judge's unit filters every 1 ms IMU sample, its monitor looks at each tick's own:
    a NaN sample between two ticks (skipped by the filter) is counted for the next tick's
    sensor source. It was seen by no one."""
    unit = suspension_unit(robot)
    rng = np.random.default_rng(4)
    for i, ref in enumerate(walking_refs[600:612]):
        sample = reading(ref, rng)
        for k in range(5):  # the IMU samples of the tick's period, the tick's own last
            gyro = np.full(3, np.nan) if (i == 6 and k == 2) else sample.gyro + 1e-5 * k
            unit.on_imu(gyro, sample.accel, 0.001)
        _, state = unit.tick(ref, sample, 0.0, False)
        assert state.sources[Source.SENSOR].eflag == (i == 6), i
        if i == 6:
            assert unit.monitor.reason == "imu: 1 non-finite samples since the last tick"
    assert state.sources[Source.SENSOR].count == 0 and not state.sources[Source.SENSOR].jflag


def _lose_pattern_in_single_support(robot, refs, history: int):
    """Feed ``history`` ticks of the pattern up to the middle of a single support, then 1 s of
    ticks without references; returns (unit, last reference, outputs, state)."""
    unit = suspension_unit(robot)
    rng = np.random.default_rng(3)
    start = next(i for i in range(1000, len(refs)) if refs[i].support is not None
                 and abs(refs[i].soles["left"][2] - refs[i].soles["right"][2]) > 0.03)
    for ref in refs[start - history:start]:
        out, state = unit.tick(ref, reading(ref, rng), 0.0, False)
    assert state.trigger is None and not state.jflag
    last = refs[start - 1]
    outs = []
    for k in range(1, 200):
        out, state = unit.tick(None, reading(last, rng), 0.0, False, t=last.t + k * DT)
        outs.append(out)
    return unit, last, outs, state


def test_a_lost_pattern_in_single_support_finishes_the_step_then_stops(robot,
                                                                      walking_refs) -> None:
    """The judge's reference source latches after reference_count_max ticks and the stop starts
    at once (no Aflag will come); the step in progress is finished (the swing foot lands ahead,
    as far as it lifted behind), then the body decelerates in double support (eqs 10-11)."""
    unit, last, outs, state = _lose_pattern_in_single_support(robot, walking_refs, 400)
    support = last.support
    lifted = "left" if support == "right" else "right"
    assert state.trigger == Source.REFERENCE
    cmax = JudgeConfig().reference_count_max
    assert state.t_judge == pytest.approx(last.t + cmax * DT)
    assert state.t_s == state.t_judge  # no waiting for Aflag
    assert unit.references_missed == 199
    assert unit.system.state == SuspensionState.STOPPED
    m = unit.system.memorised
    c = m.completion
    assert c is not None and 0.05 <= c.duration <= 0.4
    stance = last.soles[support]
    assert c.target[0] > stance[0] + 0.1  # ahead of the support foot
    assert c.target[2] == pytest.approx(stance[2])
    # the ZMP brakes: ahead of the pattern's, inside the support sole
    assert last.zmp[0] < c.zmp[0] < stance[0] + robot.geometry.sole_half_length
    landing = next(o for o in outs if o.support is None)
    np.testing.assert_allclose(landing.soles[lifted], c.target, atol=1e-9)
    np.testing.assert_allclose(outs[-1].soles[lifted], c.target, atol=1e-9)
    z = np.array([o.soles[lifted][2] for o in outs])
    assert z.max() > last.soles[lifted][2]  # lifted clear on the way
    assert outs[-1].phase == Phase.DOUBLE and np.allclose(outs[-1].body_vel, 0.0)
    eq13 = unit.system.eq13
    assert eq13 is not None and eq13.lhs <= eq13.rhs  # evaluated for the landing's support


def test_a_lost_pattern_before_any_step_lands_the_foot_where_it_is(robot,
                                                                   walking_refs) -> None:
    """With no complete single support seen (nothing to finish the step from), the lifted
    foot comes straight down over T_e while the body decelerates."""
    unit, last, outs, state = _lose_pattern_in_single_support(robot, walking_refs, 20)
    support = last.support
    lifted = "left" if support == "right" else "right"
    assert state.trigger == Source.REFERENCE and unit.system.memorised.completion is None
    z = np.array([o.soles[lifted][2] for o in outs])
    assert z[0] > last.soles[support][2] + 0.03
    assert z[-1] == pytest.approx(last.soles[support][2], abs=1e-9)
    assert np.all(np.diff(z) <= 1e-12)
    cmax = JudgeConfig().reference_count_max
    xy = np.array([o.soles[lifted][:2] for o in outs[cmax:]])
    np.testing.assert_allclose(xy, np.tile(xy[0], (len(xy), 1)), atol=1e-12)
    assert outs[cmax + 5].support == support and outs[-1].phase == Phase.DOUBLE
    assert np.allclose(outs[-1].body_vel, 0.0)


def test_a_single_missing_reference_does_not_suspend(robot, walking_refs) -> None:
    unit = suspension_unit(robot)
    rng = np.random.default_rng(4)
    for i, ref in enumerate(walking_refs[:800]):
        lost = i == 700
        out, state = unit.tick(None if lost else ref, reading(ref, rng), 0.0, False, t=ref.t)
        if lost:
            assert state.sources[Source.REFERENCE].eflag and out.t == ref.t
    assert state.trigger is None
    assert state.sources[Source.REFERENCE].count == 0  # counted down again (eq 3)


def test_malformed_sensor_messages_are_a_sensor_error(robot, walking_refs) -> None:
    unit = suspension_unit(robot)
    rng = np.random.default_rng(5)
    for ref in walking_refs[:10]:
        _, state = unit.tick(ref, reading(ref, rng), 0.0, False, rejected_inputs=0)
    assert not state.sources[Source.SENSOR].eflag
    for ref in walking_refs[10:12]:
        _, state = unit.tick(ref, reading(ref, rng), 0.0, False, rejected_inputs=3)
    assert state.trigger == Source.SENSOR
    assert "3 malformed" in unit.monitor.reason


# ---------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize(("kind", "speed", "source"), [
    ("imu_nan", 1.35, "sensor"), ("joint_nan", 2.8, "sensor"), ("ft_dead", 2.8, "sensor"),
    ("wrench_inf", 2.8, "sensor"), ("joint_inf", 1.35, "sensor"),
    ("imu_dropout", 1.35, "sensor"), ("ref_drop", 2.8, "reference"),
])
def test_one_process_faults_stop_within_one_step_without_falling(kind, speed, source) -> None:
    spec = RunSpec(speed_kmh=speed, duration=7.5, options=ScenarioOptions(fault=kind))
    result = ClosedLoop(spec).run()
    assert result["fell"] is False
    assert result["suspended"] is True and result["trigger"] == source
    assert result["steps_after_judge"] <= 1
    assert 5.3 <= result["t_judge"] <= 5.3 + 0.05  # the fault comes at 5.3 s
    assert result["t_disturbance"] == pytest.approx(5.3, abs=0.002)


# ---------------------------------------------------------------------------- the matrix
def test_fault_matrix_rows_are_checked(tmp_path) -> None:
    good = {"suspended": True, "trigger": "sensor", "t_judge": 5.31, "t_start": 5.52,
            "steps_after_judge": 0, "fell": False, "state": "stopped", "killed": None,
            "watchdog": None, "zero_torque_steps": 0, "exit_codes": None, "fault_at_s": 5.3}
    row = outcome("imu_nan", 1.35, "graph", good, 20.0)
    assert row["ok"] and row["judge_delay_s"] == pytest.approx(0.01)
    for change, problem in ((dict(fell=True), "fell"),
                            (dict(trigger="posture"), "suspended by posture, expected sensor"),
                            (dict(suspended=False), "not suspended"),
                            (dict(steps_after_judge=2), "2 steps after"),
                            (dict(zero_torque_steps=4), "zero torque")):
        bad = outcome("imu_nan", 1.35, "graph", {**good, **change}, 20.0)
        assert not bad["ok"] and any(problem in p for p in bad["problems"]), change
    # a fault the judge cannot see only has to keep the robot up
    blind = outcome("kill_motion_suspension", 1.35, "graph",
                    {**good, "suspended": False, "trigger": None}, 20.0)
    assert not blind["ok"] and blind["problems"] == ["joint_servo did not stop by itself"]
    log_dir = tmp_path / "graph"
    log_dir.mkdir()
    (log_dir / "joint_servo.log").write_text(f"[ERROR] ...: {STOP_LOG_MARK} both feet down\n")
    held = outcome("kill_motion_suspension", 1.35, "graph",
                   {**good, "suspended": False, "trigger": None,
                    "graph_log_dir": str(log_dir)}, 20.0)
    assert held["ok"] and held["servo_held"] is True
    no_hold = outcome("kill_joint_servo", 2.8, "graph", {**good, "trigger": "impact"}, 20.0)
    assert no_hold["problems"] == ["the bridge did not switch to its damped hold"]
    failed = outcome("kill_stabilizer", 2.8, "graph", None, 3.0, "GraphError: node x died\nlog")
    assert check_row(failed) == ["run failed: GraphError: node x died"]
    table = markdown([row, failed])
    assert table.count("\n") == 3
    assert "| imu_nan | 1.35 | graph, lockstep | sensor | yes | sensor |" in table
    assert "NO: run failed" in table


def test_fault_matrix_picture(tmp_path) -> None:
    from hrp2_suspension.plots import plot_fault_matrix

    base = {"suspended": True, "trigger": "sensor", "t_judge": 5.31, "t_start": 5.52,
            "steps_after_judge": 0, "fell": False, "state": "stopped", "killed": None,
            "watchdog": None, "zero_torque_steps": 0, "exit_codes": None, "fault_at_s": 5.3}
    rows = [outcome(kind, speed, "graph", {**base, "fell": kind == "ft_dead" and speed > 2},
                    10.0) for kind in ("imu_nan", "ft_dead") for speed in (1.35, 2.8)]
    rows.append(outcome("kill_joint_servo", 1.35, "graph",
                        {**base, "trigger": "servo", "killed": "joint_servo",
                         "watchdog": {"action": "damped_hold", "t": 5.33}}, 10.0))
    path = tmp_path / "m.png"
    plot_fault_matrix(rows, path)
    assert path.stat().st_size > 10_000
    import matplotlib.image

    img = matplotlib.image.imread(path)
    red = (img[..., 0] > 0.9) & (img[..., 1] < 0.7) & (img[..., 2] < 0.7)
    green = (img[..., 1] > 0.8) & (img[..., 0] < 0.7)
    assert red.sum() > 1000 and green.sum() > 3 * red.sum()  # one failed row of five


def test_a_dropped_imu_is_missing_from_the_bag_too(tmp_path) -> None:
    from hrp2_suspension.bags.mcap_io import BagReader

    spec = RunSpec(duration=6.0, options=ScenarioOptions(fault="imu_dropout", fault_at=5.0))
    ClosedLoop(spec, bag=tmp_path / "d.mcap").run()
    with BagReader(tmp_path / "d.mcap") as reader:
        counts: dict[str, int] = {}
        for topic, _, _, _ in reader.messages(["imu/data_raw", "joint_states"]):
            counts[topic] = counts.get(topic, 0) + 1
    assert counts == {"/joint_states": 6000, "/imu/data_raw": 5000}
