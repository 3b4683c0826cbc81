"""What every node shares: parameter declaration from :mod:`hrp2_suspension.params` (its own
parameters and the run's wiring: the run specification, the mode, ...), and a ``main`` that
turns errors into exit codes."""

from __future__ import annotations

import contextlib
import dataclasses
import faulthandler
import gc
import json
import os
import signal
import struct
import sys
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ..core.errors import ModelError, ParameterError, ScenarioError
from ..lifecycle import STOP_SIGNALS, StopSignals
from ..params import (
    DECLARED_PARAMS,
    MODES,
    NODE_PARAMS,
    ParamSpec,
    robot_values,
    settings_from_config,
    validate,
)
from ..spec import RunSpec, Settings, run_spec_from_json
from ..wire.qos import ListenedPublisher

_TYPES = {
    "float": ParameterType.PARAMETER_DOUBLE,
    "int": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
    "str": ParameterType.PARAMETER_STRING,
    "float_list": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "str_list": ParameterType.PARAMETER_STRING_ARRAY,
}


def node_run_spec(name: str, values: dict[str, Any]) -> RunSpec:
    """The node's run: its ``run_spec``, of the robot its ``robot`` parameter names (a
    run_spec that names a robot must name the same: ParameterError naming both)."""
    spec = run_spec_from_json(values["run_spec"])
    robot = values["robot"]
    named = json.loads(values["run_spec"] or "{}").get("robot")
    if named is not None and named != robot:
        raise ParameterError(f"{name}.run_spec: its robot {named!r} is not the robot "
                             f"parameter's {robot!r}")
    return dataclasses.replace(spec, robot=robot)


def node_settings(name: str, values: dict[str, Any], own: dict[str, Any]) -> Settings:
    """The Settings of node ``name``: its own parameters (``own``) over the run's files
    (``config_dir``, ``params_file`` in ``values``) for every other node's section.

    Raises:
        ParameterError: A folder or file that is not there (naming the parameter), or a bad
            value in them (naming the node and parameter).
    """
    folder, params_file = values["config_dir"], values["params_file"]
    if folder and not Path(folder).is_dir():
        raise ParameterError(f"{name}.config_dir: '{folder}' is not a folder")
    if params_file and not Path(params_file).is_file():
        raise ParameterError(f"{name}.params_file: '{params_file}' is not a file")
    return settings_from_config(Path(folder) if folder else None, {name: own},
                                Path(params_file) if params_file else None,
                                robot=values["robot"])


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    d = ParameterDescriptor(name=spec.name, type=_TYPES[spec.kind],
                            description=spec.description, read_only=spec.read_only)
    if spec.kind == "float" and (spec.minimum is not None or spec.maximum is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.minimum if spec.minimum is not None else -1e300),
            to_value=float(spec.maximum if spec.maximum is not None else 1e300), step=0.0)]
    elif spec.kind == "int" and (spec.minimum is not None or spec.maximum is not None):
        d.integer_range = [IntegerRange(
            from_value=int(spec.minimum if spec.minimum is not None else -(2**62)),
            to_value=int(spec.maximum if spec.maximum is not None else 2**62), step=1)]
    return d


def _default(spec: ParamSpec) -> Any:
    if spec.kind in ("float_list", "str_list"):
        return list(spec.default)
    return spec.default


def tear_down(executor: Executor | None, nodes: list[Node]) -> None:
    """Stop spinning ``nodes`` and destroy them (their ``close`` first, where they have one).
    The executor lets go of the nodes' entities before they are destroyed: a node destroyed
    under it waited once for an event handler the executor still held (a pattern generator
    hung at its exit until SIGKILL, in the full test suite)."""
    if executor is not None:
        for node in nodes:
            executor.remove_node(node)
        executor.shutdown()
    for node in nodes:
        close = getattr(node, "close", None)
        if close is not None:
            close()
        node.destroy_node()


def declare_node_parameters(node: Node, name: str) -> dict[str, Any]:
    """Declare every parameter of ``name`` (:data:`~hrp2_suspension.params.DECLARED_PARAMS`:
    its own and the run's wiring, with descriptors and ranges); return the values, its own
    validated. The ``robot`` parameter is declared first: what its robot file sets of this
    node's parameters (the servo's joints and gains, ...) are their defaults. A bad value
    raises ParameterError naming it."""
    specs = sorted(DECLARED_PARAMS[name], key=lambda s: s.name != "robot")
    values: dict[str, Any] = {}
    from_robot: dict[str, Any] = {}
    for spec in specs:
        default = from_robot[spec.name] if spec.name in from_robot else _default(spec)
        try:
            param = node.declare_parameter(spec.name, default, descriptor(spec))
        except ParameterException as exc:  # wrong type, outside the range, ...
            raise ParameterError(f"{name}.{spec.name}: {exc}") from exc
        values[spec.name] = param.value
        if spec.name == "robot":
            try:
                from_robot = robot_values(param.value).get(name, {})
            except ModelError as exc:  # no such robot, or a robot file that cannot be used
                raise ParameterError(f"{name}.robot: {exc}") from exc
    if values["mode"] not in MODES:  # else anything but lockstep = realtime
        raise ParameterError(f"{name}.mode: '{values['mode']}' is not one of {', '.join(MODES)}")
    checked = validate(name, own_values(name, values))
    checked.update({k: v for k, v in values.items() if k not in checked})
    return checked


def own_values(name: str, values: dict[str, Any]) -> dict[str, Any]:
    """Of ``values``, the parameters of node ``name``'s own (its YAML's), not the wiring."""
    own = {s.name for s in NODE_PARAMS[name]}
    return {k: v for k, v in values.items() if k in own}


# a node's next_deadline() at once, after one turn of the executor (what is ready: a service
# request, a parameter change, a timer, a message from another process): the bridge stepping
# with the sensors by call, in lockstep and in a realtime catch-up
EXECUTOR_TURN = 0.0


def heard(pub: Publisher) -> bool:
    """Someone subscribes to ``pub``'s topic. What a node of one process hands on by a call
    (:func:`~.compose.link`) it publishes only then, for a bag or a tool: not built for no one
    (a subscriber that comes later gets the stream from then on, not the writer's history).
    A publisher of :func:`~..wire.qos.publisher` counts its matched readers itself."""
    if isinstance(pub, ListenedPublisher):
        return pub.matched_readers > 0
    return pub.get_subscription_count() > 0


COMMS_PRIORITY = 30  # SCHED_FIFO of a realtime process's other threads (set_realtime_priority)


def set_realtime_priority(priority: int) -> str:
    """Put this process under SCHED_FIFO at ``priority`` (0: leave it); returns the scheduling
    in effect, for the result record and the log."""
    if priority <= 0:
        return "SCHED_OTHER"
    # nor does the garbage collector stop the loop: it does not run automatically while the
    # loop runs (reference counting still frees everything without a cycle, which is all but
    # nothing here: over a 20 s realtime walk the young passes found 33 objects, the middle
    # ones none, while these took 1.4 ms (median) to 3.3 ms every 0.6 s, each making the next
    # steps late; a full pass took 40 ms once the run's log had grown)
    gc.freeze()
    gc.disable()
    try:
        # every thread of the process (as ``chrt --all-tasks``): the loop's at ``priority``,
        # the others (DDS delivery and acknowledgement) at COMMS_PRIORITY, above any normal
        # thread (one holding a writer's lock on a busy machine stalled the loop behind it for
        # milliseconds) and below every loop (the hardware's receiving the controllers' many
        # outputs preempted the controllers' own loop on the core they shared)
        me = threading.get_native_id()
        for tid in sorted(int(t) for t in os.listdir("/proc/self/task")):
            level = priority if tid == me else min(priority, COMMS_PRIORITY)
            with contextlib.suppress(ProcessLookupError):  # a thread that has just ended
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(level))
    except (PermissionError, OSError) as exc:  # no CAP_SYS_NICE / RLIMIT_RTPRIO: say so, go on
        print(f"realtime_priority {priority}: SCHED_FIFO refused ({exc}); normal scheduler",
              file=sys.stderr)
        return f"SCHED_OTHER (SCHED_FIFO {priority} refused)"
    return f"SCHED_FIFO {priority}"


CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


def hold_cpu_latency(limit_us: int, device: str = CPU_LATENCY_DEVICE) -> tuple[int | None, str]:
    """Ask the kernel that no CPU take longer than ``limit_us`` to wake while this process
    runs (-1: nothing asked). Returns the open request (the kernel keeps it until the file is
    closed, by :func:`os.close` or the process's end, a crash or SIGKILL included) and what
    is in effect, for the result record.

    Why: an idle CPU halts, and on a virtual machine a halted vCPU is given back to the
    hypervisor, which takes its time to run it again. Measured on a 2-vCPU KVM guest (8 s
    realtime walks with the servo in a process of its own, four alternating pairs): 16-235 of
    8000 steps started late and 3 of 4 runs were judged before their fault, against 9-30 and
    none with idle CPUs polling (limit 0)."""
    if limit_us < 0:
        return None, "CPU latency: the kernel's"
    try:
        fd = os.open(device, os.O_WRONLY)
        try:
            os.write(fd, struct.pack("i", limit_us))
        except OSError:
            os.close(fd)
            raise
    except OSError as exc:  # no such device, or not root: say so, go on
        print(f"cpu_latency_us {limit_us}: {device} refused ({exc}); the kernel's idle states",
              file=sys.stderr)
        return None, f"CPU latency: the kernel's ({limit_us} us refused)"
    return fd, f"CPU latency <= {limit_us} us"


FLUSH_S = 2.0  # at the end of a run: longest wait for readers to acknowledge (_flush)
DRAIN_S = 0.2  # at the end of a run: the callbacks still pending in the process run this long


def _flush(nodes: list[Node]) -> None:
    """Wait (``FLUSH_S`` in all, at most) until every reader has acknowledged what the nodes
    published: a process that ends at once loses its last reliable messages, e.g. the last
    references to a bag when the bridge finishing ends a process that holds every node."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + FLUSH_S
    for node in nodes:
        for pub in node.publishers:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))


def run_node(factory: Callable[[], Node], executor_name: str = "events") -> int:
    """:func:`run_nodes` of one node, with this process's ROS arguments."""
    return run_nodes([factory], executor_name)


DRAIN_CALLS = 256  # callbacks an executor turn that drains takes at most
DRAIN_EVERY = 8  # executor turns: one of them drains what is ready, the others take one
# callbacks of the graph's nodes run in this process (CountingNode), so that an executor turn
# knows when a spin_once ran none
CALLBACKS_RUN = [0]


class CountingNode(Node):
    """A node whose subscription, timer and service callbacks are counted in
    :data:`CALLBACKS_RUN` (:func:`spin_nodes` drains an executor turn by it)."""

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[[Any], None],
                            qos_profile: Any, **kwargs: Any) -> Any:
        def counted(msg: Any) -> None:
            CALLBACKS_RUN[0] += 1
            callback(msg)

        return super().create_subscription(msg_type, topic, counted, qos_profile, **kwargs)

    def create_timer(self, timer_period_sec: float, callback: Callable[[], None],
                     *args: Any, **kwargs: Any) -> Any:
        def counted() -> None:  # no parameter: the executor then gives it no TimerInfo
            CALLBACKS_RUN[0] += 1
            callback()

        return super().create_timer(timer_period_sec, counted, *args, **kwargs)

    def create_service(self, srv_type: Any, srv_name: str, callback: Callable[[Any, Any], Any],
                       **kwargs: Any) -> Any:
        def counted(request: Any, response: Any) -> Any:
            CALLBACKS_RUN[0] += 1
            return callback(request, response)

        return super().create_service(srv_type, srv_name, counted, **kwargs)


def spin_nodes(executor: Executor, nodes: list[Node], done: Callable[[], bool]) -> None:
    """Run the nodes' callbacks, and the deadlines of those that pace themselves, until
    ``done()`` (looked at after each callback, and every 0.05 s at least): the loop of
    :func:`run_nodes`, also for a test that runs nodes in its own process."""
    # rclpy's EventsExecutor: spin_once runs one callback (or waits up to its timeout for
    # one); spin_until_future_complete runs every ready one, but keeps a Python object per
    # call (measured: 1.00 allocated block per call, with a new or the same future; none per
    # spin_once): called on every turn it grew a realtime run by 3 MB a minute. So a turn
    # waits with spin_once until the next deadline of a node that paces itself (the realtime
    # bridge's next step), 0.05 s at most, and an executor turn takes the ready callbacks one
    # spin_once each: the first one always, all of them (until one runs none of the nodes'
    # callbacks: CountingNode) every DRAIN_EVERY turns. Finding the end costs a spin_once that
    # runs nothing, ~85 us (the executor's own wait): every turn, it slowed a lockstep walk in
    # one process by a quarter; one callback a turn alone fell behind what several nodes in a
    # process get by DDS (a judge beside the bridge ran 2 s behind it)
    paced = [n for n in nodes if hasattr(n, "next_deadline")]
    turns = 0
    while not done():
        due = [d for n in paced if (d := n.next_deadline()) is not None]
        wait = 0.05 if not due else min(0.05, min(due) - time.perf_counter())
        if wait > 0.0:
            executor.spin_once(timeout_sec=wait)
        elif EXECUTOR_TURN in due:  # whatever is ready, then on
            turns += 1
            for _ in range(DRAIN_CALLS if turns % DRAIN_EVERY == 0 else 1):
                before = CALLBACKS_RUN[0]
                executor.spin_once(timeout_sec=0.0)
                if CALLBACKS_RUN[0] == before:
                    break
        for node in paced:
            deadline = node.next_deadline()
            if deadline is not None and deadline <= time.perf_counter():
                node.on_deadline()


def run_nodes(factories: list[Callable[[], Node]], executor_name: str = "events",
              link: Callable[[list[Node]], None] | None = None,
              init_args: list[str] | None = None) -> int:
    """Spin the nodes made by ``factories`` in one executor (``link`` connects them once
    built) until SIGINT/SIGTERM (exit 0), one of them finishes (its exit code) or an error
    (exit 1; a bad parameter: exit 2 with the parameter named).

    Both signals are handled here whatever this process inherited (an ignored SIGINT included).
    While rclpy starts and the node is being built (a PatternGenerator takes seconds) a signal
    raises StopRequested at once, so a node still in its constructor exits promptly, with 0.
    Once the node spins, a signal only sets a flag that the spin loop checks (every 0.1 s at
    most): an exception raised by a signal handler would land inside whatever callback is
    running, where the executor logs it as a FATAL callback error with its stack, or cuts a
    lockstep step or the bridge's result file in half.
    """
    stop = StopSignals(raising=True)
    previous = {sig: signal.signal(sig, stop) for sig in STOP_SIGNALS}
    # a process that does not stop is sent SIGUSR1 before SIGKILL (graph.stop_children): the
    # stack of every thread then goes to stderr, its log, from C (a hung main thread runs no
    # Python handler)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    nodes: list[Node] = []
    code = 0
    latency_fd = None
    executor = None
    try:
        rclpy.init(args=sys.argv if init_args is None else init_args,
                   signal_handler_options=SignalHandlerOptions.NO)
        for factory in factories:
            nodes.append(factory())
        if link is not None:
            link(nodes)
        # before the executor: the threads it starts get their priority with the others
        scheduling = set_realtime_priority(max(getattr(n, "realtime_priority", 0) for n in nodes))
        asked = [n.cpu_latency_us for n in nodes if getattr(n, "cpu_latency_us", -1) >= 0]
        latency_fd, latency = hold_cpu_latency(min(asked) if asked else -1)
        scheduling = f"{scheduling}; {latency}"
        for node in nodes:
            node.scheduling = scheduling
            # a line for the user, and the logger's first message (its file, /rosout: 40-90
            # ms) paid before the run, not inside a realtime tick
            node.get_logger().info(f"up ({getattr(node, 'mode', 'no mode')}; {scheduling})")
        if executor_name == "events":
            from rclpy.experimental import EventsExecutor

            executor = EventsExecutor()
        else:
            from rclpy.executors import SingleThreadedExecutor

            executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        stop.hold()  # from here on a flag (see above)
        spin_nodes(executor, nodes, lambda: (
            stop.requested or not rclpy.ok()
            or any(getattr(node, "finished", False) for node in nodes)))
        code = max(int(getattr(node, "exit_code", 0)) for node in nodes)
        if not stop.requested:
            # what the nodes of this process published to each other before the end is still
            # taken (the bridge's last joint samples give the pattern generator beside it the
            # time of its last reference); then every reader's acknowledgement is waited for
            executor.spin_until_future_complete(Future(), timeout_sec=DRAIN_S)
            _flush(nodes)
    except (ParameterError, ScenarioError) as exc:  # a configuration that cannot run
        print(f"{exc}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:  # StopRequested while starting
        code = 0
    except Exception:  # a crash is a non-zero exit, with its traceback
        traceback.print_exc()
        code = 1
    finally:
        stop.hold()  # the clean-up runs to its end, whatever arrives now
        tear_down(executor, nodes)
        if rclpy.ok():
            rclpy.shutdown()
        if latency_fd is not None:
            os.close(latency_fd)  # the request ends with it
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
    return code


def exit_process(code: int) -> NoReturn:
    """End a node process with ``code`` once run_node has cleaned up, skipping the
    interpreter's own teardown: after a long run that takes seconds (measured: 5 s after 90 s
    of lockstep on a loaded 2-core machine, 17 s after 150 s; 0.1 s without it), which made a
    stopped node outlive the grace its parent gives it before SIGKILL."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)

