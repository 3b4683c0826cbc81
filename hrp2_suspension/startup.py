"""Start-up readiness of the node graph: what the bridge's first step waits for, and the words
for what is still missing. ROS-free: the bridge hands in what the ROS graph shows
(:class:`GraphView`) and acts on the :class:`Verdict`.

The bridge is the gate. It owns the robot's time: until its first step no clock runs, no
sensor sample exists and every other node is idle, so the robot stands (MuJoCo is not stepped)
whatever order the nodes come up in. Before that step it looks at the graph every 50 ms and
starts once, for a settling second (:data:`SETTLE_S`), every node of another process is
discovered with the readers and writers the run needs from it (:func:`graph_needs`), and the
servo's law has been heard from a servo apart (its first message: the servo is spinning, not
just discovered). Meanwhile it logs once a second (:data:`REPORT_S`) which nodes, and which of
their topics, it waits for; after ``startup_timeout`` it gives up with an error naming them
(:data:`EXIT_TIMEOUT`) and takes no step. A node whose readers or writers have the other mode's
reliability (``mode`` lockstep beside realtime: they would never match) is an error at once,
naming the node (:data:`EXIT_MODE`). docs/architecture.md ("Start-up") says why this gate and
not a lifecycle manager.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from .params.table import NODES
from .wire import topics
from .wire.topics import normalize_topic

BRIDGE = "mujoco_bridge"
GRAPH_NODES: tuple[str, ...] = NODES
"""The five nodes of the graph (``params.table.NODES``)."""

SETTLE_S = 1.0  # everything found this long before the first step: every pair matches, not ours
REPORT_S = 1.0  # a line of what is missing this often while waiting
EXIT_TIMEOUT = 1  # the bridge's exit code when a node never came up
EXIT_MODE = 2  # ... when a node runs the other mode
# realtime: a watchdog on a node's silence guards it from that node's ARM_AFTER-th message on
# (0.1 s of a 5 ms stream). The first ticks of a cold process are slow (first deliveries on
# each path, first log lines); counted from the first message, a stabilizer's 25 ms gap at
# 5-30 ms started the servo's stop, whose work silenced the servo past the bridge's 50 ms
# watchdog: a damped hold and a servo judgement at 0.055 s in a robot still standing
ARM_AFTER = 20

# the two 5 ms nodes of one process share one subscription per sensor stream (compose.link)
_SENSOR_SHARERS = frozenset({"motion_suspension", "stabilizer"})


@dataclass(frozen=True)
class Link:
    """``producer`` sends ``topics`` to ``consumer``: by a call when both share a process
    (nodes/compose.py), on the topics otherwise."""

    producer: str
    topics: tuple[str, ...]
    consumer: str


# what a walking run needs to flow between the nodes (security.NODE_IO has every topic each
# node may use; these are the ones the first tick cannot do without)
LINKS: tuple[Link, ...] = (
    # the nodes take the sensors a tick at a time (wire.bundle); their stream subscriptions
    # are made with the bundle's
    Link(BRIDGE, (topics.SENSOR_BUNDLE,), "motion_suspension"),
    Link(BRIDGE, (topics.SENSOR_BUNDLE,), "stabilizer"),
    Link(BRIDGE, (topics.SENSOR_BUNDLE,), "joint_servo"),
    Link(BRIDGE, (topics.CLOCK,), "pattern_generator"),
    # the references a tick at a time (wire.reference_tick); the parts' subscriptions too
    Link("pattern_generator", (topics.PATTERN_TICK,), "motion_suspension"),
    Link("motion_suspension", (topics.SUSPENSION_TICK,), "stabilizer"),
    Link("motion_suspension", (topics.STATUS, topics.SUSPENSION_TICK), BRIDGE),
    Link("stabilizer", (topics.JOINT_COMMAND,), "joint_servo"),
    Link("joint_servo", (topics.SERVO_SETPOINT, topics.SERVO_LAW), BRIDGE),
    Link("joint_servo", (topics.SERVO_ERROR,), "motion_suspension"),
)


@dataclass(frozen=True)
class Need:
    """One thing the first step waits for.

    ``kind``: ``node`` (``node`` discovered), ``reader`` / ``writer`` (an endpoint on ``topic``
    of one of the nodes ``by``), ``heard`` (a message on ``topic`` received from ``node``),
    ``extra`` (``count`` readers on ``topic`` of nodes outside the graph: a recorder).
    """

    node: str
    kind: str
    topic: str = ""
    by: frozenset[str] = field(default_factory=frozenset)
    count: int = 1

    def words(self) -> str:
        """What is missing, for the log line."""
        if self.kind == "node":
            return "not discovered"
        if self.kind == "heard":
            return f"nothing heard on {self.topic}"
        if self.kind == "extra":
            return f"{self.count} reader(s) of {self.topic}"
        return f"no {self.kind} of {self.topic}"


@dataclass(frozen=True)
class Endpoint:
    """A reader or writer the graph shows: its node's name and whether it is reliable."""

    node: str
    reliable: bool


@dataclass(frozen=True)
class GraphView:
    """What the bridge sees: node names, the endpoints of the topics asked for
    (:meth:`StartupWait.lookups`), and the topics it has heard from a node apart."""

    nodes: frozenset[str]
    readers: Mapping[str, tuple[Endpoint, ...]]
    writers: Mapping[str, tuple[Endpoint, ...]]
    heard: frozenset[str] = frozenset()


@dataclass(frozen=True)
class Verdict:
    """One look's outcome: ``start`` the run; ``info`` to log; ``error`` (then exit with
    ``exit_code``, no step taken)."""

    start: bool = False
    info: str | None = None
    error: str | None = None
    exit_code: int = 0


def process_groups(layout: str) -> list[frozenset[str]]:
    """The processes of the parameter ``process_layout`` ('a+b c', node names): each a set of
    nodes; empty: one process per node. ValueError for an unknown or repeated node."""
    groups = [frozenset(g.split("+")) for g in layout.split()]
    if not groups:
        return [frozenset({n}) for n in GRAPH_NODES]
    named = [n for g in layout.split() for n in g.split("+")]
    unknown = sorted(set(named) - set(GRAPH_NODES))
    if unknown:
        raise ValueError(f"unknown node(s) {unknown}; the graph's are {list(GRAPH_NODES)}")
    repeated = sorted({n for n in named if named.count(n) > 1})
    if repeated:
        raise ValueError(f"node(s) {repeated} in more than one process")
    rest = [frozenset({n}) for n in GRAPH_NODES if n not in named]
    return groups + rest


def graph_needs(layout: str, beside: Iterable[str] = (), extra: int = 0) -> tuple[Need, ...]:
    """What the bridge's first step waits for, in the process layout ``layout`` with the nodes
    ``beside`` it (linked to it by calls, as nodes/compose.py does) and ``extra`` listeners
    outside the graph (a recorder: a reader of every recorded topic)."""
    groups = process_groups(layout)
    own = set(beside) | {BRIDGE}
    for g in groups:
        if BRIDGE in g:
            own |= g
    process = {n: (frozenset(own) if n in own else next(g for g in groups if n in g))
               for n in GRAPH_NODES}
    needs: list[Need] = [Need(n, "node") for n in GRAPH_NODES if n not in own]
    for link in LINKS:
        p, c = link.producer, link.consumer
        if process[p] == process[c]:
            continue  # by a call
        if link.topics == (topics.CLOCK,) and ({"motion_suspension", BRIDGE} & process[c]):
            continue  # the pattern generator keeps time by its neighbour's samples or steps
        for topic in link.topics:
            if c not in own:
                sharers = process[c] & _SENSOR_SHARERS if topic == topics.SENSOR_BUNDLE else set()
                # one need for a shared subscription, named after the first of its nodes
                who = min(sharers, key=GRAPH_NODES.index) if sharers else c
                needs.append(Need(who, "reader", topic, frozenset(sharers or {c})))
            if p not in own:
                needs.append(Need(p, "writer", topic, frozenset({p})))
    if "joint_servo" not in own:
        needs.append(Need("joint_servo", "heard", topics.SERVO_LAW))
    if extra:
        published = {t for io in _published() for t in io}
        needs += [Need("recorder", "extra", t, count=extra)
                  for t in topics.TOPIC_TYPES if t in published]
    unique: dict[tuple, Need] = {}
    for need in needs:
        unique.setdefault((need.node, need.kind, need.topic, need.by), need)
    return tuple(unique.values())


def _published() -> list[tuple[str, ...]]:
    from .security import NODE_IO  # the graph's topic contract

    return [NODE_IO[n].publish for n in GRAPH_NODES]


def readers_wanted(needs: Iterable[Need]) -> dict[str, int]:
    """Topic -> the readers in other processes the first step waits for (for tools and tests
    that count them)."""
    wanted: dict[str, int] = {}
    for need in needs:
        if need.kind in ("reader", "extra"):
            wanted[need.topic] = wanted.get(need.topic, 0) + need.count
    return wanted


def _met(need: Need, view: GraphView) -> bool:
    if need.kind == "node":
        return need.node in view.nodes
    if need.kind == "heard":
        return need.topic in view.heard
    if need.kind == "extra":
        outside = [e for e in view.readers.get(need.topic, ()) if e.node not in GRAPH_NODES]
        return len(outside) >= need.count
    found = (view.readers if need.kind == "reader" else view.writers).get(need.topic, ())
    return any(e.node in need.by for e in found)


def mode_conflicts(needs: Iterable[Need], view: GraphView, mode: str,
                   realtime_streams: frozenset[str]) -> list[str]:
    """The nodes whose endpoints on a realtime stream have the other mode's reliability
    (best-effort in realtime, reliable in lockstep), each as 'node (reader of topic)'. A node's
    readers of a topic are judged together: with ``use_sim_time`` rclpy adds a best-effort
    /clock reader of its own beside a lockstep node's reliable one."""
    realtime = mode == "realtime"
    out: list[str] = []
    for need in needs:
        if need.kind not in ("reader", "writer") or normalize_topic(need.topic) not in \
                realtime_streams:
            continue
        found = (view.readers if need.kind == "reader" else view.writers).get(need.topic, ())
        for node in sorted({e.node for e in found if e.node in need.by}):
            reliable = [e.reliable for e in found if e.node == node]
            # realtime: any reliable endpoint is a lockstep node's; lockstep: a reader with no
            # reliable endpoint, or any best-effort writer, is a realtime node's
            wrong = (any(reliable) if realtime else
                     not any(reliable) if need.kind == "reader" else not all(reliable))
            text = f"{node} ({need.kind} of {need.topic})"
            if wrong and text not in out:
                out.append(text)
    return out


def describe(missing: Iterable[Need]) -> str:
    """'node: what, what; node: what' for the needs not met, by node in graph order."""
    by_node: dict[str, list[str]] = {}
    for need in missing:
        by_node.setdefault(need.node, []).append(need.words())
    order = [*GRAPH_NODES, "recorder"]
    return "; ".join(f"{n}: {', '.join(by_node[n])}"
                     for n in sorted(by_node, key=lambda n: order.index(n)
                                     if n in order else len(order)))


class StartupWait:
    """The bridge's wait for the graph: :meth:`update` once per look, on a steady clock.

    ``needs`` from :func:`graph_needs`; ``timeout_s`` the parameter ``startup_timeout`` (wall
    seconds from the first look); ``mode`` the bridge's; ``realtime_streams`` the topics that
    are best-effort in realtime (``wire.qos.REALTIME_STREAMS``).
    """

    def __init__(self, needs: tuple[Need, ...], timeout_s: float, mode: str,
                 realtime_streams: frozenset[str], settle_s: float = SETTLE_S,
                 report_s: float = REPORT_S) -> None:
        if not timeout_s > 0.0:
            raise ValueError(f"startup timeout must be > 0 s, got {timeout_s}")
        self.needs = needs
        self.timeout_s = timeout_s
        self.mode = mode
        self.realtime_streams = realtime_streams
        self.settle_s = settle_s
        self.report_s = report_s
        self.t0: float | None = None  # the first look
        self.ready_since: float | None = None
        self.last_report: float | None = None
        self.missing: tuple[Need, ...] = needs

    def lookups(self) -> tuple[frozenset[str], frozenset[str]]:
        """(topics whose readers, topics whose writers) the view must hold."""
        readers = frozenset(n.topic for n in self.needs if n.kind in ("reader", "extra"))
        writers = frozenset(n.topic for n in self.needs if n.kind == "writer")
        return readers, writers

    def waiting_for(self) -> list[str]:
        """The nodes still missing something (graph order)."""
        names = {n.node for n in self.missing}
        return [n for n in (*GRAPH_NODES, "recorder") if n in names]

    def update(self, view: GraphView, now: float) -> Verdict:
        """One look at the graph at ``now`` (steady seconds)."""
        if self.t0 is None:
            self.t0 = self.last_report = now
        conflicts = mode_conflicts(self.needs, view, self.mode, self.realtime_streams)
        if conflicts:
            other = "lockstep" if self.mode == "realtime" else "realtime"
            return Verdict(error=(
                f"start-up: {', '.join(conflicts)} run(s) mode {other} but this bridge runs "
                f"{self.mode}: their streams would never match; start every node with "
                f"-p mode:={self.mode}"), exit_code=EXIT_MODE)
        self.missing = tuple(n for n in self.needs if not _met(n, view))
        waited = now - self.t0
        if self.missing:
            self.ready_since = None
            if waited >= self.timeout_s:
                return Verdict(error=(
                    f"start-up: gave up after {waited:.1f} s (startup_timeout "
                    f"{self.timeout_s:g} s), no step taken; still waiting for "
                    f"{', '.join(self.waiting_for())}: {describe(self.missing)}"),
                    exit_code=EXIT_TIMEOUT)
            assert self.last_report is not None
            if now - self.last_report >= self.report_s:
                self.last_report = now
                return Verdict(info=(f"waiting {waited:.0f} s (of {self.timeout_s:g}) for "
                                     f"{', '.join(self.waiting_for())}: "
                                     f"{describe(self.missing)}"))
            return Verdict()
        if self.ready_since is None:
            self.ready_since = now
            return Verdict(info="start-up: every node is up; starting in "
                                f"{self.settle_s:g} s" if self.needs else None)
        if now - self.ready_since >= self.settle_s:
            return Verdict(start=True)
        return Verdict()
