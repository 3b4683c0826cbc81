"""Start, watch and stop the node processes (the bringup), and run a scenario on them.

Children are started with their YAML (and no ``use_sim_time``: no node reads its ROS clock,
every output is stamped from its inputs, and a /clock time source per node would cost a
delivery per millisecond each) and the loopback Fast DDS profile unless the user chose one,
in the process layout asked for (:data:`LAYOUTS`), each in a process group of its own and set
to die with this process (see :mod:`hrp2_suspension.lifecycle`), and stopped by signalling
their own pid: SIGTERM (which a node handles as it does SIGINT), then SIGKILL after a grace
period. Every function here that owns children stops them all in a ``finally``, on SIGINT and
SIGTERM too (:func:`~hrp2_suspension.lifecycle.stop_signals`), and removes its work folder in
the temp directory unless the caller asked to keep the logs.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from . import lifecycle
from .core.errors import GraphError
from .lifecycle import StopRequested, stop_signals
from .params import robot_values
from .ros_env import default_ros_env, find_share_file
from .spec import RunSpec, run_spec_from_json, run_spec_to_json

if TYPE_CHECKING:
    from .bags.folder import BagTarget

NODES = ("mujoco_bridge", "pattern_generator", "motion_suspension", "stabilizer", "joint_servo")
# which nodes share a process (nodes/compose.py links the nodes of one process by calls, as
# rclcpp's intra-process delivery does, and still publishes everything). "single", the
# default: all five, one loop as ros2_control runs read -> update -> write (realtime: each
# tick inside its step); "composed": the hardware side (bridge + servo) and the three 5 ms
# nodes, one process per core; "separate": one process per node, everything on topics
CONTROLLERS = ("pattern_generator", "motion_suspension", "stabilizer")
# realtime mode: SCHED_FIFO priority of each node's process (ros2_control's loop runs at 50);
# where it is not permitted the nodes say so and run on the normal scheduler
REALTIME_PRIORITY = {"mujoco_bridge": 50, "joint_servo": 50, "pattern_generator": 40,
                     "motion_suspension": 40, "stabilizer": 40}
# realtime mode: idle CPUs poll rather than halt while a node process runs (its
# cpu_latency_us; nodes.common.hold_cpu_latency says why)
REALTIME_CPU_LATENCY_US = 0
LAYOUTS: dict[str, tuple[tuple[str, ...], ...]] = {
    "composed": (("mujoco_bridge", "joint_servo"), CONTROLLERS),
    "single": (("mujoco_bridge", "joint_servo", *CONTROLLERS),),
    "separate": tuple((name,) for name in NODES),
}
DEFAULT_DOMAIN_ID = 42  # bringup and suspend must meet: a fixed default, overridable
KILL_FALLBACK_S = 1.0  # sim s after a kill fault's time: SIGKILL from the runner if still alive
STOP_GRACE_S = 3.0  # a stop asked for by a signal: SIGKILL after this (every child gone in 5 s)
STACKS_S = 0.5  # a child that outlived its grace: time to write its stacks before SIGKILL
END_GRACE_S = 7.0  # the end of a run: a loaded machine may need longer for a clean exit


def config_dir(path: Path | None = None) -> Path:
    if path is not None:
        return path
    found = find_share_file("config/mujoco_bridge.yaml")
    if found is None:
        raise GraphError("cannot find config/*.yaml (source tree or share/hrp2_suspension)")
    return found.parent


def realtime_scheduling(name: str, layout: str, configs: Path) -> dict[str, str]:
    """A realtime node's ``realtime_priority`` and ``cpu_latency_us`` in ``layout``. One
    process per node: what ``realtime.yaml`` gives every node started by hand (of ``configs``,
    else the package's), so that ``run --processes separate`` runs as README's ``ros2 run``
    lines do (one priority for all five): what it measures is what a user gets. Otherwise
    :data:`REALTIME_PRIORITY`: the hardware loop first."""
    if layout == "separate":
        path = configs / "realtime.yaml"
        if not path.is_file():
            path = config_dir() / "realtime.yaml"
        values = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
        return {key: str(values[key]) for key in ("realtime_priority", "cpu_latency_us")}
    return {"realtime_priority": str(REALTIME_PRIORITY.get(name, 0)),
            "cpu_latency_us": str(REALTIME_CPU_LATENCY_US)}


def domain_id(env: dict[str, str] | None = None) -> int:
    value = (env or os.environ).get("ROS_DOMAIN_ID", "")
    return int(value) if value.strip().isdigit() else DEFAULT_DOMAIN_ID


def robot_params_text(robot: str) -> str:
    """What ``robot``'s file sets of the nodes' parameters (``params.robot_values``) as a ROS 2
    parameter file: what a node is given after its ``<node>.yaml``."""
    return yaml.safe_dump({node: {"ros__parameters": own}
                           for node, own in robot_values(robot).items()}, sort_keys=False)


def robot_params_file(robot: str, path: Path) -> Path:
    """:func:`robot_params_text` written to ``path``."""
    path.write_text(robot_params_text(robot))
    return path


def node_args(name: str, spec: RunSpec, mode: str, configs: Path,
              extra: dict[str, str] | None = None,
              params_file: Path | None = None, robot_file: Path | None = None) -> list[str]:
    """The ROS arguments of one node (``robot_file``: :func:`robot_params_file`'s, over its
    ``<node>.yaml``; ``params_file``: a ROS 2 parameter file over both, as
    ``ros2 launch ... params_file:=`` gives it)."""
    args = ["--ros-args", "--params-file", str(configs / f"{name}.yaml")]
    if robot_file is not None:
        args += ["--params-file", str(robot_file)]
    if params_file is not None:
        args += ["--params-file", str(params_file)]
    # the same files for the other nodes' values it depends on (params.table.CONFIG_DIR, ...)
    args += ["-p", f"config_dir:={configs}"]
    if params_file is not None:
        args += ["-p", f"params_file:={params_file}"]
    args += ["-p", f"run_spec:='{run_spec_to_json(spec)}'", "-p", f"robot:={spec.robot}",
             "-p", f"mode:={mode}"]
    for key, value in (extra or {}).items():
        args += ["-p", f"{key}:={value}"]
    return args


def process_command(names: tuple[str, ...], args: dict[str, list[str]]) -> list[str]:
    """The command line of a process running ``names`` (``args``: each node's ROS arguments)."""
    if len(names) == 1:
        return [sys.executable, "-m", f"hrp2_suspension.nodes.{names[0]}", *args[names[0]]]
    cmd = [sys.executable, "-m", "hrp2_suspension.nodes.compose"]
    for name in names:
        cmd += ["--node", name, *args[name]]
    return cmd


@dataclass
class Child:
    name: str  # its nodes joined by "+"
    process: subprocess.Popen
    log_path: Path

    @property
    def nodes(self) -> tuple[str, ...]:
        return tuple(self.name.split("+"))

    @classmethod
    def spawn(cls, name: str, cmd: list[str], env: dict[str, str], log_path: Path | None,
              inherit_output: bool = False) -> Child:
        """Start one node process: in a process group of its own (a terminal's Ctrl-C reaches
        only its parent, which stops it), dying with this process when started from the main
        thread (PR_SET_PDEATHSIG fires when the *thread* that forked the child ends), output
        to ``log_path``. Callers record the child inside ``lifecycle.deferred()``, so that a
        signal arriving meanwhile is raised only once the child is on their list."""
        env = dict(env)
        if threading.current_thread() is threading.main_thread():
            env[lifecycle.PARENT_ENV] = str(os.getpid())
        out = None if inherit_output or log_path is None else open(log_path, "wb")  # noqa: SIM115
        try:
            proc = subprocess.Popen(cmd, env=env, stdout=out,
                                    stderr=subprocess.STDOUT if out else None,
                                    stdin=subprocess.DEVNULL, process_group=0)
        finally:
            if out is not None:
                out.close()
        return cls(name, proc, log_path or Path(os.devnull))

    def stop(self, grace: float = STOP_GRACE_S) -> int:
        """SIGTERM, SIGKILL after ``grace`` seconds; returns the exit code."""
        return stop_children([self], grace)[self.name]

    def tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])


@dataclass
class Graph:
    """The five processes of one run."""

    spec: RunSpec
    mode: str = "lockstep"
    configs: Path | None = None
    env: dict[str, str] | None = None
    log_dir: Path | None = None
    bridge_params: dict[str, str] = field(default_factory=dict)
    node_params: dict[str, dict[str, str]] = field(default_factory=dict)
    inherit_output: bool = False
    layout: str = "single"  # a key of LAYOUTS
    alone: str | None = None  # a node to run in a process of its own (groups())
    params_file: Path | None = None  # over every node's <node>.yaml (node_args)
    children: list[Child] = field(default_factory=list)
    # made by start() (no log_dir given): removed by stop()
    _own_log_dir: Path | None = field(default=None, init=False, repr=False)

    def start(self) -> None:
        configs = config_dir(self.configs)
        env = self.env or default_ros_env(domain_id=domain_id())
        if self.log_dir is None:
            self.log_dir = self._own_log_dir = Path(tempfile.mkdtemp(prefix="hrp2_graph_"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        if self.layout not in LAYOUTS:
            raise GraphError(f"unknown process layout '{self.layout}'; choose one of: "
                             f"{', '.join(LAYOUTS)}")
        args = {}
        robot_file = robot_params_file(self.spec.robot, self.log_dir / "robot_params.yaml")
        for name in NODES:
            extra = dict(self.node_params.get(name, {}))
            if self.mode == "realtime":
                for key, value in realtime_scheduling(name, self.layout, configs).items():
                    extra.setdefault(key, value)
            if name == "mujoco_bridge":
                extra.update(self.bridge_params)
                extra["process_layout"] = " ".join("+".join(g) for g in self.groups())
            args[name] = node_args(name, self.spec, self.mode, configs, extra,
                                   self.params_file, robot_file)
        for names in self.groups():
            label = "+".join(names)
            with lifecycle.deferred():  # no child unrecorded, whenever a signal comes
                self.children.append(Child.spawn(
                    label, process_command(names, args), env, self.log_dir / f"{label}.log",
                    self.inherit_output))

    def groups(self) -> tuple[tuple[str, ...], ...]:
        """The processes of this graph: the layout's, with ``alone`` taken out into one of
        its own (a node a fault will kill dies alone; the others stay as they were)."""
        groups = LAYOUTS[self.layout]
        if self.alone is None:
            return groups
        rest = tuple(tuple(n for n in g if n != self.alone) for g in groups)
        return (*(g for g in rest if g), (self.alone,))

    def dead(self) -> list[Child]:
        return [c for c in self.children if c.process.poll() is not None]

    def stop(self, grace: float = STOP_GRACE_S) -> dict[str, int]:
        """Stop every child by its pid (SIGTERM, SIGKILL after ``grace`` s); returns the exit
        codes. A log folder start() made itself is removed (read the tails before)."""
        codes = stop_children(self.children, grace)
        if self._own_log_dir is not None:
            shutil.rmtree(self._own_log_dir, ignore_errors=True)
            self._own_log_dir = None
        return codes


def stop_children(children: list[Child], grace: float = STOP_GRACE_S) -> dict[str, int]:
    """SIGTERM to every child still running (a node handles it as SIGINT, and it is never
    inherited as ignored), SIGKILL to any still running ``grace`` seconds later; returns the
    exit codes once all are gone. One that does not stop in time first gets SIGUSR1, on which
    a node writes the stack of each of its threads to its log (``nodes.common.run_nodes``):
    where it hung is then in the tail that the error shows."""
    for c in children:
        if c.process.poll() is None:
            c.process.send_signal(signal.SIGTERM)
    _wait_all(children, grace)
    # the stuck ones all at once: one after the other, five of them took 3 + 5 x 0.5 s
    stuck = [c for c in children if c.process.poll() is None]
    for c in stuck:
        with contextlib.suppress(OSError):
            c.process.send_signal(signal.SIGUSR1)
    _wait_all(stuck, STACKS_S)
    for c in stuck:
        if c.process.poll() is None:
            c.process.kill()
    for c in children:
        c.process.wait()
    return {c.name: c.process.returncode for c in children}


def _wait_all(children: list[Child], seconds: float) -> None:
    """Wait until every child has ended or ``seconds`` have passed, whichever comes first."""
    deadline = time.monotonic() + seconds
    for c in children:
        with contextlib.suppress(subprocess.TimeoutExpired):
            c.process.wait(timeout=max(0.0, deadline - time.monotonic()))


class GraphResult(dict):
    """run_graph's result record: a plain dict of JSON values (``json.dumps`` takes it as it
    is), plus what the run's work folder held, read before the folder was removed: ``log``, the
    bridge's RunLog (for the pictures), and ``node_logs``, each node's output."""

    def __init__(self, record: dict, log: object | None = None,
                 node_logs: dict[str, str] | None = None) -> None:
        super().__init__(record)
        self.log = log
        self.node_logs = node_logs or {}


CPU_FROM_S = 1.0  # sim s: the processes' CPU is measured from here (start-up and imports before)
CPU_EVERY_S = 0.5  # wall s between two readings


def process_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of process ``pid`` so far (``/proc``); None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class CpuMeter:
    """Each child process's share of one core from sim time :data:`CPU_FROM_S` to its last
    reading while the run went on (read every :data:`CPU_EVERY_S` wall seconds)."""

    def __init__(self) -> None:
        self.first: dict[str, tuple[float, float]] = {}  # name -> (wall s, cpu s)
        self.last: dict[str, tuple[float, float]] = {}
        self._next = 0.0

    def read(self, children: list, sim_t: float) -> None:
        now = time.monotonic()
        if sim_t < CPU_FROM_S or now < self._next:
            return
        self._next = now + CPU_EVERY_S
        for child in children:
            cpu = process_cpu_s(child.process.pid) if child.process.poll() is None else None
            if cpu is not None:
                self.first.setdefault(child.name, (now, cpu))
                self.last[child.name] = (now, cpu)

    def shares(self) -> dict[str, float]:
        """name -> CPU seconds per wall second (1.0: one core), for each child read twice."""
        out = {}
        for name, (w0, c0) in self.first.items():
            w1, c1 = self.last[name]
            if w1 - w0 > 0.5:
                out[name] = round((c1 - c0) / (w1 - w0), 3)
        return out


def _sim_time_watch(node: object, sim: dict[str, float], realtime: bool) -> None:
    """Keep ``sim["t"]`` (s) at the latest ``/clock`` (the bridge's, every ``clock_period``:
    5 ms), raw and read by its stamp alone. The ground truth, watched before, was then built and
    sent for this watcher alone; the 1 kHz /clock of before took a fifth of a core."""
    from rosgraph_msgs.msg import Clock

    from .wire import topics
    from .wire.cdr import leading_stamp_ns
    from .wire.qos import subscription

    def on_clock(data: bytes) -> None:
        ns = leading_stamp_ns(data)  # a Clock is its time: the same bytes as a header's stamp
        if ns is not None:
            sim["t"] = max(sim["t"], ns * 1e-9)

    subscription(node, Clock, topics.CLOCK, on_clock, realtime=realtime, raw=True)


def _judge_state_watch(node: object, judge: dict) -> None:
    """Keep ``judge["state"]`` at the Motion Suspension System's state of its latest status
    and ``judge["t"]`` at that status's time, s."""
    from diagnostic_msgs.msg import DiagnosticArray

    from .wire import topics
    from .wire.convert import stamp_ns, status_values
    from .wire.qos import subscription

    def on_status(msg: DiagnosticArray) -> None:
        judge["state"] = status_values(msg)["state"]
        judge["t"] = stamp_ns(msg.header.stamp) / 1e9

    subscription(node, DiagnosticArray, topics.STATUS, on_status)


@contextlib.contextmanager
def _work_folder(prefix: str, keep: Path | None
                 ) -> Iterator[tuple[lifecycle.StopSignals, Path]]:
    """Our SIGINT/SIGTERM handlers and the work folder: ``keep`` (created if need be) when the
    user keeps the logs, else a fresh temp folder, removed at the end, whatever the end."""
    with stop_signals() as stop:
        work = None
        try:
            if keep is not None:
                keep.mkdir(parents=True, exist_ok=True)
            work = keep if keep is not None else Path(tempfile.mkdtemp(prefix=prefix))
            yield stop, work
        finally:
            stop.hold()
            if work is not None and keep is None:
                shutil.rmtree(work, ignore_errors=True)


def run_graph(spec: RunSpec, mode: str = "lockstep", configs: Path | None = None,
              timeout: float | None = None, progress: bool = False,
              node_params: dict[str, dict[str, str]] | None = None,
              bag: BagTarget | Path | None = None, keep_logs: Path | None = None,
              layout: str = "single") -> GraphResult:
    """Run ``spec`` on the node graph and return the result record (``mode`` set).

    ``layout`` (a key of :data:`LAYOUTS`) says which nodes share a process; a node to be
    killed runs in a process of its own.

    The operator scenario's stop request is sent through the ``motion_suspension/suspend``
    service when sim time reaches ``stop_at``; a ``kill_<node>`` fault sends that node SIGKILL
    when sim time reaches ``fault_at`` (``killed`` and ``exit_codes`` in the result). Raises
    :class:`GraphError` when a node dies (other than the killed one), a survivor exits non-zero,
    the graph does not finish in ``timeout`` wall seconds, or the bridge writes no result.

    The nodes' output and the bridge's files go to a temp folder that is removed at the end,
    whatever the end: the bridge's log and each node's output come back in the result
    (:class:`GraphResult`). With ``keep_logs`` they are written to that folder instead and kept
    (``graph_log_dir`` in the result). SIGINT and SIGTERM stop every child and then raise
    :class:`~hrp2_suspension.lifecycle.StopRequested` (a KeyboardInterrupt).
    """
    with _work_folder("hrp2_run_", keep_logs) as (stop, work):
        return _run_graph_in(work, keep_logs is not None, stop, spec, mode, configs, timeout,
                             progress, node_params, bag, layout)


def _run_graph_in(work: Path, keep: bool, stop: lifecycle.StopSignals, spec: RunSpec,
                  mode: str, configs: Path | None, timeout: float | None, progress: bool,
                  node_params: dict[str, dict[str, str]] | None,
                  bag: BagTarget | Path | None, layout: str) -> GraphResult:
    """run_graph, its work folder given."""
    from std_srvs.srv import Trigger

    from .wire import topics

    result_path = work / "result.json"
    dom = 100 + os.getpid() % 100 if "ROS_DOMAIN_ID" not in os.environ else domain_id()
    env = default_ros_env(domain_id=dom)
    bridge = {"result_path": str(result_path)}
    if bag is not None:  # the recorder must hear the first step too
        bridge["extra_subscribers"] = "1"
    timeout = timeout if timeout is not None else 120.0 + 30.0 * spec.duration
    from .run_setup import RunSetup
    from .sim.faults import KILL_FAULTS

    setup = RunSetup.from_spec(spec)
    stop_at = setup.operator_stop_at
    kill = setup.fault_of(KILL_FAULTS)
    victim = kill.kind.removeprefix("kill_") if kill is not None else None
    killed = False
    graph = Graph(spec, mode, configs, env, work, bridge, node_params or {}, layout=layout,
                  alone=victim)  # the victim dies alone
    rclpy, context, node, executor = ros_session(env, "hrp2_run")
    sim = {"t": 0.0}
    _sim_time_watch(node, sim, mode == "realtime")
    client = node.create_client(Trigger, topics.SUSPEND_SERVICE)
    future = None
    # the operator's releases (operator --release-after): asked by the judge's status
    operator = setup.stop_and_go()
    releases: list[dict] = []  # each release asked: sim time, granted, the judge's answer
    judge = {"t": -1.0, "state": "walking"}
    seen_t, release_call = -1.0, None
    if operator is not None:
        release_client = node.create_client(Trigger, topics.RELEASE_SERVICE)
        _judge_state_watch(node, judge)
    cpu = CpuMeter()
    asked = 0.0  # wall time of the last request
    recorder = None
    if bag is not None:  # every topic of the graph, raw, with sim time as log time
        from .bags.recorder import BagRecorder

        recorder = BagRecorder(bag, use_sim_time=True, realtime=mode == "realtime",
                               progress=progress, context=context)
        executor.add_node(recorder)
    wall0 = time.monotonic()
    last_print = wall0
    codes: dict[str, int] = {}
    ended = False  # the bridge ended the run (else: a failure, or a stop by signal)
    def drain(budget: int = 500) -> None:
        # spin_once runs one callback: a recorder on 20 topics needs many per loop (without
        # one, a wait: polling would take a core from the graph)
        for _ in range(budget if recorder is not None else 0):
            executor.spin_once(timeout_sec=0.0)
        executor.spin_once(timeout_sec=0.005)

    try:
        graph.start()
        stop.hold()  # a flag while spinning, checked on each turn (see StopSignals.hold)
        while True:
            stop.check()
            drain()
            bridge_child = graph.children[0]  # the bridge's process
            cpu.read(graph.children, sim["t"])
            if bridge_child.process.poll() is not None:
                ended = True
                break
            if victim is not None and not killed:
                # the victim SIGKILLs itself at the fault's sim time (ControllerNode.die_if_due:
                # exact in lockstep); this runner's SIGKILL is the fallback a second later
                proc = next(c for c in graph.children if c.name == victim).process
                if proc.poll() is None and sim["t"] >= kill.t + KILL_FALLBACK_S:
                    proc.kill()
                if proc.poll() is not None:
                    killed = True
                    if progress:
                        print(f"  graph: {victim} killed (sim time {sim['t']:.3f} s)",
                              file=sys.stderr)
            dead = [c for c in graph.dead() if c.name not in (bridge_child.name, victim)]
            if dead:
                c = dead[0]
                raise GraphError(f"node {c.name} died with exit code {c.process.returncode}:\n"
                                 f"{c.tail()}")
            # the operator's request once the service is matched (a request sent before is
            # lost), again if unanswered within a second (the stop is idempotent)
            if (stop_at is not None and sim["t"] >= stop_at and client.service_is_ready()
                    and (future is None or (not future.done()
                                            and time.monotonic() - asked > 1.0))):
                future, asked = client.call_async(Trigger.Request()), time.monotonic()
            if operator is not None and judge["t"] > seen_t:
                seen_t = judge["t"]
                action = operator.action(seen_t, judge["state"])
                if action == "stop":  # the next stop: the request above, sent again
                    stop_at, future = sim["t"], None
                elif action == "release" and release_client.service_is_ready():
                    release_call = (seen_t, release_client.call_async(Trigger.Request()))
            if release_call is not None and release_call[1].done():
                answer = release_call[1].result()
                releases.append({"t": release_call[0], "granted": bool(answer.success),
                                 "message": str(answer.message)})
                release_call = None
            if time.monotonic() - wall0 > timeout:
                raise GraphError(f"the run did not finish within {timeout:.0f} s wall "
                                 f"(sim time {sim['t']:.3f} s)")
            if progress and time.monotonic() - last_print > 2.0:
                last_print = time.monotonic()
                print(f"  graph: sim time {sim['t']:.2f} s", file=sys.stderr)
    finally:
        stop.hold()  # the children are stopped whatever arrives now
        if not ended:  # stopped or failed: the children first (a drain would never go idle)
            codes = graph.stop(STOP_GRACE_S)
        if recorder is not None:  # the messages still queued, until none arrives for 0.5 s
            idle_since, last = time.monotonic(), -1
            while time.monotonic() - idle_since < 0.5:
                drain()
                if recorder.message_count != last:
                    last, idle_since = recorder.message_count, time.monotonic()
        if ended:
            codes = graph.stop(END_GRACE_S)
        if recorder is not None:
            recorder.close()
            recorder.destroy_node()
        close_session(rclpy, context, node, executor)
    bridge_process = graph.children[0].name
    if codes.get(bridge_process) != 0 or not result_path.is_file():
        raise GraphError(f"{bridge_process} exited with {codes.get(bridge_process)} and no "
                         f"result:\n{graph.children[0].tail()}")
    bad = {n: c for n, c in codes.items() if c != 0 and not (killed and n == victim)}
    if bad:
        # killed after its grace: the stacks it wrote on SIGUSR1 too
        tails = "\n".join(f"--- {c.name}:\n{c.tail(40 if bad[c.name] < 0 else 5)}"
                          for c in graph.children if c.name in bad)
        raise GraphError(f"nodes exited non-zero after the run: {bad}\n{tails}")
    result = json.loads(result_path.read_text())
    result["mode"] = mode
    result["killed"] = victim if killed else None
    result["exit_codes"] = codes
    result["process_cpu"] = cpu.shares()  # each process's cores while the run went on
    if operator is not None:
        result["release_requests"] = releases
    if keep:
        result["graph_log_dir"] = str(work)
    try:  # read now: the folder goes when the run returns
        with open(result_path.with_suffix(".log.pkl"), "rb") as f:
            log = pickle.load(f)
    except OSError as exc:
        raise GraphError(f"mujoco_bridge wrote no log: {exc}") from exc
    node_logs = {name: c.log_path.read_text(errors="replace") for c in graph.children
                 if c.log_path.is_file() for name in c.nodes}  # a shared process: its log
    return GraphResult(result, log, node_logs)


def ros_session(env: dict[str, str], name: str):
    """rclpy context + node + executor in this process, on ``env``'s DDS setup (the tools of
    this module and the benchmarks; end it with :func:`close_session`).

    The executor is rclpy's EventsExecutor, as in the node processes: the Python executor's
    wait-set work on each of the ~200 messages per second that a run's progress watch gets
    took 16 % of a core beside the graph, 5 % with this one (measured by thread CPU time)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    os.environ.update({k: env[k] for k in ("FASTRTPS_DEFAULT_PROFILES_FILE",
                                            "RMW_IMPLEMENTATION", "ROS_DOMAIN_ID") if k in env})
    context = rclpy.Context()
    # our handlers only (stop_signals): rclpy's own would shut the context down under the stop
    rclpy.init(context=context, domain_id=int(env.get("ROS_DOMAIN_ID", DEFAULT_DOMAIN_ID)),
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(name, context=context)
    # it turns on faulthandler on sys.stderr, which must then be a file with a descriptor (not
    # so under pytest's capture or in a notebook): the process's own stderr is used then
    stderr = sys.stderr
    try:
        stderr.fileno()
    except (AttributeError, OSError, io.UnsupportedOperation):
        sys.stderr = sys.__stderr__
    try:
        executor = EventsExecutor(context=context)
    finally:
        sys.stderr = stderr
    executor.add_node(node)
    return rclpy, context, node, executor


def close_session(rclpy, context, node, executor) -> None:
    """The end of a :func:`ros_session`."""
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)


def bringup(spec: RunSpec, mode: str = "lockstep", configs: Path | None = None,
            connect_timeout: float = 60.0, keep_logs: Path | None = None,
            layout: str = "single", params_file: Path | None = None,
            result: Path | None = None) -> int:
    """Start the five nodes, report the judge's state changes, stop them all on SIGINT (Ctrl-C)
    or SIGTERM or when the run ends. Returns the exit code (0, or 1 when a node died or exited
    non-zero). The nodes' output goes to ``keep_logs`` if given, else to a temp folder removed
    at the end (a dead node's last lines are printed either way). ``result``: where the bridge
    writes the run's result record when the run ends."""
    try:
        with _work_folder("hrp2_bringup_", keep_logs) as (stop, work):
            return _bringup_in(work, keep_logs is not None, stop, spec, mode, configs,
                               connect_timeout, layout, params_file, result)
    except StopRequested as exc:  # before anything started: nothing to stop
        print(f"[bringup] {exc.name}: stopped", flush=True)
        return 0


def _bringup_in(work: Path, keep: bool, stop: lifecycle.StopSignals, spec: RunSpec, mode: str,
                configs: Path | None, connect_timeout: float, layout: str,
                params_file: Path | None = None, result: Path | None = None) -> int:
    """bringup, its work folder given."""
    from diagnostic_msgs.msg import DiagnosticArray

    from .wire import topics
    from .wire.convert import stamp_ns, status_values
    from .wire.qos import subscription

    env = default_ros_env(domain_id=domain_id())
    made = work / "result.json"  # the bridge's (with its log beside it), copied to result
    bridge = {} if result is None else {"result_path": str(made)}
    graph = Graph(spec, mode, configs, env, work, bridge, layout=layout,
                  params_file=params_file)
    sim = {"t": -1.0}
    last = {"state": None}

    def on_status(msg: DiagnosticArray) -> None:
        values = status_values(msg)
        state = (values.get("state"), values.get("trigger"))
        if state != last["state"]:
            last["state"] = state
            print(f"[bringup] t = {stamp_ns(msg.header.stamp) * 1e-9:.3f} s: state {state[0]}"
                  f"{', trigger ' + state[1] if state[1] else ''}", flush=True)

    code = 0
    stopped = False
    session = None
    try:
        session = ros_session(env, "hrp2_bringup")
        rclpy, context, node, executor = session
        _sim_time_watch(node, sim, mode == "realtime")
        subscription(node, DiagnosticArray, topics.STATUS, on_status)
        processes = ", ".join("+".join(names) for names in graph.groups())
        logs = f"logs in {work}" if keep else "logs kept only with --keep-logs"
        print(f"[bringup] starting {processes} ({mode}, ROS_DOMAIN_ID "
              f"{env['ROS_DOMAIN_ID']}, {logs})", flush=True)
        graph.start()
        print("[bringup] pids " + ", ".join(f"{c.name} {c.process.pid}" for c in graph.children),
              flush=True)
        wall0 = time.monotonic()
        last_print = wall0
        connected = False
        stop.hold()  # a flag while spinning, checked on each turn (see StopSignals.hold)
        while True:
            stop.check()
            executor.spin_once(timeout_sec=0.05)
            if not connected and sim["t"] >= 0.0:
                connected = True
                last_print = time.monotonic()
                print("[bringup] graph connected, walking", flush=True)
            if connected and time.monotonic() - last_print > 2.0:
                last_print = time.monotonic()
                print(f"[bringup] sim time {sim['t']:.2f} s", flush=True)
            if not connected and time.monotonic() - wall0 > connect_timeout:
                print(f"[bringup] the graph did not connect in {connect_timeout:.0f} s",
                      file=sys.stderr)
                code = 1
                break
            dead = graph.dead()
            if dead:
                c = dead[0]
                if "mujoco_bridge" in c.nodes and c.process.returncode == 0:
                    print(f"[bringup] the run ended at {sim['t']:.3f} s", flush=True)
                else:
                    print(f"[bringup] {c.name} died with exit code {c.process.returncode}:\n"
                          f"{c.tail()}", file=sys.stderr)
                    code = 1
                break
    except StopRequested as exc:
        stopped = True
        print(f"[bringup] {exc.name}: stopping the nodes", flush=True)
    finally:
        stop.hold()  # every child is stopped, whatever arrives now
        codes = graph.stop(STOP_GRACE_S if stopped or code else END_GRACE_S)
        if session is not None:
            close_session(*session)
    # after a stop by signal, a child that got SIGTERM before its interpreter had installed the
    # nodes' handler (its first split second) was stopped all the same
    bad = {n: c for n, c in codes.items()
           if c != 0 and not (stopped and c == -signal.SIGTERM)}
    if bad and code == 0:
        print(f"[bringup] nodes exited non-zero: {bad}", file=sys.stderr)
        code = 1
    if result is not None:
        if made.is_file():
            result.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(made, result)
            print(f"[bringup] result record in {result}", flush=True)
        else:
            print("[bringup] no result record: the run did not reach its end", flush=True)
    return code


def suspend(timeout: float = 10.0) -> tuple[bool, str]:
    """Call ``motion_suspension/suspend`` (the operator terminal). Returns (success, message)."""
    from .wire import topics

    return _operator_call(topics.SUSPEND_SERVICE, "stop", timeout)


def release(timeout: float = 10.0) -> tuple[bool, str]:
    """Call ``motion_suspension/release`` (the operator terminal): granted at rest after a
    stop, refused with the reason otherwise. Returns (success, message)."""
    from .wire import topics

    return _operator_call(topics.RELEASE_SERVICE, "release", timeout)


def _operator_call(service: str, what: str, timeout: float) -> tuple[bool, str]:
    from std_srvs.srv import Trigger

    env = default_ros_env(domain_id=domain_id())
    rclpy, context, node, executor = ros_session(env, "hrp2_operator_terminal")
    try:
        client = node.create_client(Trigger, service)
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            executor.spin_once(timeout_sec=0.1)
            if time.monotonic() > deadline:
                return False, (f"no {service} service within {timeout:.0f} s "
                               f"(ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}): is the graph running?")
        future = client.call_async(Trigger.Request())
        while not future.done():
            executor.spin_once(timeout_sec=0.1)
            if time.monotonic() > deadline:
                return False, f"the {what} request timed out"
        response = future.result()
        return bool(response.success), str(response.message)
    finally:
        close_session(rclpy, context, node, executor)


def record(output: BagTarget | Path, topic_names: list[str] | None = None,
           realtime: bool = False, max_rate_hz: float = 0.0) -> int:
    """Record the running graph (ROS_DOMAIN_ID default 42; ``realtime``: a graph in realtime
    mode, whose sensor streams are best-effort) until SIGINT (Ctrl-C) or SIGTERM, then close
    the bag."""
    with stop_signals():
        try:
            return _record_in(output, topic_names, realtime, max_rate_hz)
        except StopRequested:  # before the bag was open: nothing to close
            return 0


def _record_in(output: BagTarget | Path, topic_names: list[str] | None, realtime: bool,
               max_rate_hz: float) -> int:
    from .bags.recorder import DEFAULT_TOPICS, BagRecorder

    env = default_ros_env(domain_id=domain_id())
    rclpy, context, node, executor = ros_session(env, "hrp2_record")
    wanted = None
    if topic_names:
        unknown = [t for t in topic_names if t.lstrip("/") not in
                   {k.lstrip("/") for k in DEFAULT_TOPICS}]
        if unknown:
            print(f"hrp2-suspension: error: unknown topics {unknown}", file=sys.stderr)
            return 2
        wanted = {k: v for k, v in DEFAULT_TOPICS.items()
                  if k.lstrip("/") in {t.lstrip("/") for t in topic_names}}
    recorder = BagRecorder(output, wanted, use_sim_time=True, realtime=realtime, progress=True,
                           max_rate_hz=max_rate_hz, context=context)
    executor.add_node(recorder)
    print(f"[record] writing {recorder.path} (ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}); "
          "Ctrl-C to stop", flush=True)
    try:
        lifecycle.hold()  # a flag while spinning, checked on each turn (see StopSignals.hold)
        while True:
            lifecycle.check()
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:  # StopRequested: SIGINT or SIGTERM
        pass
    finally:
        lifecycle.hold()  # the bag is closed whatever arrives now
        recorder.close()
        left = sum(recorder.left_out.values())
        print(f"[record] {recorder.message_count} messages in {recorder.path}"
              + (f" ({left} left out by --max-rate)" if left else ""), flush=True)
        recorder.destroy_node()
        close_session(rclpy, context, node, executor)
    return 0


def replay(bag: Path, rate: float, topic_names: list[str] | None, start: float,
           loop: bool) -> int:
    """Publish a bag's messages with their timing and /clock (ROS_DOMAIN_ID default 42), until
    the end (or SIGINT/SIGTERM)."""
    with stop_signals():
        try:
            return _replay_in(bag, rate, topic_names, start, loop)
        except StopRequested:
            return 0


def _replay_in(bag: Path, rate: float, topic_names: list[str] | None, start: float,
               loop: bool) -> int:
    from .bags.replay import BagPlayer

    env = default_ros_env(domain_id=domain_id())
    rclpy, context, node, executor = ros_session(env, "hrp2_replay")
    player = None
    try:
        # everything is checked before a single message is published
        player = BagPlayer(bag, rate=rate, topics=topic_names, start_s=start, loop=loop,
                           progress=True, context=context)
        player.wait_for_subscribers(2.0)
        count = player.play()
        print(f"[replay] published {count} messages from {bag}", flush=True)
    except KeyboardInterrupt:  # StopRequested: SIGINT or SIGTERM
        pass
    finally:
        lifecycle.hold()
        if player is not None:
            player.destroy_node()
        close_session(rclpy, context, node, executor)
    return 0


JUDGE_INPUTS = ("/clock", "imu/data_raw", "joint_states", "foot/right/wrench",
                "foot/left/wrench", "servo/error", "pattern/joint_reference",
                "pattern/zmp_reference", "pattern/body", "pattern/feet", "pattern/phase")


# Replaying a bag into a fresh motion_suspension (rejudge) on a busy machine: a node process
# descheduled while the bag played on ran out of lockstep patience (its wall clock went on) and
# judged a lost reference, and the samples its full shared-memory port dropped came only with
# DDS's repair, seconds later. So the node waits REPLAY_PATIENCE_S (wall) for an input (the bag
# holds every input a tick needs: a wait is the machine stalling, not a producer gone; a bag
# that lacks one still gets judged, that tick this much later), and the player never runs more
# than REPLAY_LEAD_S of bag time ahead of the node's last tick.
REPLAY_LEAD_S = 0.03
REPLAY_PATIENCE_S = 10.0
PACE_GIVE_UP_S = 10.0  # wall seconds the player waits for a node that makes no progress


def rejudge(bag: Path, rate: float = 1.0, configs: Path | None = None,
            timeout: float = 120.0) -> dict:
    """Feed a bag's sensor and pattern topics to a fresh ``motion_suspension`` process and return
    its decisions (the judge's part of the result record) — regression testing of the judge on
    recorded data. Raises BagError for an unusable bag, GraphError when the node fails. The
    node's output goes to a temp folder, removed at the end; SIGINT/SIGTERM stop the node and
    raise StopRequested."""
    with _work_folder("hrp2_rejudge_", None) as (stop, work):
        return _rejudge_in(work, stop, bag, rate, configs, timeout)


def _rejudge_in(work: Path, stop: lifecycle.StopSignals, bag: Path, rate: float,
                configs: Path | None, timeout: float) -> dict:
    from diagnostic_msgs.msg import DiagnosticArray

    from .bags.folder import open_bag
    from .bags.mcap_io import require_topics
    from .bags.replay import BagPlayer
    from .wire import topics
    from .wire.convert import judge_summary_from_status, stamp_ns, status_values, to_ns
    from .wire.qos import subscription

    with open_bag(bag) as reader:
        require_topics(reader, JUDGE_INPUTS)
        # the operator's requests, replayed as service calls at their sim time
        present = {k.lstrip("/") for k in reader.topics()}
        requests = [t_ns for topic, _, t_ns, _ in reader.messages([topics.SUSPEND_EVENTS])
                    ] if topics.SUSPEND_EVENTS in present else []
        last_ref_ns = max(stamp_ns(reader.decode(msgtype, data).stamp)
                          for _, msgtype, _, data in reader.messages(["pattern/phase"]))
        # the robot the bag was made with (its joint names, pendulum height, stop): a bag
        # without its run specification is of the default robot
        robot = RunSpec().robot
        if topics.RUN_SPEC in present:
            for _, msgtype, _, data in reader.messages([topics.RUN_SPEC]):
                robot = run_spec_from_json(reader.decode(msgtype, data).data).robot
    dom = 100 + os.getpid() % 100 if "ROS_DOMAIN_ID" not in os.environ else domain_id()
    env = default_ros_env(domain_id=dom)
    rclpy, context, node, executor = ros_session(env, "hrp2_rejudge")
    latest: dict[str, str] = {}
    seen = {"stamp": -1}

    def on_status(m: DiagnosticArray) -> None:
        latest.update(status_values(m))
        seen["stamp"] = stamp_ns(m.header.stamp)

    subscription(node, DiagnosticArray, topics.STATUS, on_status)
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, topics.SUSPEND_SERVICE)

    def operator_request(stamp: int) -> None:
        """In the player's thread, at the request's bag time (``stamp``, ns: the tick it came
        after, which the node runs first, as it did live): call the service and wait for
        its answer before the bag goes on, so that the node gets the request at the same point
        of its input whatever the load (a call made when this process saw the replayed /clock
        pass landed up to eight ticks late)."""
        give_up = time.monotonic() + 10.0
        while stamp > 0 and seen["stamp"] < stamp and time.monotonic() < give_up:
            time.sleep(0.001)
        while not client.service_is_ready() and time.monotonic() < give_up:
            time.sleep(0.01)
        future = client.call_async(Trigger.Request())
        while not future.done() and time.monotonic() < give_up:
            time.sleep(0.001)

    lead_ns = to_ns(REPLAY_LEAD_S)

    def keep_up(t_ns: int) -> None:
        """In the player's thread, before the message at bag time ``t_ns``: wait while the
        node's last tick is more than REPLAY_LEAD_S behind it (not for one that stopped)."""
        give_up = time.monotonic() + PACE_GIVE_UP_S
        while seen["stamp"] < t_ns - lead_ns and time.monotonic() < give_up:
            last = seen["stamp"]
            time.sleep(0.0005)
            if seen["stamp"] != last:
                give_up = time.monotonic() + PACE_GIVE_UP_S

    cmd = process_command(("motion_suspension",), {"motion_suspension": node_args(
        "motion_suspension", RunSpec(robot=robot), "lockstep", config_dir(configs),
        {"watchdog.lockstep_patience": str(REPLAY_PATIENCE_S)})})
    child = None
    player = None
    try:
        with lifecycle.deferred():  # recorded before any signal is raised
            child = Child.spawn("motion_suspension", cmd, env, work / "motion_suspension.log")
        proc = child.process
        stop.hold()  # a flag while spinning, checked on each turn (see StopSignals.hold)
        player = BagPlayer(bag, rate=rate, topics=list(JUDGE_INPUTS), context=context)
        # held before the first message after the stamp: the tick of the stamp gets all of
        # its inputs, the next none
        player.holds = [(t_ns + 1, functools.partial(operator_request, t_ns))
                        for t_ns in requests]
        player.pace = keep_up
        executor.add_node(player)
        deadline = time.monotonic() + timeout
        # every input matched before the first message (a volatile writer drops what it sends
        # before that, and the node would wait for it forever)
        def matched() -> bool:
            return "motion_suspension" in node.get_node_names() and all(
                player.count_subscribers(t) >= 1 for t in JUDGE_INPUTS if t != "/clock")

        while not matched():
            stop.check()
            executor.spin_once(timeout_sec=0.05)
            if proc.poll() is not None:
                raise GraphError(f"motion_suspension exited with {proc.returncode}:\n"
                                 f"{child.tail()}")
            if time.monotonic() > deadline:
                raise GraphError("motion_suspension did not subscribe in time")
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            stop.check()
            executor.spin_once(timeout_sec=0.05)
        thread = threading.Thread(target=player.play, daemon=True)
        thread.start()
        while thread.is_alive():
            stop.check()
            executor.spin_once(timeout_sec=0.002)  # the operator's answer comes through here
            if time.monotonic() > deadline:
                player.stop()
                raise GraphError("replay did not finish in time")
        # the node works through what is still queued: wait for its last tick's status
        idle_since, last = time.monotonic(), seen["stamp"]
        while seen["stamp"] < last_ref_ns and time.monotonic() - idle_since < 3.0:
            stop.check()
            executor.spin_once(timeout_sec=0.02)
            if seen["stamp"] != last:
                last, idle_since = seen["stamp"], time.monotonic()
    finally:
        lifecycle.hold()
        if child is not None:
            child.stop(STOP_GRACE_S)  # its exit code does not matter: its status did
        if player is not None:
            player.stop()  # a playing thread (stopped by a signal) publishes no more
            player.destroy_node()
        close_session(rclpy, context, node, executor)
    if not latest:
        raise GraphError(f"the fresh motion_suspension published no status:\n{child.tail()}")
    return judge_summary_from_status(latest)
