"""A robot that runs for hours: a run keeps a window of its last ticks (memory bounded by the
window, not by the length of the run), its record's whole-run figures counted as it goes."""

from __future__ import annotations

import gc
import os
import sys
from array import array
from collections import deque

import numpy as np
import pytest

from hrp2_suspension.core.errors import ParameterError
from hrp2_suspension.loop import ClosedLoop
from hrp2_suspension.spec import Log, Ring, RunSpec, complete_tick, windowed_log

WHOLE_RUN = ("distance_m", "steps", "zmp_inside_ratio", "max_tilt_deg", "sim_time_s", "fell")


def test_a_windowed_log_lines_its_series_up_by_tick() -> None:
    """The ground truth's series and the controllers' (which may lag it) are cut to the ticks
    both still hold, and the touchdowns to those after the first."""
    log = windowed_log(3)
    for i in range(5):
        log.t.append(i * 0.005)
        log.com.append(np.array([i, 0.0, 0.8]))
        log.truth_ticks += 1
        if i % 2 == 0:
            log.touchdowns.append((i * 0.005, "right", np.zeros(3)))
    for i in range(4):  # one tick behind
        complete_tick(log, {"state": f"s{i}"}, None, None, None)
    assert isinstance(log.t, Ring) and len(log.t) == 3 and len(log.state) == 3
    out = log.settled()
    assert out.t == pytest.approx([0.01, 0.015])  # ticks 2 and 3: held by both groups
    assert out.state == ["s2", "s3"]
    assert [c[0] for c in out.com] == [2, 3]
    assert [td[0] for td in out.touchdowns] == pytest.approx([0.01, 0.02])
    assert all(len(v) == 2 for v in out.value.values())
    assert out.settled() is out
    plain = Log()
    assert plain.settled() is plain
    with pytest.raises(ParameterError, match="log_window"):
        windowed_log(0)


def test_a_ring_gives_back_what_it_took_the_oldest_overwritten() -> None:
    """Numbers, rows and dicts of rows come back as they went in, in order, the last
    ``maxlen`` of them; a value of another shape or other keys is an error."""
    numbers, rows, soles = Ring(3), Ring(3), Ring(3)
    for i in range(5):
        numbers.append(i * 0.5)
        rows.append(np.array([i, -i, np.nan]))
        soles.append({"right": np.full(3, i), "left": np.full(3, -i)})
    assert list(numbers) == [1.0, 1.5, 2.0] and isinstance(numbers[0], float)
    assert numbers[-1] == 2.0 and len(numbers) == 3
    assert [r[0] for r in rows] == [2, 3, 4] and np.isnan(rows[1][2])
    kept = rows[0]
    kept[0] = 99.0  # a copy: the ring is not changed through it
    assert rows[0][0] == 2
    assert [d["left"][0] for d in soles] == [-2, -3, -4] and list(soles[0]) == ["right", "left"]
    counts = Ring(2, np.int64)
    counts.append(7)
    assert counts[0] == 7 and isinstance(counts[0], int)
    with pytest.raises(IndexError):
        numbers[3]
    with pytest.raises(ValueError):
        rows.append(np.zeros(2))
    with pytest.raises(ValueError, match="keys"):
        soles.append({"left": np.zeros(3)})


@pytest.fixture(scope="module")
def walks() -> tuple[ClosedLoop, dict, ClosedLoop, dict]:
    spec = RunSpec(scenario="obstacle", speed_kmh=1.35, duration=7.5, seed=4)
    whole, short = ClosedLoop(spec), ClosedLoop(spec, log_window=2.0)
    return whole, whole.run(), short, short.run()


def test_a_short_window_keeps_the_last_ticks_and_the_whole_runs_figures(walks) -> None:
    whole, full, short, windowed = walks
    assert {k: windowed[k] for k in WHOLE_RUN} == {k: full[k] for k in WHOLE_RUN}
    assert len(short.log.t) == 400  # 2 s of 5 ms ticks
    assert windowed["log_from_s"] == pytest.approx(whole.log.t[-400])
    assert "log_from_s" not in full
    assert short.log.t == whole.log.t[-400:]
    np.testing.assert_array_equal(np.asarray(short.log.com), np.asarray(whole.log.com[-400:]))
    for source, flags in short.log.jflag.items():
        assert flags == whole.log.jflag[source][-400:], source
    assert short.log.state == whole.log.state[-400:]
    # the stop began inside the window: its per-tick fields are the same
    for key in ("t_judge", "t_start", "t_stopped", "steps_after_judge", "zmp_margin_min_m"):
        assert windowed[key] == full[key], key


def test_the_bridge_folds_the_controllers_outputs_into_a_window_as_it_goes() -> None:
    """Lockstep graph, a 2 s window on a 7.5 s obstacle run: the log holds the last 400 ticks,
    each with the judge's state and references (folded in as the run went), and the record's
    whole-run figures are those of the default window."""
    from hrp2_suspension.graph import run_graph

    spec = RunSpec(scenario="obstacle", speed_kmh=1.35, duration=7.5, seed=4)
    full = run_graph(spec, "lockstep")
    short = run_graph(spec, "lockstep", node_params={"mujoco_bridge": {"log_window": "2.0"}})
    assert {k: short[k] for k in WHOLE_RUN} == {k: full[k] for k in WHOLE_RUN}
    assert len(short.log.t) == 400
    assert short.log.t == full.log.t[-400:]
    assert short.log.state == full.log.state[-400:]
    assert all(short.log.state)  # every tick's status came and was folded in
    np.testing.assert_array_equal(np.asarray(short.log.com_ref),
                                  np.asarray(full.log.com_ref[-400:]))
    assert short["trigger"] == full["trigger"] and short["t_judge"] == full["t_judge"]


# ------------------------------------------------------------------ nothing else grows
LONG_TICKS = int(os.environ.get("HRP2_LONG_TICKS", "4000"))  # make long-test: 10^5
SLACK = 16  # a queue may hold a few items more at one instant than at another


def malloc_in_use() -> int | None:
    """Bytes of glibc's heap in use (``mallinfo2``), or None on another C library."""
    import ctypes

    class MallInfo2(ctypes.Structure):
        _fields_ = [(name, ctypes.c_size_t) for name in (
            "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
            "fordblks", "keepcost")]

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallinfo2.restype = MallInfo2
    except (OSError, AttributeError):
        return None
    info = libc.mallinfo2()
    return int(info.uordblks + info.hblkhd)


def grew(before: int, after: int) -> bool:
    """More than a queue's slack, and by more than SLACK items or by half (a list taking an
    item a step, 0.8 s, grows by half between the checkpoints of the shortest run)."""
    return after > SLACK and (after - before > SLACK or after > 1.5 * before)


def container_sizes(root: object, name: str, depth: int = 5) -> dict[str, int]:
    """The length of every list, dict, set, deque, array and bytearray reachable from
    ``root`` through the attributes of this package's objects (and the values of their dicts):
    ``{attribute path: length}``; a deque with a ``maxlen`` is bounded by it, left out."""
    sizes: dict[str, int] = {}
    seen: set[int] = set()

    def ours(obj: object) -> bool:
        return type(obj).__module__.startswith("hrp2_suspension")

    def walk(obj: object, path: str, left: int) -> None:
        if id(obj) in seen or left < 0:
            return
        seen.add(id(obj))
        if isinstance(obj, (list, dict, set, frozenset, deque, array, bytearray)):
            if not (isinstance(obj, deque) and obj.maxlen is not None):
                sizes[path] = len(obj)
            if isinstance(obj, dict):
                for key, value in list(obj.items())[:64]:
                    walk(value, f"{path}[{key!r}]", left - 1)
            elif isinstance(obj, (list, deque)) and obj and ours(obj[0]):
                walk(obj[0], f"{path}[0]", left - 1)
            return
        if ours(obj) and hasattr(obj, "__dict__"):
            for key, value in list(vars(obj).items()):
                walk(value, f"{path}.{key}", left - 1)

    walk(root, name, depth)
    return sizes


def capped(nodes: list) -> dict[str, int]:
    """The containers that fill up to a cap of their own (a short run may not reach it):
    ``{attribute path: cap}``."""
    from hrp2_suspension.nodes.mujoco_bridge import ROUND_TRIPS_KEPT
    from hrp2_suspension.sim.realtime import LATER_MAX, StepDurations

    # the slack's deferred jobs: a backlog at a checkpoint, run at once past LATER_MAX
    caps = {"mujoco_bridge.round_trips": ROUND_TRIPS_KEPT, "mujoco_bridge.slack.later": LATER_MAX}
    for kind in StepDurations.KINDS:  # then a histogram
        caps[f"mujoco_bridge.durations._seconds[{kind!r}]"] = StepDurations.EXACT
    for node in nodes:
        sensors = getattr(node, "sensors", None)
        for stream in getattr(sensors, "history", {}):
            caps[f"{node.get_name()}.sensors.history[{stream!r}]"] = sensors.history_limit
    return caps


@pytest.mark.parametrize(("layout", "mode"), [("linked", "lockstep"), ("apart", "lockstep"),
                                            ("linked", "realtime")])
def test_no_node_keeps_more_the_longer_it_runs(layout: str, mode: str) -> None:
    """The five nodes in this process on the lockstep graph (linked by calls as in the single
    layout, or apart, every message through DDS): between a checkpoint past the log window
    (2 s) and the end of the run, no list, dict, set or array of any node grows (:func:`grew`),
    those with a cap of their own stay within it, and the process holds no more Python
    objects.
    ``HRP2_LONG_TICKS`` 5 ms ticks (4000, apart at least 4000 and a quarter of them;
    ``make long-test``: 10^5): apart, messages in flight move the object count by some 150
    between checkpoints, so a quarter of 2000 ticks read a noise of 0.3 a tick as a leak."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from hrp2_suspension.graph import config_dir, node_args
    from hrp2_suspension.nodes.common import spin_nodes, tear_down
    from hrp2_suspension.nodes.compose import _node_classes, link

    ticks = LONG_TICKS if layout == "linked" else max(4000, LONG_TICKS // 4)
    if mode == "realtime":  # on the wall clock
        ticks = max(2000, LONG_TICKS // 2)
    spec = RunSpec(scenario="walk", speed_kmh=1.35, duration=ticks * 0.005 + 1.0, seed=2)
    configs = config_dir()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=60 + os.getpid() % 40,
               signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    executor = None
    try:
        for name, cls in _node_classes().items():
            extra = {"log_window": "2.0"} if name == "mujoco_bridge" else {}
            nodes.append(cls(cli_args=node_args(name, spec, mode, configs, extra),
                             context=context))
        if layout == "linked":
            link(nodes)
        bridge = nodes[0]
        executor = EventsExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        checkpoints, blocks, malloced = [], [], []
        for fraction in (0.5, 0.75, 1.0):
            target = int(ticks * fraction) * 5  # 1 ms steps
            spin_nodes(executor, nodes, lambda target=target: bridge.step_index >= target
                       or bridge.finished)
            assert not bridge.finished, "the run ended before its checkpoint"
            sizes: dict[str, int] = {}
            for node in nodes:
                sizes.update(container_sizes(node, node.get_name()))
            checkpoints.append(sizes)
            gc.collect()
            blocks.append(sys.getallocatedblocks())
            heap = malloc_in_use()
            # less the capped arrays of exact step durations and round trips (filling: 40
            # bytes a tick on the wall clock)
            capped_bytes = sum(sys.getsizeof(a) for a in bridge.durations._seconds.values())
            malloced.append(None if heap is None
                            else heap - capped_bytes - sys.getsizeof(bridge.round_trips))
        first, last = checkpoints[0], checkpoints[-1]
        # Python objects nothing holds (a leak in C: rclpy's EventsExecutor kept one per
        # spin_until_future_complete, 1-5 a tick): none for the last half of the run
        # the smaller growth of the two quarters: a leak grows both, a queue that happens to
        # be longer at one checkpoint (on the wall clock) only one
        def growth(samples: list[int]) -> float:
            return min(samples[1] - samples[0], samples[2] - samples[1]) / (ticks / 4)

        per_tick = growth(blocks)
        # lockstep only: on the wall clock the count swings by 5-7 a tick between two
        # checkpoints (objects in flight, both ways), past what a leak of one a tick would add;
        # there the containers and the C heap are checked
        if mode == "lockstep":
            assert per_tick < 0.3, f"{per_tick:.2f} Python objects more per tick"
        # memory of C code (a binding's leak: pinocchio.Quaternion(matrix) kept 80 bytes a
        # call, 250 bytes a tick): glibc's heap in use, where the platform reports it. Linked
        # only: apart, the DDS writers' histories (5000 samples a stream, wire/qos.py) still
        # fill at this length, 10 kB a tick
        if malloced[0] is not None and layout == "linked":
            per_tick = growth(malloced)
            assert per_tick < 50, f"{per_tick:.0f} bytes more of the C heap per tick"
        caps = capped(nodes)
        assert {p: n for p, n in last.items() if p in caps and n > caps[p]} == {}
        grown = {path: (first.get(path, 0), n) for path, n in last.items()
                 if path not in caps and grew(first.get(path, 0), n)}
        assert grown == {}, f"grew between ticks {ticks // 2} and {ticks}: {grown}"
        assert len(bridge.plant.log.t) == 400  # the 2 s window, full
    finally:
        tear_down(executor, nodes)
        rclpy.shutdown(context=context)
