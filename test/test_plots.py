"""Pictures of a suspended run: Fig 5 time chart, Fig 6(b) stop, the one-picture run summary and
the photo strip of frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hrp2_suspension import plots
from hrp2_suspension.frames import CAPTION_HEIGHT, MAX_FRAMES, frame_times, render_strip
from hrp2_suspension.loop import ClosedLoop, RunSpec
from hrp2_suspension.sim.scenarios import ScenarioOptions

STOP_AT = 4.3


@pytest.fixture(scope="module")
def run() -> tuple[ClosedLoop, dict]:
    loop = ClosedLoop(
        RunSpec(scenario="operator", speed_kmh=1.35, duration=6.5,
                options=ScenarioOptions(stop_at=STOP_AT))
    )
    result = loop.run()
    assert result["suspended"] and result["trigger"] == "operator"
    return loop, result


def _sole_half(loop: ClosedLoop) -> tuple[float, float]:
    g = loop.robot.geometry
    return g.sole_half_length, g.sole_half_width


def _check_png(path: Path, figsize: tuple[float, float]) -> Image.Image:
    assert path.is_file() and path.stat().st_size > 0
    with Image.open(path) as img:
        img.load()
        width, height = img.size
        assert img.format == "PNG"
        assert width / height == pytest.approx(figsize[0] / figsize[1], rel=0.02)
        assert width == pytest.approx(figsize[0] * plots.DPI, abs=2)
        pixels = np.asarray(img.convert("L"))
    assert pixels.std() > 5  # something is drawn, not a blank canvas
    return img


def _not_suspended(result: dict) -> dict:
    keys = ("trigger", "t_judge", "t_start", "t_stopped", "t_disturbance", "eq13_lhs_m",
            "eq13_rhs_m", "eq13_satisfied", "stop_distance_m", "zmp_margin_min_m",
            "steps_after_judge")
    return {**result, "suspended": False, **dict.fromkeys(keys)}


def test_plot_judgement(run, tmp_path) -> None:
    loop, result = run
    path = tmp_path / "judgement.png"
    plots.plot_judgement(loop.log, result, loop.settings.judge, path)
    _check_png(path, plots.FIGSIZE_JUDGEMENT)


def test_plot_judgement_without_trigger_shows_posture(run, tmp_path) -> None:
    loop, result = run
    path = tmp_path / "judgement_none.png"
    plots.plot_judgement(loop.log, _not_suspended(result), loop.settings.judge, path)
    _check_png(path, plots.FIGSIZE_JUDGEMENT)


def test_plot_stop(run, tmp_path) -> None:
    loop, result = run
    path = tmp_path / "stop.png"
    plots.plot_stop(loop.log, result, path, _sole_half(loop))
    _check_png(path, plots.FIGSIZE_STOP)


def test_plot_run_suspended_is_one_picture(run, tmp_path) -> None:
    loop, result = run
    path = tmp_path / "run.png"
    plots.plot_run(loop.log, result, loop.settings.judge, path, _sole_half(loop))
    img = _check_png(path, plots.FIGSIZE_RUN)
    assert img.size[0] <= 16 * 120 and img.size[1] <= 12 * 120


def test_plot_run_not_suspended_is_the_walk(run, tmp_path) -> None:
    loop, result = run
    path = tmp_path / "walk_only.png"
    plots.plot_run(loop.log, _not_suspended(result), loop.settings.judge, path, _sole_half(loop))
    _check_png(path, plots.FIGSIZE_WALK)


def test_plot_walk_still_works(run, tmp_path) -> None:
    loop, result = run
    path = tmp_path / "nested" / "walk.png"
    plots.plot_walk(loop.log, result, path, _sole_half(loop))
    _check_png(path, plots.FIGSIZE_WALK)


def test_frame_times() -> None:
    suspended = {"suspended": True, "t_judge": 5.0, "t_disturbance": 4.9, "t_stopped": 6.0}
    times = frame_times(suspended, 0.5, 10.0)
    assert times == pytest.approx([4.0, 4.5, 5.0, 5.5, 6.0, 6.5])
    # a disturbance long before the judgement starts the strip
    early = {**suspended, "t_disturbance": 3.2}
    assert frame_times(early, 0.5, 10.0)[0] == pytest.approx(3.2)
    # not at rest: up to the end of the run, never more than MAX_FRAMES
    running = {**suspended, "t_stopped": None}
    times = frame_times(running, 0.25, 9.0)
    assert len(times) == MAX_FRAMES
    assert times[-1] <= 9.0
    assert np.allclose(np.diff(times), 0.25)
    # no judgement at all: from the start
    times = frame_times({"suspended": False, "t_judge": None}, 1.5, 20.0)
    assert times[0] == 0.0 and len(times) == MAX_FRAMES
    assert frame_times({"t_judge": 0.1}, 0.5, 3.0)[0] == 0.0
    with pytest.raises(ValueError):
        frame_times(suspended, 0.0, 10.0)


def test_render_strip(run, tmp_path) -> None:
    loop, result = run
    width, height = 160, 200
    times = [result["t_judge"] - 0.5, result["t_start"], result["t_stopped"]]
    path = tmp_path / "strip.png"
    try:
        render_strip(loop.hw.model, loop.log.qpos, loop.log.t, times, path, width=width,
                     height=height)
    except RuntimeError as exc:
        if "OpenGL" not in str(exc):
            raise
        print(f"no OpenGL context: {exc}")
        pytest.skip(f"no OpenGL context for offscreen rendering: {exc}")
    with Image.open(path) as img:
        assert img.size == (3 * width, height + CAPTION_HEIGHT)
        pixels = np.asarray(img.convert("L"), dtype=float)
    # each frame shows something (the robot on the floor), not an empty buffer
    for k in range(3):
        assert pixels[:height, k * width:(k + 1) * width].std() > 10
