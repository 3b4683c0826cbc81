"""Pictures of a suspended run: Fig 5 time chart, Fig 6(b) stop, the one-picture run summary and
the photo strip of frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hrp2_suspension import plots
from hrp2_suspension.core.judge import Source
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


def _line(ax, label: str):
    """The line of ``ax`` labelled ``label`` (exactly one)."""
    (line,) = [ln for ln in ax.lines if ln.get_label() == label]
    return line


def _vertical_lines(ax) -> list[float]:
    """The times of the dashed event lines (``axvline``: x constant, y across the axes)."""
    return sorted(float(ln.get_xdata()[0]) for ln in ax.lines
                  if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1]
                  and list(ln.get_ydata()) == [0, 1])


def _horizontal_lines(ax) -> list[float]:
    """The heights of the ``axhline`` lines (a threshold, count_max)."""
    return [float(ln.get_ydata()[0]) for ln in ax.lines
            if list(ln.get_xdata()) == [0, 1] and ln.get_ydata()[0] == ln.get_ydata()[1]]


def _events(result: dict) -> list[float]:
    # the operator's disturbance is the judgement's tick: one line for both
    assert result["t_disturbance"] == pytest.approx(result["t_judge"], abs=1e-6)
    return [result["t_judge"], result["t_start"], result["t_stopped"]]


def _check_walk(axes, log, result: dict) -> None:
    """Fig 6(a)'s three axes draw the log's ZMP reference, measured ZMP and CoM."""
    top, ax_x, ax_y = axes
    t, com, zmp_ref, zmp = (np.asarray(v) for v in (log.t, log.com, log.zmp_ref, log.zmp))
    ref = _line(top, "ZMP reference")
    assert np.array_equal(ref.get_xdata(), zmp_ref[:, 0])
    assert np.array_equal(ref.get_ydata(), zmp_ref[:, 1])
    assert np.array_equal(_line(top, "CoM").get_ydata(), com[:, 1])
    assert top.get_title().startswith(f"Fig 6(a) walk: operator {result['speed_kmh']:.2f} km/h")
    for axis, ax in ((0, ax_x), (1, ax_y)):
        assert ax.get_ylabel() == f"{'xy'[axis]} [m]"
        assert ax.get_xlim() == (t[0], t[-1])
        for label, series in (("ZMP reference", zmp_ref), ("measured ZMP", zmp), ("CoM", com)):
            line = _line(ax, label)
            assert np.array_equal(line.get_xdata(), t)
            assert np.array_equal(line.get_ydata(), series[:, axis], equal_nan=True), label


def test_plot_judgement(run, tmp_path) -> None:
    """Fig 5 of the operator's stop: [t_judge - 1.5 s, t_s + 2 s] (the run ends first), the
    operator's request, Eflag, its counter with count_max, Jflag, Aflag and Sflag of the log,
    and the events t_judge, t_s and rest on every axis."""
    loop, result = run
    path = tmp_path / "judgement.png"
    fig = plots.plot_judgement(loop.log, result, loop.settings.judge, path)
    _check_png(path, plots.FIGSIZE_JUDGEMENT)
    t = np.asarray(loop.log.t)
    lo, hi = result["t_judge"] - 1.5, min(result["t_start"] + 2.0, t[-1])
    view = (t >= lo - 0.01) & (t <= hi + 0.01)
    ax_v, ax_e, ax_c, ax_j, ax_a, ax_s = fig.axes
    assert ax_v.get_ylabel() == "operator request [0/1]"
    for ax, series in ((ax_v, loop.log.value["operator"]), (ax_e, loop.log.eflag["operator"]),
                       (ax_c, loop.log.count["operator"]), (ax_j, loop.log.jflag["operator"]),
                       (ax_a, loop.log.aflag), (ax_s, loop.log.sflag)):
        assert ax.get_xlim() == pytest.approx((lo, hi))
        drawn = ax.lines[0]
        assert np.array_equal(drawn.get_xdata(), t[view])
        assert np.array_equal(drawn.get_ydata(), np.asarray(series, dtype=float)[view])
        assert _vertical_lines(ax) == pytest.approx(_events(result))
    assert _horizontal_lines(ax_c) == [loop.settings.judge.count_max(Source.OPERATOR)]
    assert np.asarray(loop.log.sflag, dtype=float)[view].max() == 1.0  # Sflag rose in view
    title = fig.get_suptitle()
    assert "trigger operator" in title and f"t_judge {result['t_judge']:.3f} s" in title
    assert f"t_s {result['t_start']:.3f} s" in title


def test_plot_judgement_without_trigger_shows_posture(run, tmp_path) -> None:
    """Not suspended: phi_err over the whole run with its threshold (phi_threshold), no event."""
    loop, result = run
    path = tmp_path / "judgement_none.png"
    fig = plots.plot_judgement(loop.log, _not_suspended(result), loop.settings.judge, path)
    _check_png(path, plots.FIGSIZE_JUDGEMENT)
    t = np.asarray(loop.log.t)
    ax_v = fig.axes[0]
    assert ax_v.get_ylabel() == r"$\varphi_{err}$ [rad]"
    assert ax_v.get_xlim() == (t[0], t[-1])
    phi = ax_v.lines[0]
    assert np.array_equal(phi.get_xdata(), t)
    assert np.array_equal(phi.get_ydata(), np.asarray(loop.log.value["posture"], dtype=float),
                          equal_nan=True)
    assert _horizontal_lines(ax_v) == [loop.settings.judge.posture_threshold]
    assert all(_vertical_lines(ax) == [] for ax in fig.axes)
    assert "trigger none (posture shown)" in fig.get_suptitle()


def test_plot_stop(run, tmp_path) -> None:
    """Fig 6(b): the ZMP reference and CoM from t_s - 1 s to rest, the CoM marked at t_judge,
    t_s and rest."""
    loop, result = run
    path = tmp_path / "stop.png"
    fig = plots.plot_stop(loop.log, result, path, _sole_half(loop))
    _check_png(path, plots.FIGSIZE_STOP)
    t, com, zmp_ref = (np.asarray(v) for v in (loop.log.t, loop.log.com, loop.log.zmp_ref))
    i0 = int(np.searchsorted(t, result["t_start"] - 1.0 - 1e-9))
    i1 = int(np.searchsorted(t, result["t_stopped"] - 1e-9)) + 1
    ax = fig.axes[0]
    for label, series in (("ZMP reference", zmp_ref), ("CoM", com)):
        line = _line(ax, label)
        assert np.array_equal(line.get_xdata(), series[i0:i1, 0])
        assert np.array_equal(line.get_ydata(), series[i0:i1, 1])
    for key, name in (("t_judge", "t_judge"), ("t_start", "t_s"), ("t_stopped", "rest")):
        i = int(np.searchsorted(t, result[key] - 1e-9))
        marker = _line(ax, f"CoM at {name} ({t[i]:.2f} s)")
        assert (marker.get_xdata()[0], marker.get_ydata()[0]) == (com[i, 0], com[i, 1])
    assert fig.get_suptitle() == (f"Fig 6(b) suspension: operator 1.35 km/h, trigger operator, "
                                  f"t_s {result['t_start']:.3f} s, "
                                  f"at rest {result['t_stopped']:.3f} s")


def test_plot_run_suspended_is_one_picture(run, tmp_path) -> None:
    """The walk above, Fig 5 and Fig 6(b) below: the same axes as each picture apart."""
    loop, result = run
    path = tmp_path / "run.png"
    fig = plots.plot_run(loop.log, result, loop.settings.judge, path, _sole_half(loop))
    img = _check_png(path, plots.FIGSIZE_RUN)
    assert img.size[0] <= 16 * 120 and img.size[1] <= 12 * 120
    assert len(fig.axes) == 3 + 6 + 3
    _check_walk(fig.axes[:3], loop.log, result)
    assert fig.axes[3].get_ylabel() == "operator request [0/1]"
    assert _vertical_lines(fig.axes[8]) == pytest.approx(_events(result))  # Sflag's axes
    assert [ln.get_label() for ln in fig.axes[9].lines][:3] == [
        "ZMP reference", "measured ZMP (F/T)", "CoM"]
    judgement, stop = fig.subfigs[1].subfigs
    assert judgement.get_suptitle().startswith("Fig 5 Judge of Suspension")
    assert stop.get_suptitle().startswith("Fig 6(b) suspension")


def test_plot_run_not_suspended_is_the_walk(run, tmp_path) -> None:
    loop, result = run
    path = tmp_path / "walk_only.png"
    fig = plots.plot_run(loop.log, _not_suspended(result), loop.settings.judge, path,
                         _sole_half(loop))
    _check_png(path, plots.FIGSIZE_WALK)
    assert len(fig.axes) == 3  # the walk alone
    _check_walk(fig.axes, loop.log, result)
    assert "suspended" not in fig.axes[0].get_title()


def test_plot_walk_still_works(run, tmp_path) -> None:
    loop, result = run
    path = tmp_path / "nested" / "walk.png"
    fig = plots.plot_walk(loop.log, result, path, _sole_half(loop))
    _check_png(path, plots.FIGSIZE_WALK)
    _check_walk(fig.axes, loop.log, result)
    assert f"suspended by operator at t_s = {result['t_start']:.3f} s" in fig.axes[0].get_title()
    for ax in fig.axes[1:]:
        assert _vertical_lines(ax) == pytest.approx(_events(result))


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


@pytest.mark.usefixtures("offscreen_gl")
def test_render_strip(run, tmp_path) -> None:
    loop, result = run
    width, height = 160, 200
    times = [result["t_judge"] - 0.5, result["t_start"], result["t_stopped"]]
    path = tmp_path / "strip.png"
    render_strip(loop.hw.model, loop.log.qpos, loop.log.t, times, path, width=width,
                 height=height)
    with Image.open(path) as img:
        assert img.size == (3 * width, height + CAPTION_HEIGHT)
        pixels = np.asarray(img.convert("L"), dtype=float)
    # each frame shows something (the robot on the floor), not an empty buffer
    for k in range(3):
        assert pixels[:height, k * width:(k + 1) * width].std() > 10
