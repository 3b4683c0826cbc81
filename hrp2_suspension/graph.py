"""Start, watch and stop the five node processes (the bringup), and run a scenario on them.

Children are started with their YAML, ``use_sim_time`` (all but the bridge, which is the
clock) and the loopback Fast DDS profile unless the user chose one, and stopped by signalling
their own pid: SIGINT, then SIGTERM after a grace period, then SIGKILL.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from .core.errors import GraphError
from .ros_env import default_ros_env, find_share_file
from .spec import RunSpec, run_spec_to_json

NODES = ("mujoco_bridge", "pattern_generator", "motion_suspension", "stabilizer", "joint_servo")
DEFAULT_DOMAIN_ID = 42  # bringup and suspend must meet: a fixed default, overridable


def config_dir(path: Path | None = None) -> Path:
    if path is not None:
        return path
    found = find_share_file("config/mujoco_bridge.yaml")
    if found is None:
        raise GraphError("cannot find config/*.yaml (source tree or share/hrp2_suspension)")
    return found.parent


def domain_id(env: dict[str, str] | None = None) -> int:
    value = (env or os.environ).get("ROS_DOMAIN_ID", "")
    return int(value) if value.strip().isdigit() else DEFAULT_DOMAIN_ID


def node_command(name: str, spec: RunSpec, mode: str, configs: Path,
                 extra: dict[str, str] | None = None) -> list[str]:
    """The command line of one node process."""
    cmd = [sys.executable, "-m", f"hrp2_suspension.nodes.{name}", "--ros-args",
           "--params-file", str(configs / f"{name}.yaml"),
           "-p", f"use_sim_time:={'false' if name == 'mujoco_bridge' else 'true'}",
           "-p", f"run_spec:='{run_spec_to_json(spec)}'", "-p", f"mode:={mode}"]
    for key, value in (extra or {}).items():
        cmd += ["-p", f"{key}:={value}"]
    return cmd


@dataclass
class Child:
    name: str
    process: subprocess.Popen
    log_path: Path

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
    children: list[Child] = field(default_factory=list)

    def start(self) -> None:
        configs = config_dir(self.configs)
        env = self.env or default_ros_env(domain_id=domain_id())
        log_dir = self.log_dir or Path(tempfile.mkdtemp(prefix="hrp2_graph_"))
        log_dir.mkdir(parents=True, exist_ok=True)
        for name in NODES:
            extra = dict(self.node_params.get(name, {}))
            if name == "mujoco_bridge":
                extra.update(self.bridge_params)
            log_path = log_dir / f"{name}.log"
            out = None if self.inherit_output else open(log_path, "wb")  # noqa: SIM115
            proc = subprocess.Popen(node_command(name, self.spec, self.mode, configs, extra),
                                    env=env, stdout=out, stderr=subprocess.STDOUT if out else None,
                                    stdin=subprocess.DEVNULL)
            if out is not None:
                out.close()
            self.children.append(Child(name, proc, log_path))

    def dead(self) -> list[Child]:
        return [c for c in self.children if c.process.poll() is not None]

    def stop(self, grace: float = 5.0) -> dict[str, int]:
        """Stop every child by its pid; returns the exit codes."""
        for c in self.children:
            if c.process.poll() is None:
                c.process.send_signal(signal.SIGINT)
        deadline = time.monotonic() + grace
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for c in self.children:
                remaining = max(0.0, deadline - time.monotonic())
                try:
                    c.process.wait(timeout=remaining)
                except subprocess.TimeoutExpired:
                    c.process.send_signal(sig)
            deadline = time.monotonic() + 2.0
        for c in self.children:
            c.process.wait()
        return {c.name: c.process.returncode for c in self.children}


def run_graph(spec: RunSpec, mode: str = "lockstep", configs: Path | None = None,
              timeout: float | None = None, progress: bool = False,
              node_params: dict[str, dict[str, str]] | None = None,
              bag: Path | None = None) -> dict:
    """Run ``spec`` on the node graph and return the result record (``mode`` set).

    The operator scenario's stop request is sent through the ``motion_suspension/suspend``
    service when sim time reaches ``stop_at``; a ``kill_<node>`` fault sends that node SIGKILL
    when sim time reaches ``fault_at`` (``killed`` and ``exit_codes`` in the result). Raises
    :class:`GraphError` when a node dies (other than the killed one), a survivor exits non-zero,
    the graph does not finish in ``timeout`` wall seconds, or the bridge writes no result.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger

    from .wire import topics
    from .wire.convert import stamp_ns
    from .wire.qos import subscription

    work = Path(tempfile.mkdtemp(prefix="hrp2_run_"))
    result_path = work / "result.json"
    dom = 100 + os.getpid() % 100 if "ROS_DOMAIN_ID" not in os.environ else domain_id()
    env = default_ros_env(domain_id=dom)
    bridge = {"result_path": str(result_path)}
    if bag is not None:  # the recorder must hear the first step too
        bridge["extra_subscribers"] = "1"
    graph = Graph(spec, mode, configs, env, work, bridge, node_params or {})
    timeout = timeout if timeout is not None else 120.0 + 30.0 * spec.duration
    from .run_setup import RunSetup
    from .sim.faults import KILL_FAULTS

    setup = RunSetup.from_spec(spec)
    stop_at = setup.operator_stop_at
    kill = setup.fault_of(KILL_FAULTS)
    victim = kill.kind.removeprefix("kill_") if kill is not None else None
    killed = False
    os.environ.update({k: env[k] for k in ("FASTRTPS_DEFAULT_PROFILES_FILE",
                                            "RMW_IMPLEMENTATION", "ROS_DOMAIN_ID") if k in env})
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=dom)
    node = rclpy.create_node("hrp2_run", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    sim = {"t": 0.0}
    subscription(node, Clock, topics.CLOCK,
                             lambda m: sim.__setitem__("t", stamp_ns(m.clock) * 1e-9))
    client = node.create_client(Trigger, topics.SUSPEND_SERVICE)
    future = None
    recorder = None
    if bag is not None:  # every topic of the graph, raw, with sim time as log time
        from .bags.recorder import BagRecorder

        recorder = BagRecorder(bag, use_sim_time=True, progress=progress, context=context)
        executor.add_node(recorder)
    graph.start()
    wall0 = time.monotonic()
    last_print = wall0
    codes: dict[str, int] = {}
    def drain(budget: int = 500) -> None:
        # spin_once runs one callback: a recorder on 20 topics needs many per loop
        for _ in range(budget):
            executor.spin_once(timeout_sec=0.0)
        executor.spin_once(timeout_sec=0.005)

    try:
        while True:
            drain()
            bridge = graph.children[0]
            if bridge.process.poll() is not None:
                break
            if victim is not None and not killed and sim["t"] >= kill.t:
                next(c for c in graph.children if c.name == victim).process.kill()  # SIGKILL
                killed = True
                if progress:
                    print(f"  graph: SIGKILL to {victim} at sim time {sim['t']:.3f} s",
                          file=sys.stderr)
            dead = [c for c in graph.dead() if c.name not in ("mujoco_bridge", victim)]
            if dead:
                c = dead[0]
                raise GraphError(f"node {c.name} died with exit code {c.process.returncode}:\n"
                                 f"{c.tail()}")
            if stop_at is not None and future is None and sim["t"] >= stop_at:
                future = client.call_async(Trigger.Request())
            if time.monotonic() - wall0 > timeout:
                raise GraphError(f"the run did not finish within {timeout:.0f} s wall "
                                 f"(sim time {sim['t']:.3f} s)")
            if progress and time.monotonic() - last_print > 2.0:
                last_print = time.monotonic()
                print(f"  graph: sim time {sim['t']:.2f} s", file=sys.stderr)
    finally:
        if recorder is not None:  # the messages still queued, until none arrives for 0.5 s
            idle_since, last = time.monotonic(), -1
            while time.monotonic() - idle_since < 0.5:
                drain()
                if recorder.message_count != last:
                    last, idle_since = recorder.message_count, time.monotonic()
        codes = graph.stop()
        if recorder is not None:
            recorder.close()
            recorder.destroy_node()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    if codes.get("mujoco_bridge") != 0 or not result_path.is_file():
        raise GraphError(f"mujoco_bridge exited with {codes.get('mujoco_bridge')} and no "
                         f"result:\n{graph.children[0].tail()}")
    bad = {n: c for n, c in codes.items() if c != 0 and not (killed and n == victim)}
    if bad:
        raise GraphError(f"nodes exited non-zero after the run: {bad}")
    result = json.loads(result_path.read_text())
    result["mode"] = mode
    result["killed"] = victim if killed else None
    result["exit_codes"] = codes
    result["graph_log_dir"] = str(work)
    return result


def _ros_session(env: dict[str, str], name: str):
    """rclpy context + node + executor in this process, on ``env``'s DDS setup."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    os.environ.update({k: env[k] for k in ("FASTRTPS_DEFAULT_PROFILES_FILE",
                                            "RMW_IMPLEMENTATION", "ROS_DOMAIN_ID") if k in env})
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(env.get("ROS_DOMAIN_ID", DEFAULT_DOMAIN_ID)))
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return rclpy, context, node, executor


def bringup(spec: RunSpec, mode: str = "lockstep", configs: Path | None = None,
            connect_timeout: float = 60.0) -> int:
    """Start the five nodes, report the judge's state changes, stop them all on Ctrl-C or when
    the run ends. Returns the exit code (0, or 1 when a node died)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock

    from .wire import topics
    from .wire.convert import stamp_ns, status_values
    from .wire.qos import subscription

    env = default_ros_env(domain_id=domain_id())
    work = Path(tempfile.mkdtemp(prefix="hrp2_bringup_"))
    graph = Graph(spec, mode, configs, env, work)
    rclpy, context, node, executor = _ros_session(env, "hrp2_bringup")
    sim = {"t": -1.0}
    last = {"state": None}

    def on_status(msg: DiagnosticArray) -> None:
        values = status_values(msg)
        state = (values.get("state"), values.get("trigger"))
        if state != last["state"]:
            last["state"] = state
            print(f"[bringup] t = {stamp_ns(msg.header.stamp) * 1e-9:.3f} s: state {state[0]}"
                  f"{', trigger ' + state[1] if state[1] else ''}", flush=True)

    subscription(node, Clock, topics.CLOCK,
                             lambda m: sim.__setitem__("t", stamp_ns(m.clock) * 1e-9))
    subscription(node, DiagnosticArray, topics.STATUS, on_status)
    print(f"[bringup] starting {', '.join(NODES)} ({mode}, ROS_DOMAIN_ID "
          f"{env['ROS_DOMAIN_ID']}, logs in {work})", flush=True)
    graph.start()
    code = 0
    wall0 = time.monotonic()
    last_print = wall0
    connected = False
    try:
        while True:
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
                if c.name == "mujoco_bridge" and c.process.returncode == 0:
                    print(f"[bringup] the run ended at {sim['t']:.3f} s", flush=True)
                else:
                    print(f"[bringup] {c.name} died with exit code {c.process.returncode}:\n"
                          f"{c.tail()}", file=sys.stderr)
                    code = 1
                break
    except KeyboardInterrupt:
        print("[bringup] Ctrl-C: stopping the nodes", flush=True)
    finally:
        codes = graph.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    bad = {n: c for n, c in codes.items() if c != 0}
    if bad and code == 0:
        print(f"[bringup] nodes exited non-zero: {bad}", file=sys.stderr)
        code = 1
    return code


def suspend(timeout: float = 10.0) -> tuple[bool, str]:
    """Call ``motion_suspension/suspend`` (the operator terminal). Returns (success, message)."""
    from std_srvs.srv import Trigger

    from .wire import topics

    env = default_ros_env(domain_id=domain_id())
    rclpy, context, node, executor = _ros_session(env, "hrp2_operator_terminal")
    try:
        client = node.create_client(Trigger, topics.SUSPEND_SERVICE)
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            executor.spin_once(timeout_sec=0.1)
            if time.monotonic() > deadline:
                return False, (f"no {topics.SUSPEND_SERVICE} service within {timeout:.0f} s "
                               f"(ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}): is the graph running?")
        future = client.call_async(Trigger.Request())
        while not future.done():
            executor.spin_once(timeout_sec=0.1)
            if time.monotonic() > deadline:
                return False, "the stop request timed out"
        response = future.result()
        return bool(response.success), str(response.message)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def record(output: Path, topic_names: list[str] | None = None) -> int:
    """Record the running graph (ROS_DOMAIN_ID default 42) until Ctrl-C."""
    from .bags.recorder import DEFAULT_TOPICS, BagRecorder

    env = default_ros_env(domain_id=domain_id())
    rclpy, context, node, executor = _ros_session(env, "hrp2_record")
    wanted = None
    if topic_names:
        unknown = [t for t in topic_names if t.lstrip("/") not in
                   {k.lstrip("/") for k in DEFAULT_TOPICS}]
        if unknown:
            print(f"hrp2-suspension: error: unknown topics {unknown}", file=sys.stderr)
            return 2
        wanted = {k: v for k, v in DEFAULT_TOPICS.items()
                  if k.lstrip("/") in {t.lstrip("/") for t in topic_names}}
    recorder = BagRecorder(output, wanted, use_sim_time=True, progress=True, context=context)
    executor.add_node(recorder)
    print(f"[record] writing {output} (ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}); Ctrl-C to stop",
          flush=True)
    try:
        while True:
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        recorder.close()
        print(f"[record] {recorder.message_count} messages in {output}", flush=True)
        recorder.destroy_node()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    return 0


def replay(bag: Path, rate: float, topic_names: list[str] | None, start: float,
           loop: bool) -> int:
    """Publish a bag's messages with their timing and /clock (ROS_DOMAIN_ID default 42)."""
    from .bags.replay import BagPlayer

    env = default_ros_env(domain_id=domain_id())
    rclpy, context, node, executor = _ros_session(env, "hrp2_replay")
    player = None
    try:
        # everything is checked before a single message is published
        player = BagPlayer(bag, rate=rate, topics=topic_names, start_s=start, loop=loop,
                           progress=True, context=context)
        player.wait_for_subscribers(2.0)
        count = player.play()
        print(f"[replay] published {count} messages from {bag}", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        if player is not None:
            player.destroy_node()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    return 0


JUDGE_INPUTS = ("/clock", "imu/data_raw", "joint_states", "foot/right/wrench",
                "foot/left/wrench", "servo/error", "pattern/joint_reference",
                "pattern/zmp_reference", "pattern/body", "pattern/feet", "pattern/phase")


def rejudge(bag: Path, rate: float = 1.0, configs: Path | None = None,
            timeout: float = 120.0) -> dict:
    """Feed a bag's sensor and pattern topics to a fresh ``motion_suspension`` process and return
    its decisions (the judge's part of the result record) — regression testing of the judge on
    recorded data. Raises BagError for an unusable bag, GraphError when the node fails."""
    from diagnostic_msgs.msg import DiagnosticArray

    from .bags.mcap_io import BagReader, require_topics
    from .bags.replay import BagPlayer
    from .wire import topics
    from .wire.convert import judge_summary_from_status, stamp_ns, status_values
    from .wire.qos import subscription

    with BagReader(bag) as reader:
        require_topics(reader, JUDGE_INPUTS)
        # the operator's requests, replayed as service calls at their sim time
        requests = [t_ns / 1e9 for topic, _, t_ns, _ in reader.messages([topics.SUSPEND_EVENTS])
                    ] if topics.SUSPEND_EVENTS in {k.lstrip("/") for k in reader.topics()} else []
        last_ref_ns = max(stamp_ns(reader.decode(msgtype, data).stamp)
                          for _, msgtype, _, data in reader.messages(["pattern/phase"]))
    dom = 100 + os.getpid() % 100 if "ROS_DOMAIN_ID" not in os.environ else domain_id()
    env = default_ros_env(domain_id=dom)
    rclpy, context, node, executor = _ros_session(env, "hrp2_rejudge")
    latest: dict[str, str] = {}
    seen = {"stamp": -1}

    def on_status(m: DiagnosticArray) -> None:
        latest.update(status_values(m))
        seen["stamp"] = stamp_ns(m.header.stamp)

    subscription(node, DiagnosticArray, topics.STATUS, on_status)
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger

    from .wire.qos import subscription

    sim = {"t": -1.0}
    subscription(node, Clock, topics.CLOCK,
                             lambda m: sim.__setitem__("t", stamp_ns(m.clock) / 1e9))
    client = node.create_client(Trigger, topics.SUSPEND_SERVICE)
    work = Path(tempfile.mkdtemp(prefix="hrp2_rejudge_"))
    cmd = node_command("motion_suspension", RunSpec(), "lockstep", config_dir(configs))
    log = open(work / "motion_suspension.log", "wb")  # noqa: SIM115
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)
    log.close()
    child = Child("motion_suspension", proc, work / "motion_suspension.log")
    player = None
    try:
        player = BagPlayer(bag, rate=rate, topics=list(JUDGE_INPUTS), context=context)
        executor.add_node(player)
        deadline = time.monotonic() + timeout
        # every input matched before the first message (a volatile writer drops what it sends
        # before that, and the node would wait for it forever)
        def matched() -> bool:
            return "motion_suspension" in node.get_node_names() and all(
                player.count_subscribers(t) >= 1 for t in JUDGE_INPUTS if t != "/clock")

        while not matched():
            executor.spin_once(timeout_sec=0.05)
            if proc.poll() is not None:
                raise GraphError(f"motion_suspension exited with {proc.returncode}:\n"
                                 f"{child.tail()}")
            if time.monotonic() > deadline:
                raise GraphError("motion_suspension did not subscribe in time")
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        import threading

        thread = threading.Thread(target=player.play, daemon=True)
        thread.start()
        while thread.is_alive():
            executor.spin_once(timeout_sec=0.002)
            if requests and sim["t"] >= requests[0]:
                requests.pop(0)
                client.call_async(Trigger.Request())
            if time.monotonic() > deadline:
                player.stop()
                raise GraphError("replay did not finish in time")
        # the node works through what is still queued: wait for its last tick's status
        idle_since, last = time.monotonic(), seen["stamp"]
        while seen["stamp"] < last_ref_ns and time.monotonic() - idle_since < 3.0:
            executor.spin_once(timeout_sec=0.02)
            if seen["stamp"] != last:
                last, idle_since = seen["stamp"], time.monotonic()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if player is not None:
            player.destroy_node()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    if not latest:
        raise GraphError(f"the fresh motion_suspension published no status:\n{child.tail()}")
    return judge_summary_from_status(latest)
