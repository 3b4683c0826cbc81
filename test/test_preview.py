"""ZMP preview control: published HRP-2 gains, step tracking with preview, argument checks."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from hrp2_suspension.core.preview import (
    PreviewController,
    SlidingWindow,
    cart_table_matrices,
    preview_gains,
)

DT = 0.005
Z_C = 0.814


@pytest.fixture(scope="module")
def gains():
    return preview_gains(DT, Z_C, 9.81, q_e=1.0, q_x=0.0, r=1e-6, horizon=320)


def test_published_hrp2_gains(gains) -> None:
    # jrl-walkgen's HRP-2 gains for T = 5 ms, z_c = 0.814 m, Q = 1, R = 1e-6, N = 320
    assert gains.G_i == pytest.approx(618.70, abs=0.01)
    assert gains.G_d[-1] == pytest.approx(-5.03, abs=0.01)
    assert gains.horizon == 320
    assert gains.G_x.shape == (3,)
    assert np.all(gains.G_x > 0)
    # the preview gains decay in magnitude over the horizon
    assert abs(gains.G_d[-1]) < 0.01 * abs(gains.G_d[0])


def test_cart_table_matrices() -> None:
    a, b, c = cart_table_matrices(DT, Z_C, 9.81)
    x = np.array([0.1, 0.2, 0.3])
    jerk = 4.0
    nxt = a @ x + b * jerk
    assert nxt[2] == pytest.approx(0.3 + jerk * DT)
    assert nxt[1] == pytest.approx(0.2 + 0.3 * DT + jerk * DT**2 / 2)
    assert nxt[0] == pytest.approx(0.1 + 0.2 * DT + 0.3 * DT**2 / 2 + jerk * DT**3 / 6)
    assert c @ x == pytest.approx(0.1 - Z_C / 9.81 * 0.3)


def _track_step(gains, n_before: int, n_total: int, step: np.ndarray) -> np.ndarray:
    n = gains.horizon
    ref = np.zeros((n_total + n + 1, 2))
    ref[n_before:] = step
    ctrl = PreviewController(gains)
    com = np.empty((n_total, 2))
    for k in range(n_total):
        # state after step(window at k) is the state at k + 1
        com[k] = ctrl.step(ref[k : k + n + 1])[0]
    return com, ctrl


def test_step_reference_tracking_and_preview(gains) -> None:
    step = np.array([0.10, -0.05])
    n_before, n_total = 600, 1800  # step at 3 s, run 9 s
    com, ctrl = _track_step(gains, n_before, n_total, step)
    # settles on the new ZMP (CoM and cart-table ZMP)
    np.testing.assert_allclose(com[-1], step, atol=1e-3)
    np.testing.assert_allclose(ctrl.zmp, step, atol=1e-3)
    np.testing.assert_allclose(ctrl.state[1], 0.0, atol=1e-3)
    # preview: the CoM starts moving towards the new ZMP before the reference steps
    direction = step / np.linalg.norm(step)
    progress = com @ direction / np.linalg.norm(step)
    assert progress[n_before - 100 - 1] > 0.05  # already moving 0.5 s before the step
    assert progress[n_before - 1] > 0.3  # ~halfway at the step (symmetric ZMP tracking)
    assert progress[n_before - 1] < 0.7
    # it never moves the wrong way, and stays still while the step is beyond the horizon
    assert progress.min() > -1e-3
    first_move = int(np.argmax(np.abs(progress) > 1e-3))
    assert n_before - gains.horizon - 1 <= first_move < n_before - 100


def test_controller_starts_at_initial_position(gains) -> None:
    ctrl = PreviewController(gains, np.array([0.2, -0.1, 0.7]))
    np.testing.assert_array_equal(ctrl.state[0], [0.2, -0.1])
    window = np.tile([0.2, -0.1], (gains.horizon + 1, 1))
    worst = 0.0
    for _ in range(2000):
        worst = max(worst, float(np.max(np.abs(ctrl.step(window)[0] - [0.2, -0.1]))))
    # the truncated preview (1.6 s) leaves a sub-millimetre transient the integral removes
    assert worst < 1e-3
    np.testing.assert_allclose(ctrl.state[0], [0.2, -0.1], atol=1e-6)
    np.testing.assert_allclose(ctrl.state[1:], 0.0, atol=1e-6)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dt": 0.0},
        {"dt": -0.005},
        {"z_c": 0.0},
        {"z_c": -0.8},
        {"gravity": 0.0},
        {"horizon": 0},
        {"r": 0.0},
        {"r": -1e-6},
    ],
)
def test_invalid_gain_arguments(kwargs) -> None:
    args = {"dt": DT, "z_c": Z_C, "gravity": 9.81, "r": 1e-6, "horizon": 10}
    args.update(kwargs)
    with pytest.raises(ValueError):
        preview_gains(**args)


def test_wrong_window_shape(gains) -> None:
    ctrl = PreviewController(gains)
    with pytest.raises(ValueError):
        ctrl.step(np.zeros((gains.horizon, 2)))
    with pytest.raises(ValueError):
        ctrl.step(np.zeros((gains.horizon + 1, 3)))


def test_sliding_window_fifo() -> None:
    capacity = 5
    window = SlidingWindow(capacity)
    model: deque[tuple[float, float]] = deque()
    assert len(window) == 0
    assert window.view().shape == (0, 2)
    rng = np.random.default_rng(0)
    counter = 0
    # far more traffic than the buffer holds: exercises the compaction
    for _ in range(2000):
        if len(model) < capacity and (not model or rng.random() < 0.6):
            sample = (float(counter), -float(counter))
            counter += 1
            window.append(np.array(sample))
            model.append(sample)
        else:
            window.popleft()
            model.popleft()
        assert len(window) == len(model)
        np.testing.assert_array_equal(window.view(), np.array(model).reshape(-1, 2))
    assert counter > 500


def test_sliding_window_view_is_contiguous_oldest_first() -> None:
    window = SlidingWindow(3)
    for i in range(3):
        window.append(np.array([i, 10 * i]))
    view = window.view()
    assert view.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(view, [[0, 0], [1, 10], [2, 20]])
    window.popleft()
    window.append(np.array([3, 30]))
    np.testing.assert_array_equal(window.view(), [[1, 10], [2, 20], [3, 30]])
