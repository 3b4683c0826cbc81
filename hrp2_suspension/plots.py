"""Pictures of a run, drawn like the paper's figures (matplotlib, no display needed).

* :func:`plot_walk`: Fig 6(a), footprints, ZMP and CoM from above and against time;
* :func:`plot_judgement`: Fig 5, the Judge of Suspension's time chart for the source that fired;
* :func:`plot_stop`: Fig 6(b), the feet held at t_s, the double-support polygon and the stop;
* :func:`plot_run`: one picture of a run (Fig 6(a) on top, Figs 5 and 6(b) below if suspended).

Every function takes the loop's :class:`~hrp2_suspension.loop.Log` and result record, writes
one PNG (``DPI`` dots per inch, the ``FIGSIZE_*`` size in inches) and returns the figure it drew
(closed: its axes and artists stay readable, as the tests read them).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Polygon, Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from matplotlib.transforms import blended_transform_factory  # noqa: E402

from .core.geometry import convex_hull, sole_corners  # noqa: E402
from .core.judge import JudgeConfig, Source  # noqa: E402

DPI = 110
FIGSIZE_WALK = (13.0, 8.0)
FIGSIZE_JUDGEMENT = (10.0, 9.0)
FIGSIZE_STOP = (11.0, 5.8)
FIGSIZE_RUN = (16.0, 12.0)

SIDE_COLOR = {"right": "tab:red", "left": "tab:blue"}
ZMP_COLOR = "tab:green"
# the event lines of every time axis: result key, label, colour
EVENTS = (
    ("t_disturbance", "disturbance", "tab:brown"),
    ("t_judge", "t_judge", "tab:orange"),
    ("t_start", "t_s", "tab:purple"),
    ("t_stopped", "at rest", "tab:green"),
    ("t_fall", "fall", "black"),
)
EVENT_COLOR = {key: color for key, _, color in EVENTS}
# what the state of the suspension system looks like behind the time charts
STATE_SHADE = {"judged": "#ffd27f", "suspending": "#c9a3e6", "stopped": "#a8dba8"}
STATE_LABEL = {"judged": "judged (waiting for Aflag)", "suspending": "suspending (eqs 10-12)",
               "stopped": "stopped (t >= t_s + T_e)"}

# Fig 5 per source: value axis label, JudgeConfig threshold field, flag subscript
_SOURCE_PLOT = {
    "posture": (r"$\varphi_{err}$ [rad]", "posture_threshold", r"\varphi"),
    "impact": (r"max foot $F_z$ [N]", "impact_threshold", "F"),
    "slip": ("slip observer [m]", "slip_threshold", "slip"),
    "servo": ("servo error [rad]", "servo_error_threshold", "servo"),
    "sensor": ("sensor fault [0/1]", None, "sensor"),
    "operator": ("operator request [0/1]", None, "op"),
}


# ---------------------------------------------------------------------------------- helpers
def _fmt(value: float | None, unit: str = "s", digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f} {unit}".rstrip()


def _index(t: np.ndarray, time: float | None) -> int | None:
    """Index of the first tick at or after ``time`` (clamped to the log), None without time."""
    if time is None or len(t) == 0:
        return None
    return int(min(np.searchsorted(t, time - 1e-9), len(t) - 1))


def _touchdowns(log) -> list[tuple[float, str, np.ndarray]]:
    """(t, side, sole position) of every touchdown, whatever else the log records with them."""
    return [(float(td[0]), str(td[1]), np.asarray(td[2])) for td in log.touchdowns]


def _footprint(ax, pos, sole_half, side, lw=1.0, ls="-", fill_alpha=0.0, zorder=2) -> None:
    corners = sole_corners(pos, 0.0, *sole_half)
    color = SIDE_COLOR.get(side, "gray")
    if fill_alpha > 0:
        ax.add_patch(Polygon(corners, closed=True, facecolor=color, alpha=fill_alpha, lw=0,
                             zorder=zorder))
    ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor=color, lw=lw, ls=ls,
                         zorder=zorder))


def _events(result: dict) -> list[tuple[float, str, str]]:
    """(time, label, colour) of the run's events, events at the same tick merged into one."""
    out: list[tuple[float, str, str]] = []
    for key, label, color in EVENTS:
        value = result.get(key)
        if value is None:
            continue
        for i, (t, lab, col) in enumerate(out):
            if abs(t - value) < 1e-3:
                out[i] = (t, f"{lab} = {label}", col)
                break
        else:
            out.append((float(value), label, color))
    return sorted(out)


def _draw_events(axes, events, label_ax=None, window=None) -> None:
    """Dashed vertical lines at the events on every axis; names above ``label_ax``, staggered
    in rows so that close events do not overprint each other."""
    for ax in axes:
        for t, _, color in events:
            ax.axvline(t, color=color, ls="--", lw=1.1, zorder=1)
    if label_ax is None or not events:
        return
    lo, hi = window if window is not None else label_ax.get_xlim()
    span = max(hi - lo, 1e-9)
    # a bold 8.5 pt character is about 0.62 em wide; the layout may shrink the axes a little
    char = 0.62 * 8.5 * label_ax.figure.dpi / 72.0 / max(0.85 * label_ax.bbox.width, 1.0)
    trans = blended_transform_factory(label_ax.transData, label_ax.transAxes)
    rows: list[list[tuple[float, float]]] = []  # occupied (left, right) axes fractions per row
    for t, label, color in events:
        if not lo <= t <= hi:
            continue
        x = (t - lo) / span
        width = char * (len(label) + 1)
        # to the left of its line, to the right, or centred on it: the first that fits
        spans = {"right": (x - width, x + 0.004), "left": (x - 0.004, x + width),
                 "center": (x - width / 2, x + width / 2)}
        placed = None
        for row, taken in enumerate([*rows, []]):
            for ha, (a, b) in spans.items():
                if a < -0.02 or b > 1.02:
                    continue
                if all(b <= ta or a >= tb for ta, tb in taken):
                    placed = row, ha, (a, b)
                    break
            if placed:
                break
        if placed is None:  # too long for the axes: centre it in a new row
            placed = len(rows), "center", spans["center"]
        row, ha, extent = placed
        if row == len(rows):
            rows.append([])
        rows[row].append(extent)
        label_ax.annotate(label, xy=(t, 1.0), xycoords=trans, xytext=(0, 3 + 12 * row),
                          textcoords="offset points", ha=ha, va="bottom", fontsize=8.5,
                          color=color, fontweight="bold", annotation_clip=False)


def _state_spans(t: np.ndarray, states: list[str], lo: float, hi: float):
    """Contiguous (start, end, state) spans of the suspension system's state."""
    spans = []
    start = 0
    for i in range(1, len(states) + 1):
        if i == len(states) or states[i] != states[start]:
            a, b = float(t[start]), float(t[min(i, len(t) - 1)])
            if b >= lo and a <= hi:
                spans.append((max(a, lo), min(b, hi), states[start]))
            start = i
    return spans


def _shade_states(axes, t, states, lo, hi) -> list[Patch]:
    spans = _state_spans(t, states, lo, hi)
    seen: dict[str, Patch] = {}
    for a, b, state in spans:
        color = STATE_SHADE.get(state)
        if color is None:
            continue
        for ax in axes:
            ax.axvspan(a, b, color=color, alpha=0.2, lw=0, zorder=0)
        seen.setdefault(state, Patch(color=color, alpha=0.4, label=STATE_LABEL[state]))
    return list(seen.values())


def _window(t: np.ndarray, result: dict) -> tuple[float, float]:
    """Fig 5's time window: [t_judge - 1.5 s, t_s + 2 s] (the whole run when not suspended),
    widened to show the disturbance onset and the time the robot came to rest."""
    if len(t) == 0:
        return 0.0, 1.0
    t0, t1 = float(t[0]), float(t[-1])
    t_judge, t_s = result.get("t_judge"), result.get("t_start")
    if t_judge is None or t_s is None:
        return t0, t1
    lo, hi = t_judge - 1.5, t_s + 2.0
    t_dist, t_rest = result.get("t_disturbance"), result.get("t_stopped")
    if t_dist is not None and t_dist < lo:
        lo = max(t_dist - 0.3, t_judge - 4.0)
    if t_rest is not None and t_rest > hi:
        hi = t_rest + 0.3
    return max(lo, t0), min(hi, t1)


# ---------------------------------------------------------------------------------- Fig 6(a)
def _draw_walk(top, ax_x, ax_y, log, result: dict, sole_half: tuple[float, float]) -> None:
    """Fig 6(a) on three axes: the top view (footprints, ZMP reference, measured ZMP, CoM) and
    the x and y coordinates against time, with the suspension's events marked."""
    t, com, zmp_ref, zmp = (np.asarray(v) for v in (log.t, log.com, log.zmp_ref, log.zmp))
    if log.soles:  # the feet the robot starts on (no touchdown of their own)
        for side, pos in log.soles[0].items():
            _footprint(top, pos, sole_half, side, lw=0.8, ls="--")
    for _, side, pos in _touchdowns(log):
        _footprint(top, pos, sole_half, side)
    top.plot(zmp_ref[:, 0], zmp_ref[:, 1], "k-", lw=1.4, label="ZMP reference")
    top.plot(zmp[:, 0], zmp[:, 1], "-", color=ZMP_COLOR, lw=0.6, alpha=0.8,
             label="measured ZMP (F/T)")
    top.plot(com[:, 0], com[:, 1], "k:", lw=1.6, label="CoM")
    handles, _ = top.get_legend_handles_labels()
    handles += [Line2D([], [], color=SIDE_COLOR["right"], lw=1, label="right footprint"),
                Line2D([], [], color=SIDE_COLOR["left"], lw=1, label="left footprint")]
    for key, marker, label in (("t_judge", "v", "CoM at t_judge"), ("t_start", "s", "CoM at t_s"),
                               ("t_stopped", "*", "CoM at rest")):
        i = _index(t, result.get(key))
        if i is not None:
            handles.append(top.plot(com[i, 0], com[i, 1], marker, color=EVENT_COLOR[key],
                                    ms=11 if marker == "*" else 7, mec="k", mew=0.6, ls="none",
                                    label=label, zorder=5)[0])
    handles.append(Line2D([], [], color="gray", lw=0.8, ls="--", label="start feet"))
    top.set_aspect("equal", adjustable="datalim")
    top.margins(0.02, 0.08)
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.grid(alpha=0.25)
    top.legend(handles=handles, loc="center left", bbox_to_anchor=(1.005, 0.5), fontsize=8,
               framealpha=0.9)
    title = (
        f"Fig 6(a) walk: {result['scenario']} {result['speed_kmh']:.2f} km/h, seed "
        f"{result['seed']}: distance {result['distance_m']:.2f} m, ZMP inside "
        f"{100 * result['zmp_inside_ratio']:.1f}%, fell {result['fell']}"
    )
    if result.get("suspended"):
        title += f"; suspended by {result.get('trigger')} at t_s = {_fmt(result.get('t_start'))}"
    top.set_title(title, fontsize=10)
    events = _events(result)
    for axis, name, ax in ((0, "x", ax_x), (1, "y", ax_y)):
        ax.plot(t, zmp_ref[:, axis], "k-", lw=1.2, label="ZMP reference")
        ax.plot(t, zmp[:, axis], "-", color=ZMP_COLOR, lw=0.6, label="measured ZMP")
        ax.plot(t, com[:, axis], "k:", lw=1.5, label="CoM")
        ax.set_ylabel(f"{name} [m]")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        if len(t):
            ax.set_xlim(float(t[0]), float(t[-1]))
        _draw_events([ax], events)
    handles, _ = ax_x.get_legend_handles_labels()
    handles += [Line2D([], [], color=c, ls="--", lw=1.1, label=f"{lab} {tt:.3f} s")
                for tt, lab, c in events]
    ax_x.legend(handles=handles, loc="upper left", fontsize=8, ncol=2, framealpha=0.9)


def plot_walk(log, result: dict, path: Path, sole_half: tuple[float, float]) -> Figure:
    """Fig 6(a)-style: footprints, ZMP reference, measured ZMP and CoM from above, plus x and y
    against time."""
    fig = plt.figure(figsize=FIGSIZE_WALK, layout="constrained")
    grid = fig.add_gridspec(3, 1, height_ratios=[1.4, 1, 1])
    top = fig.add_subplot(grid[0])
    ax_x = fig.add_subplot(grid[1])
    ax_y = fig.add_subplot(grid[2], sharex=ax_x)
    _draw_walk(top, ax_x, ax_y, log, result, sole_half)
    ax_x.set_xlabel("")
    return _save(fig, path)


# ---------------------------------------------------------------------------------- Fig 5
def _draw_judgement(axes, log, result: dict, judge_config: JudgeConfig) -> str:
    """Fig 5 on six stacked axes sharing time: value, Eflag, counter, Jflag, Aflag, Sflag of
    the source that fired (posture if none). Returns the source drawn."""
    source = result.get("trigger") or Source.POSTURE.value
    ylabel, threshold_field, sub = _SOURCE_PLOT.get(source, (source, None, source))
    t = np.asarray(log.t)
    lo, hi = _window(t, result)
    view = (t >= lo - 0.01) & (t <= hi + 0.01)
    tv = t[view]
    ax_v, ax_e, ax_c, ax_j, ax_a, ax_s = axes
    for ax in axes:
        ax.set_xlim(lo, hi)
        ax.grid(alpha=0.25)
    shade = _shade_states(axes, t, list(log.state), lo, hi)

    value = np.asarray(log.value[source], dtype=float)[view]
    binary = threshold_field is None
    ax_v.plot(tv, value, color="tab:blue", lw=1.3, drawstyle="steps-post" if binary else "default",
              label=ylabel.split(" [")[0]
              + (" (Eflag also rises on torque saturation)" if source == "servo" else ""))
    if threshold_field is not None:
        thr = float(getattr(judge_config, threshold_field))
        ax_v.axhline(thr, color="tab:red", ls="-.", lw=1.2,
                     label=f"threshold {thr:g} {ylabel.split('[')[-1].rstrip(']')}")
        top = max(float(np.nanmax(value)) if len(value) else thr, thr)
        ax_v.set_ylim(min(0.0, float(np.nanmin(value)) if len(value) else 0.0), 1.3 * top)
    else:
        ax_v.set_ylim(-0.15, 1.3)
        ax_v.set_yticks([0, 1])
        t_judge = result.get("t_judge")
        if source == Source.OPERATOR.value and t_judge is not None:
            # the terminal's request latches the operator Jflag directly (no Eflag sample)
            ax_v.annotate("stop request", xy=(t_judge, 1.0), xytext=(t_judge - 0.05 * (hi - lo),
                          1.0), ha="right", va="center", fontsize=8.5,
                          arrowprops={"arrowstyle": "->", "color": "tab:blue"})
            ax_v.plot([t_judge], [1.0], "o", color="tab:blue")
    ax_v.set_ylabel(ylabel)
    ax_v.legend(loc="upper left", fontsize=8, framealpha=0.9)

    def flag(ax, series, color, label) -> None:
        y = np.asarray(series, dtype=float)[view]
        ax.fill_between(tv, 0, y, step="post", color=color, alpha=0.2, lw=0)
        ax.plot(tv, y, drawstyle="steps-post", color=color, lw=1.5)
        ax.set_ylim(-0.15, 1.3)
        ax.set_yticks([0, 1])
        ax.set_ylabel(label, rotation=0, ha="right", va="center", fontsize=11)

    flag(ax_e, log.eflag[source], "tab:red", rf"$Eflag_{{{sub}}}$")
    cmax = judge_config.count_max(Source(source))
    count = np.asarray(log.count[source], dtype=float)[view]
    ax_c.plot(tv, count, drawstyle="steps-post", color="tab:brown", lw=1.5)
    ax_c.axhline(cmax, color="tab:red", ls="-.", lw=1.1)
    ax_c.text(0.995, cmax, f"count_max = {cmax}", transform=blended_transform_factory(
        ax_c.transAxes, ax_c.transData), ha="right", va="bottom", fontsize=8, color="tab:red")
    ax_c.set_ylim(-0.3, cmax * 1.45 + 0.3)
    ax_c.yaxis.set_major_locator(MaxNLocator(integer=True, nbins=4))
    ax_c.set_ylabel("count\n(eq 3)", rotation=0, ha="right", va="center", fontsize=10)
    flag(ax_j, log.jflag[source], "tab:orange", rf"$Jflag_{{{sub}}}$")
    flag(ax_a, log.aflag, "tab:cyan", "$Aflag$")
    flag(ax_s, log.sflag, "tab:purple", "$Sflag$")
    if shade:
        # under the time axis: the flags fill the panels up to the right edge
        ax_s.legend(handles=shade, title="state of the suspension system (shaded)",
                    loc="upper center", bbox_to_anchor=(0.5, -0.62), fontsize=8,
                    title_fontsize=8, ncol=len(shade), frameon=False)
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    ax_s.set_xlabel("time [s]")
    _draw_events(axes, _events(result), label_ax=ax_v, window=(lo, hi))
    for ax in axes:  # axvline/axvspan must not widen the window
        ax.set_xlim(lo, hi)
    return source


def _judgement_title(result: dict, source: str) -> str:
    trig = result.get("trigger")
    head = (f"Fig 5 Judge of Suspension: {result['scenario']} {result['speed_kmh']:.2f} km/h, "
            f"trigger {trig if trig else 'none (posture shown)'}")
    times = (f"t_judge {_fmt(result.get('t_judge'))}, t_s {_fmt(result.get('t_start'))}, "
             f"disturbance {_fmt(result.get('t_disturbance'))}, "
             f"at rest {_fmt(result.get('t_stopped'))}")
    return f"{head}\n{times}"


def plot_judgement(log, result: dict, judge_config: JudgeConfig, path: Path) -> Figure:
    """Fig 5: the time chart of the Judge of Suspension for the source that fired
    (``result['trigger']``, posture if none): the monitored value with its threshold, Eflag,
    the accumulative counter with count_max, Jflag, Aflag and Sflag, zoomed to
    [t_judge - 1.5 s, t_s + 2 s] (the whole run when not suspended)."""
    fig = plt.figure(figsize=FIGSIZE_JUDGEMENT, layout="constrained")
    axes = _judgement_axes(fig)
    source = _draw_judgement(axes, log, result, judge_config)
    fig.suptitle(_judgement_title(result, source), fontsize=10.5)
    return _save(fig, path)


def _judgement_axes(fig) -> list:
    grid = fig.add_gridspec(6, 1, height_ratios=[2.4, 1, 1.3, 1, 1, 1])
    first = fig.add_subplot(grid[0])
    return [first] + [fig.add_subplot(grid[i], sharex=first) for i in range(1, 6)]


# ---------------------------------------------------------------------------------- Fig 6(b)
def _draw_stop(ax, legend_ax, text_ax, log, result: dict,
               sole_half: tuple[float, float]) -> tuple[tuple[float, float], tuple[float, float]]:
    """Fig 6(b): the last footprints, the feet held at t_s (bold) and their double-support
    polygon, ZMP reference, measured ZMP and CoM around the stop, the y' axis joining the held
    soles. Legend on ``legend_ax``, the stop's numbers on ``text_ax``. Returns the view limits."""
    t, com, zmp_ref, zmp = (np.asarray(v) for v in (log.t, log.com, log.zmp_ref, log.zmp))
    t_s = result.get("t_start")
    suspended = t_s is not None
    t_ref = t_s if suspended else (result.get("t_judge") or float(t[-1]))
    ref_name = "t_s" if suspended else ("t_judge" if result.get("t_judge") else "the end")
    i_s = _index(t, t_ref)
    t_rest = result.get("t_stopped")
    i0 = _index(t, t_ref - 1.0)
    i1 = (_index(t, t_rest) if t_rest is not None else len(t) - 1) + 1
    points = [com[i0:i1, :2], zmp_ref[i0:i1, :2]]

    tds = _touchdowns(log)
    # the start feet count as footprints too when the stop comes within the first steps
    start = [(float(t[0]), side, np.asarray(pos)) for side, pos in log.soles[0].items()]
    before = (start + [td for td in tds if td[0] <= t_ref + 1e-9])[-3:]
    after = [td for td in tds if td[0] > t_ref + 1e-9]
    for td_t, side, pos in before:
        _footprint(ax, pos, sole_half, side, lw=1.0)
        ax.text(pos[0] - sole_half[0] + 0.005, pos[1] + (-1 if side == "right" else 1)
                * (sole_half[1] + 0.004),
                f"{side[0].upper()} " + ("start" if td_t <= t[0] else f"landed {td_t:.2f} s"),
                ha="left", va="top" if side == "right" else "bottom", fontsize=7.5,
                color=SIDE_COLOR[side])
        points.append(sole_corners(pos, 0.0, *sole_half))
    for _, side, pos in after:
        _footprint(ax, pos, sole_half, side, lw=1.0, ls=":")
        points.append(sole_corners(pos, 0.0, *sole_half))

    held = log.soles[i_s]
    corners = np.vstack([sole_corners(held[s], 0.0, *sole_half) for s in ("right", "left")])
    hull = convex_hull(corners)
    ax.add_patch(Polygon(hull, closed=True, facecolor="gold", alpha=0.25, edgecolor="goldenrod",
                         lw=1.0, zorder=1))
    for side in ("right", "left"):
        _footprint(ax, held[side], sole_half, side, lw=2.6, zorder=3)
    points.append(corners)

    # y' joins the held soles, x' is perpendicular to it (forward)
    c_r, c_l = held["right"][:2], held["left"][:2]
    d = c_l - c_r
    length = float(np.hypot(*d))
    u = d / length if length > 1e-9 else np.array([0.0, 1.0])
    n = np.array([u[1], -u[0]])
    mid = (c_r + c_l) / 2
    a, b = c_r - 0.06 * u, c_l + 0.06 * u
    ax.annotate("", xy=b, xytext=a, arrowprops={"arrowstyle": "->", "color": "dimgray",
                                                "lw": 1.2, "ls": "-."}, zorder=4)
    label_box = {"boxstyle": "round,pad=0.1", "facecolor": "white", "alpha": 0.7, "lw": 0}
    ax.text(*(b + 0.012 * u), "y'", fontsize=12, color="dimgray", ha="center", va="bottom",
            fontweight="bold", bbox=label_box, zorder=7)
    tip = mid + 0.1 * n
    ax.annotate("", xy=tip, xytext=mid, arrowprops={"arrowstyle": "->", "color": "dimgray",
                                                    "lw": 1.2}, zorder=4)
    ax.text(*(tip + 0.012 * n), "x'", fontsize=12, color="dimgray", ha="left", va="center",
            fontweight="bold", bbox=label_box, zorder=7)
    points.append(np.array([a, b, tip]))

    seg = slice(i0, i1)
    ax.plot(zmp_ref[seg, 0], zmp_ref[seg, 1], "k-", lw=1.5, label="ZMP reference", zorder=4)
    ax.plot(zmp[seg, 0], zmp[seg, 1], "-", color=ZMP_COLOR, lw=0.7, alpha=0.8,
            label="measured ZMP (F/T)", zorder=4)
    ax.plot(com[seg, 0], com[seg, 1], "k:", lw=2.0, label="CoM", zorder=4)
    for key, marker, label in (("t_judge", "v", "CoM at t_judge"), ("t_start", "s", "CoM at t_s"),
                               ("t_stopped", "*", "CoM at rest")):
        i = _index(t, result.get(key))
        if i is not None:
            ax.plot(com[i, 0], com[i, 1], marker, color=EVENT_COLOR[key], ms=13 if marker == "*"
                    else 8, mec="k", mew=0.7, ls="none", label=f"{label} ({t[i]:.2f} s)",
                    zorder=6)
    pts = np.vstack([p for p in points if len(p)])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    # the view: everything drawn, autoscaled (equal aspect fills the axes with floor)
    ax.update_datalim(pts)
    ax.margins(0.04)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    xlim, ylim = ax.get_xlim(), ax.get_ylim()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.25)

    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], color="gray", lw=1.0, label=f"last footprints before {ref_name}"),
        Line2D([], [], color="gray", lw=2.6,
               label=("feet held at t_s" if suspended else f"feet at {ref_name}")
               + " (R red, L blue)"),
        Patch(facecolor="gold", alpha=0.35, edgecolor="goldenrod", label="double-support polygon"),
    ]
    if after:
        handles.append(Line2D([], [], color="gray", lw=1.0, ls=":", label="steps after t_s"))
    legend_ax.axis("off")
    legend_ax.legend(handles=handles, loc="center", fontsize=8, ncol=2, frameon=False)
    text_ax.axis("off")
    text_ax.text(0.0, 0.5, _stop_text(result), transform=text_ax.transAxes, ha="left",
                 va="center", fontsize=8.5, family="monospace",
                 bbox={"boxstyle": "round", "facecolor": "whitesmoke", "edgecolor": "gray"})
    return xlim, ylim


def _stop_text(result: dict) -> str:
    sat = result.get("eq13_satisfied")
    lhs, rhs = result.get("eq13_lhs_m"), result.get("eq13_rhs_m")
    if lhs is None or rhs is None:
        eq = "eq 13      n/a (not suspended)"
    else:
        eq = f"eq 13      {lhs:.3f} {'<=' if sat else '>'} {rhs:.3f} m: " + (
            "holds" if sat else "VIOLATED")
    v_y = result.get("eq13_v_y_mps")
    margin = result.get("zmp_margin_min_m")
    lines = [
        eq,
        f"v_y' at t_s {_fmt(v_y, 'm/s')}",
        f"stop dist. {_fmt(result.get('stop_distance_m'), 'm')} (CoM, t_s to rest)",
        f"min ZMP margin {_fmt(margin, 'm')}" + ("" if margin is None or margin >= 0
                                                  else " (outside)"),
        f"steps after judge {result.get('steps_after_judge')}",
        f"fell {result.get('fell')}"
        + (f" ({result.get('fall_reason')})" if result.get("fell") else ""),
    ]
    return "\n".join(lines)


def _stop_axes(fig, height_ratios=(3.2, 1.0)):
    grid = fig.add_gridspec(2, 2, height_ratios=height_ratios, width_ratios=[1.25, 1])
    return fig.add_subplot(grid[0, :]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])


def _stop_title(result: dict) -> str:
    if result.get("t_start") is None:
        return (f"Fig 6(b) view: {result['scenario']} {result['speed_kmh']:.2f} km/h, not "
                "suspended (feet and trajectories around "
                + ("t_judge)" if result.get("t_judge") else "the end of the run)"))
    return (f"Fig 6(b) suspension: {result['scenario']} {result['speed_kmh']:.2f} km/h, "
            f"trigger {result.get('trigger')}, t_s {_fmt(result.get('t_start'))}, "
            f"at rest {_fmt(result.get('t_stopped'))}")


def plot_stop(log, result: dict, path: Path,
              sole_half: tuple[float, float] = (0.12, 0.07)) -> Figure:
    """Fig 6(b): top view of the stop: the last three footprints before t_s, the feet held at
    t_s (bold) and their double-support polygon, ZMP reference, measured ZMP and CoM from
    t_s - 1 s to rest, the CoM at t_judge, t_s and rest, and the y' axis joining the held soles;
    with eq 13, the stop distance, the smallest ZMP margin, the steps after the judgement."""
    fig = plt.figure(figsize=FIGSIZE_STOP, layout="constrained")
    ax, legend_ax, text_ax = _stop_axes(fig)
    _draw_stop(ax, legend_ax, text_ax, log, result, sole_half)
    fig.suptitle(_stop_title(result), fontsize=10.5)
    return _save(fig, path)


# ---------------------------------------------------------------------------------- one picture
def plot_run(log, result: dict, judge_config: JudgeConfig, path: Path,
             sole_half: tuple[float, float] = (0.12, 0.07)) -> Figure:
    """One PNG of a run: the walk (Fig 6(a)) and, if the run was suspended, the judgement
    time chart (Fig 5) and the stop (Fig 6(b)) under it."""
    if not result.get("suspended"):
        return plot_walk(log, result, path, sole_half)
    fig = plt.figure(figsize=FIGSIZE_RUN, layout="constrained")
    upper, lower = fig.subfigures(2, 1, height_ratios=[1, 1.45])
    grid = upper.add_gridspec(2, 2, height_ratios=[1.1, 1])
    top = upper.add_subplot(grid[0, :])
    ax_x = upper.add_subplot(grid[1, 0])
    ax_y = upper.add_subplot(grid[1, 1], sharex=ax_x)
    _draw_walk(top, ax_x, ax_y, log, result, sole_half)
    left, right = lower.subfigures(1, 2, width_ratios=[0.95, 1])
    source = _draw_judgement(_judgement_axes(left), log, result, judge_config)
    left.suptitle(_judgement_title(result, source), fontsize=10)
    ax, legend_ax, text_ax = _stop_axes(right, (2.3, 1.0))
    xlim, ylim = _draw_stop(ax, legend_ax, text_ax, log, result, sole_half)
    right.suptitle(_stop_title(result), fontsize=10)
    top.add_patch(Rectangle((xlim[0], ylim[0]), xlim[1] - xlim[0], ylim[1] - ylim[0], fill=False,
                            ls="--", lw=1.0, edgecolor="gray", zorder=1))
    top.text(xlim[1], ylim[0], "Fig 6(b) ", ha="right", va="bottom", fontsize=7.5, color="gray")
    return _save(fig, path)


def _save(fig: Figure, path: Path) -> Figure:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return fig


def plot_fault_matrix(rows: list[dict], path: Path) -> None:
    """The fault matrix as a grid: one row per fault, one column per speed; green when the row
    holds, red when not; each cell names the source that stopped the robot, how long after the
    fault it was judged and the steps after the judgement (or the watchdog that acted)."""
    faults = list(dict.fromkeys(r["fault"] for r in rows))
    speeds = sorted({r["speed_kmh"] for r in rows})
    cell = {(r["fault"], r["speed_kmh"]): r for r in rows}
    fig, ax = plt.subplots(figsize=(3.0 + 3.2 * len(speeds), 0.42 * len(faults) + 1.2))
    for i, fault in enumerate(faults):
        for j, speed in enumerate(speeds):
            r = cell.get((fault, speed))
            if r is None:
                continue
            ax.add_patch(Rectangle((j, i), 0.96, 0.9, color="#9fd89f" if r["ok"] else "#f19c9c"))
            if r.get("error"):
                text = "run failed"
            elif r["suspended"]:
                delay = r["judge_delay_s"]
                text = (f"{r['trigger']}" + (f" +{1e3 * delay:.0f} ms" if delay is not None
                                            else "") + f", {r['steps_after_judge']} steps")
            else:
                text = "not suspended"
            extra = [x for x in (r.get("watchdog"), r.get("servo_held") and "servo held",
                                 r.get("killed") and "killed") if x]
            if extra:
                text += " | " + ", ".join(extra)
            if not r["ok"] and not r.get("error"):
                text += " | " + r["problems"][0]
            ax.text(j + 0.48, i + 0.45, text, ha="center", va="center", fontsize=8)
    ax.set_xlim(0, len(speeds))
    ax.set_ylim(len(faults), 0)
    ax.set_xticks([j + 0.48 for j in range(len(speeds))], [f"{s:g} km/h" for s in speeds])
    ax.set_yticks([i + 0.45 for i in range(len(faults))], faults, fontsize=8)
    ax.tick_params(length=0)
    ax.spines[:].set_visible(False)
    held = sum(r["ok"] for r in rows)
    ax.set_title(f"Fault matrix: {held} of {len(rows)} rows hold (no fall, no zero torque, "
                 "expected source, <= 1 step)", fontsize=9)
    fig.tight_layout()
    _save(fig, path)
