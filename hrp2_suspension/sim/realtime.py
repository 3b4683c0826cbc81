"""The bridge's realtime machinery, ROS-free (as ros2_control keeps its loop's timing in the
controller manager, apart from the hardware interfaces): the wall-clock pacing of the physics
steps, the queue of work deferred to the slack between steps, the watchdog on the servo's
silence, and the figures of a realtime run (CPU time stolen by the hypervisor, each step's own
duration). ``nodes/mujoco_bridge.py`` converts messages and wires these; ``test/test_realtime.py``
tests them on their own.
"""

from __future__ import annotations

import os
import time
from array import array
from collections import deque
from collections.abc import Callable

import numpy as np

from ..startup import ARM_AFTER

LATE_START_S = 0.001  # a step started later than this after its instant is late
RESYNC_STEPS = 100  # this far behind (0.1 s) the pacing re-syncs to the wall clock
# deferred work starts only with this much time left before the next step, unless more than
# LATER_MAX jobs wait (some 50 ticks of outputs: they must not fall ever behind)
LATER_SLACK_S = 0.0003
LATER_MAX = 200
# ... but work another process waits for (a judge apart waits for the pattern's references)
# runs ahead of those, and within SOON_STEPS steps whatever the slack: behind 200 jobs of an
# overloaded loop, a reference made 15 ms ahead reached its judge after it had given up
SOON_STEPS = 3
RECENT_SECONDS = 120  # StealMeter: the seconds kept one by one (the run's in its counters)


def steps_due(wall0: float, step_index: int, dt: float) -> tuple[int, float | None]:
    """How many steps are due by now (``time.perf_counter()``) for a loop whose step ``k`` is
    due at ``wall0 + k * dt`` (s) and that has run ``step_index`` steps (one, unless a step
    started late), and the new ``wall0`` when it is more than RESYNC_STEPS behind (too far to
    catch up: it goes on from now, one step due), else None."""
    due = int((time.perf_counter() - wall0) / dt) + 1 - step_index
    if due > RESYNC_STEPS:
        return 1, time.perf_counter() - step_index * dt
    return due, None


class Pacer:
    """Step ``k`` of a loop of period ``dt`` (s) at ``wall0 + k * dt`` on ``time.perf_counter``:
    the steps due, the late starts and the re-syncs."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.wall0 = time.perf_counter()
        self.late_starts = 0  # steps started more than LATE_START_S after their instant
        self.resyncs = 0  # times it fell more than RESYNC_STEPS behind

    def start(self, at: float) -> None:
        """Step 0 is due at ``at`` (perf_counter s)."""
        self.wall0 = at

    def deadline(self, step_index: int) -> float:
        """The instant of step ``step_index``."""
        return self.wall0 + step_index * self.dt

    def due(self, step_index: int) -> int:
        """The steps due now (a re-sync counted and applied)."""
        due, resynced = steps_due(self.wall0, step_index, self.dt)
        if resynced is not None:
            self.resyncs += 1
            self.wall0 = resynced
        return due

    def started_late(self, step_index: int, start: float) -> bool:
        """Step ``step_index`` started at ``start``: late? (counted)"""
        late = start - self.deadline(step_index) > LATE_START_S
        self.late_starts += late
        return late


class SlackQueue:
    """Work that is not a step's own (scoring, publishing for others), run in the slack before
    a later step: :meth:`defer` for what no one waits for, :meth:`defer_soon` for what another
    process waits for (first, and at most SOON_STEPS steps late whatever the slack)."""

    def __init__(self) -> None:
        self.later: deque[Callable[[], None]] = deque()
        self.soon: deque[tuple[int, Callable[[], None]]] = deque()  # (step deferred at, job)

    def defer(self, job: Callable[[], None]) -> None:
        self.later.append(job)

    def defer_soon(self, step_index: int, job: Callable[[], None]) -> None:
        self.soon.append((step_index, job))

    def run(self, step_index: int, next_step_at: float, drain: bool = False) -> None:
        """Deferred jobs, oldest first, while ``next_step_at`` (perf_counter s) is more than
        LATER_SLACK_S away (or more than LATER_MAX wait), those of :meth:`defer_soon` first and
        once SOON_STEPS old in any case; every one with ``drain`` (at the end). Each job took
        its values when it was deferred: the order of the ticks is all it needs."""
        deadline = next_step_at - LATER_SLACK_S
        soon = self.soon
        while soon and (drain or step_index - soon[0][0] >= SOON_STEPS
                        or time.perf_counter() < deadline):
            soon.popleft()[1]()
        later = self.later
        while later and (drain or len(later) > LATER_MAX or time.perf_counter() < deadline):
            later.popleft()()


class ServoSilence:
    """The bridge's watchdog on the servo, as a motor driver's: silent for ``timeout_ns`` of sim
    time (realtime, from its ``arm_after``-th message with a torque or a command on:
    ``startup.ARM_AFTER``) or ``patience_s`` of wall time (lockstep, from its first) once it
    has started."""

    def __init__(self, timeout_ns: int, patience_s: float, arm_after: int = ARM_AFTER) -> None:
        self.timeout_ns = timeout_ns
        self.patience_s = patience_s
        self.arm_after = arm_after
        self.started = 0  # messages with a torque or a command
        self.seen = False  # it guards a servo that has started, not a slow start
        self.last_ns = 0  # stamp of the servo's newest torque or setpoint
        self.last_wall = time.monotonic()

    def heard(self, t_ns: int, started: bool = True) -> None:
        """The servo spoke for the step at ``t_ns``; ``started``: with a torque or a command
        (a servo apart holding before the graph's first command is starting)."""
        self.last_wall = time.monotonic()
        self.last_ns = max(self.last_ns, t_ns)
        self.started += started
        self.seen = self.started > 0

    def restart_wall(self) -> None:
        """The wall-clock wait starts now (the run's first step)."""
        self.last_wall = time.monotonic()

    def silent_for_sim(self, t_ns: int) -> bool:
        """Realtime: nothing for more than ``timeout_ns`` before step ``t_ns``."""
        return self.started >= self.arm_after and t_ns - self.last_ns > self.timeout_ns

    def wall_waited(self) -> float:
        return time.monotonic() - self.last_wall

    def silent_for_wall(self) -> bool:
        """Lockstep: nothing for more than ``patience_s`` wall seconds."""
        return self.seen and self.wall_waited() > self.patience_s


class StealMeter:
    """CPU time the hypervisor took from this machine (``steal`` of ``/proc/stat``), per second
    of a realtime run, beside the steps started late in that second: a virtual machine's stolen
    time stalls the loop where no profile of the process can see it. Inert where the kernel does
    not report it."""

    def __init__(self, steps_per_second: int = 1000) -> None:
        self.hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        # (stolen ticks, late steps) of the last seconds; the whole run's in the counters
        self.recent: deque[tuple[int, int]] = deque(maxlen=RECENT_SECONDS)
        self.stolen_ticks = 0
        self.seconds_measured = 0
        self.seconds_with_steal = 0
        self.late_in_stolen_seconds = 0
        self._last = self._read()
        self._late = 0
        self.steps_per_second = steps_per_second
        self._next_step = steps_per_second  # the step that ends the next second

    @staticmethod
    def _read() -> int | None:
        try:
            with open("/proc/stat", "rb") as f:
                return int(f.readline().split()[8])  # the machine's cpu line: steal, USER_HZ
        except (OSError, IndexError, ValueError):
            return None

    def at_step(self, step_index: int, late_starts: int) -> None:
        """After a run's step ``step_index``: a second is counted at each whole second of
        steps (physics steps, so a re-sync does not make a second longer)."""
        if step_index >= self._next_step:
            self._next_step += self.steps_per_second
            self.second(late_starts)

    def second(self, late_starts: int) -> None:
        """One more second run, ``late_starts`` the run's count of late steps so far."""
        now = self._read()
        if now is not None and self._last is not None:
            stolen, late = now - self._last, late_starts - self._late
            self.recent.append((stolen, late))
            self.stolen_ticks += stolen
            self.seconds_measured += 1
            if stolen > 0:
                self.seconds_with_steal += 1
                self.late_in_stolen_seconds += late
        self._last, self._late = now, late_starts

    def figures(self) -> dict[str, float | int]:
        """For the result record: stolen CPU time (s, all cores) and the late steps of the
        seconds with and without any."""
        return {
            "cpu_steal_s": self.stolen_ticks / self.hz,
            "seconds_with_cpu_steal": self.seconds_with_steal,
            "seconds_measured": self.seconds_measured,
            "late_start_steps_in_seconds_with_steal": self.late_in_stolen_seconds,
        }


class StepDurations:
    """How long each realtime step took on the wall clock: its own work (the torque,
    ``mj_step``, the next instant's sensors out and, with the 5 ms nodes beside the bridge,
    their tick when that instant is a tick's: its torque is then the next step's), not the
    slack after it, kept apart for the steps that carry a tick and the others. A step that
    runs past the next step's instant by more than the 1 ms of grace makes that one start
    late: the record says how close the loop's own work comes, and ``bench/bench_host.py``
    replays the same profile on the host alone."""

    KINDS = ("tick", "other")
    # durations kept one by one per kind (0.8 MB each: a 100 s run's steps, the realtime
    # benches' and tests' runs); beyond, a long run's memory stays flat:
    EXACT = 100_000
    BIN_S = 1e-6  # ... all of them in a histogram of 1 us bins
    BINS = 100_000  # up to 100 ms (the last bin takes the longer ones; the longest is exact)

    def __init__(self, steps_per_tick: int) -> None:
        if steps_per_tick < 1:
            raise ValueError(f"steps_per_tick must be >= 1, got {steps_per_tick}")
        self.steps_per_tick = steps_per_tick
        self._seconds = {kind: array("d") for kind in self.KINDS}
        self._hist: dict[str, np.ndarray] = {}
        self._max = {kind: 0.0 for kind in self.KINDS}

    def add(self, step_index: int, seconds: float) -> None:
        """Step ``step_index`` (0: the first) took ``seconds``; it carries a tick when the
        instant it ends at, ``step_index + 1``, is a tick's."""
        kind = "tick" if (step_index + 1) % self.steps_per_tick == 0 else "other"
        exact = self._seconds[kind]
        if len(exact) < self.EXACT:
            exact.append(seconds)
            return
        hist = self._hist.get(kind)
        if hist is None:  # from now on in bins, the exact ones first
            hist = self._hist[kind] = np.zeros(self.BINS, dtype=np.int64)
            np.add.at(hist, self._bin(np.frombuffer(exact, dtype=np.float64)), 1)
            self._max[kind] = max(exact)
        hist[min(int(seconds / self.BIN_S), self.BINS - 1)] += 1
        if seconds > self._max[kind]:
            self._max[kind] = seconds

    def _bin(self, seconds: np.ndarray) -> np.ndarray:
        return np.minimum((seconds / self.BIN_S).astype(np.int64), self.BINS - 1)

    def figures(self) -> dict[str, dict[str, float | int]]:
        """Per kind: the number of steps and their median, 99th percentile and longest
        duration, ms (a kind without steps is left out); past :data:`EXACT` steps the median
        and percentile to the bin (1 us), the longest still exact."""
        out: dict[str, dict[str, float | int]] = {}
        for kind, seconds in self._seconds.items():
            if not seconds:
                continue
            hist = self._hist.get(kind)
            if hist is None:
                ms = np.frombuffer(seconds, dtype=np.float64) * 1e3
                out[kind] = {"steps": int(ms.size), "median": round(float(np.median(ms)), 4),
                             "p99": round(float(np.percentile(ms, 99)), 4),
                             "max": round(float(ms.max()), 4)}
                continue
            total = int(hist.sum())
            cumulative = np.cumsum(hist)

            def quantile(q: float, cumulative: np.ndarray = cumulative, total: int = total
                         ) -> float:
                i = int(np.searchsorted(cumulative, q * total))
                return round((i + 0.5) * self.BIN_S * 1e3, 4)

            out[kind] = {"steps": total, "median": quantile(0.5), "p99": quantile(0.99),
                         "max": round(self._max[kind] * 1e3, 4)}
        return out
