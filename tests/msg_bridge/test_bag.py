"""rosbag2 bags without ros2cli: record a live simulated run, replay it into the learner."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from smc_msg_bridge.bag import read

SMC = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), 'config', 'sim.yaml')


def smc(*args, env, cwd, timeout=90):
    return subprocess.run([SMC, *args], env=env, cwd=str(cwd), capture_output=True, text=True,
                          timeout=timeout)


def test_bad_bag_requests_are_refused_with_a_message(tmp_path):
    env = dict(os.environ)
    out = smc('bag', 'play', str(tmp_path / 'nothing'), env=env, cwd=tmp_path)
    assert out.returncode == 2 and 'is not a bag directory or a bag file' in out.stderr
    (tmp_path / 'taken').mkdir()
    out = smc('bag', 'record', '--out', str(tmp_path / 'taken'), env=env, cwd=tmp_path)
    assert out.returncode == 2 and 'a bag is never overwritten' in out.stderr
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'metadata.yaml').write_text('not: a bag\n')
    out = smc('bag', 'play', str(tmp_path / 'junk'), env=env, cwd=tmp_path)
    assert out.returncode == 2 and 'cannot be read as a rosbag2 bag' in out.stderr


@pytest.mark.ros
def test_a_recorded_run_replays_into_perception_and_the_learner(tmp_path, ros_env, start_node):
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image

    from smc_msg_bridge.image import image_to_array
    from smc_ros.perception.observation import stamp_seconds

    # live: the simulator (marker in view at the start), perception, the model-free explorer
    live = [start_node('smc_sim.node', '-p', 'sim_node:seed:=2'),
            start_node('smc_ros.nodes.perception_node', name='live_perception'),
            start_node('smc_ros.nodes.learner_node', '-p',
                       'learner_node:learner.policy:=explore', name='explorer')]
    # asked for a minute, interrupted after 12 s (Ctrl-C): the bag is closed and complete
    bag = tmp_path / 'run'
    rec = subprocess.Popen([SMC, 'bag', 'record', '--out', str(bag), '--duration', '60'],
                           env=ros_env, cwd=str(tmp_path), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while not (bag / 'metadata.yaml').exists() and not any(bag.glob('*.mcap')) and \
            time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(12)
    rec.send_signal(signal.SIGINT)
    stdout, stderr = rec.communicate(timeout=30)
    assert rec.returncode == 0 and 'interrupted' in stderr, stderr
    recorded = json.loads(stdout)
    for p in live:
        p.stop()
    assert recorded['/camera/image_raw'] >= 100, recorded          # 15 Hz for 12 s
    assert recorded['/ir_bump'] > 0 and recorded['/clock'] > 0 and recorded['/cmd_vel'] > 0

    # the metadata says what ros2 bag play needs: the distribution and each topic's QoS
    meta = (bag / 'metadata.yaml').read_text()
    assert 'ros_distro: jazzy' in meta and 'offered_qos_profiles: []' not in meta
    assert 'reliability: reliable' in meta

    # the bag reads back: every message, in time order, images decode
    images = list(read(str(bag), ['/camera/image_raw']))
    assert len(images) == recorded['/camera/image_raw']
    stamps = [m[2] for m in images]
    assert stamps == sorted(stamps)
    first = image_to_array(deserialize_message(images[0][3], Image))
    assert first.shape == (120, 160, 3)
    clock = [deserialize_message(m[3], Clock).clock for m in read(str(bag), ['/clock'])]
    t_first = stamp_seconds(clock[0].sec, clock[0].nanosec)
    t_last = stamp_seconds(clock[-1].sec, clock[-1].nanosec)

    # replay: perception and a learner with a model on disk, on the bag's clock
    model = tmp_path / 'model.sqlite'
    start_node('smc_ros.nodes.perception_node')
    learner = start_node('smc_ros.nodes.learner_node', '-p',
                         f'learner_node:model_path:={model}')
    out = smc('bag', 'play', str(bag), '--topics', '/camera/image_raw', '/ir_bump', '/clock',
              env=ros_env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    played = json.loads(out.stdout)
    assert played['/camera/image_raw'] == recorded['/camera/image_raw']
    time.sleep(1.5)                      # the last images through perception and the learner
    with sqlite3.connect(model) as db:   # what one replay taught (read beside the writer)
        replayed = {q: db.execute(q).fetchall() for q in (
            'SELECT component, id, v, x, y, h FROM states ORDER BY component, id',
            'SELECT component, src, action, dst, n, y FROM links ORDER BY 1, 2, 3, 4')}

    # a replay interrupted (SIGTERM) stops at once, says so, and reports what it sent
    play = subprocess.Popen([SMC, 'bag', 'play', str(bag), '--subscriber-timeout', '0.5'],
                            env=ros_env, cwd=str(tmp_path), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    play.send_signal(signal.SIGTERM)
    stdout, stderr = play.communicate(timeout=10)
    assert play.returncode == 0 and 'interrupted' in stderr, stderr
    assert 0 < json.loads(stdout)['/camera/image_raw'] < recorded['/camera/image_raw']
    assert learner.stop() == 0
    with sqlite3.connect(model) as db:
        states = db.execute('SELECT COUNT(*) FROM states').fetchone()[0]
        epochs, t_min, t_max = db.execute('SELECT COUNT(*), MIN(t), MAX(t) FROM epochs').fetchone()
    # the marker came in and out of view: several states and epochs were learned, all
    # stamped inside the recorded run's simulated time
    assert states >= 2 and epochs >= 2, (states, epochs, learner.log()[-2000:])
    assert t_first - 0.5 <= t_min <= t_max <= t_last + 0.5, (t_min, t_max, t_first, t_last)

    # offline, no ROS graph: the same bag read straight into the core learns the same model
    offline = tmp_path / 'offline.sqlite'
    out = smc('bag', 'learn', str(bag), '--model', str(offline), '--params-file', CONFIG,
              env=ros_env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)['images'] == recorded['/camera/image_raw']
    with sqlite3.connect(offline) as db:
        learned = {q: db.execute(q).fetchall() for q in replayed}
    (states_q, links_q) = replayed
    assert learned[states_q] == replayed[states_q]
    assert [r[:5] for r in learned[links_q]] == [r[:5] for r in replayed[links_q]]
    assert all(abs(p[5] - q[5]) < 1e-9 for p, q in zip(learned[links_q], replayed[links_q]))


LATE_PUBLISHER = """
import sys, time
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('late')
node.create_subscription(String, '/late', lambda m: None, 10)   # the topic is in the graph
print('subscribed', flush=True)
time.sleep(float(sys.argv[1]))
pub = node.create_publisher(String, '/late', QoSProfile(
    depth=7, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
end = time.monotonic() + 20
while time.monotonic() < end:
    pub.publish(String(data='x'))
    rclpy.spin_once(node, timeout_sec=0.05)
"""


@pytest.mark.ros
def test_a_topic_subscribed_before_it_is_published_keeps_its_publishers_qos(tmp_path, ros_env):
    """The simulator subscribes to cmd_vel before the learner publishes it: the recorder
    waits for the publisher, so the bag carries the QoS ``ros2 bag play`` offers again
    (it recorded an empty list when the learner came up late)."""
    late = subprocess.Popen([sys.executable, '-c', LATE_PUBLISHER, '2.0'], env=ros_env,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert late.stdout.readline().strip() == 'subscribed'
        bag = tmp_path / 'late'
        r = smc('bag', 'record', '--out', str(bag), '--topics', '/late', '--duration', '1',
                env=ros_env, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)['/late'] > 0
        meta = (bag / 'metadata.yaml').read_text()
        assert 'offered_qos_profiles: []' not in meta
        # what discovery tells of a publisher (history and depth it does not carry)
        assert 'durability: transient_local' in meta and 'reliability: reliable' in meta, meta
    finally:
        late.kill()
        late.wait()


@pytest.mark.parametrize('msgtype', ['os/msg/system', 'subprocess/Popen', 'sensor_msgs/srv/X',
                                     'sensor_msgs/msg/__loader__', 'not a type'])
def test_a_bag_cannot_make_us_import_what_is_not_a_message_package(msgtype):
    from smc_msg_bridge.bag import BagError, message_class
    with pytest.raises(BagError, match='not a ROS 2 message type'):
        message_class(msgtype)


def test_message_types_of_the_common_interfaces_resolve():
    from sensor_msgs.msg import Image

    from smc_msg_bridge.bag import message_class
    assert message_class('sensor_msgs/msg/Image') is Image
    assert message_class('sensor_msgs/Image') is Image


def test_the_stop_request_is_safe_to_set_from_a_signal_handler():
    # a threading.Event set from a handler can deadlock the main thread inside wait()
    import threading

    from smc_msg_bridge.bag import _Stop
    stop = _Stop()
    t0 = time.monotonic()
    assert stop.wait(0.1) is False and time.monotonic() - t0 >= 0.1
    previous = signal.signal(signal.SIGUSR1, stop.set)
    try:
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGUSR1)).start()
        t0 = time.monotonic()
        for _ in range(10 ** 6):                 # signals landing anywhere in the waits
            if stop.wait(0.001):
                break
        assert stop.is_set() and time.monotonic() - t0 < 2.0
    finally:
        signal.signal(signal.SIGUSR1, previous)


def foreign_mcap(path, texts):
    """A bag as another writer makes it: MCAP written by mcap-ros2-support, no
    metadata.yaml, its own time base."""
    from mcap_ros2.writer import Writer
    with open(path, 'wb') as f:
        w = Writer(f)
        schema = w.register_msgdef('std_msgs/msg/String', 'string data')
        for i, text in enumerate(texts):
            t = 1_700_000_000_000_000_000 + i * 50_000_000
            w.write_message(topic='/chatter', schema=schema, message={'data': text},
                            log_time=t, publish_time=t)
        w.finish()


@pytest.mark.ros
@pytest.mark.parametrize('layout', ['bare file', 'folder without metadata'])
def test_a_bag_from_another_writer_plays_as_a_file_or_a_folder(tmp_path, ros_env, probe,
                                                               layout):
    from std_msgs.msg import String
    texts = [f'message {i}' for i in range(5)]
    folder = tmp_path / 'other'
    folder.mkdir()
    foreign_mcap(folder / 'recording_0.mcap', texts)
    target = folder / 'recording_0.mcap' if layout == 'bare file' else folder
    assert [m[3][:4] for m in read(str(target))]             # it reads
    got = []
    probe.create_subscription(String, '/chatter', lambda m: got.append(m.data), 10)
    play = subprocess.Popen([SMC, 'bag', 'play', str(target)], env=ros_env, cwd=str(tmp_path),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    probe.spin_until(lambda: len(got) == len(texts) or play.poll() is not None, 30,
                     'the messages')
    stdout, stderr = play.communicate(timeout=30)
    assert play.returncode == 0, stderr
    probe.spin_until(lambda: len(got) == len(texts), 5, 'the last messages')
    assert got == texts and json.loads(stdout) == {'/chatter': len(texts)}
    # a folder with two storage files and no metadata is ambiguous: refused by name
    foreign_mcap(folder / 'recording_1.mcap', texts)
    out = smc('bag', 'play', str(folder), env=ros_env, cwd=tmp_path)
    assert out.returncode == 2 and 'no metadata.yaml and 2 storage files' in out.stderr
