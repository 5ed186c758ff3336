"""Record and replay rosbag2 bags with no ROS 2 install beyond the pip wheels.

There are no pip wheels of rosbag2 or ros2cli (STACK.md), so the file format is
`rosbags <https://gitlab.com/ternaris/rosbags>`_'s (rosbag2 version 9, MCAP or sqlite3, the
files ``ros2 bag info/play`` read) and the wire is rclpy's: the recorder subscribes with
``raw=True`` and stores the CDR bytes as they arrived, the player publishes those bytes
unchanged (rclpy's ``Publisher.publish(bytes)``), so nothing is deserialised on the way.

Timestamps are receive times on the recorder's wall clock, as ``ros2 bag record`` stores
them; replay keeps their spacing (scaled by ``rate``). Record ``/clock`` with the rest and
run the nodes with ``use_sim_time: true``: the replayed clock and the messages' own header
stamps then agree, and the learner's durations (taken from stamps) are those of the live
run.
"""

import contextlib
import importlib
import os
import re
import signal
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from . import qos

DEFAULT_TOPICS = ('/camera/image_raw', '/camera/camera_info', '/ir_bump', '/odom',
                  '/cmd_vel', '/clock')
STORAGES = ('mcap', 'sqlite3')


class BagError(ValueError):
    """A bag cannot be written or read as asked."""


# a bag names the types of its topics; only message packages are imported for them, never
# whatever module a (possibly hostile) bag file names
_MESSAGE_PACKAGE = re.compile(r'^[a-z][a-z0-9_]*_(msgs|interfaces)$')
_KNOWN_PACKAGES = {'rosgraph_msgs', 'builtin_interfaces', 'rcl_interfaces', 'std_msgs'}
_NAME = re.compile(r'^[A-Z][A-Za-z0-9]*$')


def message_class(msgtype: str):
    """The rclpy message class of ``'pkg/msg/Name'`` (or ``'pkg/Name'``), from a message
    package (``*_msgs``, ``*_interfaces``) only."""
    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not _NAME.match(parts[2]) or not (
            parts[0] in _KNOWN_PACKAGES or _MESSAGE_PACKAGE.match(parts[0])):
        raise BagError(f'not a ROS 2 message type: {msgtype!r}')
    try:
        cls = getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise BagError(f'message type {msgtype} is not installed here') from None
    if not hasattr(type(cls), '__import_type_support__'):
        raise BagError(f'{msgtype} is not a ROS 2 message class')
    return cls


def _absolute(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def _publisher_qos(topic: str):
    if topic == '/clock':
        return qos.CLOCK_PUB
    if topic.endswith('image_raw') or topic.endswith('image'):
        return qos.IMAGE_PUB
    return qos.SENSOR_PUB


def _subscriber_qos(topic: str):
    return qos.COMMAND if topic.endswith('cmd_vel') else qos.SENSOR_SUB


class _Stop:
    """A stop request that a signal handler may set.

    Not a ``threading.Event``: its ``set()`` takes a plain lock, and a handler that runs
    while the main thread is inside ``wait()`` holding that lock deadlocks the process (a
    replay hung on SIGTERM now and then). Setting a bool is safe; ``wait`` sleeps in short
    steps, which a signal interrupts."""

    STEP = 0.02

    def __init__(self):
        self._set = False

    def set(self, *_):
        self._set = True

    def is_set(self) -> bool:
        return self._set

    def wait(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not self._set:
            left = end - time.monotonic()
            if left <= 0:
                break
            time.sleep(min(self.STEP, left))
        return self._set


@contextlib.contextmanager
def _ros(context):
    """A context (ours, unless given) and a stop request set by SIGINT or SIGTERM, so
    Ctrl-C or a kill ends a recording or a replay cleanly, with the bag closed."""
    stop = _Stop()
    own = context is None
    previous = {}
    if own:
        context = rclpy.Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, stop.set)
    try:
        yield context, stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if own:
            rclpy.try_shutdown(context=context)


def record(out: str, topics=DEFAULT_TOPICS, duration: float = 10.0, storage: str = 'mcap',
           discovery_timeout: float = 10.0, context=None, log=print) -> dict:
    """Record ``topics`` for ``duration`` wall seconds into a new bag directory ``out``.

    Waits up to ``discovery_timeout`` s for each topic to be advertised (its type comes
    from the graph) and published (the bag keeps the publishers' QoS for ``ros2 bag
    play``); topics never seen are reported, not fatal, unless none is seen.
    Returns ``{topic: messages}``. SIGINT or SIGTERM ends the recording early and keeps
    the bag, closed and readable.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    if storage not in STORAGES:
        raise BagError(f'storage must be one of {list(STORAGES)}, got {storage!r}')
    if not duration > 0:
        raise BagError(f'duration must be positive, got {duration}')
    if os.path.exists(out):
        raise BagError(f'{out} exists; a bag is never overwritten')
    topics = [_absolute(t) for t in topics]
    typestore = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(out, version=9, storage_plugin=StoragePlugin[storage.upper()])
    counts = {}
    with _ros(context) as (context, stop):
        node = Node('smc_bag_recorder', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            types = {}
            deadline = time.monotonic() + discovery_timeout
            # a topic is in the graph as soon as anything subscribes to it (the simulator's
            # cmd_vel), before its publisher is discovered; the bag needs the publishers'
            # QoS, so wait for a publisher on each topic too
            while time.monotonic() < deadline and not stop.is_set() and (
                    len(types) < len(topics) or
                    any(node.count_publishers(t) == 0 for t in types)):
                executor.spin_once(timeout_sec=0.1)
                advertised = dict(node.get_topic_names_and_types())
                types.update({t: advertised[t][0] for t in topics if advertised.get(t)})
            missing = [t for t in topics if t not in types]
            if len(missing) == len(topics):
                raise BagError(f'none of {topics} was advertised within {discovery_timeout} '
                               f's (ROS_DOMAIN_ID {os.environ.get("ROS_DOMAIN_ID", "0")})')
            if missing:
                log(f'not recording {missing}: never advertised')
            silent = sorted(t for t in types if node.count_publishers(t) == 0)
            if silent:
                log(f'no publisher yet on {silent}: recorded if one comes, without its QoS')
            writer.open()
            for topic, msgtype in types.items():
                if msgtype not in typestore.types:
                    log(f'not recording {topic}: type {msgtype} unknown to the bag typestore')
                    continue
                conn = writer.add_connection(topic, msgtype, typestore=typestore,
                                             offered_qos_profiles=_offered_qos(node, topic))
                counts[topic] = 0

                def write(data, conn=conn, topic=topic):
                    writer.write(conn, time.time_ns(), data)
                    counts[topic] += 1
                node.create_subscription(message_class(msgtype), topic, write,
                                         _subscriber_qos(topic), raw=True)
            log(f'recording {sorted(counts)} for {duration} s into {out}')
            end = time.monotonic() + duration
            while time.monotonic() < end and not stop.is_set():
                executor.spin_once(timeout_sec=0.05)
            if stop.is_set():
                log('interrupted: bag closed with what was recorded')
        finally:
            if writer.storage is not None:
                writer.close()
                _mark_distro(out)
            node.destroy_node()
            executor.shutdown()
    return counts


def _offered_qos(node, topic) -> list:
    """The QoS the topic's publishers offer, as rosbag2 records them (``ros2 bag play``
    reads them to choose its own publishers' QoS)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def t(duration):
        sec, nsec = divmod(int(duration.nanoseconds), 10 ** 9)
        return QosTime(sec, nsec)

    def enum(cls, value):
        try:
            return cls(int(value))
        except ValueError:
            return cls.UNKNOWN
    out = []
    for info in node.get_publishers_info_by_topic(topic):
        q = info.qos_profile
        out.append(Qos(enum(QosHistory, q.history), int(q.depth),
                       enum(QosReliability, q.reliability),
                       enum(QosDurability, q.durability), t(q.deadline), t(q.lifespan),
                       enum(QosLiveliness, q.liveliness), t(q.liveliness_lease_duration),
                       bool(q.avoid_ros_namespace_conventions)))
    return out


def _mark_distro(out):
    """metadata.yaml names the distribution the messages are from (rosbags writes its own
    name there)."""
    path = os.path.join(out, 'metadata.yaml')
    if os.path.exists(path):
        with open(path) as f:
            text = f.read()
        with open(path, 'w') as f:
            f.write(text.replace('ros_distro: rosbags', 'ros_distro: jazzy'))


STORAGE_FILES = ('.mcap', '.db3')


def bag_source(bag: str) -> str:
    """What to open for ``bag``: a rosbag2 directory (with ``metadata.yaml``), a bare storage
    file (``.mcap``, ``.db3``, as any writer leaves them), or a folder holding exactly one
    storage file and no ``metadata.yaml``."""
    if os.path.isfile(bag):
        if not bag.endswith(STORAGE_FILES):
            raise BagError(f'{bag} is a file but not a bag ({" or ".join(STORAGE_FILES)})')
        return bag
    if not os.path.isdir(bag):
        raise BagError(f'{bag} is not a bag directory or a bag file')
    if os.path.exists(os.path.join(bag, 'metadata.yaml')):
        return bag
    files = sorted(f for f in os.listdir(bag) if f.endswith(STORAGE_FILES))
    if len(files) != 1:
        raise BagError(f'{bag} has no metadata.yaml and {len(files)} storage files '
                       f'({", ".join(files) or "none"}); give the bag file itself')
    return os.path.join(bag, files[0])


def read(bag: str, topics=None):
    """``(topic, msgtype, timestamp_ns, cdr_bytes)`` in time order (all topics if None)."""
    from rosbags.rosbag2 import Reader

    source = bag_source(bag)
    try:
        reader = Reader(source)
        reader.open()
    except Exception as exc:        # rosbags raises its own errors for bad metadata/storage
        raise BagError(f'{bag} cannot be read as a rosbag2 bag: {exc}') from None
    try:
        wanted = None if topics is None else {_absolute(t) for t in topics}
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if wanted is not None:
            absent = sorted(wanted - {c.topic for c in conns})
            if absent:
                raise BagError(f'{bag} has no topic(s) {absent}; it has '
                               f'{sorted(c.topic for c in reader.connections)}')
        for conn, stamp, data in reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, stamp, bytes(data)
    finally:
        reader.close()


def play(bag: str, topics=None, rate: float = 1.0, remap=None, subscriber_timeout: float = 10.0,
         context=None, log=print) -> dict:
    """Publish a bag's messages with their recorded spacing divided by ``rate``.

    ``remap`` maps bag topic names to the names to publish on. Waits up to
    ``subscriber_timeout`` s for something to subscribe to any of the topics first, so the
    start of the bag is not played to nobody. Returns ``{topic: messages published}``.
    """
    if not (rate > 0 and rate < 1000):
        raise BagError(f'rate must be in (0, 1000), got {rate}')
    remap = {_absolute(k): _absolute(v) for k, v in (remap or {}).items()}
    messages = list(read(bag, topics))
    if not messages:
        raise BagError(f'{bag} holds no messages on {topics or "any topic"}')
    counts = {}
    with _ros(context) as (context, stop):
        node = Node('smc_bag_player', context=context)
        try:
            pubs = {}
            for topic, msgtype, _, _ in messages:
                if topic not in pubs:
                    name = remap.get(topic, topic)
                    pubs[topic] = node.create_publisher(message_class(msgtype), name,
                                                        _publisher_qos(name))
                    counts[topic] = 0
            deadline = time.monotonic() + subscriber_timeout
            while time.monotonic() < deadline and not stop.is_set() and \
                    not any(p.get_subscription_count() for p in pubs.values()):
                time.sleep(0.05)
            stop.wait(0.5)                   # let the other subscriptions match too
            span = (messages[-1][2] - messages[0][2]) / 1e9
            log(f'playing {len(messages)} messages, {span:.1f} s of bag at rate {rate}')
            t_bag0, t_wall0 = messages[0][2], time.monotonic()
            for topic, _, stamp, data in messages:
                wait = t_wall0 + (stamp - t_bag0) / 1e9 / rate - time.monotonic()
                if (wait > 0 and stop.wait(wait)) or stop.is_set():
                    log('interrupted')
                    break
                pubs[topic].publish(data)
                counts[topic] += 1
            time.sleep(0.2)                  # let the last messages leave
        finally:
            node.destroy_node()
    return counts
