"""MCAP bags: writer/reader round trip, independent reading with rosbags, bad files, record/replay.

Message bytes are the ones a raw subscription receives (a typed publisher's wire bytes), exactly
what the recorder stores; ``serialize_message`` output carries trailing/uninitialised padding that
rosbags rejects (checked below).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from hrp2_suspension.bags.mcap_io import (
    DELIMITER,
    BagError,
    BagReader,
    BagWriter,
    get_message_class,
    message_definition,
    require_topics,
    share_directory,
)
from hrp2_suspension.wire import topics as T

N_PER_TOPIC = 4


def sample(msgtype: str, i: int) -> Any:
    """A filled message of ``msgtype`` (index ``i`` varies the content)."""
    msg = get_message_class(msgtype)()
    if hasattr(msg, 'header'):
        msg.header.stamp.sec = i
        msg.header.stamp.nanosec = 1000 * i + 7
        msg.header.frame_id = f'frame{i}' * (i % 3)
    name = msgtype.split('/')[-1]
    if name == 'Clock':
        msg.clock.sec, msg.clock.nanosec = i, 500
    elif name == 'JointState':
        msg.name = [f'j{k}' for k in range(i % 4)]
        msg.position = [0.1 * k for k in range(i % 4)]
        msg.velocity = [0.2 * k for k in range(i % 4)] if i % 2 else []
        msg.effort = [float(k) for k in range(i % 4)]
    elif name == 'Imu':
        msg.angular_velocity.x = 0.5 * i
        msg.linear_acceleration.z = 9.81
        msg.orientation_covariance[0] = -1.0
    elif name == 'WrenchStamped':
        msg.wrench.force.z = 300.0 + i
        msg.wrench.torque.y = -1.5 * i
    elif name == 'PointStamped':
        msg.point.x, msg.point.y = 0.01 * i, -0.02 * i
    elif name == 'PoseArray':
        from geometry_msgs.msg import Pose

        msg.poses = [Pose() for _ in range(i % 6)]
        for k, pose in enumerate(msg.poses):
            pose.position.x = float(k)
            pose.orientation.w = 1.0
    elif name == 'Header':
        msg.frame_id = ('standing', 'double', 'right_support', 'left_support')[i % 4]
    elif name == 'DiagnosticArray':
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        st = DiagnosticStatus(level=bytes([i % 3]), name='motion_suspension', message=f'm{i}')
        st.values = [KeyValue(key=f'k{k}', value=str(k)) for k in range(i % 3)]
        msg.status = [st] * (i % 2)
    elif name == 'String':
        msg.data = 'operator stop' * (i % 2)
    return msg


class RosContext:
    """A fresh rclpy context with an executor spinning in a thread. What the thread raises
    (a callback's exception) reaches the test: :meth:`close` raises it."""

    def __init__(self) -> None:
        """Init the context and start spinning."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.error: BaseException | None = None
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._closing.is_set():
                self.executor.spin_once(timeout_sec=0.02)
        except BaseException as exc:  # noqa: BLE001 - kept for close() to raise in the test
            self.error = exc

    def node(self, name: str) -> Node:
        """Create a node on this context and add it to the executor."""
        node = rclpy.create_node(name, context=self.context)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        """Stop spinning, then shut down (the thread ends before the context does: nothing it
        raises is the shutdown's); raise what the thread raised."""
        self._closing.set()
        self._thread.join(timeout=5.0)
        alive = self._thread.is_alive()
        self.executor.shutdown(timeout_sec=1.0)
        rclpy.shutdown(context=self.context)
        if self.error is not None:
            raise AssertionError(f"the executor thread raised {self.error!r}") from self.error
        assert not alive, "the executor thread did not end"


@pytest.fixture
def ros() -> Iterator[RosContext]:
    """A fresh rclpy context per test."""
    ctx = RosContext()
    try:
        yield ctx
    finally:
        ctx.close()


def wait_for(pred: Any, timeout: float = 10.0) -> bool:
    """Poll ``pred`` until true or timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return bool(pred())


def wire_bytes(ros: RosContext, msgs_by_type: dict[str, list[Any]]) -> dict[str, list[bytes]]:
    """Publish each message with a typed publisher and collect the raw bytes a subscriber gets."""
    node = ros.node('wire')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    got: dict[str, list[bytes]] = {t: [] for t in msgs_by_type}
    pubs = {}
    for k, msgtype in enumerate(msgs_by_type):
        cls = get_message_class(msgtype)
        node.create_subscription(cls, f'wire{k}', got[msgtype].append, qos, raw=True)
        pubs[msgtype] = node.create_publisher(cls, f'wire{k}', qos)
    assert wait_for(lambda: all(p.get_subscription_count() for p in pubs.values()))
    for msgtype, msgs in msgs_by_type.items():
        for m in msgs:
            pubs[msgtype].publish(m)
    assert wait_for(lambda: all(len(got[t]) == len(m) for t, m in msgs_by_type.items()))
    return got


@pytest.fixture
def full_bag(tmp_path: Path, ros: RosContext) -> tuple[Path, dict[str, list[Any]]]:
    """A bag with N_PER_TOPIC wire-serialized messages on every topic of the graph."""
    types = sorted(set(T.TOPIC_TYPES.values()))
    msgs = {t: [sample(t, i) for i in range(N_PER_TOPIC)] for t in types}
    raw = wire_bytes(ros, msgs)
    path = tmp_path / 'full.mcap'
    expected: dict[str, list[Any]] = {}
    with BagWriter(path) as bag:
        for topic, msgtype in T.TOPIC_TYPES.items():
            bag.add_topic(topic, msgtype)
        for i in range(N_PER_TOPIC):
            for j, (topic, msgtype) in enumerate(T.TOPIC_TYPES.items()):
                bag.write(topic, 1_000_000 * i + j, raw[msgtype][i])
                expected.setdefault('/' + topic.lstrip('/'), []).append(msgs[msgtype][i])
    return path, expected


def test_definition_like_rosbag2() -> None:
    text = message_definition('sensor_msgs/msg/JointState')
    main = (share_directory('sensor_msgs') / 'msg' / 'JointState.msg').read_text()
    assert text.startswith(main)
    parts = text.split('\n' + DELIMITER + '\n')
    assert [p.splitlines()[0] for p in parts[1:]] == [
        'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time'
    ]
    imu = message_definition('sensor_msgs/msg/Imu')
    names = [line for line in imu.splitlines() if line.startswith('MSG: ')]
    assert len(names) == len(set(names))
    assert 'MSG: geometry_msgs/Quaternion' in names


def test_write_read_round_trip(full_bag: tuple[Path, dict[str, list[Any]]]) -> None:
    path, expected = full_bag
    with BagReader(path) as bag:
        topics = bag.topics()
        assert set(topics) == {'/' + t.lstrip('/') for t in T.TOPIC_TYPES}
        for topic, msgtype in T.TOPIC_TYPES.items():
            assert topics['/' + topic.lstrip('/')] == (msgtype, N_PER_TOPIC)
        assert bag.start_ns == 0
        assert bag.end_ns == 1_000_000 * (N_PER_TOPIC - 1) + len(T.TOPIC_TYPES) - 1
        seen: dict[str, list[Any]] = {}
        last = -1
        for topic, msgtype, t_ns, data in bag.messages():
            assert t_ns >= last
            last = t_ns
            assert msgtype == topics[topic][0]
            seen.setdefault(topic, []).append(bag.decode(msgtype, data))
        assert seen == expected
        sub = list(bag.messages(topics=['zmp', '/clock'], start_ns=2_000_000))
        assert [m[0] for m in sub] == ['/clock', '/zmp'] * (N_PER_TOPIC - 2)
        require_topics(bag, ['joint_states', '/clock', T.STATUS])


def test_rosbags_reads_every_message(full_bag: tuple[Path, dict[str, list[Any]]]) -> None:
    from rosbags.highlevel import AnyReader

    path, expected = full_bag
    n = 0
    # rosbags >= 0.10 reads a bare .mcap file (no metadata.yaml needed)
    with AnyReader([path]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            '/' + t.lstrip('/'): m for t, m in T.TOPIC_TYPES.items()
        }
        for connection, _t, rawdata in reader.messages():
            msg = reader.deserialize(rawdata, connection.msgtype)
            n += 1
            if connection.msgtype == 'sensor_msgs/msg/JointState':
                assert list(msg.name) in ([], ['j0'], ['j0', 'j1'], ['j0', 'j1', 'j2'])
    assert n == N_PER_TOPIC * len(T.TOPIC_TYPES) == sum(len(v) for v in expected.values())


def test_serialize_message_padding_is_rejected_by_rosbags(tmp_path: Path) -> None:
    """Why the recorder stores wire bytes: rclpy's serialize_message pads beyond CDR's 3 bytes."""
    from rosbags.highlevel import AnyReader
    from sensor_msgs.msg import JointState

    path = tmp_path / 'padded.mcap'
    with BagWriter(path) as bag:
        bag.add_topic('joint_states', 'sensor_msgs/msg/JointState')
        bag.write('joint_states', 1, serialize_message(JointState()))
    with BagReader(path) as ours:  # rclpy itself reads it back
        (_, msgtype, _, data), = ours.messages()
        assert ours.decode(msgtype, data) == JointState()
    with AnyReader([path]) as reader:
        (connection, _, rawdata), = reader.messages()
        with pytest.raises(Exception, match='size mismatch'):
            reader.deserialize(rawdata, connection.msgtype)


def _good_bag(path: Path) -> Path:
    from std_msgs.msg import Header

    with BagWriter(path) as bag:
        bag.add_topic('pattern/phase', 'std_msgs/msg/Header')
        for i in range(200):
            bag.write('pattern/phase', i, serialize_message(Header(frame_id=f'{i}' * 40)))
    return path


def test_bad_files_name_file_and_problem(tmp_path: Path) -> None:
    good = _good_bag(tmp_path / 'good.mcap')
    data = good.read_bytes()
    cases = {
        'missing.mcap': None,
        'empty.mcap': b'',
        'text.mcap': b'this is not an mcap file\n' * 10,
        'truncated.mcap': data[: len(data) // 2],
        'truncated_tail.mcap': data[:-20],
        'corrupt.mcap': data[:200] + bytes(b ^ 0x5A for b in data[200:260]) + data[260:],
        'zeroed.mcap': data[: len(data) // 3] + bytes(8) + data[len(data) // 3 + 8:],
    }
    problems = {
        'missing.mcap': 'no such bag file',
        'empty.mcap': 'empty file',
        'text.mcap': 'not an MCAP',
        'truncated.mcap': 'truncated or corrupt',
        'truncated_tail.mcap': 'truncated or corrupt',
        'corrupt.mcap': 'corrupt',
        'zeroed.mcap': 'corrupt',
    }
    for name, content in cases.items():
        path = tmp_path / name
        if content is not None:
            path.write_bytes(content)
        with pytest.raises(BagError) as err:
            BagReader(path)
        assert str(path) in str(err.value), name
        assert problems[name] in str(err.value), (name, str(err.value))


def test_a_damaged_message_index_is_refused(tmp_path: Path) -> None:
    """Message index records carry no CRC and reading by the chunks never looks at them; a
    reader that seeks by them would get garbage, so opening checks each entry."""
    import struct

    good = _good_bag(tmp_path / 'good.mcap')
    data = bytearray(good.read_bytes())
    pos = 8  # after the magic: records are opcode (1 byte), length (uint64), body
    while data[pos] != 0x07:  # MessageIndex
        pos += 9 + struct.unpack_from('<Q', data, pos + 1)[0]
    # body: channel id (uint16), entries' byte length (uint32), then (log time, offset) pairs
    data[pos + 9 + 6:pos + 9 + 6 + 16] = b'\xff' * 16
    bad = tmp_path / 'bad_index.mcap'
    bad.write_bytes(bytes(data))
    with pytest.raises(BagError, match='message index of channel .* points outside its chunk'):
        BagReader(bad)
    BagReader(good).close()


def _raw_mcap(path: Path, profile: str, schema: tuple[str, str, bytes], topic: str,
              encoding: str, message: bytes | None) -> Path:
    """An MCAP file written by hand (not by BagWriter): one schema (name, encoding, data), one
    channel, and one message unless ``message`` is None."""
    from mcap.writer import Writer

    with open(path, 'wb') as f:
        w = Writer(f)
        w.start(profile=profile, library='test')
        sid = w.register_schema(*schema)
        cid = w.register_channel(topic, encoding, sid)
        if message is not None:
            w.add_message(cid, 0, message, 0)
        w.finish()
    return path


def test_wrong_profile_and_encoding(tmp_path: Path) -> None:
    path = _raw_mcap(tmp_path / 'json.mcap', '', ('x', 'jsonschema', b'{}'), '/x', 'json', None)
    with pytest.raises(BagError, match='profile'):
        BagReader(path)
    _raw_mcap(path, 'ros2', ('x', 'jsonschema', b'{}'), '/x', 'json', b'{}')
    with pytest.raises(BagError, match="message encoding 'json'"):
        BagReader(path)


def test_missing_topics_and_unknown_types(tmp_path: Path) -> None:
    good = _good_bag(tmp_path / 'good.mcap')
    with BagReader(good) as bag:
        with pytest.raises(BagError) as err:
            require_topics(bag, ['pattern/phase', 'joint_states', 'imu/data_raw'])
        msg = str(err.value)
        assert str(good) in msg and '/joint_states' in msg and '/imu/data_raw' in msg
        assert 'pattern/phase,' not in msg.split('(')[0]
        with pytest.raises(BagError, match='unknown message type'):
            bag.decode('nosuch_msgs/msg/Thing', b'\x00\x01\x00\x00')
    with pytest.raises(BagError, match='unknown message type nosuch_msgs/msg/Thing'):
        BagWriter(tmp_path / 'x.mcap').add_topic('a', 'nosuch_msgs/msg/Thing')
    # a bag whose schema names a type this machine cannot import
    path = _raw_mcap(tmp_path / 'alien.mcap', 'ros2',
                     ('alien_msgs/msg/Thing', 'ros2msg', b'int32 a\n'), '/thing', 'cdr',
                     b'\x00\x01\x00\x00\x01\x00\x00\x00')
    with BagReader(path) as bag, pytest.raises(BagError) as err:
        require_topics(bag, ['thing'])
    assert str(path) in str(err.value) and 'alien_msgs/msg/Thing' in str(err.value)


def test_player_validates_before_publishing(tmp_path: Path, ros: RosContext) -> None:
    from hrp2_suspension.bags.replay import BagPlayer

    good = _good_bag(tmp_path / 'good.mcap')
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(good.read_bytes()[:-30])
    with pytest.raises(BagError, match='truncated'):
        BagPlayer(bad, context=ros.context)
    with pytest.raises(BagError, match='missing topic'):
        BagPlayer(good, topics=['zmp'], context=ros.context)
    with pytest.raises(BagError, match='rate'):
        BagPlayer(good, rate=0.0, context=ros.context)


def test_record_and_replay_round_trip(
    tmp_path: Path, ros: RosContext, capsys: pytest.CaptureFixture[str]
) -> None:
    from geometry_msgs.msg import PointStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    from hrp2_suspension.bags.recorder import BagRecorder, qos_for_topic
    from hrp2_suspension.bags.replay import BagPlayer
    from hrp2_suspension.wire.convert import suspend_event_msg
    from hrp2_suspension.wire.topics import SUSPEND_EVENTS

    n = 20
    path = tmp_path / 'rec.mcap'
    recorder = BagRecorder(
        path, {T.CLOCK: 'rosgraph_msgs/msg/Clock', T.JOINT_STATES: 'sensor_msgs/msg/JointState',
               T.ZMP: 'geometry_msgs/msg/PointStamped', SUSPEND_EVENTS: 'std_msgs/msg/Header'},
        use_sim_time=True, progress=True, context=ros.context,
    )
    ros.executor.add_node(recorder)
    src = ros.node('source')
    pubs = {
        T.CLOCK: src.create_publisher(Clock, T.CLOCK, qos_for_topic(T.CLOCK)),
        T.JOINT_STATES: src.create_publisher(JointState, T.JOINT_STATES,
                                             qos_for_topic(T.JOINT_STATES)),
        T.ZMP: src.create_publisher(PointStamped, T.ZMP, qos_for_topic(T.ZMP)),
    }
    assert wait_for(lambda: all(p.get_subscription_count() for p in pubs.values()))
    events = src.create_publisher(Header, SUSPEND_EVENTS, qos_for_topic(SUSPEND_EVENTS))
    assert wait_for(lambda: events.get_subscription_count() == 1)
    for i in range(1, n + 1):
        clock = Clock()
        clock.clock.nanosec = i * 1_000_000
        pubs[T.CLOCK].publish(clock)
        assert wait_for(lambda i=i: recorder.log_time_ns() == i * 1_000_000)
        for topic, msgtype in ((T.JOINT_STATES, 'sensor_msgs/msg/JointState'),
                               (T.ZMP, 'geometry_msgs/msg/PointStamped')):
            msg = sample(msgtype, i)
            msg.header.stamp.sec, msg.header.stamp.nanosec = 0, i * 1_000_000  # sim time
            pubs[topic].publish(msg)
        time.sleep(0.002)
    assert wait_for(lambda: recorder.message_count == 3 * n)
    # an operator request the sender received at 7 ms, heard after the 20th /clock: logged at
    # its stamp, where a replay must call the stop service, not at the recorder's latest /clock
    events.publish(suspend_event_msg(0.007, 'suspend new=True state=walking'))
    assert wait_for(lambda: recorder.message_count == 3 * n + 1)
    recorder.close()
    with BagReader(path) as bag:
        counts = {t: c for t, (_, c) in bag.topics().items()}
        assert counts == {'/clock': n, '/joint_states': n, '/zmp': n, '/' + SUSPEND_EVENTS: 1}
        assert bag.start_ns == 1_000_000 and bag.end_ns == n * 1_000_000
        times = [t for topic, _, t, _ in bag.messages() if topic == '/zmp']
        assert times == [i * 1_000_000 for i in range(1, n + 1)]
        assert [t for topic, _, t, _ in bag.messages() if topic == '/' + SUSPEND_EVENTS] == [
            7_000_000]
    assert f'[record] {path}: {3 * n + 1} messages, sim time 0.020 s' in capsys.readouterr().err
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:  # recorded wire bytes + event + QoS metadata
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        # every stream is recorded reliably (a bag missing a sample cannot be replayed)
        assert qos['/joint_states'][0].reliability.name == 'RELIABLE'
        assert qos['/zmp'][0].reliability.name == 'RELIABLE'
        assert qos['/zmp'][0].depth == 5000
        decoded = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
        assert len(decoded) == 3 * n + 1

    # replay into a fresh subscriber
    sink = ros.node('sink')
    got: dict[str, list[Any]] = {T.CLOCK: [], T.JOINT_STATES: [], T.ZMP: []}
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    volatile = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)  # a controller's
    for topic, cls in ((T.CLOCK, Clock), (T.JOINT_STATES, JointState), (T.ZMP, PointStamped)):
        sink.create_subscription(cls, topic, got[topic].append, volatile)
    player = BagPlayer(path, rate=2.0, topics=[T.JOINT_STATES, T.ZMP], context=ros.context)
    assert player.topics == ['/clock', '/joint_states', '/zmp']
    assert player.wait_for_subscribers(10.0)
    t0 = time.monotonic()
    published = player.play()
    elapsed = time.monotonic() - t0
    assert published == 3 * n
    assert elapsed >= 0.9 * (n - 1) * 1e-3 / 2.0
    assert wait_for(lambda: all(len(v) == n for v in got.values()))
    assert [m.clock.nanosec for m in got[T.CLOCK]] == [i * 1_000_000 for i in range(1, n + 1)]
    def stamped(msgtype: str, i: int) -> Any:
        msg = sample(msgtype, i)
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0, i * 1_000_000
        return msg

    assert got[T.ZMP] == [stamped('geometry_msgs/msg/PointStamped', i) for i in range(1, n + 1)]
    assert got[T.JOINT_STATES][-1] == stamped('sensor_msgs/msg/JointState', n)
    player.destroy_node()


def test_replay_synthesises_clock(tmp_path: Path, ros: RosContext) -> None:
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Header

    from hrp2_suspension.bags.replay import BagPlayer

    path = tmp_path / 'noclock.mcap'
    with BagWriter(path) as bag:
        bag.add_topic('pattern/phase', 'std_msgs/msg/Header')
        for i in range(3):
            bag.write('pattern/phase', 5_000_000 + 10_000_000 * i, serialize_message(Header()))
    sink = ros.node('sink')
    clocks: list[Clock] = []
    phases: list[Header] = []
    sink.create_subscription(Clock, '/clock', clocks.append, QoSProfile(depth=1000))
    sink.create_subscription(Header, 'pattern/phase', phases.append, QoSProfile(depth=1000))
    player = BagPlayer(path, rate=math.inf, context=ros.context, start_s=0.01)
    assert player.wait_for_subscribers(10.0)
    assert player.play() == 2 + 11  # 2 messages from 15 ms on, ticks 15..25 ms
    assert wait_for(lambda: len(clocks) == 11 and len(phases) == 2)
    assert clocks[0].clock.nanosec == 15_000_000 and clocks[-1].clock.nanosec == 25_000_000
    player.destroy_node()


def test_a_split_recording_replays_from_its_folder(tmp_path: Path, ros: RosContext) -> None:
    from geometry_msgs.msg import PointStamped
    from rosgraph_msgs.msg import Clock

    from hrp2_suspension.bags.folder import BagTarget, open_bag
    from hrp2_suspension.bags.recorder import BagRecorder, qos_for_topic
    from hrp2_suspension.bags.replay import BagPlayer

    n, folder = 20, tmp_path / 'split'
    recorder = BagRecorder(
        BagTarget(folder, max_duration_s=0.005),
        {T.CLOCK: 'rosgraph_msgs/msg/Clock', T.ZMP: 'geometry_msgs/msg/PointStamped'},
        use_sim_time=True, context=ros.context,
    )
    ros.executor.add_node(recorder)
    thin = BagRecorder(  # beside it, at most 500 messages a second per topic
        tmp_path / 'thin.mcap',
        {T.CLOCK: 'rosgraph_msgs/msg/Clock', T.ZMP: 'geometry_msgs/msg/PointStamped'},
        use_sim_time=True, max_rate_hz=500.0, context=ros.context, node_name='thin_recorder',
    )
    ros.executor.add_node(thin)
    src = ros.node('source')
    clock_pub = src.create_publisher(Clock, T.CLOCK, qos_for_topic(T.CLOCK))
    zmp_pub = src.create_publisher(PointStamped, T.ZMP, qos_for_topic(T.ZMP))
    # (a node on sim time subscribes /clock too)
    assert wait_for(lambda: clock_pub.get_subscription_count() >= 2 and
                    zmp_pub.get_subscription_count() == 2)
    for i in range(1, n + 1):
        clock = Clock()
        clock.clock.nanosec = i * 1_000_000
        clock_pub.publish(clock)
        msg = sample('geometry_msgs/msg/PointStamped', i)
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0, i * 1_000_000
        zmp_pub.publish(msg)
    assert wait_for(lambda: recorder.message_count == 2 * n)
    recorder.close()
    # 1 ms, then one of each 2 ms period from 2 ms: 11 of 20 per topic, the 9 others counted
    assert wait_for(lambda: thin.message_count + sum(thin.left_out.values()) == 2 * n)
    assert thin.message_count == 22 and thin.left_out == {'/clock': 9, '/zmp': 9}
    thin.close()
    assert recorder.path == folder
    assert len(list(folder.glob('split_*.mcap'))) == 4  # 5 ms a file
    with open_bag(folder) as bag:
        assert {t: c for t, (_, c) in bag.topics().items()} == {'/clock': n, '/zmp': n}
    sink = ros.node('sink')
    got: list[PointStamped] = []
    sink.create_subscription(PointStamped, T.ZMP, got.append,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    player = BagPlayer(folder, rate=math.inf, topics=[T.ZMP], context=ros.context)
    assert player.wait_for_subscribers(10.0)
    assert player.play() == 2 * n
    assert wait_for(lambda: len(got) == n)
    assert [m.header.stamp.nanosec for m in got] == [i * 1_000_000 for i in range(1, n + 1)]
    player.destroy_node()
