"""The bridge's realtime machinery on its own (hrp2_suspension/sim/realtime.py): the pacing,
the slack queue and the watchdog on the servo's silence."""

from __future__ import annotations

import time

import numpy as np

from hrp2_suspension.sim.realtime import (
    LATER_MAX,
    RESYNC_STEPS,
    SOON_STEPS,
    Pacer,
    ServoSilence,
    SlackQueue,
)


def test_pacer_counts_late_starts_and_resyncs_far_behind() -> None:
    pacer = Pacer(0.001)
    now = time.perf_counter()
    pacer.start(now + 1.0)  # the first step a second from now
    assert pacer.due(0) <= 0 and pacer.deadline(3) == now + 1.003
    assert not pacer.started_late(0, now + 1.0005)
    assert pacer.started_late(0, now + 1.0011) and pacer.late_starts == 1
    pacer.start(time.perf_counter() - 0.05)  # 50 steps behind: caught up
    assert 50 <= pacer.due(0) <= RESYNC_STEPS and pacer.resyncs == 0
    pacer.start(time.perf_counter() - 1.0)  # a second behind: from now on
    assert pacer.due(0) == 1 and pacer.resyncs == 1
    assert abs(pacer.deadline(0) - time.perf_counter()) < 0.01


def test_slack_runs_soon_jobs_first_and_bounds_the_queue() -> None:
    slack, done = SlackQueue(), []
    for k in range(LATER_MAX + 5):
        slack.defer(lambda k=k: done.append(("later", k)))
    slack.defer_soon(0, lambda: done.append(("soon", 0)))
    slack.run(step_index=0, next_step_at=time.perf_counter() - 1.0)  # no slack at all
    # the queue past LATER_MAX is worked off whatever the slack; the soon job waits its steps
    assert len(slack.later) == LATER_MAX and ("soon", 0) not in done
    slack.run(step_index=SOON_STEPS, next_step_at=time.perf_counter() - 1.0)
    assert ("soon", 0) in done and not slack.soon
    slack.run(step_index=SOON_STEPS, next_step_at=time.perf_counter() + 10.0)
    assert not slack.later and done[-1] == ("later", LATER_MAX + 4)  # in order, all of them
    slack.defer(lambda: done.append("last"))
    slack.run(step_index=0, next_step_at=0.0, drain=True)
    assert done[-1] == "last"


def test_servo_silence_guards_a_started_servo_only() -> None:
    watch = ServoSilence(timeout_ns=50_000_000, patience_s=0.05, arm_after=3)
    assert not watch.silent_for_sim(10**9)  # never spoke: starting, not silent
    watch.heard(5_000_000, started=False)  # a hold before the first command
    assert not watch.silent_for_sim(10**9) and not watch.silent_for_wall()
    watch.heard(10_000_000)
    watch.last_wall -= 0.06
    assert watch.silent_for_wall()  # lockstep: from the first command on
    # realtime: from the arm_after-th on (a cold process's first ticks are slow)
    assert not watch.silent_for_sim(10**9)
    watch.heard(15_000_000)
    watch.heard(20_000_000)
    assert not watch.silent_for_sim(70_000_000) and watch.silent_for_sim(70_000_001)


def test_step_durations_beyond_the_exact_ones_go_into_a_histogram_of_bounded_size() -> None:
    """Past EXACT steps of a kind the durations are binned (1 us): the median and p99 to the
    bin, the longest exact, the memory no longer growing with the run."""
    from hrp2_suspension.sim.realtime import StepDurations

    class Few(StepDurations):
        EXACT = 100

    rng = np.random.default_rng(0)
    seconds = rng.uniform(0.1e-3, 0.9e-3, 5000)
    seconds[1234] = 0.25  # a stall past the last bin
    binned, exact = Few(5), StepDurations(5)
    for i, s in enumerate(seconds):
        binned.add(5 * i + 4, float(s))  # every one a tick's step
        exact.add(5 * i + 4, float(s))
    got, want = binned.figures()["tick"], exact.figures()["tick"]
    assert got["steps"] == want["steps"] == 5000
    assert got["max"] == want["max"] == 250.0
    assert abs(got["median"] - want["median"]) <= 0.001  # ms: within a bin
    assert abs(got["p99"] - want["p99"]) <= 0.001
    assert len(binned._seconds["tick"]) == 100  # the exact ones stopped there
