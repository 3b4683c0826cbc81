"""ZMP preview control on the cart-table model (Kajita et al., ICRA 2003).

Cart-table model, per axis, sampled at T:  x_{k+1} = A x_k + B u_k,  p_k = C x_k,
x = (position, velocity, acceleration) of the CoM, u = jerk, p = ZMP, C = (1, 0, -z_c/g).
The optimal preview law minimising  sum Q_e e^2 + dx^T Q_x dx + R du^2  is

    u_k = -G_i sum_{i<=k} (p_i - p^ref_i) - G_x x_k - sum_{j=1}^{N} G_d(j) p^ref_{k+j}

with the gains from the discrete algebraic Riccati equation of the augmented (integral) system,
solved by scipy (never a hand-written Riccati loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are


@dataclass(frozen=True)
class PreviewGains:
    """Gains of the preview law: ``G_i`` (integral), ``G_x`` (state, 3) and ``G_d`` (preview, N)."""

    dt: float  # T, s
    z_c: float  # CoM height, m
    gravity: float  # g, m/s^2
    G_i: float
    G_x: np.ndarray
    G_d: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    @property
    def horizon(self) -> int:
        """Number of preview samples N."""
        return int(self.G_d.shape[0])


def cart_table_matrices(dt: float, z_c: float, gravity: float) -> tuple[np.ndarray, ...]:
    """(A, B, C) of the discrete cart-table model with jerk input."""
    a = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    b = np.array([dt**3 / 6.0, dt * dt / 2.0, dt])
    c = np.array([1.0, 0.0, -z_c / gravity])
    return a, b, c


def preview_gains(
    dt: float,
    z_c: float,
    gravity: float = 9.81,
    q_e: float = 1.0,
    q_x: float = 0.0,
    r: float = 1e-6,
    horizon: int = 320,
) -> PreviewGains:
    """Preview gains for sample time ``dt`` (s), CoM height ``z_c`` (m) and ``horizon`` samples.

    The defaults with dt = 5 ms, z_c = 0.814 m reproduce HRP-2's published gains
    (G_i = 618.70, G_d(320) = -5.03).
    """
    if dt <= 0 or z_c <= 0 or gravity <= 0 or horizon < 1 or r <= 0:
        raise ValueError("preview control needs dt, z_c, g, r > 0 and horizon >= 1")
    a, b, c = cart_table_matrices(dt, z_c, gravity)
    a_t = np.zeros((4, 4))
    a_t[0, 0] = 1.0
    a_t[0, 1:] = c @ a
    a_t[1:, 1:] = a
    b_t = np.concatenate([[c @ b], b]).reshape(4, 1)
    i_t = np.array([[1.0], [0.0], [0.0], [0.0]])
    q = np.zeros((4, 4))
    q[0, 0] = q_e
    q[1:, 1:] = q_x * (c[:, None] @ c[None, :]) if q_x else 0.0
    r_m = np.array([[r]])
    p = solve_discrete_are(a_t, b_t, q, r_m)
    s = r_m + b_t.T @ p @ b_t
    k = np.linalg.solve(s, b_t.T @ p @ a_t).ravel()
    a_c = a_t - b_t @ k[None, :]
    x = -a_c.T @ p @ i_t
    g_d = np.empty(horizon)
    g_d[0] = -k[0]
    for j in range(1, horizon):
        g_d[j] = np.linalg.solve(s, b_t.T @ x).item()
        x = a_c.T @ x
    return PreviewGains(dt, z_c, gravity, float(k[0]), k[1:].copy(), g_d, a, b, c)


class PreviewController:
    """Online preview controller for both horizontal axes at once (one sample per ``step``)."""

    def __init__(self, gains: PreviewGains, initial: np.ndarray | None = None) -> None:
        self.gains = gains
        # state[:, axis] = (position, velocity, acceleration) for axis x, y
        self.state = np.zeros((3, 2))
        if initial is not None:
            self.state[0] = initial[:2]
        self.error_sum = np.zeros(2)

    @property
    def zmp(self) -> np.ndarray:
        """Cart-table ZMP p = C x of the current state, m."""
        return self.gains.C @ self.state

    def step(self, zmp_window: np.ndarray) -> np.ndarray:
        """Advance one sample.

        ``zmp_window`` holds p^ref_k ... p^ref_{k+N} (shape (N+1, 2)): the reference at the
        current sample and N samples of preview. Returns the new state (3, 2).
        """
        g = self.gains
        if zmp_window.shape != (g.horizon + 1, 2):
            raise ValueError(f"zmp window must be ({g.horizon + 1}, 2), got {zmp_window.shape}")
        self.error_sum += self.zmp - zmp_window[0]
        u = -g.G_i * self.error_sum - g.G_x @ self.state - g.G_d @ zmp_window[1:]
        # B[:, None] * u is what np.outer computes, without its Python-level wrapping
        self.state = g.A @ self.state + g.B[:, None] * u[None, :]
        return self.state


class SlidingWindow:
    """FIFO of 2-D samples whose live part is always one contiguous array (no copies per tick)."""

    def __init__(self, capacity: int) -> None:
        self._buf = np.zeros((4 * capacity + 8, 2))
        self._head = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def append(self, sample: np.ndarray) -> None:
        end = self._head + self._size
        if end == self._buf.shape[0]:
            self._buf[: self._size] = self._buf[self._head : end]
            self._head, end = 0, self._size
        self._buf[end] = sample
        self._size += 1

    def popleft(self) -> None:
        self._head += 1
        self._size -= 1

    def view(self) -> np.ndarray:
        return self._buf[self._head : self._head + self._size]
