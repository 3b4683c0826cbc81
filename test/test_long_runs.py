"""A robot that runs for hours: a run keeps a window of its last ticks (memory bounded by the
window, not by the length of the run), its record's whole-run figures counted as it goes."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from hrp2_suspension.core.errors import ParameterError
from hrp2_suspension.loop import ClosedLoop
from hrp2_suspension.spec import Log, RunSpec, complete_tick, windowed_log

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
    assert isinstance(log.t, deque) and len(log.t) == 3 and len(log.state) == 3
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
