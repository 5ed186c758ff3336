"""The long fault suite (``make faults``): what must hold however often a fault is repeated.

Each test prints what it measured. The nodes run as separate processes in a private ROS
domain, as in ``tests/nodes``; a probe in the test plays the sensors (``FakeSensors``) or
the whole simulated robot runs.
"""

import os
import random
import signal
import sqlite3
import time

from conftest import FakeSensors
import numpy as np
import pytest

from smc_ros.models.model_store import read_links

pytestmark = [pytest.mark.ros, pytest.mark.faults, pytest.mark.timeout(1200)]


def _fields(status):
    return {kv.key: kv.value for kv in status.values}


def _moving(m):
    return m.linear.x != 0.0 or m.angular.z != 0.0


def test_twenty_random_sigkills_lose_nothing_committed(start_node, probe, tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus

    from smc_msg_bridge import qos
    statuses = []
    probe.create_subscription(DiagnosticStatus, 'smc/status', statuses.append, qos.SENSOR_SUB)
    FakeSensors(probe)
    model = str(tmp_path / 'model.sqlite')
    rng = random.Random(20)
    before, lost, unusable, created = {}, 0, 0, 0
    for trial in range(20):
        if trial % 4 == 0 and os.path.exists(model):      # a kill while creating the file
            for suffix in ('', '-wal', '-shm'):
                if os.path.exists(model + suffix):
                    os.remove(model + suffix)
            before = {}
            created += 1
        learner = start_node('smc_ros.nodes.learner_node', '-p',
                             f'learner_node:model_path:={model}', name=f'learner{trial}')
        probe.spin_for(rng.uniform(0.3, 4.0))           # from start-up to deciding
        learner.signal(signal.SIGKILL)
        learner.proc.wait(10)
        if not os.path.exists(model):
            continue                                     # killed before it got so far
        conn = sqlite3.connect(model)
        ok = conn.execute('PRAGMA integrity_check').fetchone()[0]
        conn.close()
        if ok != 'ok':
            unusable += 1
            continue
        links = read_links(model)
        lost += sum(max(0, n - links.get(k, (0, 0))[0]) for k, (n, _) in before.items())
        before = links
    # and the file the storm leaves is used by the next learner, which learns on
    statuses.clear()
    last = start_node('smc_ros.nodes.learner_node', '-p', f'learner_node:model_path:={model}',
                      name='learner_after')
    probe.spin_until(lambda: statuses and int(_fields(statuses[-1])['epochs']) >
                     sum(n for n, _ in before.values()), 60, 'learning after the storm')
    print(f'20 SIGKILLs ({created} of them around file creation): {lost} committed link '
          f'counts lost, {unusable} unusable files')
    assert lost == 0 and unusable == 0 and 'refusing' not in last.log()


def test_thirty_stalls_stop_the_robot_within_input_timeout(start_node, probe):
    from geometry_msgs.msg import Twist

    from smc_msg_bridge import qos
    cmds = []
    probe.create_subscription(Twist, 'cmd_vel', lambda m: cmds.append((time.monotonic(), m)),
                              qos.COMMAND)
    sensors = FakeSensors(probe)
    start_node('smc_ros.nodes.learner_node')
    delays = []
    for trial in range(30):
        probe.spin_until(lambda: cmds and _moving(cmds[-1][1]), 30, 'the learner driving')
        sensors.beam_on = sensors.obs_on = False
        t_stop = time.monotonic()
        probe.spin_until(lambda: cmds[-1][0] > t_stop and not _moving(cmds[-1][1]), 5,
                         'a zero twist')
        zero_at = next(t for t, m in cmds if t > t_stop and not _moving(m))
        probe.spin_for(0.5)
        assert not any(_moving(m) for t, m in cmds if t > zero_at), 'moved again while stale'
        delays.append(zero_at - t_stop)
        sensors.beam_on = sensors.obs_on = True
    bound = 1.0 + 0.2                                    # input_timeout + 0.2 s
    print(f'stall -> zero twist: {min(delays):.2f}-{max(delays):.2f} s over 30 stalls; '
          f'{sum(d <= bound for d in delays)} of 30 within {bound} s')
    assert all(d <= bound for d in delays)


def _random_cloud(rng, header):
    from sensor_msgs.msg import PointCloud2, PointField
    n_fields = int(rng.integers(0, 12))
    names = ['u', 'v', 'area', 'hue', 'saturation', 'value', 'bbox_w', 'bbox_h', 'label', 'x']
    fields = [PointField(name=str(rng.choice(names)), offset=int(rng.integers(0, 64)),
                         datatype=int(rng.integers(0, 10)), count=int(rng.integers(0, 3)))
              for _ in range(n_fields)]
    width, height = int(rng.integers(0, 20)), int(rng.integers(0, 3))
    step = int(rng.integers(0, 80))
    data = rng.integers(0, 256, int(rng.integers(0, 2000)), dtype=np.uint8)
    if rng.random() < 0.3:      # well-formed layout with wild values
        from smc_msg_bridge.observation import FIELDS, records_to_cloud
        rec = np.zeros(width, dtype=[(n, t) for n, t in FIELDS])
        for n, _ in FIELDS:
            rec[n] = rng.choice([np.nan, np.inf, -1.0, 1e38, 0.5, 2.0], width)
        return records_to_cloud(rec, header)
    return PointCloud2(header=header, height=height, width=width, fields=fields,
                       is_bigendian=bool(rng.random() < 0.1), point_step=step,
                       row_step=step * width, data=data.tobytes(),
                       is_dense=bool(rng.random() < 0.5))


def _random_range(rng, header):
    from sensor_msgs.msg import Range
    vals = [np.nan, np.inf, -np.inf, 0.0, 0.2, -1.0, 1e308]
    return Range(header=header, radiation_type=int(rng.integers(0, 3)),
                 field_of_view=float(rng.choice(vals)), min_range=float(rng.choice(vals)),
                 max_range=float(rng.choice(vals)), range=float(rng.choice(vals)))


def _random_image(rng, header):
    from sensor_msgs.msg import Image
    enc = str(rng.choice(['rgb8', 'bgr8', 'mono8', 'rgba8', 'bgra8', '16UC1', 'yuv422', '',
                          'rgb8 ', 'RGB8']))
    w, h = int(rng.integers(0, 400)), int(rng.integers(0, 300))
    step = int(rng.integers(0, 3 * w + 8))
    data = rng.integers(0, 256, int(rng.integers(0, 4 * w * h + 16)), dtype=np.uint8)
    return Image(header=header, height=h, width=w, encoding=enc,
                 is_bigendian=int(rng.random() < 0.1), step=step, data=data.tobytes())


def _random_twist(rng):
    from geometry_msgs.msg import Twist
    t = Twist()
    vals = [np.nan, np.inf, -np.inf, 1e308, -5.0, 0.1, 0.0]
    t.linear.x, t.linear.y, t.angular.z = (float(rng.choice(vals)) for _ in range(3))
    return t


def test_ten_thousand_random_messages_per_input_topic_crash_nothing(start_node, probe):
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import Twist
    from sensor_msgs.msg import Image, PointCloud2, Range
    from std_msgs.msg import Header

    from smc_msg_bridge import qos
    statuses, observations = [], []
    probe.create_subscription(DiagnosticStatus, 'smc/status', statuses.append, qos.SENSOR_SUB)
    probe.create_subscription(PointCloud2, 'smc/observation', observations.append,
                              qos.SENSOR_SUB)
    # one learner fed by fakes, one perception node, one sim (its cmd_vel fuzzed) on
    # topics of their own so the fuzz reaches only the node it is meant for
    sensors = FakeSensors(probe)
    learner = start_node('smc_ros.nodes.learner_node')
    perception = start_node('smc_ros.nodes.perception_node', '-r',
                            'smc/observation:=fuzz/observation', params_file=None)
    sim = start_node('smc_sim.node', '-r', 'cmd_vel:=fuzz/cmd_vel', '-r',
                     'camera/image_raw:=fuzz/sim_image', '-r', 'ir_bump:=fuzz/sim_bump',
                     '-r', '/clock:=/fuzz_clock')
    pubs = {'smc/observation': probe.create_publisher(PointCloud2, 'smc/observation', 50),
            'ir_bump': probe.create_publisher(Range, 'ir_bump', 50),
            'camera/image_raw': probe.create_publisher(Image, 'camera/image_raw', 50),
            'fuzz/cmd_vel': probe.create_publisher(Twist, 'fuzz/cmd_vel', 50)}
    probe.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()), 30,
                     'every fuzzed node subscribing')
    probe.spin_until(lambda: len(statuses) >= 5, 30, 'the learner deciding')
    rng = np.random.default_rng(10000)
    makers = {'smc/observation': _random_cloud, 'ir_bump': _random_range,
              'camera/image_raw': _random_image}
    for topic, pub in pubs.items():
        for k in range(10000):
            stamp = Time(sec=int(rng.integers(0, 2 ** 31)), nanosec=int(rng.integers(0, 10 ** 9)))
            if rng.random() < 0.5:
                sec, nsec = divmod(int(sensors.now() * 1e9), 10 ** 9)
                stamp = Time(sec=sec, nanosec=nsec)
            header = Header(stamp=stamp, frame_id='fuzz')
            msg = _random_twist(rng) if topic.endswith('cmd_vel') else \
                makers[topic](rng, header)
            pub.publish(msg)
            if k % 20 == 0:
                probe.spin_for(0.0)
    probe.spin_for(2.0)
    for p in (learner, perception, sim):
        assert p.proc.poll() is None, p.log()[-2000:]
    # and they still work: the learner decides on good input, perception perceives
    n = len(statuses)
    probe.spin_until(lambda: len(statuses) > n + 5, 20, 'the learner deciding after the fuzz')
    from smc_msg_bridge.image import array_to_image
    seen = []
    probe.create_subscription(PointCloud2, 'fuzz/observation', seen.append, qos.SENSOR_SUB)
    probe.spin_for(1.0)
    img = np.zeros((120, 160, 3), np.uint8)
    img[40:80, 60:100] = (230, 20, 20)
    for _ in range(20):
        pubs['camera/image_raw'].publish(array_to_image(img, 'rgb8', None, 'camera'))
        probe.spin_for(0.05)
    probe.spin_until(lambda: seen, 10, 'an observation after the fuzz')
    for p in (learner, perception, sim):
        assert 'Traceback' not in p.log()
    print('10,000 random messages on each of smc/observation, ir_bump, camera/image_raw and '
          'cmd_vel: 0 crashes; every node still working')


def _rss_kb(pid):
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    return 0


def test_an_hour_of_simulated_learning_keeps_memory_flat(start_node, probe, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    diags, clock = [], [0.0]
    probe.create_subscription(Clock, '/clock', lambda m: clock.__setitem__(
        0, m.clock.sec + 1e-9 * m.clock.nanosec), 10)
    probe.create_subscription(DiagnosticArray, '/diagnostics',
                              lambda m: diags.append(_fields(m.status[0]))
                              if m.status[0].name.endswith('learner') else None, 10)
    start_node('smc_sim.node', '-p', 'sim_node:real_time_factor:=8.0')
    start_node('smc_ros.nodes.perception_node')
    learner = start_node('smc_ros.nodes.learner_node', '-p',
                         f'learner_node:model_path:={tmp_path / "soak.sqlite"}')
    probe.spin_until(lambda: diags, 60, 'the learner reporting')
    samples = []                                         # (wall s, states, rss kB)
    t0, sim0 = time.monotonic(), clock[0]
    while clock[0] - sim0 < 3600.0 and time.monotonic() - t0 < 1000.0:
        probe.spin_for(5.0)
        samples.append((time.monotonic() - t0, int(diags[-1]['states']),
                        _rss_kb(learner.proc.pid)))
    simulated = clock[0] - sim0
    states = np.array([s for _, s, _ in samples])
    rss = np.array([r for *_, r in samples], float)
    # from when the model has 90% of the states it ends with
    level = int(np.argmax(states >= 0.9 * states[-1]))
    tail = rss[level:]
    spread = (tail.max() - tail.min()) / tail.mean()
    print(f'soak: {samples[-1][0]:.0f} s wall, {simulated:.0f} s simulated, states {states[0]}->'
          f'{states[-1]}, learner RSS {rss[0] / 1024:.1f}->{rss[-1] / 1024:.1f} MiB; from '
          f'{samples[level][0]:.0f} s on it stayed within {100 * spread:.1f}% '
          f'({tail.min() / 1024:.1f}-{tail.max() / 1024:.1f} MiB)')
    assert simulated >= 3600.0 and len(tail) >= 10 and spread <= 0.10


class _NoisyEyes:
    """A camera relay: Gaussian noise of 20/255 on a 30% darker image."""

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def __call__(self, img):
        x = img.astype(np.float32) * 0.7 + self.rng.normal(0.0, 20.0, img.shape)
        return np.clip(x, 0, 255).astype(np.uint8)


def test_noisy_eyes_still_find_the_marker_and_a_trained_model_still_reaches_the_goal(
        tmp_path):
    from smc_ros.perception.colour import ColourConfig, find_components
    from smc_ros.studies.fast_path import FastPath
    from smc_ros.studies.protocol import Job, StudyConfig, run_episode, stages_of

    study = StudyConfig(runs=20)
    job = Job('ch4-study1', 0, 'smdp', study, str(tmp_path))
    (stage,) = stages_of(job)
    path = FastPath(study)
    model = str(tmp_path / 'trained.sqlite')
    try:
        path.begin_stage(job, stage, model)             # train on clean images
        for r in range(study.runs):
            run_episode(path, 1000 * job.seed + r, study, True)
            path.after_run()
        path.end_stage()

        eyes, found, in_view, reached = _NoisyEyes(7), 0, 0, 0
        noisy_cfg = ColourConfig(blur_px=3)
        decide = path.decide

        def noisy_decide(t):
            img = eyes(path._obs['image'])
            obs = find_components(img, noisy_cfg, stamp=t)
            path._prim = path.agent.step(t, obs, path._obs['beam'])

        path.decide = noisy_decide
        path.begin_stage(job, stage, model)             # the trained model, noisy eyes
        runs = 10
        for r in range(runs):
            reached += run_episode(path, 500_000 + r, study, True)['reached']
            path.after_run()
        path.end_stage()
        # how often the marker, in view by ground truth, is found in the noisy image
        path.decide = decide
        for seed in range(200):
            obs, info = path.world.reset(seed=600_000 + seed)
            if 'marker' not in info['in_view']:
                continue
            in_view += 1
            comps = find_components(eyes(obs['image']), noisy_cfg).components
            clean = find_components(obs['image']).components
            found += bool(comps and clean and comps[0].label == clean[0].label and
                          np.hypot(comps[0].u - clean[0].u, comps[0].v - clean[0].v) < 0.05)
    finally:
        path.close()
    print(f'noisy eyes (blur_px 3): the marker found, largest and within 0.05 of its clean '
          f'centroid, in {found} of {in_view} views; the trained model reached the goal in '
          f'{reached} of {runs} runs')
    assert found >= 0.8 * in_view and reached > runs / 2
