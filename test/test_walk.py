"""Closed-loop walk in MuJoCo at 1.35 km/h: walks, keeps the ZMP inside, reports the record."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hrp2_suspension.loop import ClosedLoop, RunSpec
from hrp2_suspension.plots import plot_walk

SPEED_KMH = 1.35
DURATION = 8.0
SEED = 3

# docs/contracts.md, "The result record": never renamed or dropped
RECORD_FIELDS = (
    "scenario", "speed_kmh", "seed", "sim_time_s", "wall_time_s", "real_time_factor", "fell",
    "distance_m", "steps", "zmp_inside_ratio", "suspended", "trigger", "t_disturbance",
    "t_judge", "t_start", "t_stopped", "steps_after_judge", "stop_distance_m",
    "zmp_margin_min_m", "eq13_lhs_m", "eq13_rhs_m", "eq13_satisfied", "mode",
)


@pytest.fixture(scope="module")
def walk() -> tuple[ClosedLoop, dict]:
    loop = ClosedLoop(RunSpec(speed_kmh=SPEED_KMH, duration=DURATION, seed=SEED))
    return loop, loop.run()


def test_walks_without_falling(walk) -> None:
    loop, result = walk
    assert result["fell"] is False
    assert result["sim_time_s"] == pytest.approx(DURATION, abs=0.01)
    assert result["commanded_distance_m"] == pytest.approx(
        SPEED_KMH / 3.6 * (result["sim_time_s"] - loop.gait.stand_time)
    )
    assert result["commanded_distance_m"] > 1.5
    assert result["distance_m"] >= 0.9 * result["commanded_distance_m"]
    assert result["distance_m"] <= 1.2 * result["commanded_distance_m"]
    # straight: the CoM stays between the feet laterally
    com = np.asarray(loop.log.com)
    assert np.max(np.abs(com[:, 1])) < 0.08
    assert np.max(loop.log.tilt) < np.deg2rad(10.0)


def test_zmp_inside_support_polygon(walk) -> None:
    _, result = walk
    assert result["zmp_inside_ratio"] >= 0.99


def test_steps_match_the_plan(walk) -> None:
    loop, result = walk
    planned = [t for t in loop.pattern.plan.touchdown_times() if t <= result["sim_time_s"]]
    assert len(planned) >= 5
    assert abs(result["steps"] - len(planned)) <= 1
    assert result["steps"] == len(loop.log.touchdowns)
    # each measured touchdown is near a planned one, alternating from the right foot
    sides = [td[1] for td in loop.log.touchdowns]
    assert sides[0] == "right"
    assert all(a != b for a, b in zip(sides, sides[1:], strict=False))
    for td in loop.log.touchdowns:
        assert min(abs(td[0] - t) for t in planned) < 0.15


def test_result_record_fields_and_json(walk) -> None:
    _, result = walk
    missing = [f for f in RECORD_FIELDS if f not in result]
    assert not missing, missing
    assert result["scenario"] == "walk"
    assert result["speed_kmh"] == SPEED_KMH
    assert result["seed"] == SEED and isinstance(result["seed"], int)
    assert isinstance(result["fell"], bool)
    assert isinstance(result["suspended"], bool)
    assert isinstance(result["steps"], int)
    assert result["mode"] in ("in-process", "lockstep", "realtime")
    assert result["real_time_factor"] > 0
    assert 0.0 <= result["zmp_inside_ratio"] <= 1.0
    # a plain walk: nothing latched, nothing suspended
    assert result["suspended"] is False
    assert result["trigger"] is None
    for key in ("sim_time_s", "wall_time_s", "distance_m"):
        assert isinstance(result[key], float) and math.isfinite(result[key])
    text = json.dumps(result, allow_nan=False)
    assert json.loads(text) == result


def test_plot_walk_writes_png(walk, tmp_path) -> None:
    loop, result = walk
    path = tmp_path / "sub" / "walk.png"
    g = loop.robot.geometry
    plot_walk(loop.log, result, path, (g.sole_half_length, g.sole_half_width))
    data = path.read_bytes()
    assert len(data) > 10_000
    assert data[:8] == b"\x89PNG\r\n\x1a\n"


def _com_log(seed: int) -> np.ndarray:
    loop = ClosedLoop(RunSpec(speed_kmh=SPEED_KMH, duration=1.0, seed=seed))
    loop.run()
    return np.asarray(loop.log.com)


def test_same_seed_same_run() -> None:
    first, second = _com_log(SEED), _com_log(SEED)
    assert first.shape == second.shape
    assert len(first) == 200
    np.testing.assert_array_equal(first, second)
    # the seed matters (the noise reaches the plant through the controllers)
    assert not np.array_equal(first, _com_log(SEED + 1))


def test_judge_estimate_does_not_drift_over_a_long_fast_walk() -> None:
    """A 40 s walk at 2.8 km/h is not judged: the judge's slow attitude filter (time constant
    about 30 s) keeps its posture error flat. With the accelerometer's tilt taken as the angle of
    the specific force it drifted (phi_err 0.036 rad in the 30-35 s window, judged at 34.9 s)."""
    loop = ClosedLoop(RunSpec(speed_kmh=2.8, duration=40.0, seed=0))
    result = loop.run()
    assert result["fell"] is False and result["suspended"] is False
    phi_err = np.abs(np.array(loop.log.value["posture"]))
    ticks = round(1.0 / loop.settings.pattern.dt)  # per simulated second
    late = float(np.max(phi_err[25 * ticks:]))
    assert late < 0.03 < loop.settings.judge.posture_threshold


@pytest.mark.parametrize(("speed_kmh", "inside"), [(3.6, 0.99), (4.0, 0.95)])
def test_human_walking_speed_walks_unjudged(speed_kmh: float, inside: float) -> None:
    """Beyond the paper's 3.0 km/h: 1 m/s (and 4.0 km/h, the fastest gait measured) walks 10 s
    without a fall or a judgement, the measured ZMP inside the soles in >= 99 % (95 %) of the
    ticks. With the 2.8 km/h gait's period and double support at 3.6 km/h it was 92.6 %, and
    4.0 km/h ran out of the leg's reach."""
    result = ClosedLoop(RunSpec(speed_kmh=speed_kmh, duration=10.0, seed=1)).run()
    assert result["fell"] is False and result["suspended"] is False
    assert result["zmp_inside_ratio"] >= inside
    assert result["steps"] >= 15
