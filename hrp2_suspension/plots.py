"""Pictures of a run, drawn like the paper's figures (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from .core.geometry import sole_corners  # noqa: E402


def plot_walk(log, result: dict, path: Path, sole_half: tuple[float, float]) -> None:
    """Fig 6(a)-style: footprints, ZMP reference, measured ZMP and CoM from above, plus x and y
    against time."""
    t = np.asarray(log.t)
    com = np.asarray(log.com)
    zmp_ref = np.asarray(log.zmp_ref)
    zmp = np.asarray(log.zmp)
    fig = plt.figure(figsize=(13, 8), constrained_layout=True)
    grid = fig.add_gridspec(3, 1, height_ratios=[1.4, 1, 1])
    top = fig.add_subplot(grid[0])
    for _td_t, side, pos, _ in log.touchdowns:
        corners = sole_corners(pos, 0.0, *sole_half)
        color = "tab:red" if side == "right" else "tab:blue"
        top.add_patch(Polygon(corners, closed=True, fill=False, edgecolor=color, lw=1.0))
    top.plot(zmp_ref[:, 0], zmp_ref[:, 1], "k-", lw=1.4, label="ZMP reference")
    top.plot(zmp[:, 0], zmp[:, 1], "-", color="tab:green", lw=0.6, alpha=0.8,
             label="measured ZMP (F/T)")
    top.plot(com[:, 0], com[:, 1], "k:", lw=1.6, label="CoM")
    top.set_aspect("equal")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.legend(loc="upper left", fontsize=8, ncol=3)
    title = (
        f"{result['scenario']} {result['speed_kmh']:.2f} km/h, seed {result['seed']}: "
        f"distance {result['distance_m']:.2f} m, ZMP inside {100 * result['zmp_inside_ratio']:.1f}%"
        f", fell {result['fell']}"
    )
    top.set_title(title)
    for axis, name, ax_index in ((0, "x", 1), (1, "y", 2)):
        ax = fig.add_subplot(grid[ax_index])
        ax.plot(t, zmp_ref[:, axis], "k-", lw=1.2, label="ZMP reference")
        ax.plot(t, zmp[:, axis], "-", color="tab:green", lw=0.6, label="measured ZMP")
        ax.plot(t, com[:, axis], "k:", lw=1.5, label="CoM")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
        if ax_index == 2:
            ax.set_xlabel("time [s]")
        else:
            ax.legend(loc="upper left", fontsize=8, ncol=3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
